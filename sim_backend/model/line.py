"""The exact hybrid stick/slip integrator of the paper's single-eccentric system, eqs. (5)-(7).

State: case position x and velocity v, eccentric angle phi (from the downward vertical) and speed
omega. The accelerations depend only on (phi, omega), the duty and the contact mode:

* slip with ``s = sign(v)`` (the direction is remembered, so a slide that starts at v = 0 knows
  where it goes): eqs. (6)-(7), ``vdot = Delta1/Delta``, ``phiddot = Delta2/Delta``;
* stick (v = 0 held exactly): ``vdot = 0`` and the eccentric's own equation, the third of eq. (5)
  with ``vdot = 0``: ``m1*a**2*phiddot = M - m1*a*g*sin(phi)``. The friction that keeps the case
  still is ``F = m1*a*(phiddot*cos(phi) - omega**2*sin(phi))`` and must stay within ``mu*N``.

Integration is the core of :mod:`.dopri` (Dormand-Prince 5(4) on Python floats, PI step
control); this module supplies the equations, the error scales and the switching functions. In
stick the integrated state is only (phi, omega). Mode changes are events, each located on the
*step length* (:func:`.dopri.locate`): the step from the last accepted point is retaken with
trial lengths (Newton on the switching function, started from the root of the step's continuous
extension, safeguarded by a bracket) until the length is known to a few ulps of t. So the
switch happens on the discrete solution itself, to machine precision, and the new mode starts
exactly on the switching surface: ``v = 0`` exactly after slip->stick, ``|F| = mu*N`` to rounding at
stick->slip. Switching functions that cross zero and come back inside one step (grazing) are
caught by a cubic Hermite test on their values and slopes at the step ends
(:func:`.dopri.find_dip`). There is no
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

from .dopri import Step, StepControl, Vec, find_dip, locate, stepper
from .dopri.control import EPS
from .motor import check_duty
from .params import Params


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
_NO_EVENT, _EVENT, _RETRY = 0, 1, 2
# The integrated state: (x, v, phi, omega) in slip, (phi, omega) in stick, where the case is
# at rest and the eccentric turns as on a fixed axle; phi and omega are always the last two.
_IX, _IV, _IP, _IW = 0, 1, -2, -1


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


def _deriv(acc: AccelFn, s: int) -> Callable[[float, Vec], Vec]:
    """``f(t, y)`` of the integrated state in mode s (see ``_IX``), from the accelerations."""
    if s == 0:

        def f_stick(_t: float, y: Vec) -> Vec:
            return [y[1], acc(y[0], y[1])[1]]

        return f_stick

    def f_slip(_t: float, y: Vec) -> Vec:
        av, aw = acc(y[2], y[3])
        return [y[1], av, y[3], aw]

    return f_slip


class LineRig:
    """The single-eccentric rig on a rough line, advanced exactly through stick/slip events.

    ``advance(dt_s, duty)`` integrates over ``dt_s`` with the duty held constant, events included,
    and returns the new :class:`RigState`; a short advance in which nothing happens costs one
    Runge-Kutta step. ``run(duration_s, duty, rate_hz)`` samples a longer run. The integrator is
    the core of :mod:`.dopri`; this class supplies the equations (:func:`make_accel`), the error
    scales and the switching functions. Tolerances: each step's local error is kept below
    ``atol + rtol*scale`` per component, with scale the eccentricity a for x, 1 rad for phi,
    ``max(|v|, xi*|omega|)`` for v (xi = m1*a/(m+m1), the case's speed scale when the centre of
    mass is still) and ``|omega|`` for omega.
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
        v = float(st.v_m_s)
        self._s = 0 if v == 0.0 else (1 if v > 0.0 else -1)
        self._x_rest = float(st.x_m)  # x while the case sticks
        self._y: Vec = [float(st.phi_rad), float(st.omega_rad_s)]
        if self._s != 0:
            self._y = [self._x_rest, v, *self._y]
        self._duty = 0.0
        self._needs_resolve = v == 0.0
        self._rtol = rtol
        self._atol = atol
        self._sc_x = atol + rtol * params.a_m
        self._sc_p = atol + rtol
        self._xi = params.m1_kg * params.a_m / (params.m_kg + params.m1_kg)
        self._control = StepControl(1e-3, max_step_s)
        self._big_a = params.m1_kg * params.a_m
        self._big_j = params.m1_kg * params.a_m * params.a_m
        self._w = (params.m_kg + params.m1_kg) * params.g_m_s2
        self._acc: AccelFn = make_accel(params, self._s, 0.0)
        self._f = _deriv(self._acc, self._s)
        self._step_fn = stepper(len(self._y))
        self._tol = self._tol_stick if self._s == 0 else self._tol_slip
        self._k1: Vec | None = None
        # the stick switching functions and their slopes at the current point, if known
        self._left: tuple[float, float, float, float] | None = None
        self._next_left: tuple[float, float, float, float] | None = None
        self._fresh_slip = False
        # First accepted step length of the latest phase in each mode: the phases of a periodic
        # motion resemble each other, so it is the best first try when the mode is entered again.
        self._h_enter: dict[int, float] = {}
        self._entering = False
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
        x, v, ph, om = self._full(self._y)
        return RigState(self._t, x, v, ph, om, Mode.STICK if s == 0 else Mode.SLIP, s)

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
        return self._forces(self._y[_IP], self._y[_IW], self._s, d)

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
            self._sample_point(self._t, *self._full(self._y))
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
        """(mu*N - F, mu*N + F, their time derivatives, N) in stick, F the holding force.

        Eq. (2) for N and the first of eq. (5) with vdot = 0 for F; the derivatives use the
        jerk of phi from the third of eq. (5) with the motor of eq. (4).
        """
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
        """Eq. (2)."""
        return self._w + self._big_a * (aw * math.sin(ph) + om * om * math.cos(ph))

    def _delta(self, ph: float, s: int) -> float:
        """Eq. (7)'s Delta for a slide in direction s."""
        p = self.params
        sn, cs = math.sin(ph), math.cos(ph)
        return self._big_j * (p.m_kg + p.m1_kg * sn * (sn - p.mu * s * cs))

    def _full(self, y: Vec) -> tuple[float, float, float, float]:
        """``(x, v, phi, omega)`` of an integrated state in the current mode."""
        if self._s == 0:
            return self._x_rest, 0.0, y[0], y[1]
        return y[0], y[1], y[2], y[3]

    def _tol_slip(self, y0: Vec, y1: Vec) -> tuple[float, float, float, float]:
        """The error scales of the class docstring, ``atol + rtol*scale`` per component."""
        aw = max(abs(y0[_IW]), abs(y1[_IW]))
        av = max(abs(y0[_IV]), abs(y1[_IV]), self._xi * aw)
        atol, rtol = self._atol, self._rtol
        return self._sc_x, atol + rtol * av, self._sc_p, atol + rtol * aw

    def _tol_stick(self, y0: Vec, y1: Vec) -> tuple[float, float]:
        """The scales of phi and omega (x and v do not move)."""
        return self._sc_p, self._atol + self._rtol * max(abs(y0[_IW]), abs(y1[_IW]))

    def _set_duty(self, duty: float) -> None:
        self._duty = check_duty(duty)
        self._acc = make_accel(self.params, self._s, self._duty)
        self._f = _deriv(self._acc, self._s)
        self._k1 = None
        self._left = None
        if self._s == 0 or self._y[_IV] == 0.0:
            # A new duty changes the holding force at once: re-check the friction cone.
            self._needs_resolve = True

    def _resolve_at_rest(self) -> None:
        """At v = 0: stick if the holding force is inside the friction cone, else slide away."""
        self._needs_resolve = False
        ph, om = self._y[_IP], self._y[_IW]
        aw = make_accel(self.params, 0, self._duty)(ph, om)[1]
        gp, gm, _dp, _dm, n = self._stick_values(ph, om, aw)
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
        if new_s != 0 and self._delta(self._y[_IP], new_s) <= 0.0:
            self._fail_delta(self._t, new_s, starting=True)
        ph, om = self._y[_IP], self._y[_IW]
        if new_s == 0:
            if self._s != 0:
                self._x_rest = self._y[_IX]
            self._y = [ph, om]
        else:
            self._y = [self._x_rest if self._s == 0 else self._y[_IX], 0.0, ph, om]
        self._s = new_s
        self._fresh_slip = new_s != 0
        self._acc = make_accel(self.params, new_s, self._duty)
        self._f = _deriv(self._acc, new_s)
        self._step_fn = stepper(len(self._y))
        self._tol = self._tol_stick if new_s == 0 else self._tol_slip
        self._k1 = None
        self._left = None
        self._entering = True
        h_enter = self._h_enter.get(new_s)
        if h_enter is not None:
            self._control.h = h_enter

    def _fail_lift_off(self, t: float) -> None:
        raise ModelError(
            f"model limit at t = {t:.6f} s: the normal force N of eq. (2) fell to 0, so the case "
            f"would lift off the plane (phi = {self._y[_IP]:.4f} rad, "
            f"omega = {self._y[_IW]:.3f} rad/s); the model covers only motion on the plane"
        )

    def _fail_delta(self, t: float, s: int, starting: bool = False) -> None:
        when = "is <= 0 for the slide that would start" if starting else "fell to 0 while sliding"
        raise ModelError(
            f"model limit at t = {t:.6f} s: the determinant Delta of eq. (7) {when} in direction "
            f"{s:+d} (phi = {self._y[_IP]:.4f} rad): the sliding equations are singular for this "
            "friction and mass ratio (Painleve paradox)"
        )

    # ------------------------------------------------------------------ the driver loop

    def _trial(self, h: float) -> Step:
        """A step of length h from the current point (k1 known)."""
        assert self._k1 is not None
        return self._step_fn(self._f, self._t, self._y, h, self._k1, self._tol, None)

    def _integrate(self, t_end: float) -> None:
        if self._needs_resolve:
            self._resolve_at_rest()
        control = self._control
        stalled = 0
        while self._t < t_end:
            if self._k1 is None:
                self._k1 = self._f(self._t, self._y)
            rem = t_end - self._t
            h_want = control.h
            truncated = h_want >= rem
            h = rem if truncated else h_want
            st = self._trial(h)
            if not st.err <= 1.0:  # also catches NaN
                self.rejected += 1
                control.rejected(h, st.err, self._t)
                continue
            h_next = control.accepted(h, st.err, h_want if truncated else None)
            t_before = self._t
            outcome = self._handle_events(st)
            if outcome == _NO_EVENT:
                if self._entering:
                    self._entering = False
                    if not truncated:
                        self._h_enter[self._s] = h
                self._accept(st, t_end if truncated else None)
                self._left = self._next_left
                control.h = h_next
                stalled = 0
                continue
            if outcome == _EVENT and not self._entering:
                control.h = h_next
            stalled = stalled + 1 if self._t == t_before else 0
            if stalled > 10_000:
                raise ModelError(
                    f"no progress at t = {self._t:.6f} s: mode changes without time passing"
                )

    def _accept(self, st: Step, t_exact: float | None) -> None:
        if self._sampler is not None:
            self._sample_step(st)
        if self._s == 0:
            self.stick_time_s += st.h
        self._t = t_exact if t_exact is not None else self._t + st.h
        self._y = st.y
        self._k1 = st.k7
        self.steps += 1
        self._fresh_slip = False
        self._left = None

    # ------------------------------------------------------------------ events

    def _handle_events(self, st: Step) -> int:
        """Check the step; on an event move to it and switch modes.

        Returns _NO_EVENT (the caller accepts the whole step), _EVENT (the state is now at the
        event, in the new mode) or _RETRY (nothing moved; retry with the shorter step).
        """
        s = self._s
        y5, k7 = st.y, st.k7
        if s == 0:
            end = self._stick_values(y5[_IP], y5[_IW], k7[_IW])
            left = self._left
            if left is None:
                left = self._stick_values(self._y[_IP], self._y[_IW], st.k1[_IW])[:4]
            hit = -1
            if end[0] <= 0.0:
                hit = 0
            if end[1] <= 0.0 and (hit < 0 or end[1] < end[0]):
                hit = 1
            top: Step | None = None
            if hit < 0:
                dip = self._stick_dip(st, left, end)
                if dip is None:
                    if end[4] <= 0.0:
                        self._locate_failure(st, "N")
                    self._next_left = end[:4]
                    return _NO_EVENT
                hit, top = dip
            g, slope = self._stick_function(hit)
            self._accept(locate(g, self._trial, st, left[hit], top, slope), None)
            if self._normal(self._y[_IP], self._y[_IW], self._k1[_IW]) <= 0.0:  # type: ignore[index]
                self._fail_lift_off(self._t)
            self._switch(-1 if hit == 0 else 1)
            self._emit(TransitionKind.STICK_TO_SLIP, 0, self._s)
            return _EVENT

        self._next_left = None
        sv_end = s * y5[_IV]
        if self._fresh_slip and sv_end <= 0.0:
            # The slide that has just begun did not develop within h: retry shorter. One that
            # never develops is a grazing contact, and the case stays stuck.
            if st.h > 1e-9 * max(1.0, abs(self._t)):
                self._control.h = st.h * 0.125
                self.rejected += 1
                return _RETRY
            self._switch(0)
            self._emit(TransitionKind.SLIP_TO_STICK, s, 0)
            return _EVENT
        if self._normal(y5[_IP], y5[_IW], k7[_IW]) <= 0.0:
            self._locate_failure(st, "N")
        if self._delta(y5[_IP], s) <= 0.0:
            self._locate_failure(st, "Delta")
        top = None
        if sv_end > 0.0:
            d0, d1 = s * st.k1[_IV], s * k7[_IV]
            if self._fresh_slip or not d0 < 0.0 < d1:
                return _NO_EVENT
            top = find_dip(
                st.h,
                s * self._y[_IV],
                sv_end,
                d0,
                d1,
                lambda tau: self._slip_extension(st, tau),
                self._slip_trial,
            )
            if top is None:
                return _NO_EVENT
        ev = locate(
            lambda y: s * y[_IV], self._trial, st, s * self._y[_IV], top, lambda r: s * r.k7[_IV]
        )
        self._accept(ev, None)
        self._y[_IV] = 0.0
        self._resolve_at_rest()
        return _EVENT

    def _stick_function(self, which: int) -> tuple[Callable[[Vec], float], Callable[[Step], float]]:
        """Stick switching function ``which`` (0: mu*N - F, 1: mu*N + F) of a state, and its
        time derivative at a step's end."""

        def g(y: Vec) -> float:
            ph, om = y[_IP], y[_IW]
            return self._stick_values(ph, om, self._acc(ph, om)[1])[which]

        def slope(r: Step) -> float:
            return self._stick_values(r.y[_IP], r.y[_IW], r.k7[_IW])[which + 2]

        return g, slope

    def _stick_dip(
        self,
        st: Step,
        left: tuple[float, float, float, float],
        end: tuple[float, float, float, float, float],
    ) -> tuple[int, Step] | None:
        """A stick switching function that dips below zero inside the step: (which, a step
        to a point where it is <= 0), the earlier of the two."""
        best: tuple[int, Step] | None = None
        for i in (0, 1):
            if not left[i + 2] < 0.0 < end[i + 2]:
                continue  # no interior minimum (find_dip's first test, without the closures)

            def on_extension(tau: float, i: int = i) -> tuple[float, float]:
                y = st.at(tau)
                ph, om = y[_IP], y[_IW]
                g = self._stick_values(ph, om, self._acc(ph, om)[1])
                return g[i], g[i + 2]

            def on_step(tau: float, i: int = i) -> tuple[float, float, Step]:
                r = self._trial(tau)
                g = self._stick_values(r.y[_IP], r.y[_IW], r.k7[_IW])
                return g[i], g[i + 2], r

            found = find_dip(st.h, left[i], end[i], left[i + 2], end[i + 2], on_extension, on_step)
            if found is not None and (best is None or found.h < best[1].h):
                best = (i, found)
        return best

    def _slip_extension(self, st: Step, tau: float) -> tuple[float, float]:
        """``s*v`` and its slope ``s*vdot`` on the step's continuous extension."""
        y = st.at(tau)
        return self._s * y[_IV], self._s * self._acc(y[_IP], y[_IW])[0]

    def _slip_trial(self, tau: float) -> tuple[float, float, Step]:
        r = self._trial(tau)
        return self._s * r.y[_IV], self._s * r.k7[_IV], r

    def _locate_failure(self, st: Step, what: str) -> None:
        """Find when N or Delta reached 0 inside the step, move there and raise ModelError."""
        s = self._s

        def value(y: Vec) -> float:
            if what == "N":
                return self._normal(y[_IP], y[_IW], self._acc(y[_IP], y[_IW])[1])
            return self._delta(y[_IP], s)

        g0 = value(self._y)
        if g0 > 0.0:
            self._accept(locate(value, self._trial, st, g0), None)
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
        x, _v, ph, om = self._full(self._y)
        sampler = self._sampler
        if sampler is not None and sampler.include_transitions:
            self._sample_point(self._t, x, 0.0, ph, om, force_s=old_s)
            self._sample_point(self._t, x, 0.0, ph, om, force_s=new_s)
        cb = self.on_transition
        if cb is not None:
            cb(Transition(kind, self._t, x, ph, om, new_s))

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

    def _sample_step(self, st: Step) -> None:
        """The samples that fall inside an accepted step, from its continuous extension."""
        sampler = self._sampler
        assert sampler is not None
        t0, h = self._t, st.h
        t1 = t0 + h
        limit = t1 + 4.0 * EPS * max(1.0, abs(t1))
        while sampler.next_t <= limit:
            ts = sampler.next_t
            y = st.y if (ts - t0) / h >= 1.0 else st.at(ts - t0)
            self._sample_point(ts, *self._full(y))
            sampler.advance_index()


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
