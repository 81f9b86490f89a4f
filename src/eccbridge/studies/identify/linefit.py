"""Identify mu, M0 and k of the line model from one run (docs/identification.md).

Three stages, each started from the one before:

1. **Stick phases and the motor.** Where the body is still (:mod:`.stick`) the wheel's own
   equation holds exactly; fitting it to the encoder gives M0, k and each phase's start state
   (:mod:`.wheel`). Without a position the case is taken to be held for the whole run.
2. **Friction, alone.** Each stick phase starts a shooting segment of the line model on the
   run's duty (:mod:`.shooting`); with the motor known, mu is found by a search on the positions
   of the segments in which the body travelled farthest: a coarse grid over every plausible
   surface, then Brent's method. Then each duty change is put on the unseen control tick that
   fits best, and slides longer than :data:`MAX_SEGMENT_S` are cut into pieces.
3. **All together.** Levenberg-Marquardt on the chosen parameters and every segment's start
   state, on the encoder's angles and the positions; then a profile-likelihood interval for each
   parameter (:mod:`.gauss`), and the checks that say whether the model explains the run.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from eccbridge.errors import UsageError
from sim_backend.model.params import Params

from .gauss import (
    Block,
    Interval,
    Problem,
    Solution,
    gauss_newton,
    normal_equations,
    profile_interval,
)
from .rundata import FloatArray, RunData, require_wheel0_motion
from .schedule import DutySchedule
from .shooting import LineShooting, Prediction, Segment, segments_from
from .stick import (
    MIN_JITTER_M,
    MIN_POSE_SIGMA_M,
    position_noise_m,
    still_noise_m,
    still_runs,
)
from .wheel import (
    MotorFit,
    MotorProblem,
    Phase,
    WheelConstants,
    encoder_noise_rad,
    fit_motor,
    quantised_residual,
    repeated_readings,
)

LINE_FITTABLE = ("mu", "M0_n_m", "k_n_m_s")
MODEL_RATE_HZ = 125.0
"""The model is compared with the wheel angle at about this rate (every n-th row)."""
RMS_LIMIT = 2.0
"""A channel whose residual RMS exceeds this many noise levels is not explained by the model."""
SIDEWAYS_LIMIT_M = 0.002
TURN_LIMIT_RAD = math.radians(1.0)
MIN_TRAVEL_NOISE = 10.0
"""mu needs the body to travel at least this many position-noise levels (and 1 mm)."""
MIN_TRAVEL_M = 0.001
HOPELESS_RMS = 20.0
"""Stick-phase residuals this many times the noise: the run is not one of this model at all."""
MAX_REL_WIDTH = 0.5
"""An interval wider than this fraction of its value is reported as not identified."""
MU_GRID = (0.05, 1.5, 16)
"""The first search for mu: this many values from ... to ..., geometrically spaced."""
MU_SEARCH_TOL = 2e-3
SEARCH_SEGMENTS = 4
"""The first search for mu uses only the segments in which the body travelled farthest."""
AFTER_CHANGE_S = 0.1
"""A segment starts this long after a duty change inside a rest (see segment_starts)."""
EXHAUSTIVE_TICKS = 6
"""Up to this many candidate ticks of a duty change are all tried."""
MERGE_FIRST_M_S = 0.005
MERGE_FITTED_M_S = 0.0005
"""A rest is dropped where the model arrives faster than this (first guess / fitted model)."""
MAX_SEGMENT_S = 0.8
MIN_PIECE_S = 0.25
MOVING_V_M_S = 0.005
"""A long slide is cut where the model's case moves at least this fast."""
FD_STEP = {"mu": 1e-6, "M0_n_m": 1e-6, "k_n_m_s": 1e-7}
LOCAL_FD_STEP = (1e-5, 1e-4, 1e-5)


@dataclass(frozen=True, slots=True)
class Estimate:
    """One parameter: value and 95 % interval, or why there is none."""

    name: str
    value: float
    low: float
    high: float
    unit: str
    status: str = "fitted"
    """``fitted``, ``fixed`` (given, not fitted) or ``not identified: <why>``."""

    @property
    def identified(self) -> bool:
        """Whether the run determines the parameter (a bounded, narrow interval)."""
        return self.status == "fitted"


@dataclass(frozen=True, slots=True)
class Check:
    """One test of the fit: a measured value against its limit."""

    name: str
    value: float
    limit: float
    passed: bool
    text: str
    """What a failure means, as a sentence."""


@dataclass
class LineFitResult:
    """What ``eccbridge fit`` reports for the line model."""

    run: RunData
    params: Params
    estimates: list[Estimate]
    checks: list[Check]
    sigma_x_m: float
    sigma_phi_rad: float
    converged: bool
    model_phi_rad: FloatArray
    """Model wheel angle at the rows the model was sampled on (nan elsewhere)."""
    model_omega_rad_s: FloatArray
    model_x_m: FloatArray
    """Model position at the pose times, each segment placed at its measured rest position."""
    model_stick: FloatArray
    """1 where the model's case sticks (at the sampled rows), 0 where it slides, nan elsewhere."""
    segment_starts_s: list[float] = field(default_factory=list)
    simulations: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def problems(self) -> list[str]:
        """The checks that failed, as sentences."""
        return [c.text for c in self.checks if not c.passed]


