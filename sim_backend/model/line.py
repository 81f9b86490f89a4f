"""The exact hybrid stick/slip integrator of the paper's single-eccentric system, eqs. (5)-(7).

State: case position x and velocity v, eccentric angle phi (from the downward vertical) and speed
omega. The accelerations depend only on (phi, omega), the duty and the contact mode:

* slip with ``s = sign(v)`` (the direction is remembered, so a slide that starts at v = 0 knows
  where it goes): eqs. (6)-(7), ``vdot = Delta1/Delta``, ``phiddot = Delta2/Delta``;
* stick (v = 0 held exactly): ``vdot = 0`` and the eccentric's own equation, the third of eq. (5)
  with ``vdot = 0``: ``m1*a**2*phiddot = M - m1*a*g*sin(phi)``. The friction that keeps the case
  still is ``F = m1*a*(phiddot*cos(phi) - omega**2*sin(phi))`` and must stay within ``mu*N``.

Integration is Dormand-Prince 5(4) written out on Python floats. Mode changes are events, each
located on the *step length*: the step from the last accepted point is retaken with trial lengths
(Newton on the switching function, started from the root of the step's continuous extension,
safeguarded by a bracket) until the length is known to a few ulps of t. So the switch happens on
the discrete solution itself, to machine precision, and the new mode starts exactly on the
switching surface: ``v = 0`` exactly after slip->stick, ``|F| = mu*N`` to rounding at
stick->slip. Switching functions that cross zero and come back inside one step (grazing) are
caught by a cubic Hermite test on their values and slopes at the step ends. There is no
regularisation: in stick x and v do not change at all.

Domain checks: N <= 0 (lift-off, eq. 2) and Delta <= 0 (eq. 7, singular sliding equations) stop
the run with :class:`eccbridge.errors.ModelError` naming the time and the cause.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from eccbridge.errors import UsageError
from sim_backend.model.errors import ModelError

from .dopri import (
    A21,
    A31,
    A32,
    A41,
    A42,
    A43,
    A51,
    A52,
    A53,
    A54,
    A61,
    A62,
    A63,
    A64,
    A65,
    B1,
    B3,
    B4,
    B5,
    B6,
    E1,
    E3,
    E4,
    E5,
    E6,
    E7,
    dense_weights,
    hermite_minimum,
)
from .motor import check_duty
from .params import Params

_EPS = 2.220446049250313e-16
_SAFETY = 0.9
_GROW_MAX = 5.0
_SHRINK_MIN = 0.2
_NO_EVENT, _EVENT, _RETRY = 0, 1, 2


class Mode(enum.Enum):
    """Contact mode of the case's feet."""

    STICK = "stick"
    SLIP = "slip"


class TransitionKind(enum.Enum):
    """The mode changes the integrator locates."""

    STICK_TO_SLIP = "stick->slip"
    SLIP_TO_STICK = "slip->stick"
    REVERSAL = "reversal"


@dataclass(frozen=True, slots=True)
class RigState:
    """The model's state at time ``t_s``.

    ``slip_dir`` is the sign of the sliding velocity (+1 or -1) in slip, 0 in stick. As an input
    only t, x, v, phi and omega count: with v != 0 the case slides in the direction of v, with
    v = 0 the mode follows from the friction cone at the first advance.
    """

    t_s: float = 0.0
    x_m: float = 0.0
    v_m_s: float = 0.0
    phi_rad: float = 0.0
    omega_rad_s: float = 0.0
    mode: Mode = Mode.STICK
    slip_dir: int = 0


@dataclass(frozen=True, slots=True)
class Forces:
    """Contact forces, motor torque and accelerations at the current state and duty."""

    N_n: float
    F_n: float
    M_n_m: float
    vdot_m_s2: float
    phiddot_rad_s2: float


@dataclass(frozen=True, slots=True)
class Transition:
    """One located mode change: the state on the switching surface and the new slip direction."""

    kind: TransitionKind
    t_s: float
    x_m: float
    phi_rad: float
    omega_rad_s: float
    slip_dir: int


@dataclass(slots=True)
class Trajectory:
    """Samples of a run (one list per column) plus the located transitions and totals."""

    t_s: list[float] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    v_m_s: list[float] = field(default_factory=list)
    phi_rad: list[float] = field(default_factory=list)
    omega_rad_s: list[float] = field(default_factory=list)
    N_n: list[float] = field(default_factory=list)
    F_n: list[float] = field(default_factory=list)
    M_n_m: list[float] = field(default_factory=list)
    mode: list[Mode] = field(default_factory=list)
    transitions: list[Transition] = field(default_factory=list)
    stick_time_s: float = 0.0
    duration_s: float = 0.0
    initial: RigState = field(default_factory=RigState)
    final: RigState = field(default_factory=RigState)

    @property
    def stick_share(self) -> float:
        """Fraction of the run's time spent in stick."""
        return self.stick_time_s / self.duration_s if self.duration_s > 0 else 0.0


