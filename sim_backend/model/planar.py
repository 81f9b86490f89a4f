"""The planar two-eccentric rig on four feet with 2-D Coulomb friction: the public API.

Generalised coordinates: the position (X, Y) of the feet's centre O on the floor, the heading
theta of the case, and the wheel angles phi1 (longitudinal wheel, spinning in the case's vertical
x-z plane) and phi2 (transversal wheel, in the y-z plane), both from the downward vertical as in
the paper's Fig. 6. Each wheel is the paper's mathematical pendulum (eq. 1): a point mass m_k at
eccentricity a_k about an axle at body point (p_kx, p_ky) and height h_k; the case is a rigid
body of mass m_case with its own centre of mass at (cx, cy, hc) and yaw inertia Ic.

The model is split by concern:

* :mod:`.planar_params`: the parameters (Table 1 / Table 3 and the choices);
* :mod:`.planar_constants`: :class:`PlanarMode` and :class:`~.planar_constants.PlanarConstants`,
  what the two engines share;
* :mod:`.planar_equations`: the equations of motion in each contact mode (Newton-Euler, the
  linear normal-force law, Coulomb friction);
* :mod:`.planar_gauge`: whether the feet at rest hold a load (the friction set's gauge);
* :mod:`.planar_contact`: the contact modes and their events, the Python engine of an advance;
* :mod:`.planar_native`: the same engine in C (``planar_native.c``), used when gcc builds it
  (``ECCBRIDGE_PLANAR_NATIVE=0`` forces the Python one, which is the reference);
* this module: :class:`PlanarRig`, the state and trajectory types.

The only approximation of the contact law is the slide's regularisation:
``s_j = (v_j + v_reg*u_j)/max(|v_j + v_reg*u_j|, v_reg)``, u_j the foot's direction when the
slide started, ``v_reg`` = 1e-4 m/s by default (measured effect in docs/planar-model.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Generic, NamedTuple, TypeVar

from eccbridge.errors import UsageError

from . import planar_native
from .motor import check_duty
from .planar_constants import PlanarConstants, PlanarMode
from .planar_contact import PlanarEngine
from .planar_gauge import gauge
from .planar_params import PlanarParams

__all__ = ["PlanarMode", "PlanarRig", "PlanarState", "PlanarTrajectory"]

_MODES = tuple(PlanarMode)  # by code
T = TypeVar("T")


class _EngineValue(Generic[T]):
    """A read-only attribute of the rig that is its engine's attribute of the same name."""

    def __init__(self, doc: str) -> None:
        self.__doc__ = doc
        self._name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self._name = name

    def __get__(self, rig: Any, owner: Any = None) -> T:
        return getattr(rig.engine, self._name)  # type: ignore[no-any-return]


class PlanarState(NamedTuple):
    """The planar model's state; world frame for position and velocity, heading from +X.

    A named tuple (immutable, built at every advance: a 1 kHz device builds a thousand a second,
    and a tuple costs a fraction of a frozen dataclass).
    """

    t_s: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    omega_z_rad_s: float = 0.0
    phi1_rad: float = 0.0
    omega1_rad_s: float = 0.0
    phi2_rad: float = 0.0
    omega2_rad_s: float = 0.0
    mode: PlanarMode = PlanarMode.STICK


@dataclass(slots=True)
class PlanarTrajectory:
    """Samples of a run, one list per column."""

    t_s: list[float] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    y_m: list[float] = field(default_factory=list)
    theta_rad: list[float] = field(default_factory=list)
    phi1_rad: list[float] = field(default_factory=list)
    phi2_rad: list[float] = field(default_factory=list)
    mode: list[PlanarMode] = field(default_factory=list)