def wheel_constants(params: Params) -> WheelConstants:
    """``J = m1*a**2`` and ``m1*a*g`` of the line model's eccentric."""
    return WheelConstants(params.m1_kg * params.a_m**2, params.m1_kg * params.a_m * params.g_m_s2)


def stick_phases(
    run: RunData, schedule: DutySchedule, intervals: Sequence[tuple[float, float]]
) -> list[Phase]:
    """Row ranges of the still intervals, cut at each duty change (the rows where it may have
    happened left out), each phase numbered with its rest."""
    t = run.t_s
    out = []
    for rest, (a, b) in enumerate(intervals):
        i0 = int(np.searchsorted(t, a, side="left"))
        i1 = int(np.searchsorted(t, b, side="right"))
        cuts = [i0]
        for c in schedule.changes:
            if c.candidates_s[-1] > t[i0] and c.candidates_s[0] <= t[max(i0, i1 - 1)]:
                lo = int(np.searchsorted(t, c.candidates_s[0], side="left"))
                hi = int(np.searchsorted(t, c.candidates_s[-1], side="left"))
                cuts += [lo, min(hi, i1)]
        cuts.append(i1)
        for k in range(0, len(cuts) - 1, 2):
            s0, s1 = cuts[k], cuts[k + 1]
            if s1 - s0 >= 2:
                out.append(Phase(s0, s1, schedule.at(float(t[s0])), rest))
    return out


def segment_starts(
    run: RunData, motor: MotorFit, problem: MotorProblem
) -> tuple[list[int], list[FloatArray]]:
    """Where the shooting segments start, and their start states, from the motor's phases.

    A rest's first phase starts a segment at its first row. A phase that begins at a duty
    change inside a rest starts one only :data:`AFTER_CHANGE_S` later (with the motor stage's
    angle and speed there), so that the segment before runs through the change: a step of the
    duty can start a slide at once, and the wheel's answer to the step is what tells on which
    control tick it came. A phase shorter than that starts none.
    """
    g = np.array([motor.m0_n_m, motor.k_n_m_s])
    loc = [np.array([a, w]) for a, w in zip(motor.phi0_rad, motor.omega0_rad_s, strict=True)]
    phi, omega, _sens = problem.run(g, loc)
    rows_of = problem.batch.rows
    starts: list[int] = []
    states: list[FloatArray] = []
    seen: set[int] = set()
    t = run.t_s
    for j, ph in enumerate(motor.phases):
        if ph.rest not in seen:
            seen.add(ph.rest)
            starts.append(ph.i0)
            states.append(loc[j])
            continue
        k = int(np.searchsorted(t[rows_of[j]], t[ph.i0] + AFTER_CHANGE_S))
        if k < problem.batch.lens[j]:
            starts.append(int(rows_of[j][k]))
            states.append(np.array([phi[j, k], omega[j, k]]))
    return starts, states


