"""The identification's parts on their own: engine, wheel fit, schedule, stillness, surfaces."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from eccbridge.errors import UsageError
from eccbridge.studies.identify.gauss import (
    CHI2_95,
    Block,
    gauss_newton,
    normal_equations,
    profile_interval,
)
from eccbridge.studies.identify.rundata import FloatArray, applied_duty
from eccbridge.studies.identify.schedule import DutySchedule
from eccbridge.studies.identify.stick import position_noise_m, still_runs
from eccbridge.studies.identify.wheel import (
    Phase,
    WheelConstants,
    fit_motor,
    quantised_residual,
    repeated_readings,
)
from eccbridge.surfaces import Surface, add_surface, load_library, lookup_mu, normalise
from sim_backend.model import Encoder, LineRig, Params, RigState


class Linear:
    """y = a*x + b + c_j per block j: two globals (a, b would be confounded: b only), locals."""

    def __init__(self, rng: np.random.Generator, blocks: int = 5, n: int = 40) -> None:
        self.x = [rng.uniform(-1, 1, n) for _ in range(blocks)]
        self.true = (2.0, 0.5)
        self.off = rng.normal(0, 1, blocks)
        self.y = [
            self.true[0] * x + self.true[1] * x**2 + c + rng.normal(0, 1, n)
            for x, c in zip(self.x, self.off, strict=True)
        ]

    def residuals(self, g: FloatArray, loc: Sequence[FloatArray]) -> FloatArray:
        return np.concatenate(
            [g[0] * x + g[1] * x**2 + c[0] - y for x, y, c in zip(self.x, self.y, loc, strict=True)]
        )

    def jacobian(
        self, g: FloatArray, loc: Sequence[FloatArray], r: FloatArray
    ) -> tuple[FloatArray, list[Block]]:
        jg = np.concatenate([np.stack([x, x**2], axis=1) for x in self.x])
        n = self.x[0].size
        blocks = [Block(np.arange(j * n, (j + 1) * n), np.ones((n, 1))) for j in range(len(self.x))]
        return jg, blocks


def test_block_elimination_equals_the_dense_solution() -> None:
    prob = Linear(np.random.default_rng(1))
    g0, loc0 = np.zeros(2), [np.zeros(1) for _ in prob.x]
    r = prob.residuals(g0, loc0)
    jg, blocks = prob.jacobian(g0, loc0, r)
    dg, dl = normal_equations(r, jg, blocks).step()
    dense = np.zeros((r.size, 2 + len(blocks)))
    dense[:, :2] = jg
    for j, b in enumerate(blocks):
        dense[b.rows, 2 + j] = b.jac[:, 0]
    ref = np.linalg.lstsq(dense, -r, rcond=None)[0]
    assert np.allclose(dg, ref[:2]) and np.allclose([d[0] for d in dl], ref[2:])


def test_profile_interval_of_a_linear_model_is_the_exact_one() -> None:
    prob = Linear(np.random.default_rng(2))
    sol = gauss_newton(prob, np.zeros(2), [np.zeros(1) for _ in prob.x])
    assert sol.converged
    dense = np.zeros((sol.r.size, 2 + len(prob.x)))
    dense[:, :2] = sol.jg
    for j, b in enumerate(sol.blocks):
        dense[b.rows, 2 + j] = 1.0
    cov = np.linalg.inv(dense.T @ dense)
    for i in (0, 1):
        iv = profile_interval(prob, sol, i)
        half = math.sqrt(CHI2_95 * cov[i, i] * sol.variance_scale)
        # the search stops within 5 % of the chi2 rise: 2.5 % of the distance
        assert sol.g[i] - iv.low == pytest.approx(half, rel=0.026)
        assert iv.high - sol.g[i] == pytest.approx(half, rel=0.026)
        assert iv.low < prob.true[i] < iv.high


def test_the_wheel_equation_gives_m0_and_k_from_a_clamped_rig() -> None:
    p = Params(mu=5.0, M0_n_m=0.37, k_n_m_s=0.022)  # the case never slides
    enc = Encoder(1920)
    rig = LineRig(p, RigState())
    t, phi, duty = [], [], []
    for d, n in ((128 / 255, 200), (0.0, 150), (-1.0, 300)):
        for _ in range(n):
            t.append(rig.t_s)
            phi.append(rig.state.phi_rad)
            duty.append(d)
            rig.advance(0.004, d)
    counts = np.array([enc.counts(v) for v in phi])
    res = enc.resolution_rad
    edges = [0, 200, 350, 650]
    phases = [Phase(edges[i] + 1, edges[i + 1], duty[edges[i] + 1]) for i in range(3)]
    wc = WheelConstants(0.5 * 0.06**2, 0.5 * 0.06 * 9.8)
    fit, _problem, _sol = fit_motor(np.array(t), (counts + 0.5) * res, counts, phases, wc, res)
    assert fit.converged and fit.rms_ratio < 1.5
    se = np.sqrt(np.diag(fit.cov))
    assert abs(fit.m0_n_m - 0.37) < 4 * se[0] and se[0] < 1e-3 * 0.37
    assert abs(fit.k_n_m_s - 0.022) < 4 * se[1] and se[1] < 1e-3 * 0.022


def test_a_repeated_reading_counts_once_at_the_middle_of_its_run() -> None:
    counts = np.array([10, 10, 10, 20, 40, 40])
    repeated = repeated_readings(counts)
    assert repeated.tolist() == [True, False, True, False, False, True]
    res = 0.01
    r = quantised_residual(np.array([0.1, 0.1004, 0.1, 0.2, 0.4, 0.4]), counts, res, repeated, 1.0)
    assert r[[0, 2, 5]].tolist() == [0.0, 0.0, 0.0]
    assert r[1] == pytest.approx(0.1004 - 0.105)  # from the count's centre
    assert r[3] == pytest.approx(0.2 - 0.205)


def test_duty_changes_between_rows_have_candidate_ticks() -> None:
    t = np.arange(0, 0.05, 0.004)
    duty = np.where(t < 0.02, 0.0, -1.0)
    s = DutySchedule.from_rows(t, duty)
    (c,) = s.changes
    assert c.candidates_s == pytest.approx((0.017, 0.018, 0.019, 0.020))
    assert s.at(0.0195) == 0.0 and s.at(0.0201) == -1.0  # the row that shows it, by default
    assert s.with_choice(0, 0).at(0.0175) == -1.0
    assert s.pieces(0.0, 0.03) == [(0.0, c.t_s, 0.0), (c.t_s, 0.03, -1.0)]
    q15 = np.round(np.array([0.5, -0.8, 0.999, 0.3, 0.7]) * 32767) / 32767  # as telemetry has them
    # as the firmware rounds float32(d)*255: 0.3 -> 77 (76.5000003), 0.7 -> 178 (178.4999997)
    assert applied_duty(q15).tolist() == [128 / 255, -204 / 255, 1.0, 77 / 255, 178 / 255]


def test_still_runs_and_noise_from_a_noisy_staircase() -> None:
    rng = np.random.default_rng(4)
    t = np.arange(0, 3, 0.002)
    x = np.where(t < 1.0, 0.0, np.where(t < 1.2, 0.05 * (t - 1.0) / 0.2, 0.05))
    x = x + rng.normal(0, 0.5e-3, t.size)
    assert position_noise_m(x) == pytest.approx(0.5e-3, rel=0.1)
    runs = still_runs(t, x, 0.5e-3)
    assert len(runs) == 2
    (a0, b0), (a1, b1) = runs
    assert a0 == 0.0 and 0.85 < b0 < 1.0 and 1.2 < a1 < 1.35 and b1 > 2.9


def test_surface_library(tmp_path: Path) -> None:
    lib = tmp_path / "s.toml"
    assert lookup_mu("0.41", lib) == 0.41
    assert lookup_mu("Laminated chipboard 1", lib) == 0.31
    assert normalise("  Laminated__chipboard - 2 ") == "laminated-chipboard-2"
    with pytest.raises(UsageError, match="neither a number nor a known surface"):
        lookup_mu("ice", lib)
    with pytest.raises(UsageError, match=">= 0"):
        lookup_mu("-1", lib)
    add_surface(Surface("Ice rink", 0.05, "measured", 0.04, 0.06), lib)
    add_surface(Surface("glass", 0.5, "our glass"), lib)  # overrides Table 2's
    found = load_library(lib)
    assert found["ice-rink"].mu == 0.05 and found["ice-rink"].high == 0.06
    assert lookup_mu("glass", lib) == 0.5 and lookup_mu("plywood", lib) == 0.34
    lib.write_text("[surfaces.x]\nmu = 'high'\n")
    with pytest.raises(UsageError, match="must be a number"):
        load_library(lib)