class PlanarRig:
    """The planar rig, advanced through stick/slip events: ``advance(dt_s, duty1, duty2)``.

    The integrator is the core of :mod:`.dopri` (Dormand-Prince 5(4), PI step control, events
    on the step length), each step's error per component below ``atol + rtol*scale`` (scales:
    a1 for positions, 1 rad for angles, ``|v| + xi*|omega1|`` for velocities, ``|omega| + 1``
    for wheel speeds). ``max_steps`` bounds the rig's total steps, ``native=False`` takes the
    Python engine even where the C one builds.
    """

    def __init__(
        self,
        params: PlanarParams,
        state: PlanarState | None = None,
        *,
        rtol: float = 1e-8,
        atol: float = 1e-10,
        max_step_s: float = 0.01,
        v_reg_m_s: float = 1e-4,
        max_steps: int | None = None,
        native: bool = True,
    ) -> None:
        if not (rtol > 0.0 and atol > 0.0 and max_step_s > 0.0 and v_reg_m_s > 0.0):
            raise UsageError("rtol, atol, max_step_s and v_reg_m_s must be > 0")
        self.params = params
        st = state if state is not None else PlanarState()
        y = [
            float(v)
            for v in (
                st.x_m, st.y_m, st.theta_rad, st.vx_m_s, st.vy_m_s, st.omega_z_rad_s,
                st.phi1_rad, st.omega1_rad_s, st.phi2_rad, st.omega2_rad_s,
            )
        ]  # fmt: skip
        if not all(math.isfinite(v) for v in y) or not math.isfinite(st.t_s):
            raise UsageError("initial planar state must be finite")
        self.constants = PlanarConstants.derive(
            params, rtol=rtol, atol=atol, v_reg_m_s=v_reg_m_s, max_step_s=max_step_s
        )
        lib = planar_native.library() if native else None
        self.engine: PlanarEngine | planar_native.NativeEngine = (
            planar_native.NativeEngine(lib, self.constants, float(st.t_s), y, max_steps)
            if lib is not None
            else PlanarEngine(self.constants, float(st.t_s), y, max_steps)
        )
        """The engine that advances the state: the C one, or the Python reference."""

    # ------------------------------------------------------------------ public API

    @property
    def t_s(self) -> float:
        """Current time."""
        return self.engine.t

    @property
    def mode(self) -> PlanarMode:
        """Current contact mode."""
        return _MODES[self.engine.mode]

    @property
    def state(self) -> PlanarState:
        """The current state."""
        return PlanarState._make(self.engine.snapshot())

    @property
    def wheel_angles(self) -> tuple[float, float]:
        """``(phi1, phi2)`` now (cheaper than :attr:`state` for a caller that needs only them)."""
        return self.engine.wheel_angles()

    def normal_forces(self) -> tuple[float, float, float, float]:
        """The four feet's normal forces now (front-left, front-right, rear-left, rear-right)."""
        return self.engine.contact_forces()[0]

    def contact_forces(self) -> tuple[float, float, float]:
        """``(N, Fx, Fy)``: the total normal force and the total friction force in world axes.

        The friction is what the horizontal momentum balance requires of the floor (eq. 1's
        first line in the plane), so it holds in every contact mode.
        """
        n, (px, py) = self.engine.contact_forces()
        th = self.engine.y[2]
        c, s = math.cos(th), math.sin(th)
        # summed left to right (sum() compensates its rounding from Python 3.12 on; the native
        # device sums in C as here)
        return n[0] + n[1] + n[2] + n[3], c * px - s * py, s * px + c * py

    def gauge(
        self, wrench: tuple[float, float, float], normals: tuple[float, float, float, float]
    ) -> tuple[float, tuple[float, float, float]]:
        """``(gamma, d)``: the load factor of ``wrench`` on the friction set and its twist.

        Stick is feasible iff gamma <= 1; see :func:`.planar_gauge.gauge` (from a cold start).
        """
        gam, d, _foot, _warm = gauge(self.constants, wrench, normals, None)
        return gam, d

    def advance(
        self, dt_s: float, duty1: float, duty2: float = 0.0, *, max_steps: int | None = None
    ) -> PlanarState:
        """Integrate over ``dt_s`` seconds with the motors at the two duties (signed, [-1, 1]).

        ``max_steps`` bounds this advance's integrator steps (a real-time caller's budget);
        beyond it, or beyond the rig's own ``max_steps`` in total, a :class:`ModelError`.
        """
        if not 0.0 <= dt_s < math.inf:
            raise UsageError(f"advance: dt_s must be finite and >= 0, got {dt_s}")
        if max_steps is not None and max_steps < 1:
            raise UsageError(f"advance: max_steps must be >= 1, got {max_steps}")
        e = self.engine
        if not (type(duty1) is float and -1.0 <= duty1 <= 1.0):
            duty1 = check_duty(duty1)
        if not (type(duty2) is float and -1.0 <= duty2 <= 1.0):
            duty2 = check_duty(duty2)
        e.advance_by(dt_s, duty1, duty2, max_steps)
        return PlanarState._make(e.snapshot())

    def run(
        self, duration_s: float, duty1: float, duty2: float = 0.0, rate_hz: float = 100.0
    ) -> PlanarTrajectory:
        """Advance for ``duration_s`` and sample at ``rate_hz`` (first sample: the start)."""
        if not (rate_hz > 0.0 and duration_s >= 0.0):
            raise UsageError("run: rate_hz must be > 0 and duration_s >= 0")
        tr = PlanarTrajectory()
        n = round(duration_s * rate_hz)
        t0 = self.t_s
        self._sample(tr)
        for i in range(1, n + 1):
            self.advance(t0 + i / rate_hz - self.t_s, duty1, duty2)
            self._sample(tr)
        return tr

    def _sample(self, tr: PlanarTrajectory) -> None:
        st = self.state
        tr.t_s.append(st.t_s)
        tr.x_m.append(st.x_m)
        tr.y_m.append(st.y_m)
        tr.theta_rad.append(st.theta_rad)
        tr.phi1_rad.append(st.phi1_rad)
        tr.phi2_rad.append(st.phi2_rad)
        tr.mode.append(st.mode)

    # ------------------------------------------------------------------ the engine's counters

    steps: _EngineValue[int] = _EngineValue(
        "Integrator steps taken (accepted and rejected, not those of event location)."
    )
    rejected: _EngineValue[int] = _EngineValue("Steps rejected by the error control.")
    transition_count: _EngineValue[int] = _EngineValue("Mode changes so far.")
    pivots: _EngineValue[int] = _EngineValue("Turns about one foot started.")
    grazes: _EngineValue[int] = _EngineValue(
        "Motions from rest that did not develop (see docs/planar-model.md)."
    )
    captures: _EngineValue[int] = _EngineValue(
        "Velocity-threshold captures of a slow foot or body."
    )
    stick_time_s: _EngineValue[float] = _EngineValue("Time spent in stick.")
    pivot_time_s: _EngineValue[float] = _EngineValue("Time spent turning about one foot.")
    max_capture_m_s: _EngineValue[float] = _EngineValue(
        "The largest velocity dropped by a capture or a located stop."
    )
    min_normal_n: _EngineValue[float] = _EngineValue("The lowest foot normal force seen.")