class ShootingProblem:
    """Residuals of the shooting segments: wheel angle (grid rows) and position (pose times).

    Globals are the parameters ``names``; each segment's locals are its start state. The
    residual vector is laid out segment by segment (angles, then positions), and each
    segment's positions are shifted by their mean misfit: the rest position x the equations
    do not contain.
    """

    def __init__(
        self,
        run: RunData,
        shooting: LineShooting,
        base: Params,
        names: Sequence[str],
        sigma_phi: float,
        sigma_x: float,
        *,
        use_phi: bool = True,
        counter: list[int] | None = None,
    ) -> None:
        pose = run.pose
        assert pose is not None
        self.run = run
        self.sh = shooting
        self.base = base
        self.names = tuple(names)
        self.sigma_phi = sigma_phi
        self.sigma_x = sigma_x
        self.use_phi = use_phi
        self.angle = run.angle_rad()
        self.x_obs = pose.x_m
        self.phi_rows = []
        self.repeated: list[np.ndarray] = []
        layout = []
        pos = 0
        for seg in shooting.segments:
            on = np.nonzero(shooting.on_grid[seg.r0 : seg.r1])[0] + seg.r0
            self.repeated.append(repeated_readings(run.counts0[on]))
            self.phi_rows.append(on)
            n_x = seg.q1 - seg.q0
            layout.append((pos, pos + on.size, pos + on.size + n_x))
            pos += on.size + n_x
        self.layout = layout
        self.size = pos
        self.counter = [0] if counter is None else counter
        """Simulations run, shared with the problems this one replaced."""

    @property
    def simulations(self) -> int:
        """Simulations of the whole run (or of the segments) so far."""
        return self.counter[0]

    @property
    def segments(self) -> list[Segment]:
        """The shooting segments."""
        return self.sh.segments

    def params_for(self, g: FloatArray) -> Params:
        """The base parameters with the globals g put in."""
        return self.base.with_values({n: float(v) for n, v in zip(self.names, g, strict=True)})

    def predict(self, g: FloatArray, loc: Sequence[FloatArray]) -> Prediction | None:
        """Simulate every segment; None if the parameters are outside the model's domain."""
        try:
            params = self.params_for(g)
        except UsageError:
            return None
        self.counter[0] += 1
        return self.sh.simulate(params, loc)

    def residuals(self, g: FloatArray, loc: Sequence[FloatArray]) -> FloatArray:
        pr = self.predict(g, loc)
        if pr is None:
            return np.full(self.size, np.nan)
        return self.residuals_of(pr)

    def residuals_of(self, pr: Prediction) -> FloatArray:
        """The weighted residual vector of a prediction."""
        r = np.empty(self.size)
        for j, (a, b, c) in enumerate(self.layout):
            rows = self.phi_rows[j]
            if self.use_phi:
                r[a:b] = quantised_residual(
                    pr.phi_rad[rows],
                    self.run.counts0[rows],
                    self.run.resolution_rad,
                    self.repeated[j],
                    self.sigma_phi,
                )
            else:
                r[a:b] = 0.0
            seg = self.sh.segments[j]
            d = pr.x_pose_m[seg.q0 : seg.q1] - self.x_obs[seg.q0 : seg.q1]
            r[b:c] = (d - (np.mean(d) if d.size else 0.0)) / self.sigma_x
        return r

    def placed_x(self, pr: Prediction) -> FloatArray:
        """The model's positions at the pose times, each segment shifted onto the data."""
        out = pr.x_pose_m.copy()
        for seg in self.sh.segments:
            if seg.q1 > seg.q0:
                d = self.x_obs[seg.q0 : seg.q1] - pr.x_pose_m[seg.q0 : seg.q1]
                out[seg.q0 : seg.q1] += np.mean(d)
        return out

    def jacobian(
        self, g: FloatArray, loc: Sequence[FloatArray], r: FloatArray
    ) -> tuple[FloatArray, list[Block]]:
        """Forward differences: one simulation per global, one per start-state component.

        The segments do not share start states, so one simulation with every segment's k-th
        component moved gives the k-th local column of all blocks at once.
        """
        jg = np.empty((self.size, len(self.names)))
        for i, name in enumerate(self.names):
            step = FD_STEP[name] * max(1.0, abs(float(g[i])) / _SCALE[name])
            gp = g.copy()
            gp[i] += step
            jg[:, i] = (self.residuals(gp, loc) - r) / step
        n_loc = max(len(x) for x in loc)
        cols = []
        for k in range(n_loc):
            lp = [x.copy() for x in loc]
            for x in lp:
                if k < x.size:
                    x[k] += LOCAL_FD_STEP[k]
            cols.append((self.residuals(g, lp) - r) / LOCAL_FD_STEP[k])
        blocks = []
        for j, (a, _b, c) in enumerate(self.layout):
            m = loc[j].size
            blocks.append(
                Block(np.arange(a, c), np.stack([cols[k][a:c] for k in range(m)], axis=1))
            )
        return jg, blocks


_SCALE = {"mu": 1.0, "M0_n_m": 1.0, "k_n_m_s": 0.1}


def brent_minimum(
    f: Callable[[float], float], a: float, b: float, x: float, fx: float, *, rel_tol: float
) -> float:
    """Brent's minimisation (golden sections and parabolas) of f on [a, b], started at x."""
    golden = 0.3819660112501051
    w = v = x
    fw = fv = fx
    d = e = 0.0
    for _ in range(60):
        m = 0.5 * (a + b)
        tol = rel_tol * abs(x) + 1e-12
        if abs(x - m) <= 2.0 * tol - 0.5 * (b - a):
            break
        use_golden = True
        if abs(e) > tol:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            if abs(p) < abs(0.5 * q * e) and q * (a - x) < p < q * (b - x):
                e, d = d, p / q
                use_golden = False
        if use_golden:
            e = (a - x) if x >= m else (b - x)
            d = golden * e
        u = x + (d if abs(d) >= tol else math.copysign(tol, d))
        fu = f(u)
        if fu <= fx:
            if u >= x:
                a = x
            else:
                b = x
            v, fv, w, fw, x, fx = w, fw, x, fx, u, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, fv, w, fw = w, fw, u, fu
            elif fu <= fv or v in (x, w):
                v, fv = u, fu
    return x


