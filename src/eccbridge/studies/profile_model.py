"""A wheel-speed profile run on the planar model as the device and ``eccbridge run`` run it.

The gait search and ``sweep --profile`` predict what a profile does on the rig without a device:
each 1 ms control tick reads the encoders (1920 counts per turn, the firmware's), evaluates the
segment's device table exactly as the firmware's ``ProfileRun`` does (angle tables on
``count mod cpr``, wrapping; time tables, repeating or not), runs the closed-loop speed
controller for speed tables (the firmware's PI with feed-forward and conditional integration, its
default gains, on the 16-tick count window, in floating point instead of fixed point), and holds
the resulting duty over the tick (zero-order hold, 8-bit PWM) on the model. Segments are switched
as the host does (a segment's revolutions or its device duration), then both wheels are cut and
the body coasts to rest.

Energy is the motors' **electrical** input, ``P = d*V*I`` per motor: with eq. (4)'s motor law
``M = d*M0 - k*omega`` (``M0 = Kt*V/R``, ``k = Kt*Ke/R``, ``Kt = Ke`` in SI units) this is
``P = d*(M0/k)*M``, known from the model's own parameters. Power the motor would feed back
(``P < 0``: braking while turning fast) is counted as 0, as an H-bridge on a battery without
regeneration does.

Results are measured over a **window**: from the moment the reference wheel (the first wheel the
profile drives) has turned ``warmup_revs`` to the end of the profile, so the start from rest
does not blur a gait's steady speed; the whole run's displacement (to rest) is reported too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from eccbridge import protocol as p
from eccbridge.profiles import Profile, Segment, Table, compile_segment
from eccbridge.studies.motion_table import ADVANCE_STEPS, body_motion
from sim_backend.model.errors import ModelError
from sim_backend.model.planar import PlanarMode, PlanarRig, PlanarState
from sim_backend.model.planar_params import PlanarParams

TAU = 2.0 * math.pi
DT_S = 0.001
COUNTS_PER_REV = 1920
MAX_PROFILE_POINTS = 24
SPEED_WINDOW = 16
SPEED_SCALE = TAU * 1000.0 / (COUNTS_PER_REV * SPEED_WINDOW)
"""rad/s per count of difference over the window (firmware ``ECCB_SPEED_SCALE``)."""
KP, KI, KFF = 0.10, 1.00, 0.058
"""The firmware's default speed-loop gains (config.h); a device tuned otherwise differs."""
COAST_S = 1.0


@dataclass(frozen=True, slots=True)
class ProfileRun:
    """What a profile did on the model (module notes for the window)."""

    duration_s: float
    """From the start to the end of the profile (the motors cut)."""
    final: PlanarState
    """At rest after the coast."""
    dx_m: float
    dy_m: float
    dtheta_rad: float
    """Whole run, start to rest, in the body frame at the start."""
    window_s: float
    window_dx_m: float
    window_dy_m: float
    window_dtheta_rad: float
    window_path_m: float
    """Distance the body's centre travelled in the window (for straightness)."""
    window_energy_j: float
    energy_j: float
    revolutions: tuple[float, float]
    status: str = "ok"

    @property
    def speed_m_s(self) -> float:
        """Displacement per second over the window (any direction in the plane)."""
        if self.window_s <= 0:
            return 0.0
        return math.hypot(self.window_dx_m, self.window_dy_m) / self.window_s

    @property
    def energy_per_m(self) -> float:
        """Electrical energy per metre of displacement over the window (inf without motion)."""
        dist = math.hypot(self.window_dx_m, self.window_dy_m)
        return self.window_energy_j / dist if dist > 0 else math.inf


