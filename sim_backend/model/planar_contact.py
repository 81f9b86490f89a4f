"""The planar model's contact modes and their events: the Python engine of an advance.

:class:`PlanarEngine` advances the state through the three contact modes (:class:`PlanarMode`),
with the integrator core (:mod:`.dopri`) for the steps and :mod:`.planar_equations` and
:mod:`.planar_gauge` for the physics. It is the reference of the C engine in
``planar_native.c``, which repeats it function by function (same names, same order of
evaluation, so that both take the same mode decisions; ``tests/test_planar_native.py``).

Modes and events (docs/planar-model.md has the full list):

* **stick**: all feet at rest, X, Y, theta and their rates frozen bit for bit; the mode lasts
  while the gauge of the required friction wrench is <= 1. Event: ``1 - gamma`` crosses 0; the
  motion then starts along the friction power's minimiser ``-d``: a turn about one foot when
  the minimiser is such a pivot and that foot's friction holds it, else a slide.
* **pivot** about foot j: events where the yaw rate crosses 0 (to rest) and where
  ``mu*N_j - |f_j|`` does (foot j breaks loose: a slide, that foot sliding against the friction
  it had, so that its friction is continuous).
* **slip**: all feet slide, ``s_j`` regularised in a band of ``v_reg`` about the direction the
  slide started in. Events: the body's twist turns against its direction at the step's start
  (to rest: in 1-D exactly the paper's ``v = 0``); one foot's velocity turns against its own
  (a pivot about it if that is consistent there). Inside the band a held foot or body would
  only creep: it is captured (velocity-threshold capture) if the cone holds it.
* A motion from rest that reverses within its first step is retried with shorter steps down to
  1 ns; then it is a graze: the body sticks 0.1 ms longer and the mode is decided again.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from sim_backend.model.errors import ModelError

from .dopri import Step, StepControl, Vec, locate, stepper
from .planar_constants import PlanarConstants, PlanarMode
from .planar_equations import (
    ITH,
    IVX,
    IVY,
    IW,
    IX,
    IY,
    Normals,
    Offsets,
    body_twist,
    foot_world_velocity,
    pin_to_pivot,
    pivot_solve,
    slip_solve,
    stick_deriv,
    stick_load,
)
from .planar_gauge import Twist, gauge, surely_holds

_REST = (0.0, 0.0, 0.0)  # a body twist at rest, for slice assignment
ZENO_CHANGES = 1000
"""More mode changes than this within 1 ms of simulated time end the run."""


def lift_off_message(t: float, low: float) -> str:
    """The ModelError text of a foot's normal force reaching 0 (shared with the C engine)."""
    return f"t = {t:.6f} s: a foot's normal force reached {low:.3g} N (lift-off; not modelled)"


def step_limit_message(t: float, steps: int) -> str:
    """The ModelError text of an exhausted step budget."""
    return f"t = {t:.6f} s: the integrator's step limit was reached ({steps} steps)"


def zeno_message(t: float) -> str:
    """The ModelError text of a chattering contact."""
    return f"t = {t:.6f} s: more than {ZENO_CHANGES} mode changes within 1 ms (Zeno)"