def search_mu(problem: ShootingProblem, loc: Sequence[FloatArray], rest: Params) -> float:
    """mu on a coarse geometric grid, then Brent's method between the best point's neighbours.

    chi2(mu) has plateaus (a mu so high that nothing slides, or so low that the case never
    stops) and a narrow valley, so no local method is started blind.
    """
    names = problem.names

    def cost(mu: float) -> float:
        g = np.array([mu if n == "mu" else getattr(rest, n) for n in names])
        r = problem.residuals(g, loc)
        c = float(r @ r)
        return c if math.isfinite(c) else math.inf

    grid = [float(m) for m in np.geomspace(MU_GRID[0], MU_GRID[1], MU_GRID[2])]
    costs = [cost(m) for m in grid]
    i = int(np.argmin(costs))
    lo, hi = grid[max(0, i - 1)], grid[min(len(grid) - 1, i + 1)]
    return brent_minimum(cost, lo, hi, grid[i], costs[i], rel_tol=MU_SEARCH_TOL)


def refine_locals(
    problem: ShootingProblem,
    params: Params,
    loc: list[FloatArray],
    j: int,
    pr: Prediction,
    iterations: int = 3,
) -> Prediction:
    """A few Gauss-Newton steps on segment j's start state alone (``loc[j]`` is updated)."""
    sh = problem.sh
    a, _b, c = problem.layout[j]
    for _ in range(iterations):
        r = problem.residuals_of(pr)[a:c]
        if not np.all(np.isfinite(r)):
            break
        m = loc[j].size
        jac = np.empty((c - a, m))
        for k in range(m):
            trial = list(loc)
            trial[j] = loc[j].copy()
            trial[j][k] += LOCAL_FD_STEP[k]
            rk = problem.residuals_of(sh.simulate(params, trial, which=[j], previous=pr))
            jac[:, k] = (rk[a:c] - r) / LOCAL_FD_STEP[k]
        loc[j] = loc[j] + np.linalg.lstsq(jac, -r, rcond=None)[0]
        pr = sh.simulate(params, loc, which=[j], previous=pr)
    return pr


def choose_change_ticks(
    problem: ShootingProblem,
    g: FloatArray,
    loc: list[FloatArray],
    *,
    only_poor: bool = False,
    jacobian: tuple[FloatArray, Sequence[Block]] | None = None,
) -> int:
    """Put each duty change on the unseen tick that fits best; return how many moved.

    For a candidate tick the segments the change falls into are simulated again, their start
    states re-fitted (:func:`refine_locals`), and their chi2 compared. A shifted torque step
    changes the motion about linearly in the shift, so chi2 is about quadratic in it: with
    more than :data:`EXHAUSTIVE_TICKS` candidates (telemetry slower than 170 Hz) the ends and
    the middle are tried and the parabola's vertex (with its neighbours) decides. A change
    with hardly any data after it in its segment is left alone; ``only_poor`` leaves alone
    every change whose segments already fit (chi2 per residual below 1.5). With the
    ``jacobian`` of a fit, a candidate's chi2 is the one after a Gauss-Newton step of every
    unknown on that Jacobian (no simulation more): a tick 1 ms off can otherwise hide behind a
    slightly wrong M0. ``loc`` is updated to the chosen ticks' start states.
    """
    sh = problem.sh
    base = problem.predict(g, loc)
    if base is None:
        return 0
    r_all = problem.residuals_of(base)
    params = problem.params_for(g)
    moved = 0
    for ci, change in enumerate(sh.schedule.changes):
        n = len(change.candidates_s)
        if n < 2:
            continue
        lo, hi = change.candidates_s[0], change.candidates_s[-1]
        which = [j for j, seg in enumerate(sh.segments) if seg.t0_s < hi and seg.t1_s >= lo]
        if not which or sum(_rows_after(problem, j, lo) for j in which) <= 3:
            continue
        rows = np.concatenate(
            [np.arange(problem.layout[j][0], problem.layout[j][2]) for j in which]
        )
        if only_poor and float(np.mean(r_all[rows] ** 2)) < 1.5:
            continue
        original = sh.schedule
        tried: dict[int, tuple[float, list[FloatArray], Prediction]] = {}
        cost = functools.partial(
            _tick_cost, problem, params, loc, which, rows, base, original, ci, tried, jacobian
        )
        for k in _candidates(n, cost):
            cost(k)
        best = min(tried, key=lambda k: tried[k][0])
        if not math.isfinite(tried[best][0]):
            sh.schedule = original
            continue
        sh.schedule = original.with_choice(ci, best)
        loc[:] = tried[best][1]
        base = tried[best][2]
        moved += best != change.choice
    return moved


