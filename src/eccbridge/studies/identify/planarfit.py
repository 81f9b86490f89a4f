"""Identify mu and the turning parameters of the planar model from a run (``--model planar``).

The same scheme as the line fit (:mod:`.linefit`), with the planar model
(:class:`sim_backend.model.planar.PlanarRig`) and the whole pose (x, y, heading):

1. the motor line from the stick phases of the wheel that turns (:mod:`.wheel`, with that
   wheel's mass and eccentricity);
2. shooting segments, one from each stick phase to the next, each starting with the body at
   rest where it was seen (its heading measured, its position solved for) and the turning
   wheels' angle and speed as the segment's unknowns; both wheels' duty schedules drive it;
3. mu on a grid then by Brent's method (positions and heading only), then Levenberg-Marquardt
   on every chosen parameter and the segments' start states, and a profile-likelihood
   interval for each parameter (:mod:`.gauss`).

Any parameter of the planar model can be fitted. A run of the transversal wheel
(examples/profiles/ident-turn.toml) determines mu and the motor well; of the turning
parameters, the case's yaw inertia ``Ic_kg_m2`` is the one its rotation pins down (the default);
the profile says whether a run determined what was asked.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from eccbridge.errors import UsageError
from sim_backend.model.planar import PlanarMode, PlanarRig, PlanarState
from sim_backend.model.planar_params import PLANAR_SPEC, PlanarParams

from .gauss import Block, gauss_newton, profile_interval
from .linefit import (
    MU_GRID,
    RMS_LIMIT,
    Check,
    Estimate,
    brent_minimum,
    estimate,
    segment_starts,
    stick_phases,
)
from .rundata import FloatArray, RunData
from .schedule import DutySchedule
from .shooting import Segment, segments_from
from .stick import (
    MIN_JITTER_M,
    MIN_POSE_SIGMA_M,
    position_noise_m,
    still_noise_m,
    still_runs,
)
from .wheel import WheelConstants, encoder_noise_rad, fit_motor

PLANAR_DEFAULT = ("mu", "M0_n_m", "k_n_m_s", "Ic_kg_m2")
MODEL_RATE_HZ = 125.0
MIN_HEADING_SIGMA_RAD = 1e-5
MAX_STEPS = 200_000
"""Step budget of each advance, always given: the native planar engine takes an advance
without one, at the duties it already has, as a budget of 0 (its first step fails)."""
LOCAL_STEP = (1e-5, 1e-4)


@dataclass
class PlanarFitResult:
    """What ``eccbridge fit --model planar`` reports."""

    run: RunData
    params: PlanarParams
    estimates: list[Estimate]
    checks: list[Check]
    converged: bool
    model_phi_rad: FloatArray
    model_omega_rad_s: FloatArray
    model_x_m: FloatArray
    model_y_m: FloatArray
    model_theta_rad: FloatArray
    simulations: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def problems(self) -> list[str]:
        """The checks that failed, as sentences."""
        return [c.text for c in self.checks if not c.passed]


class PlanarProblem:
    """Shooting segments of the planar model against both encoders and the whole pose."""

    def __init__(
        self,
        run: RunData,
        base: PlanarParams,
        names: Sequence[str],
        starts: Sequence[int],
        sigmas: tuple[float, float, float],
        *,
        use_angles: bool = True,
    ) -> None:
        pose = run.pose
        assert pose is not None and pose.y_m is not None and pose.theta_rad is not None
        self.run = run
        self.base = base
        self.names = tuple(names)
        self.sigma_phi, self.sigma_xy, self.sigma_th = sigmas
        self.use_angles = use_angles
        t = run.t_s
        dt = float(np.median(np.diff(t)))
        self.stride = max(1, int(1.0 / (MODEL_RATE_HZ * dt)))
        self.segments: list[Segment] = segments_from(t, None, starts)
        self.turning = [
            w
            for w, c in ((0, run.counts0), (1, run.counts1))
            if c is not None and int(np.ptp(c)) >= 8
        ]
        self.angles = {w: run.angle_rad(w) for w in (0, 1) if (w == 0 or run.counts1 is not None)}
        s1 = DutySchedule.from_rows(t, run.duty1) if run.duty1 is not None else None
        self.schedules = (DutySchedule.from_rows(t, run.duty0), s1)
        pidx = np.clip(np.searchsorted(pose.t_s, t), 0, pose.t_s.size - 1)
        self.pose_of_row = np.where(np.abs(pose.t_s[pidx] - t) <= 0.5 * dt, pidx, -1)
        layout = []
        self.rows: list[np.ndarray] = []
        self.prow: list[np.ndarray] = []
        pos = 0
        for seg in self.segments:
            rows = np.arange(seg.r0, seg.r1, self.stride)
            prow = rows[self.pose_of_row[rows] >= 0]
            self.rows.append(rows)
            self.prow.append(prow)
            n = len(self.turning) * rows.size + 3 * prow.size
            layout.append((pos, pos + n))
            pos += n
        self.layout = layout
        self.size = pos
        self.simulations = 0

    def params_for(self, g: FloatArray) -> PlanarParams:
        """The base parameters with the globals g put in."""
        return self.base.with_values(**{n: float(v) for n, v in zip(self.names, g, strict=True)})

    def _segment(self, params: PlanarParams, j: int, start: FloatArray) -> FloatArray:
        """Samples (x, y, theta, phi1, phi2, omega of the first turning wheel) at the rows."""
        seg = self.segments[j]
        t = self.run.t_s
        phis = [float(self.angles[w][seg.r0]) if w in self.angles else 0.0 for w in (0, 1)]
        oms = [0.0, 0.0]
        for k, w in enumerate(self.turning):
            phis[w], oms[w] = float(start[2 * k]), float(start[2 * k + 1])
        state = PlanarState(
            seg.t0_s,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            phis[0],
            oms[0],
            phis[1],
            oms[1],
            PlanarMode.STICK,
        )
        rig = PlanarRig(params, state, max_steps=MAX_STEPS)
        rows = self.rows[j]
        out = np.full((rows.size, 6), np.nan)
        s0, s1 = self.schedules
        tt = seg.t0_s
        w_out = self.turning[0] if self.turning else 0
        try:
            for k, i in enumerate(rows):
                ti = float(t[i])
                while tt < ti - 1e-12:
                    nxt = min(ti, _next_change(s0, tt), _next_change(s1, tt))
                    rig.advance(
                        nxt - tt,
                        s0.at(tt),
                        0.0 if s1 is None else s1.at(tt),
                        max_steps=MAX_STEPS,  # always given: see MAX_STEPS
                    )
                    tt = nxt
                st = rig.state
                om = st.omega1_rad_s if w_out == 0 else st.omega2_rad_s
                out[k] = (st.x_m, st.y_m, st.theta_rad, st.phi1_rad, st.phi2_rad, om)
        except Exception:  # ModelError (lift-off, step budget): the rest stays nan
            pass
        return out

    def simulate(
        self, g: FloatArray, loc: Sequence[FloatArray], which: Sequence[int] | None = None
    ) -> list[FloatArray] | None:
        """Every segment's samples (None when the parameters leave the model's domain)."""
        try:
            params = self.params_for(g)
        except UsageError:
            return None
        self.simulations += 1
        idx = range(len(self.segments)) if which is None else which
        return [self._segment(params, j, loc[j]) for j in idx]

    def residuals(self, g: FloatArray, loc: Sequence[FloatArray]) -> FloatArray:
        sims = self.simulate(g, loc)
        if sims is None:
            return np.full(self.size, np.nan)
        return self.residuals_of(sims)

    def placed(self, j: int, sim: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Segment j's model pose in the world: turned by the measured heading, shifted."""
        pose = self.run.pose
        assert pose is not None and pose.y_m is not None and pose.theta_rad is not None
        q0 = self.pose_of_row[self.segments[j].r0]
        th0 = float(pose.theta_rad[q0]) if q0 >= 0 else 0.0
        c, s = math.cos(th0), math.sin(th0)
        x = c * sim[:, 0] - s * sim[:, 1]
        y = s * sim[:, 0] + c * sim[:, 1]
        rows = self.rows[j]
        on = self.pose_of_row[rows] >= 0
        q = self.pose_of_row[rows[on]]
        x = x + np.nanmean(pose.x_m[q] - x[on]) if np.any(on) else x
        y = y + np.nanmean(pose.y_m[q] - y[on]) if np.any(on) else y
        return x, y, th0 + sim[:, 2]

    def residuals_of(self, sims: Sequence[FloatArray]) -> FloatArray:
        """Weighted residuals per segment: turning wheels' angles, then x, y and heading."""
        pose = self.run.pose
        assert pose is not None and pose.y_m is not None and pose.theta_rad is not None
        r = np.empty(self.size)
        for j, sim in enumerate(sims):
            a, b = self.layout[j]
            rows = self.rows[j]
            parts = []
            for w in self.turning:
                d = (sim[:, 3 + w] - self.angles[w][rows]) / self.sigma_phi
                parts.append(d if self.use_angles else np.zeros_like(d))
            x, y, th = self.placed(j, sim)
            on = self.pose_of_row[rows] >= 0
            q = self.pose_of_row[rows[on]]
            parts.append((x[on] - pose.x_m[q]) / self.sigma_xy)
            parts.append((y[on] - pose.y_m[q]) / self.sigma_xy)
            parts.append((th[on] - pose.theta_rad[q]) / self.sigma_th)
            r[a:b] = np.concatenate(parts)
        return r

    def jacobian(
        self, g: FloatArray, loc: Sequence[FloatArray], r: FloatArray
    ) -> tuple[FloatArray, list[Block]]:
        """Forward differences (one simulation per global and per start-state component)."""
        jg = np.empty((self.size, len(self.names)))
        for i in range(len(self.names)):
            step = 1e-6 * max(abs(float(g[i])), 1e-2)
            gp = g.copy()
            gp[i] += step
            jg[:, i] = (self.residuals(gp, loc) - r) / step
        n_loc = loc[0].size if loc else 0
        cols = []
        for k in range(n_loc):
            step = LOCAL_STEP[k % 2]
            lp = [x.copy() for x in loc]
            for x in lp:
                x[k] += step
            cols.append((self.residuals(g, lp) - r) / step)
        blocks = []
        for a, b in self.layout:
            jac = np.stack([c[a:b] for c in cols], axis=1) if cols else np.zeros((b - a, 0))
            blocks.append(Block(np.arange(a, b), jac))
        return jg, blocks