AccelFn = Callable[[float, float], tuple[float, float]]
# (x, v, phi, omega, vdot, phiddot at the end, error norm, stage values for the dense output:
#  6 of x' = v, 6 of v', 6 of phi' = omega, 6 of omega', for stages 1, 3, 4, 5, 6, 7)
StepResult = tuple[float, float, float, float, float, float, float, tuple[float, ...]]


class _Sampler:
    """Collects samples at ``t0 + i/rate`` (and, optionally, at transitions) into a Trajectory."""

    __slots__ = ("dt", "include_transitions", "index", "next_t", "t0", "traj")

    def __init__(self, traj: Trajectory, t0: float, rate_hz: float, include: bool) -> None:
        self.traj = traj
        self.t0 = t0
        self.dt = 1.0 / rate_hz
        self.index = 0
        self.next_t = t0
        self.include_transitions = include

    def advance_index(self) -> None:
        self.index += 1
        self.next_t = self.t0 + self.index * self.dt


def make_accel(p: Params, s: int, duty: float) -> AccelFn:
    """The right-hand side ``(vdot, phiddot)(phi, omega)`` in mode s (0 = stick) at a duty.

    Built as a closure over precomputed constants because it is the integrator's inner loop.
    """
    m, m1, a, mu, g = p.m_kg, p.m1_kg, p.a_m, p.mu, p.g_m_s2
    big_a = m1 * a
    big_j = m1 * a * a
    mt = m + m1
    dm0 = duty * p.M0_n_m
    k = p.k_n_m_s
    ag = big_a * g
    sin, cos = math.sin, math.cos
    if s == 0:
        inv_j = 1.0 / big_j

        def accel_stick(ph: float, om: float) -> tuple[float, float]:
            # third of eq. (5) with vdot = 0, motor M = d*M0 - k*omega
            return 0.0, (dm0 - k * om - ag * sin(ph)) * inv_j

        return accel_stick

    mus = mu * s
    mu_mtg_s = mu * mt * g * s

    def accel_slip(ph: float, om: float) -> tuple[float, float]:
        sn = sin(ph)
        cs = cos(ph)
        drive = dm0 - k * om - ag * sn
        common = -mu_mtg_s + big_a * om * om * (sn - mus * cs)
        delta = big_j * (m + m1 * sn * (sn - mus * cs))  # eq. (7): Delta
        return (
            (common * big_j - big_a * (cs + mus * sn) * drive) / delta,  # Delta1 / Delta
            (mt * drive - common * big_a * cs) / delta,  # Delta2 / Delta
        )

    return accel_slip