class PlanarEngine:
    """The state of a planar rig and its advance through contact events, in Python.

    ``y`` is the state of :mod:`.planar_equations`; ``torque1``/``torque2`` the motors'
    ``d_k*M0``. The counters are the rig's (:class:`~.planar.PlanarRig` shows them).
    """

    def __init__(self, c: PlanarConstants, t: float, y: Vec, max_steps: int | None = None) -> None:
        self.c = c
        self.t = t
        self.y = y
        self.max_steps = max_steps
        self.control = StepControl(1e-3, c.max_step_s)
        self._step_fn = stepper(10)
        self.k1: Vec | None = None
        self.duty1 = self.duty2 = 0.0
        self.torque1 = self.torque2 = 0.0
        self.mode = PlanarMode.STICK
        self.needs_resolve = True
        self.pivot = -1
        self.pivot_sense = 1.0
        self.pivot_x = self.pivot_y = 0.0
        # remembered slide direction: body-frame twist (vx, vy, wz), feet speeds of order 1
        self.dref: Twist = (1.0, 0.0, 0.0)
        self.offsets: Offsets = ((0.0, 0.0),) * 4
        self.warm: Twist | None = None  # the gauge's warm start
        self.gauge_foot = -1  # the foot the friction power's minimiser turns about, or -1
        self.n_fresh = 0  # accepted steps since the motion started
        self.graze_pending = False
        self.burst_t0 = -math.inf
        self.burst_n0 = 0
        self.captures = 0
        self.grazes = 0
        self.pivots = 0
        self.transition_count = 0
        self.steps = 0
        self.rejected = 0
        self.pivot_time_s = 0.0
        self.stick_time_s = 0.0
        self.max_capture_m_s = 0.0
        self.min_normal_n = math.inf
        if any(y[IVX : IW + 1]):
            self.mode = PlanarMode.SLIP
            self.needs_resolve = False
            self.set_dref(body_twist(y))

    # ------------------------------------------------------------------ the equations per mode

    def deriv(self, _t: float, y: Vec) -> Vec:
        """The right-hand side in the current mode."""
        c = self.c
        if self.mode is PlanarMode.STICK:
            return stick_deriv(c, self.torque1, self.torque2, y)
        if self.mode is PlanarMode.PIVOT:
            return pivot_solve(c, self.torque1, self.torque2, y, self.pivot, self.pivot_sense)[0]
        return slip_solve(c, self.torque1, self.torque2, self.offsets, y)[0]

    def project(self, y: Vec) -> None:
        """A pivot's constraint: foot j stays where it is."""
        pin_to_pivot(self.c, y, self.pivot, self.pivot_x, self.pivot_y)

    def tol(self, y0: Vec, _y1: Vec) -> list[float]:
        """Error scales ``atol + rtol*scale``: a1 for positions, 1 rad for angles,
        ``|v| + xi*|omega1|`` for velocities (over r_feet for the yaw rate), ``|omega| + 1``
        for wheel speeds."""
        c = self.c
        vsc = math.hypot(y0[IVX], y0[IVY]) + c.xi * abs(y0[7])
        tv = c.atol + c.rtol * vsc
        return [
            c.sc_pos, c.sc_pos, c.sc_ang, tv, tv, c.atol + c.rtol * (vsc / c.r_feet),
            c.sc_ang, c.atol + c.rtol * (abs(y0[7]) + 1.0),
            c.sc_ang, c.atol + c.rtol * (abs(y0[9]) + 1.0),
        ]  # fmt: skip

    def trial(self, h: float) -> Step:
        """A step of length h from the current point (k1 known)."""
        assert self.k1 is not None
        project = self.project if self.mode is PlanarMode.PIVOT else None
        return self._step_fn(self.deriv, self.t, self.y, h, self.k1, self.tol, project)

    def snapshot(self) -> list[Any]:
        """``[t, *y, mode]`` now: the fields of a :class:`~.planar.PlanarState`."""
        return [self.t, *self.y, self.mode]

    def wheel_angles(self) -> tuple[float, float]:
        """``(phi1, phi2)`` now."""
        return self.y[6], self.y[8]

    def contact_forces(self) -> tuple[Normals, tuple[float, float]]:
        """The normal forces and the total friction (body axes) the mode requires now."""
        c, y = self.c, self.y
        if self.mode is PlanarMode.STICK:
            (px, py, _lz), n = stick_load(c, self.torque1, self.torque2, y)
            return n, (px, py)
        if self.mode is PlanarMode.PIVOT:
            ct = pivot_solve(c, self.torque1, self.torque2, y, self.pivot, self.pivot_sense)[3]
        else:
            ct = slip_solve(c, self.torque1, self.torque2, self.offsets, y)[1]
        return ct.normals(c), ct.friction_body()

    # ------------------------------------------------------------------ checks of the physics

    def check_lift(self, n: Normals) -> None:
        """Lift-off (a foot's N <= 0) ends the run; the lowest N seen is kept."""
        low = min(n)
        self.min_normal_n = min(self.min_normal_n, low)
        if low <= 0.0:
            raise ModelError(lift_off_message(self.t, low))

    def stick_sigma(self, y: Vec) -> tuple[float, Twist]:
        """``1 - gamma`` of the load with the body at rest at ``y``, and the gauge's twist."""
        wr, n = stick_load(self.c, self.torque1, self.torque2, y)
        self.check_lift(n)
        gam, d = self.gauge(wr, n)
        return 1.0 - gam, d

    def gauge(self, wrench: tuple[float, float, float], normals: Normals) -> tuple[float, Twist]:
        """The gauge with this engine's warm start (:func:`.planar_gauge.gauge`)."""
        gam, d, self.gauge_foot, self.warm = gauge(self.c, wrench, normals, self.warm)
        return gam, d

    def pivot_margin(self, y: Vec, j: int, sense: float) -> tuple[float, Normals]:
        """``mu*N_j - |f_j|`` (>= 0 while foot j's friction can hold it) and the normals."""
        _dy, fx, fy, ct = pivot_solve(self.c, self.torque1, self.torque2, y, j, sense)
        n = ct.normals(self.c)
        return self.c.mu * n[j] - math.hypot(fx, fy), n

    def pivot_holds(self, y: Vec, j: int, sense: float) -> bool:
        """Whether turning about foot j in sense ``sense`` is consistent at ``y``.

        Foot j's friction within its cone and, from rest, the yaw acceleration in that sense.
        """
        dy, fx, fy, ct = pivot_solve(self.c, self.torque1, self.torque2, y, j, sense)
        if self.c.mu * ct.normals(self.c)[j] < math.hypot(fx, fy):
            return False
        return y[IW] * sense > 0.0 or dy[IW] * sense > 0.0

    # ------------------------------------------------------------------ mode changes

    def set_dref(
        self, dref: Twist, foot: int = -1, foot_dir: tuple[float, float] = (0.0, 0.0)
    ) -> None:
        """Remember the slide's direction: the twist ``dref`` (body axes) and, per foot, the
        unit direction of its velocity in it, times v_reg (the regularisation's offsets).

        ``foot`` (at rest in ``dref``, leaving a pivot) slides along ``foot_dir`` instead.
        """
        feet = self.c.feet
        ux, uy, w = dref
        speed = max(math.hypot(ux - w * fy, uy + w * fx) for fx, fy in feet)
        if speed > 0.0:
            ux, uy, w = ux / speed, uy / speed, w / speed
        self.dref = (ux, uy, w)
        vr = self.c.v_reg
        offsets = []
        for i, (fx, fy) in enumerate(feet):
            vx, vy = foot_dir if i == foot else (ux - w * fy, uy + w * fx)
            sp = math.hypot(vx, vy)
            offsets.append((vr * vx / sp, vr * vy / sp) if sp > 0.0 else (0.0, 0.0))
        self.offsets = tuple(offsets)

    def set_duties(self, d1: float, d2: float) -> None:
        """New duties: the motors' torques change, a body at rest is judged again."""
        if d1 != self.duty1 or d2 != self.duty2:
            self.duty1, self.duty2 = d1, d2
            self.torque1 = d1 * self.c.m0_torque
            self.torque2 = d2 * self.c.m0_torque
            self.k1 = None
            if self.mode is PlanarMode.STICK:
                self.needs_resolve = True

    def resolve_at_rest(self) -> None:
        """Decide the mode of a body at rest: stick if the friction set holds the load, else
        start moving (:meth:`start_moving`)."""
        self.pivot = -1
        if self.mode is PlanarMode.PIVOT:
            self.mode = PlanarMode.SLIP
        sig, d = self.stick_sigma(self.y)
        if sig > 0.0:
            if self.mode is not PlanarMode.STICK:
                self.transition_count += 1
            self.mode = PlanarMode.STICK
            self.k1 = None
            self.needs_resolve = False
        else:
            self.start_moving(d)

    def start_moving(self, d: Twist) -> None:
        """Leave rest along ``-d``, the friction power's minimiser: a turn about one foot when
        the minimiser is such a pivot and foot j's friction can hold it, else a slide.

        Called without a second look at the cone after a located stick -> slip event: the
        gauge's last digits depend on its warm start, and a body that does not really move
        is caught by the graze rule instead.
        """
        y = self.y
        self.pivot = -1
        foot = self.gauge_foot
        if foot >= 0:
            sense = -1.0 if d[2] > 0.0 else 1.0
            if self.pivot_holds(y, foot, sense):
                self.start_pivot(foot, sense)
            else:
                _dy, fx, fy, _ct = pivot_solve(self.c, self.torque1, self.torque2, y, foot, sense)
                self.start_slide((-d[0], -d[1], -d[2]), foot, (fx, fy))
        else:
            self.start_slide((-d[0], -d[1], -d[2]))
        self.k1 = None
        self.needs_resolve = False

    def start_slide(
        self, dref: Twist, foot: int = -1, foot_friction: tuple[float, float] = (0.0, 0.0)
    ) -> None:
        """Slip with the regularising twist ``dref`` (body axes), the twist unchanged.

        A foot at rest in ``dref`` (leaving a pivot) gets a sliding direction opposite to the
        friction it had, so that its friction is continuous.
        """
        self.mode = PlanarMode.SLIP
        self.pivot = -1
        self.set_dref(dref, foot, (-foot_friction[0], -foot_friction[1]))
        self.transition_count += 1
        self.k1 = None

    def start_pivot(self, j: int, sense: float) -> None:
        """Turn about foot j from here (sense: the sign of the yaw rate)."""
        y = self.y
        jx, jy = self.c.feet[j]
        cs, sn = math.cos(y[ITH]), math.sin(y[ITH])
        self.pivot_x, self.pivot_y = y[IX] + cs * jx - sn * jy, y[IY] + sn * jx + cs * jy
        self.mode = PlanarMode.PIVOT
        self.pivot = j
        self.pivot_sense = sense
        self.project(y)
        self.pivots += 1
        self.transition_count += 1
        self.k1 = None

    def to_rest(self) -> None:
        """The body's twist to 0; the mode is decided at the next step."""
        self.y[IVX : IW + 1] = _REST
        self.pivot = -1
        if self.mode is PlanarMode.PIVOT:
            self.mode = PlanarMode.SLIP
        self.needs_resolve = True

    # ------------------------------------------------------------------ the advance

    def advance_by(self, dt_s: float, d1: float, d2: float, budget: int | None = None) -> None:
        """Integrate over ``dt_s`` at the duties; ``budget`` bounds this call's steps."""
        t_end = self.t + dt_s
        self.set_duties(d1, d2)
        self.n_fresh = 0
        limit = self.max_steps
        if budget is not None:
            limit = self.steps + budget if limit is None else min(limit, self.steps + budget)
        control = self.control
        while self.t < t_end:
            if self.needs_resolve:
                self.resolve_at_rest()
            if self.k1 is None:
                self.k1 = self.deriv(self.t, self.y)
            rem = t_end - self.t
            if rem <= 1e-15 * max(1.0, abs(self.t)):
                self.t = t_end
                break
            if self.transition_count != self.burst_n0:
                if self.t - self.burst_t0 > 1e-3:
                    self.burst_t0, self.burst_n0 = self.t, self.transition_count
                elif self.transition_count - self.burst_n0 > ZENO_CHANGES:
                    raise ModelError(zeno_message(self.t))
            h_want = control.h
            truncated = h_want >= rem
            h = rem if truncated else h_want
            st = self.trial(h)
            self.steps += 1
            if limit is not None and self.steps > limit:
                raise ModelError(step_limit_message(self.t, self.steps))
            if not st.err <= 1.0:
                self.rejected += 1
                control.rejected(h, st.err, self.t)
                continue
            control.accepted(h, st.err, h_want if truncated else None)
            t_exact = t_end if truncated else None
            if self.mode is PlanarMode.STICK:
                self.after_stick_step(st, t_exact)
            elif self.mode is PlanarMode.PIVOT:
                self.after_pivot_step(st, t_exact)
            else:
                self.after_slip_step(st, t_exact)

    def accept(self, st: Step, t_exact: float | None, fsal: bool = True) -> None:
        """Move to the step's end (``t_exact``: the advance's end, exactly)."""
        if self.mode is PlanarMode.STICK:
            self.stick_time_s += st.h
        elif self.mode is PlanarMode.PIVOT:
            self.pivot_time_s += st.h
        self.y = st.y
        self.t = t_exact if t_exact is not None else self.t + st.h
        self.k1 = st.k7 if fsal else None

    def locate(self, st: Step, g: Callable[[Vec], float]) -> Step:
        """The step to just past the first zero of ``g`` inside ``st`` (g > 0 at its start)."""
        return locate(g, self.trial, st, g(self.y))

    def not_developing(self, h: float) -> None:
        """A motion from rest that reverses within its first step: shorter first steps (a very
        short slide), and below 1 ns a graze: the body sticks for 0.1 ms more without the
        stick -> slip event and the mode is decided again (near the cone's boundary the
        accelerations vanish, and their sense is round-off)."""
        self.control.h = h / 8.0
        if self.control.h >= 1e-9:
            return
        self.mode = PlanarMode.STICK
        self.to_rest()
        self.needs_resolve = False
        self.graze_pending = True
        self.grazes += 1
        self.k1 = None
        self.control.h = 1e-4
        self.transition_count += 1

    def after_stick_step(self, st: Step, t_exact: float | None) -> None:
        """Events of a body at rest: the load leaves the friction set."""
        if self.graze_pending:
            self.graze_pending = False
            self.accept(st, t_exact)
            self.needs_resolve = True
            return
        wr, n = stick_load(self.c, self.torque1, self.torque2, st.y)
        self.check_lift(n)
        if surely_holds(self.c, wr, n) or self.gauge(wr, n)[0] <= 1.0:
            self.accept(st, t_exact)
            return
        self.accept(self.locate(st, lambda y: self.stick_sigma(y)[0]), None, fsal=False)
        _sig, d = self.stick_sigma(self.y)
        self.start_moving(d)
        self.n_fresh = 0

    def after_pivot_step(self, st: Step, t_exact: float | None) -> None:
        """Events of a turn about one foot: the turn stops (w = 0) or the foot breaks loose."""
        j, sense = self.pivot, self.pivot_sense
        turning = st.y[IW] * sense > 0.0
        margin, n = self.pivot_margin(st.y, j, sense)
        holds = margin >= 0.0
        if turning and holds:
            self.check_lift(n)
            self.accept(st, t_exact)
            self.n_fresh += 1
            return
        if not turning and self.y[IW] == 0.0:
            self.not_developing(st.h)  # the turn from rest does not develop in this step
            return
        ev: Step | None = None
        if not turning:
            ev = self.locate(st, lambda y: y[IW] * sense)
        to_rest = ev is not None
        if not holds:
            ev_slide = self.locate(st, lambda y: self.pivot_margin(y, j, sense)[0])
            if ev is None or ev_slide.h < ev.h:
                ev, to_rest = ev_slide, False
        assert ev is not None
        _dy, fx, fy, ct = pivot_solve(self.c, self.torque1, self.torque2, ev.y, j, sense)
        self.check_lift(ct.normals(self.c))
        self.accept(ev, None, fsal=False)
        self.n_fresh = 0
        if to_rest:
            self.max_capture_m_s = max(self.max_capture_m_s, abs(self.y[IW]) * self.c.r_feet)
            self.to_rest()
        else:
            self.start_slide(body_twist(self.y), j, (fx, fy))

    def _twist_world(self, y: Vec) -> tuple[float, float, float]:
        return (y[IVX], y[IVY], y[IW] * self.c.r_feet)

    def _ref_world(self) -> tuple[float, float, float]:
        cs, sn = math.cos(self.y[ITH]), math.sin(self.y[ITH])
        bx, by, bw = self.dref
        return (cs * bx - sn * by, sn * bx + cs * by, bw * self.c.r_feet)

    def _slip_normals(self, y: Vec) -> Normals:
        return slip_solve(self.c, self.torque1, self.torque2, self.offsets, y)[1].normals(self.c)

    def after_slip_step(self, st: Step, t_exact: float | None) -> None:
        """Events of a slide: the body comes to rest, or one foot does (then it may pivot)."""
        y, y5 = self.y, st.y
        feet = self.c.feet
        at_rest = not any(y[IVX : IW + 1])
        ref = self._ref_world() if self.n_fresh == 0 and at_rest else self._twist_world(y)
        body_stops = _dot(self._twist_world(y5), ref) <= 0.0
        if body_stops and at_rest:
            self.not_developing(st.h)  # the slide from rest does not develop in this step
            return
        # each foot's velocity against its velocity at the step's start; a foot slower than
        # v_reg is in the regularised band, where the velocity-threshold capture acts instead
        vr = self.c.v_reg
        foot_refs = [foot_world_velocity(y, fx, fy) for fx, fy in feet]
        feet_stop = []
        for i, (fx, fy) in enumerate(feet):
            rx, ry = foot_refs[i]
            if rx * rx + ry * ry <= vr * vr:
                continue
            vx, vy = foot_world_velocity(y5, fx, fy)
            if vx * rx + vy * ry <= 0.0:
                feet_stop.append(i)
        if not body_stops and not feet_stop:
            self.check_lift(self._slip_normals(y5))
            self.accept(st, t_exact)
            self.n_fresh += 1
            self.capture_slow_feet()
            return
        candidates: list[tuple[float, int, Step]] = []
        if body_stops:
            ev = self.locate(st, lambda yy: _dot(self._twist_world(yy), ref))
            candidates.append((ev.h, -1, ev))
        for i in feet_stop:
            fx, fy = feet[i]
            rx, ry = foot_refs[i]

            def g_foot(
                yy: Vec, fx: float = fx, fy: float = fy, rx: float = rx, ry: float = ry
            ) -> float:
                vx, vy = foot_world_velocity(yy, fx, fy)
                return vx * rx + vy * ry

            ev = self.locate(st, g_foot)
            candidates.append((ev.h, i, ev))
        # the earliest event; on a tie the whole body stops there (all feet at once, as in 1-D)
        hs, which, ev = min(candidates, key=lambda cand: (cand[0], cand[1]))
        if body_stops and which != -1 and candidates[0][0] <= hs * (1.0 + 1e-9):
            which = -1
        self.check_lift(self._slip_normals(ev.y))
        self.accept(ev, None, fsal=False)
        self.n_fresh = 0
        if which == -1:
            tw = self._twist_world(self.y)
            rn = math.sqrt(_dot(ref, ref))
            along = _dot(tw, ref) / rn
            perp = math.sqrt(max(0.0, _dot(tw, tw) - along * along))
            self.max_capture_m_s = max(self.max_capture_m_s, perp)
            self.to_rest()
            return
        self.try_pivot(which)

    def try_pivot(self, i: int) -> bool:
        """Foot i has (nearly) stopped: turn about it if its friction holds it there."""
        y = self.y
        w = y[IW]
        if w == 0.0:
            return False
        sense = 1.0 if w > 0.0 else -1.0
        fx, fy = self.c.feet[i]
        trial = y.copy()
        cs, sn = math.cos(y[ITH]), math.sin(y[ITH])
        rx, ry = cs * fx - sn * fy, sn * fx + cs * fy
        trial[IVX], trial[IVY] = w * ry, -w * rx
        if not self.pivot_holds(trial, i, sense):
            return False
        vx, vy = foot_world_velocity(y, fx, fy)
        self.max_capture_m_s = max(self.max_capture_m_s, math.hypot(vx, vy))
        self.start_pivot(i, sense)
        return True

    def capture_slow_feet(self) -> None:
        """Velocity-threshold capture: inside the regularised band (``|v_j + v_reg*u_j| <
        v_reg``, where friction grows linearly with speed) a held foot would only creep; it, or
        the whole body, is put at rest and the friction cone decides."""
        if self.n_fresh <= 1:
            return
        ux, uy, w = body_twist(self.y)
        vr = self.c.v_reg
        speeds: list[float] = []
        banded: list[bool] = []
        for (fx, fy), (ox, oy) in zip(self.c.feet, self.offsets, strict=True):
            vx, vy = ux - w * fy, uy + w * fx
            speeds.append(math.hypot(vx, vy))
            banded.append(math.hypot(vx + ox, vy + oy) < vr)
        if not any(banded):
            return
        if max(speeds) < 2.0 * vr and self.holds_at_rest():
            self.max_capture_m_s = max(self.max_capture_m_s, max(speeds))
            self.captures += 1
            self.to_rest()
            self.n_fresh = 0
            return
        for i in sorted(range(4), key=speeds.__getitem__):
            if banded[i] and self.try_pivot(i):
                self.captures += 1
                self.n_fresh = 0
                return

    def holds_at_rest(self) -> bool:
        """Whether the friction set would hold the body if it were at rest here."""
        yy = self.y.copy()
        yy[IVX : IW + 1] = _REST
        return self.stick_sigma(yy)[0] >= 0.0


def _dot(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