class _WheelDrive:
    """One wheel: the host's segment sequence, the device's table run and speed loop."""

    def __init__(self, segments: tuple[Segment, ...], hold: bool) -> None:
        self.segments = segments
        self.hold = hold
        self.index = -1
        self.table: Table | None = None
        self.revs: float | None = None
        self.count0 = 0
        self.k = 0
        self.end_tick = 0
        self.span = 0.0
        self.value = 0.0
        self.closed = False
        self.integ = 0.0
        self.duty = 0.0
        self.done = not segments
        self.history: list[int] = []

    def next_segment(self, count: int) -> None:
        """The host starts the next segment (or ends the wheel's profile)."""
        self.index += 1
        if self.index >= len(self.segments):
            self.done = True
            self.table = None
            if not self.hold:
                self.value, self.closed, self.duty = 0.0, False, 0.0
            return
        seg = self.segments[self.index]
        last = self.index == len(self.segments) - 1
        t = compile_segment(seg, MAX_PROFILE_POINTS, hold=(not last) or self.hold)
        self.table, self.revs, self.count0, self.k = t, seg.revolutions, count, 0
        last_x = t.points[-1][0]
        if _is_angle(t) or t.options & p.ProfileOption.REPEAT:
            self.span = last_x
            self.end_tick = _ticks(t.duration_s)
        else:
            self.span = t.duration_s if 0.0 < t.duration_s < last_x else last_x
            self.end_tick = _ticks(self.span)
        speed = t.kind in (p.ProfileKind.SPEED_TIME, p.ProfileKind.SPEED_ANGLE)
        if speed and not self.closed:  # bumpless entry into closed loop
            self.integ = max(-1.0, min(1.0, self.duty - KFF * self._w()))
        self.closed = speed

    def _w(self) -> float:
        h = self.history
        return (h[-1] - h[0]) * SPEED_SCALE if len(h) > SPEED_WINDOW else 0.0

    def _table_value(self, count: int) -> float:
        t = self.table
        assert t is not None
        if _is_angle(t):
            u = (count % COUNTS_PER_REV) * TAU / COUNTS_PER_REV
            return _interp(t.points, u, wrap=True)
        tt = self.k * DT_S
        if t.options & p.ProfileOption.REPEAT and self.span > 0:
            tt = math.fmod(tt, self.span)
        elif tt > self.span or self.k >= self.end_tick:
            tt = self.span
        return _interp(t.points, tt, wrap=False)

    def tick(self, count: int) -> None:
        """One control tick with the encoder count read now; leaves :attr:`duty`."""
        self.history.append(count)
        if len(self.history) > SPEED_WINDOW + 1:
            del self.history[0]
        device_end = False
        if self.table is not None:
            self.value = self._table_value(count)
            device_end = self.k >= self.end_tick
            self.k += 1
        if self.closed:
            self.duty = self._pid(self.value)
        elif self.table is not None or self.hold:
            self.duty = self.value
        counted = self.revs is not None and abs(count - self.count0) >= self.revs * COUNTS_PER_REV
        if self.table is not None and (device_end or counted):
            self.next_segment(count)

    def _pid(self, sp: float) -> float:
        """The firmware's ``Pid::update`` in floating point (module notes)."""
        e = sp - self._w()
        base = KFF * sp + KP * e
        i_new = max(-1.0, min(1.0, self.integ + KI * DT_S * e))
        u = base + i_new
        if (u > 1.0 and e > 0) or (u < -1.0 and e < 0):
            u = base + self.integ  # conditional integration: hold I while saturated
        else:
            self.integ = i_new
        return max(-1.0, min(1.0, u))


def _is_angle(t: Table) -> bool:
    return t.kind in (p.ProfileKind.DUTY_ANGLE, p.ProfileKind.SPEED_ANGLE)


def _ticks(seconds: float) -> int:
    """``profile_ticks_ceil``."""
    return max(0, math.ceil(seconds * 1000.0 - 0.001))


def _interp(pts: tuple[tuple[float, float], ...], u: float, *, wrap: bool) -> float:
    """The firmware's piecewise-linear table value at ``u`` (angle tables wrap through 2 pi)."""
    n = len(pts)
    if n == 1:
        return pts[0][1]
    if not wrap:
        if u <= pts[0][0]:
            return pts[0][1]
        if u >= pts[-1][0]:
            return pts[-1][1]
    for i in range(n - 1):
        if pts[i][0] <= u < pts[i + 1][0]:
            (x0, y0), (x1, y1) = pts[i], pts[i + 1]
            return y0 + (u - x0) * (y1 - y0) / (x1 - x0)
    # wrap segment: from the last point through 2 pi to the first
    (x0, y0), (x1, y1) = pts[-1], pts[0]
    d = u - x0 if u >= x0 else u + TAU - x0
    return y0 + d * (y1 - y0) / (x1 + TAU - x0)


