"""The motor line of eq. (4) from the wheel's own motion while the case sticks.

While the case is at rest the eccentric obeys the third of eq. (5) with ``vdot = 0``, exactly:

    m1*a**2*phiddot = d*M0 - k*omega - m1*a*g*sin(phi)

(the duty-commanded form of eq. (4), ``M = d*M0 - k*omega``; docs/model.md). Each stick phase
of constant duty is an initial-value problem in (phi, omega) alone, so M0 and k are found by
shooting: the phases' start states are nuisance parameters, all phases share (M0, k), and the
residuals are the encoder's angles (count centres) against the integrated angle. There is no
numerical differentiation of the quantised angle anywhere; the only approximation is RK4 with
steps of at most 4 ms (error about 1e-8 rad, far below one count).

Rows whose count equals the previous row's carry no new information (the same quantisation
error again): each run of equal counts counts once, at its middle row (:func:`repeated_readings`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from eccbridge.errors import UsageError

from .gauss import Block, Solution, gauss_newton
from .rundata import FloatArray

MAX_STEP_S = 4e-3
ENCODER_NOISE_FACTOR = 1.5
"""The encoder's noise as a multiple of a uniform quantisation error's (see encoder_noise_rad)."""
MIN_SAMPLES = 6
"""Distinct encoder readings a stick phase needs to take part (4 unknowns of its own + 2)."""


@dataclass(frozen=True, slots=True)
class Phase:
    """Rows ``[i0, i1)`` of a run in which the case sticks and the duty is constant.

    ``rest`` numbers the rest (the still interval) the phase belongs to: a rest with duty
    changes in it holds several phases.
    """

    i0: int
    i1: int
    duty: float
    rest: int = 0


@dataclass(frozen=True, slots=True)
class WheelConstants:
    """The known part of the wheel's equation: ``J = m1*a**2`` and ``A*g = m1*a*g``."""

    j_kg_m2: float
    ag_n_m: float


@dataclass(frozen=True, slots=True)
class MotorFit:
    """(M0, k), their covariance, each phase's start state, and the residuals' size."""

    m0_n_m: float
    k_n_m_s: float
    cov: FloatArray
    phi0_rad: FloatArray
    omega0_rad_s: FloatArray
    phases: tuple[Phase, ...]
    rms_ratio: float
    samples: int
    converged: bool