class LineRig:
    """The single-eccentric rig on a rough line, advanced exactly through stick/slip events.

    ``advance(dt_s, duty)`` integrates over ``dt_s`` with the duty held constant, events included,
    and returns the new :class:`RigState`; a short advance in which nothing happens costs one
    Runge-Kutta step. ``run(duration_s, duty, rate_hz)`` samples a longer run. Tolerances: each
    step's local error is kept below ``atol + rtol*scale`` per component, with scale the
    eccentricity a for x, 1 rad for phi, ``max(|v|, xi*|omega|)`` for v (xi = m1*a/(m+m1), the
    case's speed scale when the centre of mass is still) and ``|omega|`` for omega.
    """

    def __init__(
        self,
        params: Params,
        state: RigState | None = None,
        *,
        rtol: float = 1e-8,
        atol: float = 1e-10,
        max_step_s: float = 0.05,
        on_transition: Callable[[Transition], None] | None = None,
    ) -> None:
        if not (rtol > 0.0 and atol > 0.0 and max_step_s > 0.0):
            raise UsageError("rtol, atol and max_step_s must be > 0")
        self.params = params
        st = state if state is not None else RigState()
        for name in ("t_s", "x_m", "v_m_s", "phi_rad", "omega_rad_s"):
            if not math.isfinite(getattr(st, name)):
                raise UsageError(f"initial state {name} must be finite")
        self._t = float(st.t_s)
        self._x = float(st.x_m)
        self._v = float(st.v_m_s)
        self._ph = float(st.phi_rad)
        self._om = float(st.omega_rad_s)
        self._s = 0 if self._v == 0.0 else (1 if self._v > 0.0 else -1)
        self._duty = 0.0
        self._needs_resolve = self._v == 0.0
        self._rtol = rtol
        self._atol = atol
        self._sc_x = atol + rtol * params.a_m
        self._sc_p = atol + rtol
        self._xi = params.m1_kg * params.a_m / (params.m_kg + params.m1_kg)
        self._h = min(1e-3, max_step_s)
        self._h_max = max_step_s
        self._big_a = params.m1_kg * params.a_m
        self._big_j = params.m1_kg * params.a_m * params.a_m
        self._w = (params.m_kg + params.m1_kg) * params.g_m_s2
        self._acc: AccelFn = make_accel(params, self._s, 0.0)
        self._rk: Callable[[float], StepResult] = self._rk_stick if self._s == 0 else self._rk_slip
        self._a1v = 0.0
        self._a1w = 0.0
        self._k1_valid = False
        self._left: tuple[float, float, float, float] | None = None
        self._next_left: tuple[float, float, float, float] | None = None
        self._fresh_slip = False
        # First accepted step length of the latest phase in each mode: the phases of a periodic
        # motion resemble each other, so it is the best first try when the mode is entered again.
        self._h_enter: dict[int, float] = {}
        self._entering = False
        self._err_old = 1e-4
        self._burst_t0 = -math.inf
        self._burst_n = 0
        self._sampler: _Sampler | None = None
        self.on_transition = on_transition
        self.stick_time_s = 0.0
        self.transition_count = 0
        self.steps = 0
        self.rejected = 0

    # ------------------------------------------------------------------ public API

    @property
    def state(self) -> RigState:
        """The current state."""
        s = self._s
        return RigState(
            self._t, self._x, self._v, self._ph, self._om, Mode.STICK if s == 0 else Mode.SLIP, s
        )

    @property
    def t_s(self) -> float:
        """Current time."""
        return self._t

    @property
    def mode(self) -> Mode:
        """Current contact mode."""
        return Mode.STICK if self._s == 0 else Mode.SLIP

    @property
    def duty(self) -> float:
        """The duty of the last advance (0 before the first)."""
        return self._duty

    def forces(self, duty: float | None = None) -> Forces:
        """N, F, motor torque and accelerations now, for the last duty (or the one given)."""
        d = self._duty if duty is None else check_duty(duty)
        return self._forces(self._ph, self._om, self._s, d)

    def advance(self, dt_s: float, duty: float) -> RigState:
        """Integrate over ``dt_s`` seconds with the motor at ``duty``; return the new state."""
        if not 0.0 <= dt_s < math.inf:
            raise UsageError(f"advance: dt_s must be finite and >= 0, got {dt_s}")
        if duty != self._duty:
            self._set_duty(duty)
        self._integrate(self._t + dt_s)
        return self.state

    def run(
        self,
        duration_s: float,
        duty: float = 1.0,
        rate_hz: float = 100.0,
        *,
        include_transitions: bool = False,
    ) -> Trajectory:
        """Integrate ``duration_s`` at constant duty, sampling at ``rate_hz`` from the start.

        With ``include_transitions`` each transition adds two samples at its time, one in the old
        mode and one in the new, so that quadratures over the samples see F's jumps exactly.
        """
        if not (duration_s > 0.0 and math.isfinite(duration_s)):
            raise UsageError(f"duration must be > 0 s, got {duration_s}")
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise UsageError(f"sample rate must be > 0 Hz, got {rate_hz}")
        if duty != self._duty:
            self._set_duty(duty)
        traj = Trajectory(initial=self.state)
        stick0 = self.stick_time_s
        sampler = _Sampler(traj, self._t, rate_hz, include_transitions)
        user_cb = self.on_transition

        def record(tr: Transition) -> None:
            traj.transitions.append(tr)
            if user_cb is not None:
                user_cb(tr)

        self.on_transition = record
        try:
            if self._needs_resolve:
                self._resolve_at_rest()  # before sampling: the first row is in the mode it gets
            self._sampler = sampler
            self._sample_point(self._t, self._x, self._v, self._ph, self._om)
            sampler.advance_index()
            self._integrate(self._t + duration_s)
        finally:
            self._sampler = None
            self.on_transition = user_cb
        traj.stick_time_s = self.stick_time_s - stick0
        traj.duration_s = duration_s
        traj.final = self.state
        return traj

    # ------------------------------------------------------------------ physics helpers

    def _forces(self, ph: float, om: float, s: int, duty: float) -> Forces:
        p = self.params
        acc = self._acc if s == self._s and duty == self._duty else make_accel(p, s, duty)
        av, aw = acc(ph, om)
        sn, cs = math.sin(ph), math.cos(ph)
        n = self._w + self._big_a * (aw * sn + om * om * cs)  # eq. (2)
        f = self._big_a * (aw * cs - om * om * sn) if s == 0 else -p.mu * n * s
        return Forces(n, f, duty * p.M0_n_m - p.k_n_m_s * om, av, aw)

    def _stick_values(
        self, ph: float, om: float, aw: float
    ) -> tuple[float, float, float, float, float]:
        """(mu*N - F, mu*N + F, their time derivatives, N) in stick, F the holding force."""
        p = self.params
        big_a = self._big_a
        sn, cs = math.sin(ph), math.cos(ph)
        om2 = om * om
        n = self._w + big_a * (aw * sn + om2 * cs)
        f = big_a * (aw * cs - om2 * sn)
        jerk = (-p.k_n_m_s * aw - big_a * p.g_m_s2 * cs * om) / self._big_j
        dn = big_a * (jerk * sn + 3.0 * om * aw * cs - om2 * om * sn)
        df = big_a * (jerk * cs - 3.0 * om * aw * sn - om2 * om * cs)
        mu = p.mu
        return mu * n - f, mu * n + f, mu * dn - df, mu * dn + df, n

    def _normal(self, ph: float, om: float, aw: float) -> float:
        return self._w + self._big_a * (aw * math.sin(ph) + om * om * math.cos(ph))

    def _delta(self, ph: float, s: int) -> float:
        p = self.params
        sn, cs = math.sin(ph), math.cos(ph)
        return self._big_j * (p.m_kg + p.m1_kg * sn * (sn - p.mu * s * cs))

    def _set_duty(self, duty: float) -> None:
        self._duty = check_duty(duty)
        self._acc = make_accel(self.params, self._s, self._duty)
        self._k1_valid = False
        self._left = None
        if self._v == 0.0:
            # A new duty changes the holding force at once: re-check the friction cone.
            self._needs_resolve = True

    def _resolve_at_rest(self) -> None:
        """At v = 0: stick if the holding force is inside the friction cone, else slide away."""
        self._needs_resolve = False
        aw = make_accel(self.params, 0, self._duty)(self._ph, self._om)[1]
        gp, gm, _dp, _dm, n = self._stick_values(self._ph, self._om, aw)
        if n <= 0.0:
            self._fail_lift_off(self._t)
        # Inside the cone: stick. Outside: slide against the holding force (s = -sign F).
        new_s = 0 if gp >= 0.0 and gm >= 0.0 else (-1 if gp < gm else 1)
        old_s = self._s
        self._switch(new_s)
        if new_s != old_s:
            if old_s == 0:
                self._emit(TransitionKind.STICK_TO_SLIP, old_s, new_s)
            elif new_s == 0:
                self._emit(TransitionKind.SLIP_TO_STICK, old_s, new_s)
            else:
                self._emit(TransitionKind.REVERSAL, old_s, new_s)

    def _switch(self, new_s: int) -> None:
        if new_s != 0 and self._delta(self._ph, new_s) <= 0.0:
            self._fail_delta(self._t, new_s, starting=True)
        self._s = new_s
        self._v = 0.0
        self._fresh_slip = new_s != 0
        self._acc = make_accel(self.params, new_s, self._duty)
        self._rk = self._rk_stick if new_s == 0 else self._rk_slip
        self._k1_valid = False
        self._left = None
        self._entering = True
        h_enter = self._h_enter.get(new_s)
        if h_enter is not None:
            self._h = h_enter

    def _fail_lift_off(self, t: float) -> None:
        raise ModelError(
            f"model limit at t = {t:.6f} s: the normal force N of eq. (2) fell to 0, so the case "
            f"would lift off the plane (phi = {self._ph:.4f} rad, omega = {self._om:.3f} rad/s); "
            "the model covers only motion on the plane"
        )

    def _fail_delta(self, t: float, s: int, starting: bool = False) -> None:
        when = "is <= 0 for the slide that would start" if starting else "fell to 0 while sliding"
        raise ModelError(
            f"model limit at t = {t:.6f} s: the determinant Delta of eq. (7) {when} in direction "
            f"{s:+d} (phi = {self._ph:.4f} rad): the sliding equations are singular for this "
            "friction and mass ratio (Painleve paradox)"
        )

    # ------------------------------------------------------------------ Runge-Kutta steps

    def _rk_slip(self, h: float) -> StepResult:
        """One Dormand-Prince step of length h in slip from the current point (k1 valid)."""
        acc = self._acc
        x, v, p, w = self._x, self._v, self._ph, self._om
        a1, b1 = self._a1v, self._a1w
        w2 = w + h * (A21 * b1)
        a2, b2 = acc(p + h * (A21 * w), w2)
        v3 = v + h * (A31 * a1 + A32 * a2)
        w3 = w + h * (A31 * b1 + A32 * b2)
        a3, b3 = acc(p + h * (A31 * w + A32 * w2), w3)
        v4 = v + h * (A41 * a1 + A42 * a2 + A43 * a3)
        w4 = w + h * (A41 * b1 + A42 * b2 + A43 * b3)
        a4, b4 = acc(p + h * (A41 * w + A42 * w2 + A43 * w3), w4)
        v5 = v + h * (A51 * a1 + A52 * a2 + A53 * a3 + A54 * a4)
        w5 = w + h * (A51 * b1 + A52 * b2 + A53 * b3 + A54 * b4)
        a5, b5 = acc(p + h * (A51 * w + A52 * w2 + A53 * w3 + A54 * w4), w5)
        v6 = v + h * (A61 * a1 + A62 * a2 + A63 * a3 + A64 * a4 + A65 * a5)
        w6 = w + h * (A61 * b1 + A62 * b2 + A63 * b3 + A64 * b4 + A65 * b5)
        a6, b6 = acc(p + h * (A61 * w + A62 * w2 + A63 * w3 + A64 * w4 + A65 * w5), w6)
        vn = v + h * (B1 * a1 + B3 * a3 + B4 * a4 + B5 * a5 + B6 * a6)
        wn = w + h * (B1 * b1 + B3 * b3 + B4 * b4 + B5 * b5 + B6 * b6)
        pn = p + h * (B1 * w + B3 * w3 + B4 * w4 + B5 * w5 + B6 * w6)
        xn = x + h * (B1 * v + B3 * v3 + B4 * v4 + B5 * v5 + B6 * v6)
        a7, b7 = acc(pn, wn)
        rtol, atol = self._rtol, self._atol
        err = abs(h * (E1 * v + E3 * v3 + E4 * v4 + E5 * v5 + E6 * v6 + E7 * vn)) / self._sc_x
        e = abs(h * (E1 * w + E3 * w3 + E4 * w4 + E5 * w5 + E6 * w6 + E7 * wn)) / self._sc_p
        if e > err:
            err = e
        aw = abs(w) if abs(w) > abs(wn) else abs(wn)
        av = max(abs(v), abs(vn), self._xi * aw)
        e = abs(h * (E1 * a1 + E3 * a3 + E4 * a4 + E5 * a5 + E6 * a6 + E7 * a7))
        e /= atol + rtol * av
        if e > err:
            err = e
        e = abs(h * (E1 * b1 + E3 * b3 + E4 * b4 + E5 * b5 + E6 * b6 + E7 * b7))
        e /= atol + rtol * aw
        if e > err:
            err = e
        stages = (v, v3, v4, v5, v6, vn, a1, a3, a4, a5, a6, a7,
                  w, w3, w4, w5, w6, wn, b1, b3, b4, b5, b6, b7)  # fmt: skip
        return xn, vn, pn, wn, a7, b7, err, stages

    def _rk_stick(self, h: float) -> StepResult:
        """The same step in stick: x and v stay exactly as they are, only phi and omega move."""
        acc = self._acc
        p, w = self._ph, self._om
        b1 = self._a1w
        w2 = w + h * (A21 * b1)
        b2 = acc(p + h * (A21 * w), w2)[1]
        w3 = w + h * (A31 * b1 + A32 * b2)
        b3 = acc(p + h * (A31 * w + A32 * w2), w3)[1]
        w4 = w + h * (A41 * b1 + A42 * b2 + A43 * b3)
        b4 = acc(p + h * (A41 * w + A42 * w2 + A43 * w3), w4)[1]
        w5 = w + h * (A51 * b1 + A52 * b2 + A53 * b3 + A54 * b4)
        b5 = acc(p + h * (A51 * w + A52 * w2 + A53 * w3 + A54 * w4), w5)[1]
        w6 = w + h * (A61 * b1 + A62 * b2 + A63 * b3 + A64 * b4 + A65 * b5)
        b6 = acc(p + h * (A61 * w + A62 * w2 + A63 * w3 + A64 * w4 + A65 * w5), w6)[1]
        wn = w + h * (B1 * b1 + B3 * b3 + B4 * b4 + B5 * b5 + B6 * b6)
        pn = p + h * (B1 * w + B3 * w3 + B4 * w4 + B5 * w5 + B6 * w6)
        b7 = acc(pn, wn)[1]
        err = abs(h * (E1 * w + E3 * w3 + E4 * w4 + E5 * w5 + E6 * w6 + E7 * wn)) / self._sc_p
        aw = abs(w) if abs(w) > abs(wn) else abs(wn)
        e = abs(h * (E1 * b1 + E3 * b3 + E4 * b4 + E5 * b5 + E6 * b6 + E7 * b7)) / (
            self._atol + self._rtol * aw
        )
        if e > err:
            err = e
        stages = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                  w, w3, w4, w5, w6, wn, b1, b3, b4, b5, b6, b7)  # fmt: skip
        return self._x, self._v, pn, wn, 0.0, b7, err, stages

    # ------------------------------------------------------------------ the driver loop

    def _integrate(self, t_end: float) -> None:
        if self._needs_resolve:
            self._resolve_at_rest()
        stalled = 0
        while self._t < t_end:
            if not self._k1_valid:
                self._a1v, self._a1w = self._acc(self._ph, self._om)
                self._k1_valid = True
            rem = t_end - self._t
            h_want = self._h
            truncated = h_want >= rem
            h = rem if truncated else h_want
            res = self._rk(h)
            err = res[6]
            if not err <= 1.0:  # also catches NaN
                self.rejected += 1
                fac = _SHRINK_MIN if err != err else max(_SHRINK_MIN, _SAFETY * err**-0.2)
                self._h = h * fac
                if self._h < 64.0 * _EPS * max(1.0, abs(self._t)):
                    raise ModelError(
                        f"step size underflow at t = {self._t:.6f} s: the equations are stiff or "
                        "singular here"
                    )
                continue
            # PI step control (Hairer & Wanner's DOPRI5 choice: beta = 0.04)
            fac = (
                _GROW_MAX
                if err < 1e-12
                else min(_GROW_MAX, _SAFETY * err**-0.17 * self._err_old**0.04)
            )
            self._err_old = err if err > 1e-4 else 1e-4
            h_next = min(self._h_max, h * fac)
            if truncated and h_next < h_want:
                h_next = h_want
            t_before = self._t
            outcome = self._handle_events(h, res)
            if outcome == _NO_EVENT:
                if self._entering:
                    self._entering = False
                    if not truncated:
                        self._h_enter[self._s] = h
                self._accept(h, res, t_end if truncated else None)
                self._left = self._next_left
                self._h = h_next
                stalled = 0
                continue
            if outcome == _EVENT and not self._entering:
                self._h = h_next
            stalled = stalled + 1 if self._t == t_before else 0
            if stalled > 10_000:
                raise ModelError(
                    f"no progress at t = {self._t:.6f} s: mode changes without time passing"
                )

    def _accept(self, h: float, res: StepResult, t_exact: float | None) -> None:
        t0 = self._t
        if self._sampler is not None:
            self._sample_step(t0, h, res)
        if self._s == 0:
            self.stick_time_s += h
        self._t = t_exact if t_exact is not None else t0 + h
        self._x, self._v, self._ph, self._om = res[0], res[1], res[2], res[3]
        self._a1v, self._a1w = res[4], res[5]
        self.steps += 1
        self._fresh_slip = False
        self._left = None

    # ------------------------------------------------------------------ events

    def _handle_events(self, h: float, res: StepResult) -> int:
        """Check the step [t, t+h]; on an event move to it and switch modes.

        Returns _NO_EVENT (the caller accepts the whole step), _EVENT (the state is now at the
        event, in the new mode) or _RETRY (nothing moved; retry with the shorter ``self._h``).
        """
        s = self._s
        if s == 0:
            end = self._stick_values(res[2], res[3], res[5])
            left = self._left
            if left is None:
                left = self._stick_values(self._ph, self._om, self._a1w)[:4]
            hit = -1
            if end[0] <= 0.0:
                hit = 0
            if end[1] <= 0.0 and (hit < 0 or end[1] < end[0]):
                hit = 1
            bracket_hi, bracket_res = h, res
            if hit < 0:
                dip = self._dip(h, res, left, end)
                if dip is None:
                    if end[4] <= 0.0:
                        self._locate_failure(h, res, "N")
                    self._next_left = end[:4]
                    return _NO_EVENT
                hit, tau = dip
                found = self._probe_dip(hit, h, tau, left[hit + 2], end[hit + 2])
                if found is None:
                    self._next_left = end[:4]
                    return _NO_EVENT
                bracket_hi, bracket_res = found
            h_ev, res_ev = self._locate(hit, left[hit], bracket_hi, bracket_res, h, res)
            self._accept(h_ev, res_ev, None)
            if self._normal(self._ph, self._om, self._a1w) <= 0.0:
                self._fail_lift_off(self._t)
            self._switch(-1 if hit == 0 else 1)
            self._emit(TransitionKind.STICK_TO_SLIP, 0, self._s)
            return _EVENT

        self._next_left = None
        sv_end = s * res[1]
        if self._fresh_slip and sv_end <= 0.0:
            # The slide that has just begun did not develop within h: retry shorter. One that
            # never develops is a grazing contact, and the case stays stuck.
            if h > 1e-9 * max(1.0, abs(self._t)):
                self._h = h * 0.125
                self.rejected += 1
                return _RETRY
            self._switch(0)
            self._emit(TransitionKind.SLIP_TO_STICK, s, 0)
            return _EVENT
        if self._normal(res[2], res[3], res[5]) <= 0.0:
            self._locate_failure(h, res, "N")
        if self._delta(res[2], s) <= 0.0:
            self._locate_failure(h, res, "Delta")
        bracket_hi, bracket_res = h, res
        if sv_end > 0.0:
            if self._fresh_slip:
                return _NO_EVENT
            d0, d1 = s * self._a1v, s * res[4]
            tau_v = self._suspect_dip(0, h, res, s * self._v, sv_end, d0, d1)
            found = None if tau_v is None else self._probe_dip(0, h, tau_v, d0, d1)
            if found is None:
                return _NO_EVENT
            bracket_hi, bracket_res = found
        h_ev, res_ev = self._locate(0, s * self._v, bracket_hi, bracket_res, h, res)
        self._accept(h_ev, res_ev, None)
        self._v = 0.0
        self._resolve_at_rest()
        return _EVENT

    def _dip(
        self,
        h: float,
        res: StepResult,
        left: tuple[float, float, float, float],
        end: tuple[float, float, float, float, float],
    ) -> tuple[int, float] | None:
        """A stick switching function that may dip below zero inside the step: (index, where)."""
        best: tuple[int, float] | None = None
        for i in (0, 1):
            tau = self._suspect_dip(i, h, res, left[i], end[i], left[i + 2], end[i + 2])
            if tau is not None and (best is None or tau < best[1]):
                best = (i, tau)
        return best

    def _suspect_dip(
        self, which: int, h: float, res: StepResult, g0: float, g1: float, d0: float, d1: float
    ) -> float | None:
        """Where switching function ``which`` (positive at both ends) may be <= 0, if anywhere.

        Only a function whose slope goes from - to + has an interior minimum. The cubic Hermite
        model of the step filters out minima far from zero; for the rest the minimum is found on
        the continuous extension (regula falsi on the slope) and reported if it comes within a
        tenth of the end values, to be checked with a real step there.
        """
        if not d0 < 0.0 < d1:
            return None
        m = hermite_minimum(h, g0, g1, d0, d1)
        low = min(g0, g1)
        if m is not None and m[1] > 0.5 * low:
            return None
        a, da, b, db = 0.0, d0, h, d1
        side = 0
        g_c, c = low, 0.5 * h
        for _ in range(40):
            c = b - db * (b - a) / (db - da)
            if not a < c < b:
                c = 0.5 * (a + b)
            g_c, d_c = self._dense_event(which, h, res, c)
            if d_c > 0.0:
                b, db = c, d_c
                if side == -1:
                    da *= 0.5
                side = -1
            else:
                a, da = c, d_c
                if side == 1:
                    db *= 0.5
                side = 1
            if b - a <= 1e-6 * h:
                break
        return c if g_c <= 0.1 * low else None

    def _probe_dip(
        self, which: int, h: float, tau: float, d0: float, d1: float
    ) -> tuple[float, StepResult] | None:
        """Check a suspected dip with real steps: a length where the function is <= 0, or None.

        Starts at the continuous extension's minimum and refines it by regula falsi on the
        slope of the real steps' end values (the extension is only as accurate as the step).
        """
        a, da, b, db = 0.0, d0, h, d1
        t = tau
        for _ in range(4):
            r = self._rk(t)
            g, dg = self._event_value(r, which)
            if g <= 0.0:
                return t, r
            if dg > 0.0:
                b, db = t, dg
            else:
                a, da = t, dg
            nxt = b - db * (b - a) / (db - da)
            if abs(nxt - t) <= 1e-9 * h:
                break
            t = nxt
        return None

    def _event_value(self, res: StepResult, which: int) -> tuple[float, float]:
        """Switching function ``which`` and its time derivative at the end of a step."""
        if self._s == 0:
            g = self._stick_values(res[2], res[3], res[5])
            return g[which], g[which + 2]
        return self._s * res[1], self._s * res[4]

    def _dense_event(
        self, which: int, h: float, res: StepResult, tau: float
    ) -> tuple[float, float]:
        """Switching function ``which`` and its slope on a step's continuous extension at t+tau."""
        wts = dense_weights(tau / h)
        st = res[7]
        ph = self._ph + h * _dot6(wts, st, 12)
        om = self._om + h * _dot6(wts, st, 18)
        av, aw = self._acc(ph, om)
        if self._s != 0:
            return self._s * (self._v + h * _dot6(wts, st, 6)), self._s * av
        g = self._stick_values(ph, om, aw)
        return g[which], g[which + 2]

    def _locate(
        self,
        which: int,
        g_lo: float,
        h_hi: float,
        res_hi: StepResult,
        h_full: float,
        res_full: StepResult,
    ) -> tuple[float, StepResult]:
        """The step length at which switching function ``which`` reaches zero.

        Known: the function is ``g_lo > 0`` at length 0 and ``<= 0`` at ``h_hi`` (step result
        ``res_hi``); ``res_full`` is the step of length ``h_full >= h_hi`` whose continuous
        extension gives the first guess. Returns a length within a few ulps of t of the root
        (normally where a Newton correction falls below that), and the step taken with it.
        """
        tol = 4.0 * _EPS * max(1.0, abs(self._t) + h_hi)
        h_lo = 0.0
        # 1. root of the continuous extension by regula falsi (Illinois): cheap, no RK steps
        a, ga = 0.0, g_lo
        b, gb = h_hi, self._dense_event(which, h_full, res_full, h_hi)[0]
        guess = h_hi
        if gb <= 0.0:
            side = 0
            for _ in range(60):
                c = b - gb * (b - a) / (gb - ga)
                if not a < c < b:
                    c = 0.5 * (a + b)
                gc = self._dense_event(which, h_full, res_full, c)[0]
                if gc <= 0.0:
                    b, gb = c, gc
                    if side == -1:
                        ga *= 0.5
                    side = -1
                else:
                    a, ga = c, gc
                    if side == 1:
                        gb *= 0.5
                    side = 1
                if b - a <= 1e-7 * h_hi or gc == 0.0:
                    break
            guess = b
        # 2. Newton on the step length with the switching function's slope, kept in the bracket
        h = guess
        for _ in range(40):
            r = self._rk(h)
            g, dg = self._event_value(r, which)
            if g <= 0.0:
                h_hi, res_hi = h, r
            else:
                h_lo = h
            nxt = h - g / dg if dg != 0.0 else -1.0
            if g == 0.0 or abs(nxt - h) <= tol:
                return h, r  # the root is within a few ulps of t + h
            if not h_lo < nxt < h_hi:
                nxt = 0.5 * (h_lo + h_hi)
            if h_hi - h_lo <= tol:
                break
            h = nxt
        return h_hi, res_hi

    def _locate_failure(self, h: float, res: StepResult, what: str) -> None:
        """Find when N or Delta reached 0 inside the step, move there and raise ModelError."""
        s = self._s

        def value(r: StepResult) -> float:
            if what == "N":
                return self._normal(r[2], r[3], r[5])
            return self._delta(r[2], s)

        lo, hi = 0.0, h
        res_hi = res
        while hi - lo > 4.0 * _EPS * max(1.0, abs(self._t) + hi):
            mid = 0.5 * (lo + hi)
            r = self._rk(mid)
            if value(r) <= 0.0:
                hi, res_hi = mid, r
            else:
                lo = mid
        self._accept(hi, res_hi, None)
        if what == "N":
            self._fail_lift_off(self._t)
        self._fail_delta(self._t, s)

    def _emit(self, kind: TransitionKind, old_s: int, new_s: int) -> None:
        self.transition_count += 1
        if self._t - self._burst_t0 > 1e-3:
            self._burst_t0, self._burst_n = self._t, 0
        self._burst_n += 1
        if self._burst_n > 1000:
            raise ModelError(
                f"model limit at t = {self._t:.6f} s: more than 1000 mode changes within 1 ms "
                "(the contact chatters: Zeno behaviour), the event-driven model cannot go on"
            )
        sampler = self._sampler
        if sampler is not None and sampler.include_transitions:
            self._sample_point(self._t, self._x, 0.0, self._ph, self._om, force_s=old_s)
            self._sample_point(self._t, self._x, 0.0, self._ph, self._om, force_s=new_s)
        cb = self.on_transition
        if cb is not None:
            cb(Transition(kind, self._t, self._x, self._ph, self._om, new_s))

    # ------------------------------------------------------------------ sampling

    def _sample_point(
        self, t: float, x: float, v: float, ph: float, om: float, force_s: int | None = None
    ) -> None:
        sampler = self._sampler
        assert sampler is not None
        s = self._s if force_s is None else force_s
        f = self._forces(ph, om, s, self._duty)
        tr = sampler.traj
        tr.t_s.append(t)
        tr.x_m.append(x)
        tr.v_m_s.append(v)
        tr.phi_rad.append(ph)
        tr.omega_rad_s.append(om)
        tr.N_n.append(f.N_n)
        tr.F_n.append(f.F_n)
        tr.M_n_m.append(f.M_n_m)
        tr.mode.append(Mode.STICK if s == 0 else Mode.SLIP)

    def _sample_step(self, t0: float, h: float, res: StepResult) -> None:
        sampler = self._sampler
        assert sampler is not None
        t1 = t0 + h
        limit = t1 + 4.0 * _EPS * max(1.0, abs(t1))
        while sampler.next_t <= limit:
            ts = sampler.next_t
            theta = (ts - t0) / h
            if theta >= 1.0:
                self._sample_point(ts, res[0], res[1], res[2], res[3])
            else:
                wts = dense_weights(theta)
                st = res[7]
                self._sample_point(
                    ts,
                    self._x + h * _dot6(wts, st, 0),
                    self._v + h * _dot6(wts, st, 6),
                    self._ph + h * _dot6(wts, st, 12),
                    self._om + h * _dot6(wts, st, 18),
                )
            sampler.advance_index()


def _dot6(w: tuple[float, ...], st: tuple[float, ...], i: int) -> float:
    return (
        w[0] * st[i]
        + w[1] * st[i + 1]
        + w[2] * st[i + 2]
        + w[3] * st[i + 3]
        + w[4] * st[i + 4]
        + w[5] * st[i + 5]
    )


def simulate(
    params: Params,
    duration_s: float,
    *,
    duty: float = 1.0,
    state: RigState | None = None,
    rate_hz: float = 100.0,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    include_transitions: bool = False,
) -> Trajectory:
    """Run the rig for ``duration_s`` at constant ``duty`` from ``state`` (default: at rest)."""
    rig = LineRig(params, state, rtol=rtol, atol=atol)
    return rig.run(duration_s, duty, rate_hz, include_transitions=include_transitions)