def _pwm(duty: float) -> float:
    """The virtual device's 8-bit PWM of a duty (sign kept)."""
    level = min(255, round(abs(duty) * 255))
    return math.copysign(level / 255.0, duty) if level else 0.0


def run_profile_on_model(
    params: PlanarParams,
    profile: Profile,
    *,
    warmup_revs: float = 2.0,
    warmup_s: float | None = None,
    max_s: float = 120.0,
    stall_s: float | None = 3.0,
    max_steps: int | None = 400_000,
) -> ProfileRun:
    """Run ``profile`` from rest on the planar model with ``params`` (module notes); the window
    starts after ``warmup_s`` seconds when given, else after ``warmup_revs`` of the first wheel.
    A first wheel that does not complete a revolution in ``stall_s`` ends the run (``stalled``:
    the wheel only rocks), so a hopeless gait costs seconds, not the profile's safety cap."""
    rig = PlanarRig(params, max_steps=max_steps)
    drives = [_WheelDrive(profile.wheels.get(w, ()), profile.hold) for w in (0, 1)]
    ref = 0 if profile.wheels.get(0) else 1
    m0, k = params.M0_n_m, params.k_n_m_s
    omega0 = m0 / k if k > 0 else 0.0
    start = rig.state
    for w in (0, 1):
        if not drives[w].done:
            drives[w].next_segment(0)
    st = start
    energy = 0.0
    window_start: tuple[PlanarState, float] | None = None
    path = 0.0
    status = "ok"
    revs_seen, rev_at = 0, 0.0
    try:
        while not all(d.done for d in drives) and st.t_s < max_s:
            phis = (st.phi1_rad, st.phi2_rad)
            counts = [math.floor(phi / TAU * COUNTS_PER_REV) for phi in phis]
            if abs(counts[ref]) >= (revs_seen + 1) * COUNTS_PER_REV:
                revs_seen, rev_at = abs(counts[ref]) // COUNTS_PER_REV, st.t_s
            elif stall_s is not None and st.t_s - rev_at > stall_s:
                status = f"stalled: wheel {ref} turned no revolution in {stall_s:g} s"
                break
            for w in (0, 1):
                drives[w].tick(counts[w])
            warm = (
                st.t_s >= warmup_s
                if warmup_s is not None
                else abs(counts[ref]) >= warmup_revs * COUNTS_PER_REV
            )
            if window_start is None and warm:
                window_start = (st, energy)
            duties = [_pwm(drives[w].duty) for w in (0, 1)]
            omegas = (st.omega1_rad_s, st.omega2_rad_s)
            for w in (0, 1):
                torque = duties[w] * m0 - k * omegas[w]
                energy += max(0.0, duties[w] * omega0 * torque) * DT_S
            prev = st
            st = rig.advance(DT_S, duties[0], duties[1], max_steps=ADVANCE_STEPS)
            if window_start is not None:
                path += math.hypot(st.x_m - prev.x_m, st.y_m - prev.y_m)
        end = st
        for _ in range(round(COAST_S / 0.01)):
            st = rig.advance(0.01, 0.0, 0.0, max_steps=ADVANCE_STEPS)
            if st.mode is PlanarMode.STICK and abs(st.omega1_rad_s) + abs(st.omega2_rad_s) < 0.5:
                break
    except ModelError as exc:
        status = str(exc)
        end = st = rig.state
    if end.t_s >= max_s and status == "ok":
        status = f"the profile did not end within {max_s:g} s"
    w0, w_energy = window_start if window_start is not None else (start, 0.0)
    win = body_motion(w0, end)
    whole = body_motion(start, st)
    return ProfileRun(
        duration_s=end.t_s - start.t_s,
        final=st,
        dx_m=whole.dx_m,
        dy_m=whole.dy_m,
        dtheta_rad=whole.dtheta_rad,
        window_s=end.t_s - w0.t_s,
        window_dx_m=win.dx_m,
        window_dy_m=win.dy_m,
        window_dtheta_rad=win.dtheta_rad,
        window_path_m=path,
        window_energy_j=energy - w_energy,
        energy_j=energy,
        revolutions=(abs(end.phi1_rad) / TAU, abs(end.phi2_rad) / TAU),
        status=status,
    )