def _next_change(s: DutySchedule | None, t: float) -> float:
    if s is None:
        return math.inf
    for c in s.changes:
        if c.t_s > t + 1e-12:
            return c.t_s
    return math.inf


def _still_intervals(run: RunData, sigma_xy: float, sigma_th: float) -> list[tuple[float, float]]:
    """Where x, y and the heading are all still."""
    pose = run.pose
    assert pose is not None and pose.y_m is not None and pose.theta_rad is not None
    sets = [
        still_runs(pose.t_s, v, s)
        for v, s in ((pose.x_m, sigma_xy), (pose.y_m, sigma_xy), (pose.theta_rad, sigma_th))
    ]
    out = sets[0]
    for other in sets[1:]:
        out = [(max(a, c), min(b, d)) for a, b in out for c, d in other if min(b, d) > max(a, c)]
    return out


def fit_planar(
    run: RunData,
    base: PlanarParams,
    names: Sequence[str] = PLANAR_DEFAULT,
    *,
    progress: Callable[[str], None] | None = None,
) -> PlanarFitResult:
    """Fit ``names`` (planar model parameters) to ``run``; see the module docstring."""
    names = tuple(names)
    for n in names:
        if n not in PLANAR_SPEC:
            raise UsageError(f"unknown planar parameter {n!r} (known: {', '.join(PLANAR_SPEC)})")
    say = progress or (lambda _msg: None)
    pose = run.pose
    if pose is None or pose.y_m is None or pose.theta_rad is None:
        raise UsageError(
            f"the planar fit needs the body's pose x_m, y_m and theta_rad: {run.path} "
            "lacks some; give --track TRACK.csv"
        )
    turned = [int(np.ptp(c)) if c is not None else 0 for c in (run.counts0, run.counts1)]
    if max(turned) < 8:
        raise UsageError(f"no motion in {run.path}: neither wheel's encoder moved")
    sigma_xy = max(position_noise_m(pose.x_m), MIN_JITTER_M)
    sigma_th = max(position_noise_m(pose.theta_rad), MIN_HEADING_SIGMA_RAD)
    intervals = _still_intervals(run, sigma_xy, sigma_th)
    sigma_xy = max(still_noise_m(pose.t_s, pose.x_m, intervals, sigma_xy), MIN_POSE_SIGMA_M)
    sigma_phi = encoder_noise_rad(run.resolution_rad)
    driven = int(np.argmax(turned))
    counts = run.counts0 if driven == 0 else run.counts1
    assert counts is not None
    m, a = (base.m1_kg, base.a1_m) if driven == 0 else (base.m2_kg, base.a2_m)
    wc = WheelConstants(m * a * a, m * a * base.g_m_s2)
    sched = DutySchedule.from_rows(run.t_s, run.duty(driven))
    phases = stick_phases(run, sched, intervals)
    say(f"motor (wheel {driven}): {len(phases)} stick phases")
    motor, mproblem, _s = fit_motor(
        run.t_s, run.angle_rad(driven), counts, phases, wc, run.resolution_rad
    )
    params = base
    for name, value in (("M0_n_m", motor.m0_n_m), ("k_n_m_s", motor.k_n_m_s)):
        if name in names:
            params = params.with_values(**{name: value})
    starts, driven_states = segment_starts(run, motor, mproblem)
    sigmas = (sigma_phi, sigma_xy, sigma_th)

    def start_states(problem: PlanarProblem) -> list[FloatArray]:
        out = []
        for j in range(len(problem.segments)):
            vals: list[float] = []
            for w in problem.turning:
                if w == driven:
                    vals += [float(driven_states[j][0]), float(driven_states[j][1])]
                else:
                    vals += [float(run.angle_rad(w)[starts[j]]), 0.0]
            out.append(np.array(vals))
        return out

    if "mu" in names:
        search = PlanarProblem(run, params, ("mu",), starts, sigmas, use_angles=False)
        loc_s = start_states(search)

        def cost(mu: float) -> float:
            r = search.residuals(np.array([mu]), loc_s)
            return float(r @ r) if np.all(np.isfinite(r)) else math.inf

        grid = [float(v) for v in np.geomspace(MU_GRID[0], MU_GRID[1], MU_GRID[2])]
        costs = [cost(v) for v in grid]
        i = int(np.argmin(costs))
        mu = brent_minimum(
            cost,
            grid[max(0, i - 1)],
            grid[min(len(grid) - 1, i + 1)],
            grid[i],
            costs[i],
            rel_tol=2e-3,
        )
        params = params.with_values(mu=mu)
        say(f"friction alone: mu = {mu:.5f} ({search.simulations} simulations)")
    problem = PlanarProblem(run, params, names, starts, sigmas)
    g0 = np.array([getattr(params, n) for n in names])
    sol = gauss_newton(problem, g0, start_states(problem), max_iter=10, progress=say)
    notes = [] if sol.converged else [f"the fit did not converge in {sol.iterations} iterations"]
    estimates = []
    for i, name in enumerate(names):
        iv = profile_interval(problem, sol, i, lower_bound=PLANAR_SPEC[name][3])
        estimates.append(estimate(name, float(sol.g[i]), iv, PLANAR_SPEC[name][0]))
        say(f"interval of {name}: [{iv.low:.6g}, {iv.high:.6g}]")
    sims = problem.simulate(sol.g, sol.loc)
    assert sims is not None
    r = problem.residuals_of(sims)
    checks = _checks(problem, r, sigmas)
    n_rows = run.t_s.size
    phi, om = np.full(n_rows, np.nan), np.full(n_rows, np.nan)
    xs, ys, ths = (np.full(pose.t_s.size, np.nan) for _ in range(3))
    for j, sim in enumerate(sims):
        rows = problem.rows[j]
        phi[rows] = sim[:, 3 + driven]
        om[rows] = sim[:, 5]
        x, y, th = problem.placed(j, sim)
        on = problem.pose_of_row[rows] >= 0
        q = problem.pose_of_row[rows[on]]
        xs[q], ys[q], ths[q] = x[on], y[on], th[on]
    return PlanarFitResult(
        run,
        problem.params_for(sol.g),
        estimates,
        checks,
        sol.converged,
        phi,
        om,
        xs,
        ys,
        ths,
        problem.simulations,
        notes,
    )