def _candidates(n: int, cost: Callable[[int], float]) -> list[int]:
    """The candidate ticks to try: all of a few, else a parabola's vertex and its neighbours."""
    if n <= EXHAUSTIVE_TICKS:
        return list(range(n))
    ks = (0, (n - 1) // 2, n - 1)
    cs = [cost(k) for k in ks]
    denom = (ks[1] - ks[0]) * (cs[1] - cs[2]) - (ks[1] - ks[2]) * (cs[1] - cs[0])
    if denom > 0.0 and all(math.isfinite(c) for c in cs):
        num = (ks[1] - ks[0]) ** 2 * (cs[1] - cs[2]) - (ks[1] - ks[2]) ** 2 * (cs[1] - cs[0])
        v = round(ks[1] - 0.5 * num / denom)
    else:
        v = ks[int(np.argmin(cs))]
    return [k for k in (v - 1, v, v + 1) if 0 <= k < n]


def _tick_cost(
    problem: ShootingProblem,
    params: Params,
    loc: Sequence[FloatArray],
    which: Sequence[int],
    rows: np.ndarray,
    base: Prediction,
    original: DutySchedule,
    change: int,
    tried: dict[int, tuple[float, list[FloatArray], Prediction]],
    jacobian: tuple[FloatArray, Sequence[Block]] | None,
    k: int,
) -> float:
    """chi2 with the change on candidate k (memoised in ``tried``): of the segments ``which``,
    or with ``jacobian``, of the whole run after one Gauss-Newton step on it."""
    if k not in tried:
        sh = problem.sh
        sh.schedule = original.with_choice(change, k)
        states = list(loc)
        pr = sh.simulate(params, states, which=which, previous=base)
        for j in which:
            pr = refine_locals(problem, params, states, j, pr)
        full = problem.residuals_of(pr)
        if jacobian is None:
            c = float(full[rows] @ full[rows])
        else:
            c = float(full @ full) - normal_equations(full, jacobian[0], jacobian[1]).decrease()
        tried[k] = (c if math.isfinite(c) else math.inf, states, pr)
    return tried[k][0]


def _rows_after(problem: ShootingProblem, j: int, t_s: float) -> int:
    """Residual rows of segment j (angles and positions) at or after time t_s."""
    seg = problem.segments[j]
    t = problem.run.t_s
    n_phi = int(np.count_nonzero(t[problem.phi_rows[j]] >= t_s))
    pose = problem.run.pose
    n_x = 0 if pose is None else int(np.count_nonzero(pose.t_s[seg.q0 : seg.q1] >= t_s))
    return n_phi + n_x


def split_long(
    problem: ShootingProblem, pr: Prediction, loc: Sequence[FloatArray]
) -> tuple[list[int], list[bool], list[FloatArray]] | None:
    """Cut segments longer than :data:`MAX_SEGMENT_S` where the model's case is moving.

    Returns the new start rows, their moving flags and start states (None if nothing is cut).
    """
    t = problem.run.t_s
    starts, moving, states = [], [], []
    cut = False
    for j, seg in enumerate(problem.segments):
        starts.append(seg.r0)
        moving.append(seg.moving)
        states.append(loc[j])
        if seg.t1_s - seg.t0_s <= MAX_SEGMENT_S:
            continue
        last = seg.t0_s
        rows = np.nonzero(problem.sh.on_grid[seg.r0 : seg.r1])[0] + seg.r0
        for i in rows:
            ti = float(t[i])
            if ti - last < MAX_SEGMENT_S or seg.t1_s - ti < MIN_PIECE_S:
                continue
            if abs(pr.v_m_s[i]) < MOVING_V_M_S or pr.stick[i] or not np.isfinite(pr.phi_rad[i]):
                continue
            starts.append(int(i))
            moving.append(True)
            states.append(np.array([pr.phi_rad[i], pr.omega_rad_s[i], pr.v_m_s[i]]))
            last = ti
            cut = True
    return (starts, moving, states) if cut else None


def start_moving_pieces(
    problem: ShootingProblem, g: FloatArray, loc: Sequence[FloatArray]
) -> list[FloatArray]:
    """Start states of the mid-slide pieces, each from where the piece before it ends.

    Pieces are taken in order: the one before is simulated, its end state starts the next,
    which then gets a few Gauss-Newton steps of its own (:func:`refine_locals`), so that no
    error of the first guess runs on through a long slide.
    """
    params = problem.params_for(g)
    out = [x.copy() for x in loc]
    sh = problem.sh
    pr = sh.simulate(params, out)
    for j, seg in enumerate(problem.segments):
        if not seg.moving or j == 0:
            continue
        end = pr.end_states[j - 1]
        if end is None:
            continue
        out[j] = np.array(end)
        pr = sh.simulate(params, out, which=[j], previous=pr)
        pr = refine_locals(problem, params, out, j, pr)
    return out


def resegment(
    problem: ShootingProblem, g: FloatArray, loc: Sequence[FloatArray], merge_v_m_s: float
) -> tuple[ShootingProblem, list[FloatArray], str]:
    """Drop the rests the model does not see, then cut the long slides.

    A segment starts on the assumption that the case is at rest there; where the segment
    before it, simulated through the boundary, arrives still sliding (the first
    milliseconds of a slide after a duty step, the slow tail of a slide that the position
    noise hid) faster than ``merge_v_m_s``, the segment is merged into the one before (a model
    still being fitted ends its slides a little early or late: hence the threshold). Then
    :func:`split_long`. Returns the new problem, its start states, and what was done ("" when
    nothing).
    """
    run = problem.run
    pose = run.pose
    assert pose is not None
    pr = problem.predict(g, loc)
    if pr is None:
        return problem, list(loc), ""
    keep = [0] + [
        j
        for j in range(1, len(problem.segments))
        if problem.segments[j].moving or _arrives_at_rest(pr.end_states[j - 1], merge_v_m_s)
    ]
    said = []
    if len(keep) < len(problem.segments):
        said.append(f"{len(problem.segments) - len(keep)} rests merged (the model slides there)")
        segs = segments_from(
            run.t_s,
            pose.t_s,
            [problem.segments[j].r0 for j in keep],
            [problem.segments[j].moving for j in keep],
        )
        loc = [loc[j] for j in keep]
        problem = _rebuilt(problem, segs)
        pr = problem.predict(g, loc)
        if pr is None:
            return problem, list(loc), ""
    cut = split_long(problem, pr, loc)
    if cut is not None:
        starts, moving, states = cut
        order = np.argsort(starts)
        segs = segments_from(
            run.t_s, pose.t_s, [starts[i] for i in order], [moving[i] for i in order]
        )
        problem = _rebuilt(problem, segs)
        loc = start_moving_pieces(problem, g, [states[int(i)] for i in order])
        said.append(f"long slides cut: {len(segs)} segments")
    return problem, list(loc), "; ".join(said)


def _arrives_at_rest(end: tuple[float, float, float] | None, v_m_s: float) -> bool:
    return end is not None and abs(end[2]) <= v_m_s


def _rebuilt(problem: ShootingProblem, segs: list[Segment]) -> ShootingProblem:
    sh = problem.sh
    stride = max(1, round(sh.h_s / float(np.median(np.diff(sh.t_rows)))))
    new = ShootingProblem(
        problem.run,
        LineShooting(sh.t_rows, sh.t_pose, sh.schedule, segs, stride=stride),
        problem.base,
        problem.names,
        problem.sigma_phi,
        problem.sigma_x,
        counter=problem.counter,
    )
    return new


def fit_line(
    run: RunData,
    base: Params,
    names: Sequence[str] = LINE_FITTABLE,
    *,
    progress: Callable[[str], None] | None = None,
) -> LineFitResult:
    """Fit ``names`` (a subset of mu, M0_n_m, k_n_m_s) to ``run``; see the module docstring."""
    names = tuple(names)
    for n in names:
        if n not in LINE_FITTABLE:
            raise UsageError(
                f"the line model fits {', '.join(LINE_FITTABLE)}; {n!r} is not one of them"
            )
    say = progress or (lambda _msg: None)
    pose = run.pose
    if "mu" in names and pose is None:
        raise UsageError(
            f"fitting mu needs the body's position: {run.path} has no x_m column; give "
            "--track TRACK.csv (or fit only M0_n_m,k_n_m_s)"
        )
    require_wheel0_motion(run)
    if not np.any(run.duty0 != 0.0):
        other = (
            ""
            if run.duty1 is None or not np.any(run.duty1 != 0.0)
            else ("; it drives wheel 1 (fit it with --model planar)")
        )
        raise UsageError(
            f"no motion of wheel 0 in {run.path}: its duty is 0 throughout, and "
            f"the line model needs a run of the longitudinal wheel{other}"
        )
    sigma_phi = encoder_noise_rad(run.resolution_rad)
    checks: list[Check] = []
    notes: list[str] = []
    schedule = DutySchedule.from_rows(run.t_s, run.duty0)

    # ---------------------------------------------------------------- stage 1: the motor
    if pose is not None:
        sigma_x = max(position_noise_m(pose.x_m), MIN_JITTER_M)
        intervals = still_runs(pose.t_s, pose.x_m, sigma_x)
        sigma_x = max(still_noise_m(pose.t_s, pose.x_m, intervals, sigma_x), MIN_POSE_SIGMA_M)
        checks += sideways_checks(run)
    else:
        sigma_x = math.nan
        intervals = [(float(run.t_s[0]), float(run.t_s[-1]))]
        notes.append("no position: the case is taken to be held still for the whole run")
    phases = stick_phases(run, schedule, intervals)
    wc = wheel_constants(base)
    say(f"motor: {len(phases)} stick phases")
    motor, mproblem, msol = fit_motor(
        run.t_s, run.angle_rad(), run.counts0, phases, wc, run.resolution_rad
    )
    checks.append(
        _rms_check(
            "wheel angle in the stick phases",
            motor.rms_ratio,
            "mrad",
            sigma_phi * 1e3,
            "the wheel's own equation does not hold while the "
            "case sticks (a wheel slipping on its shaft, or a motor that is not "
            "the straight line of eq. 4)",
        )
    )
    params = base
    hopeless = motor.rms_ratio > HOPELESS_RMS or not (motor.m0_n_m > 0.0 and motor.k_n_m_s >= 0.0)
    for name, value in (("M0_n_m", motor.m0_n_m), ("k_n_m_s", motor.k_n_m_s)):
        if name in names and not hopeless:
            params = params.with_values({name: value})
    if hopeless:
        notes.append(
            "the wheel's equation fails so badly in the stick phases that the "
            "friction was not fitted"
        )
    if "mu" not in names or hopeless:
        estimates = [
            _interval(mproblem, msol, name, ("M0_n_m", "k_n_m_s"), base, say)
            for name in LINE_FITTABLE
        ]
        if hopeless:
            estimates = [_unexplained(e) for e in estimates]
        estimates = [e if e.name in names else _fixed(e.name, base) for e in estimates]
        if "mu" in names:
            estimates[0] = Estimate(
                "mu", base.mu, -math.inf, math.inf, "-", "not identified: the motor stage failed"
            )
        nan = np.full(run.t_s.size, np.nan)
        no_x = np.full(0 if pose is None else pose.t_s.size, np.nan)
        return LineFitResult(
            run,
            params,
            estimates,
            checks,
            sigma_x,
            sigma_phi,
            msol.converged,
            nan,
            nan,
            no_x,
            nan,
            notes=notes,
        )

    # ---------------------------------------------------------------- stage 2: mu alone
    assert pose is not None
    travel = float(np.ptp(pose.x_m))
    if travel < max(MIN_TRAVEL_M, MIN_TRAVEL_NOISE * sigma_x):
        raise UsageError(
            f"mu cannot be identified from {run.path}: the body travelled only "
            f"{travel * 1e3:.2f} mm (position noise {sigma_x * 1e3:.2f} mm), it must slide; "
            "run a profile that makes it slide (examples/profiles/ident-line.toml)"
        )
    dt = float(np.median(np.diff(run.t_s)))
    stride = max(1, int(1.0 / (MODEL_RATE_HZ * dt)))
    starts, loc = segment_starts(run, motor, mproblem)
    segs = segments_from(run.t_s, pose.t_s, starts)
    travel_of = [float(np.ptp(pose.x_m[s.q0 : s.q1])) if s.q1 > s.q0 else 0.0 for s in segs]
    pick = sorted(int(j) for j in np.argsort(travel_of)[::-1][:SEARCH_SEGMENTS])
    sub_sh = LineShooting(run.t_s, pose.t_s, schedule, [segs[j] for j in pick], stride=stride)
    sub = ShootingProblem(run, sub_sh, params, names, sigma_phi, sigma_x, use_phi=False)
    mu1 = search_mu(sub, [loc[j] for j in pick], params)
    say(f"friction alone: mu = {mu1:.5f} ({sub.simulations} simulations of {len(pick)} segments)")
    params = params.with_values({"mu": mu1})
    g0 = np.array([getattr(params, n) for n in names])
    problem = ShootingProblem(
        run,
        LineShooting(run.t_s, pose.t_s, schedule, segs, stride=stride),
        params,
        names,
        sigma_phi,
        sigma_x,
    )
    moved = choose_change_ticks(problem, g0, loc)
    if moved:
        say(f"duty changes placed on their control ticks ({moved} moved)")
    problem, loc, what = resegment(problem, g0, loc, MERGE_FIRST_M_S)
    if what:
        say(what)

    # ---------------------------------------------------------------- stage 3: together
    sol = gauss_newton(problem, g0, loc, max_iter=10, progress=say)
    loc = list(sol.loc)
    moved = choose_change_ticks(problem, sol.g, loc, only_poor=True, jacobian=(sol.jg, sol.blocks))
    if moved:  # the first choice was made on the starting values
        say(f"duty changes placed again ({moved} moved)")
        sol = gauss_newton(problem, sol.g, loc, max_iter=10, progress=say)
    again, loc2, what = resegment(problem, sol.g, list(sol.loc), MERGE_FITTED_M_S)
    if what:  # the fitted model sees slides where the first guess saw rest, or the reverse
        problem = again
        say(what)
        sol = gauss_newton(problem, sol.g, loc2, max_iter=10, progress=say)
    if not sol.converged:
        notes.append(f"the fit did not converge in {sol.iterations} iterations")
    estimates = [_interval(problem, sol, name, names, base, say) for name in LINE_FITTABLE]
    pr = problem.predict(sol.g, sol.loc)
    assert pr is not None
    checks += residual_checks(problem, sol)
    if pr.failed:
        checks.append(
            Check(
                "segments the model could not run",
                len(pr.failed),
                0,
                False,
                f"the model failed in {len(pr.failed)} segments: {pr.failed[0]}",
            )
        )
    return LineFitResult(
        run=run,
        params=problem.params_for(sol.g),
        estimates=estimates,
        checks=checks,
        sigma_x_m=sigma_x,
        sigma_phi_rad=sigma_phi,
        converged=sol.converged,
        model_phi_rad=pr.phi_rad,
        model_omega_rad_s=pr.omega_rad_s,
        model_x_m=problem.placed_x(pr),
        model_stick=np.where(np.isfinite(pr.phi_rad), pr.stick.astype(np.float64), np.nan),
        segment_starts_s=[s.t0_s for s in problem.segments],
        simulations=sub.simulations + problem.simulations,
        notes=notes,
    )


def _unexplained(e: Estimate) -> Estimate:
    if e.status == "fixed":
        return e
    return Estimate(
        e.name,
        e.value,
        -math.inf,
        math.inf,
        e.unit,
        "not identified: the model does not explain the run",
    )


def _fixed(name: str, base: Params) -> Estimate:
    v = float(getattr(base, name))
    return Estimate(name, v, v, v, Params.describe(name)[0], "fixed")


def _interval(
    problem: Problem,
    sol: Solution,
    name: str,
    names: Sequence[str],
    base: Params,
    say: Callable[[str], None],
) -> Estimate:
    """The estimate of ``name`` with its profile interval (or ``fixed`` if not fitted)."""
    if name not in names:
        return _fixed(name, base)
    i = list(names).index(name)
    iv = profile_interval(problem, sol, i, lower_bound=0.0)
    say(f"interval of {name}: [{iv.low:.6g}, {iv.high:.6g}] ({iv.evaluations} evaluations)")
    return estimate(name, float(sol.g[i]), iv, Params.describe(name)[0])


def estimate(name: str, value: float, iv: Interval, unit: str) -> Estimate:
    """The estimate with its interval, or ``not identified`` and why (open or too wide)."""
    status = "fitted"
    if not iv.bounded:
        status = "not identified: the profile never rises to the 95 % level"
    elif (iv.high - iv.low) > MAX_REL_WIDTH * max(abs(value), 1e-12):
        status = f"not identified: the interval is wider than {MAX_REL_WIDTH:.0%} of the value"
    return Estimate(name, value, iv.low, iv.high, unit, status)


def _drift(t: FloatArray, y: FloatArray, window_s: float = 0.25) -> float:
    """Range of the running mean of y over ``window_s``: motion beyond the noise."""
    if y.size < 3:
        return 0.0
    dt = float(np.median(np.diff(t)))
    w = max(1, int(window_s / max(dt, 1e-9)))
    if y.size <= w:
        return float(abs(np.mean(y[-w:]) - np.mean(y[:w])))
    c = np.concatenate(([0.0], np.cumsum(y)))
    means = (c[w:] - c[:-w]) / w
    return float(np.ptp(means))


def sideways_checks(run: RunData) -> list[Check]:
    """A line-model fit of a run that turned or moved sideways is flagged outright."""
    pose = run.pose
    assert pose is not None
    out = []
    if pose.y_m is not None:
        span = _drift(pose.t_s, pose.y_m)
        out.append(
            Check(
                "sideways travel (m)",
                span,
                SIDEWAYS_LIMIT_M,
                span <= SIDEWAYS_LIMIT_M,
                f"the body moved {span * 1e3:.1f} mm sideways (y): the line model "
                "moves along x only (fit a run of the longitudinal wheel, or use "
                "--model planar)",
            )
        )
    if pose.theta_rad is not None:
        span = _drift(pose.t_s, pose.theta_rad)
        out.append(
            Check(
                "heading change (rad)",
                span,
                TURN_LIMIT_RAD,
                span <= TURN_LIMIT_RAD,
                f"the body turned by {math.degrees(span):.1f} deg: the line model does "
                "not turn (use --model planar)",
            )
        )
    return out


def _rms_check(what: str, rms: float, unit: str, noise: float, meaning: str) -> Check:
    return Check(
        f"{what}: residual RMS / noise",
        rms,
        RMS_LIMIT,
        rms <= RMS_LIMIT,
        f"{meaning}: residual RMS {rms:.1f} times the noise of {noise:.3g} {unit}",
    )


def residual_checks(problem: ShootingProblem, sol: Solution) -> list[Check]:
    """RMS of the angle and position residuals against their noise levels."""
    phi = np.concatenate([sol.r[a:b] for a, b, _c in problem.layout])
    x = np.concatenate([sol.r[b:c] for _a, b, c in problem.layout])
    out = []
    for part, what, unit, noise, meaning in (
        (
            phi,
            "wheel angle",
            "mrad",
            problem.sigma_phi * 1e3,
            "the model does not explain the wheel's motion",
        ),
        (
            x,
            "position",
            "mm",
            problem.sigma_x * 1e3,
            "the model does not explain the body's motion",
        ),
    ):
        if part.size:
            out.append(_rms_check(what, float(np.sqrt(np.mean(part * part))), unit, noise, meaning))
    return out