def informative(counts: np.ndarray) -> np.ndarray:
    """Positions standing for each run of equal readings (its middle one): for counting."""
    if counts.size == 0:
        return np.zeros(0, dtype=np.int64)
    starts = np.concatenate(([0], np.nonzero(np.diff(counts) != 0)[0] + 1))
    ends = np.concatenate((starts[1:], [counts.size]))
    return ((starts + ends - 1) // 2).astype(np.int64)


def encoder_noise_rad(resolution_rad: float) -> float:
    """The encoder angle's noise level: :data:`ENCODER_NOISE_FACTOR` times ``res/sqrt(12)``.

    ``res/sqrt(12)`` is the standard deviation of an error uniform over one count. Least
    squares on the count centres of a smooth, densely sampled angle is, however, biased by about
    one standard error (the quantisation errors are a deterministic function of the angle, not
    independent noise: measured on runs of the wheel alone, docs/identification.md), so the
    intervals are taken on a noise that large.
    """
    return ENCODER_NOISE_FACTOR * resolution_rad / math.sqrt(12.0)


def repeated_readings(counts: np.ndarray) -> np.ndarray:
    """True for the readings that repeat a count: all of each run of equal counts but its middle.

    Readings of the same count in a row share one quantisation error (a wheel at rest, or too
    slow to leave a count between rows), so each run counts once. The reading kept is the run's
    middle one: where a slow wheel is about half-way through the count, so that its error is as
    likely positive as negative. (Keeping the first reading after a count changes would pick
    the moments the wheel has just crossed a count's edge: an error of half a count, always in
    the sense of motion.)
    """
    out = np.ones(counts.size, dtype=bool)
    out[informative(counts)] = False
    return out


def quantised_residual(
    pred: FloatArray, counts: np.ndarray, resolution: float, repeated: np.ndarray, sigma: float
) -> FloatArray:
    """Model angle against encoder readings (count centres), in units of the quantisation noise.

    A reading's error is uniform over one count: standard deviation ``resolution/sqrt(12)``
    about the count's centre. Repeated readings (:func:`repeated_readings`) give 0.
    """
    centre = (counts + 0.5) * resolution
    out: FloatArray = np.where(repeated, 0.0, pred - centre) / sigma
    return out


def distinct_rows(counts: np.ndarray, i0: int, i1: int) -> np.ndarray:
    """Rows in [i0, i1) standing for each run of equal counts (its middle one)."""
    return i0 + informative(counts[i0:i1])


class _Batch:
    """All phases padded to one length, for integration in lock step (one numpy op per stage).

    Each phase is sampled every ``stride``-th row from its start, so that one RK4 step spans
    about :data:`MAX_STEP_S`; ``rows[j]`` are phase j's rows in the run.
    """

    def __init__(
        self, t: FloatArray, angle: FloatArray, counts: np.ndarray, phases: Sequence[Phase]
    ) -> None:
        dt_rows = float(np.median(np.diff(t))) if t.size > 1 else MAX_STEP_S
        stride = max(1, int(MAX_STEP_S / dt_rows + 1e-9))
        self.rows = [np.arange(ph.i0, ph.i1, stride) for ph in phases]
        lens = [r.size for r in self.rows]
        n = max(lens)
        self.lens = lens
        self.p = len(phases)
        self.n = n
        self.dt = np.zeros((self.p, n))
        self.obs = np.zeros((self.p, n))
        self.w = np.zeros((self.p, n))
        self.counts = np.zeros((self.p, n), dtype=np.int64)
        self.repeated = np.zeros((self.p, n), dtype=bool)
        """Repeated readings (see :func:`repeated_readings`): no residual."""
        self.duty = np.array([ph.duty for ph in phases])
        for j, rows in enumerate(self.rows):
            m = rows.size
            self.dt[j, 1:m] = np.diff(t[rows])
            self.obs[j, :m] = angle[rows]
            self.w[j, :m] = 1.0
            self.counts[j, :m] = counts[rows]
            self.repeated[j, :m] = repeated_readings(counts[rows])
        self.samples = int(self.w.sum())

    def integrate(
        self, phi0: FloatArray, om0: FloatArray, m0: float, k: float, wc: WheelConstants
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Angle, speed and the angle's sensitivities to (phi0, omega0, M0, k) at every row.

        Shapes (p, n), (p, n) and (p, n, 4); padded rows after a phase's end hold junk.

        Classical RK4 on the state and its variational equations, one step per row (split so
        that no step exceeds :data:`MAX_STEP_S`), written out per component to keep the number
        of array operations per stage small.
        """
        p, n = self.p, self.n
        inv_j = 1.0 / wc.j_kg_m2
        agj = wc.ag_n_m * inv_j
        kj = k * inv_j
        dm = self.duty * (m0 * inv_j)
        dj = self.duty * inv_j
        sin, cos = np.sin, np.cos
        phi = np.empty((p, n))
        omega = np.empty((p, n))
        sens = np.empty((p, n, 4))
        ph = np.asarray(phi0, dtype=np.float64).copy()
        om = np.asarray(om0, dtype=np.float64).copy()
        sp = np.zeros((p, 4))
        so = np.zeros((p, 4))
        sp[:, 0] = 1.0
        so[:, 1] = 1.0
        phi[:, 0] = ph
        omega[:, 0] = om
        sens[:, 0, :] = sp
        src = np.zeros((p, 4))

        def f(
            ph_: FloatArray, om_: FloatArray, sp_: FloatArray, so_: FloatArray
        ) -> tuple[FloatArray, FloatArray, FloatArray]:
            acc = dm - kj * om_ - agj * sin(ph_)
            src[:, 2] = dj
            src[:, 3] = -om_ * inv_j
            dso = (-agj * cos(ph_))[:, None] * sp_ - kj * so_ + src
            return acc, so_, dso

        for i in range(1, n):
            dt = self.dt[:, i]
            sub = max(1, math.ceil(float(dt.max()) / MAX_STEP_S - 1e-9))
            h = dt / sub
            h2 = 0.5 * h
            h6 = h / 6.0
            hc, h2c, h6c = h[:, None], h2[:, None], h6[:, None]
            for _ in range(sub):
                a1, dsp1, dso1 = f(ph, om, sp, so)
                a2, dsp2, dso2 = f(ph + h2 * om, om + h2 * a1, sp + h2c * dsp1, so + h2c * dso1)
                om2 = om + h2 * a1
                om3 = om + h2 * a2
                a3, dsp3, dso3 = f(ph + h2 * om2, om3, sp + h2c * dsp2, so + h2c * dso2)
                om4 = om + h * a3
                a4, dsp4, dso4 = f(ph + h * om3, om4, sp + hc * dsp3, so + hc * dso3)
                ph = ph + h6 * (om + 2.0 * om2 + 2.0 * om3 + om4)
                om = om + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                sp = sp + h6c * (dsp1 + 2.0 * dsp2 + 2.0 * dsp3 + dsp4)
                so = so + h6c * (dso1 + 2.0 * dso2 + 2.0 * dso3 + dso4)
            phi[:, i] = ph
            omega[:, i] = om
            sens[:, i, :] = sp
        return phi, omega, sens


def _initial_guess(b: _Batch, wc: WheelConstants) -> tuple[FloatArray, FloatArray, float, float]:
    """The integral form of the wheel's equation, linear in (phi0, omega0, M0, k): a start.

    ``J*(phi - phi0 - omega0*tau) = d*M0*tau**2/2 - k*int(phi - phi0) - A*g*int int sin(phi)``
    with the integrals taken over the measured angles (trapezoids), solved as one least-squares
    problem whose normal equations are reduced phase by phase as in :func:`fit_motor`.
    """

    def cumtrap(y: FloatArray, dt: FloatArray) -> FloatArray:
        out = np.zeros_like(y)
        out[:, 1:] = np.cumsum(0.5 * dt[:, 1:] * (y[:, 1:] + y[:, :-1]), axis=1)
        return out

    tau = np.cumsum(b.dt, axis=1)
    rel = b.obs - b.obs[:, :1]
    i1 = cumtrap(rel, b.dt)
    i2 = cumtrap(cumtrap(np.sin(b.obs), b.dt), b.dt)
    # columns: M0, k (global), phi0, omega0 (local); rows weighted by b.w
    cg = np.stack([b.duty[:, None] * tau**2 / (2.0 * wc.j_kg_m2), -i1 / wc.j_kg_m2], axis=2)
    cl = np.stack([np.ones_like(tau), tau], axis=2)
    rhs = b.obs + wc.ag_n_m * i2 / wc.j_kg_m2
    w = b.w[:, :, None]
    cg, cl, rhs = cg * w, cl * w, rhs * b.w
    sol_g = _solve_reduced(cg, cl, rhs)
    loc = np.array(
        [np.linalg.lstsq(cl[j], rhs[j] - cg[j] @ sol_g, rcond=None)[0] for j in range(b.p)]
    )
    return loc[:, 0], loc[:, 1], float(sol_g[0]), float(sol_g[1])


def _solve_reduced(cg: FloatArray, cl: FloatArray, rhs: FloatArray) -> FloatArray:
    """Globals of the least-squares solution of ``[cg | cl] x = rhs`` (per-phase locals out)."""
    hgg = np.zeros((cg.shape[2], cg.shape[2]))
    gg = np.zeros(cg.shape[2])
    for j in range(cg.shape[0]):
        a_g, a_l, r = cg[j], cl[j], rhs[j]
        inv_ll = np.linalg.pinv(a_l.T @ a_l)
        h_lg = a_l.T @ a_g
        hgg += a_g.T @ a_g - h_lg.T @ inv_ll @ h_lg
        gg += a_g.T @ r - h_lg.T @ inv_ll @ (a_l.T @ r)
    sol: FloatArray = np.asarray(np.linalg.solve(hgg, gg), dtype=np.float64)
    return sol


class MotorProblem:
    """The stick phases' encoder residuals (in units of the quantisation noise) for the engine.

    Globals ``(M0, k)``; each phase's locals ``(phi0, omega0)``. The Jacobian comes from the
    variational equations integrated with the state, so it is exact to the integration error.
    """

    def __init__(
        self, batch: _Batch, wc: WheelConstants, sigma_rad: float, resolution_rad: float
    ) -> None:
        self.batch = batch
        self.resolution = resolution_rad
        self.wc = wc
        self.sigma_rad = sigma_rad
        mask = batch.w.ravel() > 0.0
        self.keep = np.nonzero(mask)[0]
        rows_of = np.full(batch.w.size, -1, dtype=np.int64)
        rows_of[self.keep] = np.arange(self.keep.size)
        self.rows = [rows_of[j * batch.n : (j + 1) * batch.n] for j in range(batch.p)]
        self.rows = [r[r >= 0] for r in self.rows]

    def run(
        self, g: FloatArray, loc: Sequence[FloatArray]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Angle, speed and sensitivities of every phase for globals g and locals loc."""
        phi0 = np.array([x[0] for x in loc])
        om0 = np.array([x[1] for x in loc])
        return self.batch.integrate(phi0, om0, float(g[0]), float(g[1]), self.wc)

    def residuals(self, g: FloatArray, loc: Sequence[FloatArray]) -> FloatArray:
        pred, _om, _sens = self.run(g, loc)
        b = self.batch
        k = self.keep
        return quantised_residual(
            pred.ravel()[k],
            b.counts.ravel()[k],
            self.resolution,
            b.repeated.ravel()[k],
            self.sigma_rad,
        )

    def jacobian(
        self, g: FloatArray, loc: Sequence[FloatArray], r: FloatArray
    ) -> tuple[FloatArray, list[Block]]:
        _pred, _om, sens = self.run(g, loc)
        k = self.keep
        b = self.batch
        flat = sens.reshape(-1, 4)[k] / self.sigma_rad
        flat[b.repeated.ravel()[k]] = 0.0  # repeated readings carry no residual
        jg = flat[:, 2:].copy()
        blocks = [Block(rows, flat[rows, :2]) for rows in self.rows]
        return jg, blocks


def usable_phases(counts: np.ndarray, phases: Sequence[Phase]) -> list[Phase]:
    """The phases with enough distinct readings, each cut after its last new reading."""
    use = []
    for ph in phases:
        rows = distinct_rows(counts, ph.i0, ph.i1)
        if rows.size >= MIN_SAMPLES:
            use.append(Phase(ph.i0, int(rows[-1]) + 1, ph.duty, ph.rest))
    return use


def fit_motor(
    t: FloatArray,
    angle: FloatArray,
    counts: np.ndarray,
    phases: Sequence[Phase],
    wc: WheelConstants,
    resolution_rad: float,
) -> tuple[MotorFit, MotorProblem, Solution]:
    """Gauss-Newton on (M0, k) and every phase's start state; see the module docstring.

    ``resolution_rad`` is one encoder count; the residuals are in units of
    :func:`encoder_noise_rad` of it.
    """
    use = usable_phases(counts, phases)
    if not use:
        raise UsageError(
            "the motor (M0, k) needs the wheel turning while the case sticks: no stick phase "
            f"with {MIN_SAMPLES} or more distinct encoder readings in this run"
        )
    b = _Batch(t, angle, counts, use)
    try:
        phi0, om0, m0, k = _initial_guess(b, wc)
    except np.linalg.LinAlgError:
        raise UsageError(
            "the motor (M0, k) cannot be told apart in this run: its stick phases do not show "
            "the wheel at several speeds and duties (run examples/profiles/ident-line.toml)"
        ) from None
    problem = MotorProblem(b, wc, encoder_noise_rad(resolution_rad), resolution_rad)
    loc = [np.array([a, w]) for a, w in zip(phi0, om0, strict=True)]
    sol = gauss_newton(problem, np.array([m0, k]), loc)
    cov = sol.normal.covariance() * sol.variance_scale
    rms_ratio = math.sqrt(sol.chi2 / sol.dof)
    fit = MotorFit(
        float(sol.g[0]),
        float(sol.g[1]),
        cov,
        np.array([x[0] for x in sol.loc]),
        np.array([x[1] for x in sol.loc]),
        tuple(use),
        rms_ratio,
        b.samples,
        sol.converged,
    )
    return fit, problem, sol