def _checks(
    problem: PlanarProblem, r: FloatArray, sigmas: tuple[float, float, float]
) -> list[Check]:
    parts: dict[str, list[FloatArray]] = {"wheel angle": [], "position": [], "heading": []}
    for j, (a, _b) in enumerate(problem.layout):
        n_ang = len(problem.turning) * problem.rows[j].size
        n_p = problem.prow[j].size
        parts["wheel angle"].append(r[a : a + n_ang])
        parts["position"].append(r[a + n_ang : a + n_ang + 2 * n_p])
        parts["heading"].append(r[a + n_ang + 2 * n_p : a + n_ang + 3 * n_p])
    units = {
        "wheel angle": ("mrad", sigmas[0] * 1e3),
        "position": ("mm", sigmas[1] * 1e3),
        "heading": ("mrad", sigmas[2] * 1e3),
    }
    out = []
    for what, chunks in parts.items():
        v = np.concatenate(chunks) if chunks else np.zeros(0)
        rms = float(np.sqrt(np.nanmean(v * v))) if v.size else 0.0
        unit, noise = units[what]
        ok = bool(math.isfinite(rms) and rms <= RMS_LIMIT)
        out.append(
            Check(
                f"{what}: residual RMS / noise",
                rms,
                RMS_LIMIT,
                ok,
                f"the planar model does not explain the {what}: residual RMS {rms:.1f} "
                f"times the noise of {noise:.3g} {unit}",
            )
        )
    return out
