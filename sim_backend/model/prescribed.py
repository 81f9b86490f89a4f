"""Prescribed motion: the eccentric follows an exactly given angle phi(t), the case responds.

This is the ideal speed controller: the motor supplies whatever torque keeps phi on its schedule,
so the eccentric's equation (third of eq. 5) no longer constrains the motion but gives that torque,
``M = m1*a**2*phiddot + m1*a*vdot*cos(phi) + m1*a*g*sin(phi)``. The case obeys the first of eq. (5)
with N from eq. (2), both now explicit functions of time:

* stick: ``F_hold = m1*a*(phiddot*cos(phi) - omega**2*sin(phi))`` holds it while
  ``|F_hold| <= mu*N``; the switching functions ``mu*N -+ F_hold`` are known in closed form, with
  their slopes from the prescribed jerk, so a stick phase needs no integration at all: it is
  scanned interval by interval, with an exact search of each interior minimum, so that even a
  grazing touch of the friction cone is found;
* slip with ``s = sign(v)``: ``(m+m1)*vdot = F_hold_free``, precisely
  ``vdot = (-mu*s*N - F_hold)/(m+m1)``, integrated by the integrator core of :mod:`.dopri`
  (the line model's), with the stop ``v = 0`` located on the step length.

:func:`find_stick_threshold` uses this mode to find, by bisection on simulations, the constant
wheel speed below which a case at rest never moves; :func:`.equations.stick_threshold_rad_s` is
the closed form it is checked against.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Protocol

from eccbridge.errors import UsageError
from sim_backend.model.errors import ModelError

from .dopri import Step, StepControl, Vec, find_dip, hermite_minimum, illinois, locate, stepper
from .dopri.control import EPS
from .line import Forces, Mode, RigState, Trajectory, Transition, TransitionKind
from .params import Params


class PrescribedMotion(Protocol):
    """phi(t) and its first three derivatives: ``(phi, omega, phiddot, jerk)`` at time t."""

    def __call__(self, t_s: float) -> tuple[float, float, float, float]: ...


@dataclass(frozen=True, slots=True)
class ConstantSpeed:
    """``phi = phi0 + omega*(t - t0)``: an ideal speed controller holding ``omega_rad_s``."""

    omega_rad_s: float
    phi0_rad: float = 0.0
    t0_s: float = 0.0

    def __call__(self, t_s: float) -> tuple[float, float, float, float]:
        return self.phi0_rad + self.omega_rad_s * (t_s - self.t0_s), self.omega_rad_s, 0.0, 0.0


class PrescribedRig:
    """The case on the rough line with the eccentric's angle prescribed by ``motion``.

    Same stepping interface as :class:`.line.LineRig`, minus the duty: ``advance(dt_s)``,
    ``run(duration_s, rate_hz)``, ``state``, ``forces()``. Only t, x and v of the initial state
    are used; phi and omega come from the motion.
    """

    def __init__(
        self,
        params: Params,
        motion: PrescribedMotion,
        state: RigState | None = None,
        *,
        rtol: float = 1e-10,
        atol: float = 1e-12,
        max_step_s: float = 0.01,
        scan_rad: float = 0.05,
        on_transition: Callable[[Transition], None] | None = None,
    ) -> None:
        if not (rtol > 0.0 and atol > 0.0 and max_step_s > 0.0 and scan_rad > 0.0):
            raise UsageError("rtol, atol, max_step_s and scan_rad must be > 0")
        st = state if state is not None else RigState()
        self.params = params
        self.motion = motion
        self._t = float(st.t_s)
        self._x = float(st.x_m)
        self._v = float(st.v_m_s)
        self._s = 0 if self._v == 0.0 else (1 if self._v > 0.0 else -1)
        self._needs_resolve = self._v == 0.0
        self._rtol, self._atol = rtol, atol
        self._sc_x = atol + rtol * params.a_m
        self._control = StepControl(1e-3, max_step_s)
        self._h_max = max_step_s
        self._step_fn = stepper(2)
        self._scan = scan_rad
        self._big_a = params.m1_kg * params.a_m
        self._mt = params.m_kg + params.m1_kg
        self._w = self._mt * params.g_m_s2
        self.on_transition = on_transition
        self.stick_time_s = 0.0
        self.transition_count = 0
        self._fresh = False
        self._traj: Trajectory | None = None
        self._next_sample = math.inf
        self._sample_dt = 0.0
        self._sample_t0 = 0.0
        self._sample_i = 0

    # ------------------------------------------------------------------ public API

    @property
    def state(self) -> RigState:
        """The current state (phi and omega from the motion)."""
        ph, om, _al, _j = self.motion(self._t)
        s = self._s
        return RigState(self._t, self._x, self._v, ph, om, Mode.STICK if s == 0 else Mode.SLIP, s)

    def forces(self) -> Forces:
        """N, F, the torque the ideal controller must supply, and the accelerations, now."""
        return self._forces(self._t, self._s)

    def advance(self, dt_s: float) -> RigState:
        """Follow the motion for ``dt_s`` seconds; return the new state."""
        if not 0.0 <= dt_s < math.inf:
            raise UsageError(f"advance: dt_s must be finite and >= 0, got {dt_s}")
        self._integrate(self._t + dt_s)
        return self.state

    def run(self, duration_s: float, rate_hz: float = 100.0) -> Trajectory:
        """Follow the motion for ``duration_s``, sampled at ``rate_hz``."""
        if not (duration_s > 0.0 and math.isfinite(duration_s)):
            raise UsageError(f"duration must be > 0 s, got {duration_s}")
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise UsageError(f"sample rate must be > 0 Hz, got {rate_hz}")
        traj = Trajectory(initial=self.state)
        stick0 = self.stick_time_s
        user_cb = self.on_transition

        def record(tr: Transition) -> None:
            traj.transitions.append(tr)
            if user_cb is not None:
                user_cb(tr)

        self.on_transition = record
        self._traj = traj
        self._sample_t0, self._sample_dt, self._sample_i = self._t, 1.0 / rate_hz, 0
        self._next_sample = self._t
        try:
            if self._needs_resolve:
                self._resolve()
            self._samples_until(self._t, None)
            self._integrate(self._t + duration_s)
        finally:
            self._traj = None
            self._next_sample = math.inf
            self.on_transition = user_cb
        traj.stick_time_s = self.stick_time_s - stick0
        traj.duration_s = duration_s
        traj.final = self.state
        return traj

    # ------------------------------------------------------------------ physics

    def _hold(self, t: float) -> tuple[float, float, float, float]:
        """(N, F_hold, dN/dt, dF_hold/dt) at time t: eq. (2) and the first of eq. (5), v = 0."""
        ph, om, al, je = self.motion(t)
        big_a = self._big_a
        sn, cs = math.sin(ph), math.cos(ph)
        om2 = om * om
        n = self._w + big_a * (al * sn + om2 * cs)
        f = big_a * (al * cs - om2 * sn)
        dn = big_a * (je * sn + 3.0 * om * al * cs - om2 * om * sn)
        df = big_a * (je * cs - 3.0 * om * al * sn - om2 * om * cs)
        return n, f, dn, df

    def _vdot(self, t: float) -> float:
        n, f, _dn, _df = self._hold(t)
        return (-self.params.mu * self._s * n - f) / self._mt

    def _forces(self, t: float, s: int) -> Forces:
        p = self.params
        ph, _om, al, _je = self.motion(t)
        n, f_hold, _dn, _df = self._hold(t)
        if s == 0:
            f, vdot = f_hold, 0.0
        else:
            f = -p.mu * s * n
            vdot = (f - f_hold) / self._mt
        torque = self._big_a * (p.a_m * al + vdot * math.cos(ph) + p.g_m_s2 * math.sin(ph))
        return Forces(n, f, torque, vdot, al)

    def _check_lift_off(self, t0: float, t1: float) -> None:
        """If N (explicit in t here) is <= 0 at t1, find when it reached 0 and raise."""
        n1 = self._hold(t1)[0]
        if n1 > 0.0:
            return
        hi = t1
        n0 = self._hold(t0)[0]
        if n0 > 0.0:
            tol = 4.0 * EPS * max(1.0, abs(t1))
            hi = illinois(lambda t: self._hold(t)[0], t0, n0, t1, n1, tol)[2]
        raise ModelError(
            f"model limit at t = {hi:.6f} s: the normal force N of eq. (2) fell to 0, so the "
            "case would lift off the plane; the model covers only motion on the plane"
        )

    def _gvals(self, t: float) -> tuple[float, float, float, float]:
        n, f, dn, df = self._hold(t)
        mu = self.params.mu
        return mu * n - f, mu * n + f, mu * dn - df, mu * dn + df

    def _resolve(self) -> None:
        self._needs_resolve = False
        self._check_lift_off(self._t, self._t)
        gp, gm, _dp, _dm = self._gvals(self._t)
        new_s = 0 if gp >= 0.0 and gm >= 0.0 else (-1 if gp < gm else 1)
        old = self._s
        self._s = new_s
        self._v = 0.0
        if new_s != old:
            kind = (
                TransitionKind.STICK_TO_SLIP
                if old == 0
                else (TransitionKind.SLIP_TO_STICK if new_s == 0 else TransitionKind.REVERSAL)
            )
            self._emit(kind)

    def _emit(self, kind: TransitionKind) -> None:
        self.transition_count += 1
        if self.on_transition is not None:
            ph, om, _al, _je = self.motion(self._t)
            self.on_transition(Transition(kind, self._t, self._x, ph, om, self._s))

    # ------------------------------------------------------------------ integration

    def _integrate(self, t_end: float) -> None:
        if self._needs_resolve:
            self._resolve()
        while self._t < t_end:
            if self._s == 0:
                self._stick_until(t_end)
            else:
                self._slip_until(t_end)

    def _scan_step(self) -> float:
        om = abs(self.motion(self._t)[1])
        return self._h_max if om * self._h_max <= self._scan else self._scan / om

    def _stick_until(self, t_end: float) -> None:
        """Scan the closed-form switching functions until one reaches zero or t_end."""
        t0 = self._t
        g0 = self._gvals(t0)
        while t0 < t_end:
            h = self._scan_step()
            t1 = t_end if t0 + h >= t_end else t0 + h
            self._check_lift_off(t0, t1)
            g1 = self._gvals(t1)
            hit_t = math.inf
            hit = -1
            for i in (0, 1):
                a0, a1, d0, d1 = g0[i], g1[i], g0[i + 2], g1[i + 2]
                if a1 <= 0.0:
                    root = self._root(i, t0, a0, t1, a1)
                elif d0 < 0.0 < d1 and hermite_minimum(t1 - t0, a0, a1, d0, d1) is not None:
                    tm = self._slope_root(i, t0, t1)
                    gm = self._gvals(tm)[i]
                    if gm > 0.0:
                        continue
                    root = self._root(i, t0, a0, tm, gm)
                else:
                    continue
                if root < hit_t:
                    hit_t, hit = root, i
            if hit >= 0:
                self._advance_stick(hit_t)
                self._s = -1 if hit == 0 else 1
                self._fresh = True
                self._emit(TransitionKind.STICK_TO_SLIP)
                return
            self._advance_stick(t1)
            t0, g0 = t1, g1

    def _advance_stick(self, t: float) -> None:
        self._samples_until(t, None)
        self.stick_time_s += t - self._t
        self._t = t

    def _root(self, i: int, ta: float, ga: float, tb: float, gb: float) -> float:
        """Where the closed-form switching function i reaches 0 between ta (> 0) and tb (<= 0)."""
        tol = 4.0 * EPS * max(1.0, abs(tb))
        return illinois(lambda t: self._gvals(t)[i], ta, ga, tb, gb, tol, 200)[2]

    def _slope_root(self, i: int, ta: float, tb: float) -> float:
        """Where the slope of switching function i changes from - to + inside (ta, tb)."""
        tol = 4.0 * EPS * max(1.0, abs(tb))
        da, db = self._gvals(ta)[i + 2], self._gvals(tb)[i + 2]
        return illinois(lambda t: -self._gvals(t)[i + 2], ta, -da, tb, -db, tol, 200)[2]

    def _f(self, t: float, y: Vec) -> Vec:
        """The case's state (x, v) in a slide: ``(v, vdot(t))``."""
        return [y[1], self._vdot(t)]

    def _tol(self, y0: Vec, y1: Vec) -> tuple[float, float]:
        """Error scales: a for x, ``max(|v|, 1 mm/s)`` for v."""
        return self._sc_x, self._atol + self._rtol * max(abs(y0[1]), abs(y1[1]), 1e-3)

    def _slip_until(self, t_end: float) -> None:
        s = self._s
        fresh = self._fresh
        self._fresh = False
        control = self._control
        k1 = self._f(self._t, [self._x, self._v])

        def trial(h: float) -> Step:
            return self._step_fn(self._f, self._t, [self._x, self._v], h, k1, self._tol, None)

        def on_extension(st: Step, tau: float) -> tuple[float, float]:
            return s * st.component_at(1, tau), s * self._vdot(self._t + tau)

        def on_step(tau: float) -> tuple[float, float, Step]:
            r = trial(tau)
            return s * r.y[1], s * r.k7[1], r

        while self._t < t_end:
            rem = t_end - self._t
            h_want = control.h
            truncated = h_want >= rem
            h = rem if truncated else h_want
            st = trial(h)
            if not st.err <= 1.0:
                control.rejected(h, st.err, self._t)
                continue
            h_next = control.accepted(h, st.err, h_want if truncated else None)
            self._check_lift_off(self._t, self._t + h)
            if fresh and s * st.y[1] <= 0.0:
                if h > 1e-9 * max(1.0, abs(self._t)):
                    control.h = h * 0.125
                    continue
                # a slide that never develops: grazing contact, the case stays put
                self._s = 0
                self._v = 0.0
                self._emit(TransitionKind.SLIP_TO_STICK)
                return
            stop = s * st.y[1] <= 0.0
            top: Step | None = None
            if not stop and not fresh:
                d0, d1 = s * k1[1], s * st.k7[1]
                if d0 < 0.0 < d1:
                    top = find_dip(
                        h, s * self._v, s * st.y[1], d0, d1,
                        partial(on_extension, st), on_step,
                    )  # fmt: skip
                    stop = top is not None
            if stop:
                st = locate(lambda y: s * y[1], trial, st, s * self._v, top, lambda r: s * r.k7[1])
            self._samples_until(self._t + st.h, st)
            self._t = self._t + st.h if stop or not truncated else t_end
            self._x, self._v = st.y
            control.h = h_next
            k1 = st.k7
            fresh = False
            if stop:
                self._v = 0.0
                self._resolve()
                return

    # ------------------------------------------------------------------ sampling

    def _samples_until(self, t1: float, step: Step | None) -> None:
        traj = self._traj
        if traj is None:
            return
        limit = t1 + 4.0 * EPS * max(1.0, abs(t1))
        while self._next_sample <= limit:
            ts = self._next_sample
            if step is None:
                x, v = self._x, self._v
            else:
                x, v = step.at(min(step.h, ts - self._t))
            ph, om, _al, _je = self.motion(ts)
            fo = self._forces(ts, self._s)
            traj.t_s.append(ts)
            traj.x_m.append(x)
            traj.v_m_s.append(v)
            traj.phi_rad.append(ph)
            traj.omega_rad_s.append(om)
            traj.N_n.append(fo.N_n)
            traj.F_n.append(fo.F_n)
            traj.M_n_m.append(fo.M_n_m)
            traj.mode.append(Mode.STICK if self._s == 0 else Mode.SLIP)
            self._sample_i += 1
            self._next_sample = self._sample_t0 + self._sample_i * self._sample_dt


def moves_at_constant_speed(params: Params, omega_rad_s: float, revolutions: float = 1.5) -> bool:
    """Whether a case at rest starts to slide when the wheel turns at a constant speed.

    For constant speed the switching functions depend on phi alone, so a case that survives one
    whole revolution in stick stays stuck for ever; 1.5 revolutions leave a margin.
    """
    if omega_rad_s == 0.0:
        return False
    rig = PrescribedRig(params, ConstantSpeed(omega_rad_s))
    try:
        rig.advance(revolutions * 2.0 * math.pi / abs(omega_rad_s))
    except ModelError:
        return True
    return rig.transition_count > 0


def find_stick_threshold(
    params: Params, *, rel_tol: float = 1e-12, revolutions: float = 1.5
) -> float:
    """Bisect on simulated runs for the constant wheel speed below which the case never moves."""
    lo, hi = 0.0, 1.0
    while not moves_at_constant_speed(params, hi, revolutions):
        lo, hi = hi, 2.0 * hi
        if hi > 1e6:
            raise ModelError("the case does not move at any wheel speed up to 1e6 rad/s")
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if moves_at_constant_speed(params, mid, revolutions):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)
