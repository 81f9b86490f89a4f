"""Wheel 1, the transversal eccentric, on an axle that does not move: its motor and pendulum only.

The paper's 1-D model carries one eccentric; the transversal one turns the body, which is the
planar model's part (:class:`~sim_backend.device.body.PlanarBody`, the default). With
``model=line`` (:class:`~sim_backend.device.body.LineBody`) the simulated device still gives
wheel 1 honest dynamics of its own, so that its encoder, speed estimate, PID and profiles behave
as on the rig: a point mass
``m1`` at eccentricity ``a`` (Table 1: 2.5 cm) on a fixed axle, driven by the same kind of DC motor
as wheel 0::

    J * phiddot = d*M0 - k*omega - m1*a*g*sin(phi),     J = m1*a**2

and it has no effect on the body. The mass is not in the paper (Table 1 gives 0.5 kg for both
wheels together, Table 3 all of it to the longitudinal pendulum); 0.25 kg is a plausible share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from sim_backend.model.dopri import StepControl, integrate_plain, stepper
from sim_backend.model.params import FieldSpec, ParamSet

_SPEC: FieldSpec = {
    "w1_m1_kg": ("kg", "wheel 1: mass of the transversal eccentric", 0.0, False),
    "w1_a_m": ("m", "wheel 1: eccentricity (Table 1: 2.5 cm)", 0.0, False),
    "w1_M0_n_m": ("N*m", "wheel 1: motor stall torque at full duty", 0.0, True),
    "w1_k_n_m_s": ("N*m*s/rad", "wheel 1: motor torque loss per unit speed", 0.0, True),
    "w1_g_m_s2": ("m/s^2", "wheel 1: acceleration of gravity", 0.0, False),
}


@dataclass(frozen=True, slots=True)
class AxleParams(ParamSet):
    """Wheel 1's constants; the motor defaults are Table 3's (the same motor as wheel 0)."""

    SPEC: ClassVar[FieldSpec] = _SPEC
    KIND: ClassVar[str] = "axle parameter"

    w1_m1_kg: float = 0.25
    w1_a_m: float = 0.025
    w1_M0_n_m: float = 0.341
    w1_k_n_m_s: float = 0.020
    w1_g_m_s2: float = 9.8


class AxleWheel:
    """Motor plus pendulum on a fixed axle, stepped by the model's integrator core.

    The equation is the line model's in stick (the third of eq. (5) with the case at rest, the
    motor of eq. (4) with a signed duty), so the same Dormand-Prince steps and PI step control
    (:mod:`sim_backend.model.dopri`) integrate it, to ``rtol``/``atol`` per component (scales:
    1 rad for phi, ``|omega|`` for omega). A 1 ms tick costs one step once the step size has
    settled (with the defaults the fastest time constant is ``J/k`` = 7.8 ms and the pendulum's
    natural frequency ``sqrt(g/a)`` = 20 rad/s).
    """

    __slots__ = (
        "_ag", "_control", "_dm0", "_inv_j", "_k", "_k1", "_k1_at", "_m0", "_step",
        "_tol_omega", "_tol_phi", "omega_rad_s", "phi_rad",
    )  # fmt: skip

    def __init__(
        self,
        params: AxleParams,
        phi_rad: float = 0.0,
        omega_rad_s: float = 0.0,
        *,
        rtol: float = 1e-8,
        atol: float = 1e-10,
    ) -> None:
        j = params.w1_m1_kg * params.w1_a_m**2
        self._inv_j = 1.0 / j
        self._ag = params.w1_m1_kg * params.w1_a_m * params.w1_g_m_s2
        self._m0 = params.w1_M0_n_m
        self._k = params.w1_k_n_m_s
        self._dm0 = 0.0
        self._tol_phi = atol + rtol
        self._tol_omega = (atol, rtol)
        self._control = StepControl(1e-3, 0.05)
        self._step = stepper(2)
        self._k1: list[float] | None = None
        self._k1_at: list[float] = []
        self.phi_rad = phi_rad
        self.omega_rad_s = omega_rad_s

    def _f(self, _t: float, y: list[float]) -> list[float]:
        """``(omega, phiddot)``: ``J*phiddot = d*M0 - k*omega - m1*a*g*sin(phi)``."""
        return [y[1], (self._dm0 - self._k * y[1] - self._ag * math.sin(y[0])) * self._inv_j]

    def _tol(self, y0: list[float], y1: list[float]) -> tuple[float, float]:
        atol, rtol = self._tol_omega
        return self._tol_phi, atol + rtol * max(abs(y0[1]), abs(y1[1]))

    def torque_n_m(self, duty: float) -> float:
        """The motor torque now at ``duty``."""
        return duty * self._m0 - self._k * self.omega_rad_s

    def advance(self, dt_s: float, duty: float) -> None:
        """Integrate over ``dt_s`` with the duty held (zero-order hold, as the PWM does)."""
        dm0 = duty * self._m0
        y = [self.phi_rad, self.omega_rad_s]
        if dm0 != self._dm0 or y != self._k1_at:
            self._dm0 = dm0
            self._k1 = None  # f changed, or the state was set from outside
        y, self._k1 = integrate_plain(
            self._step, self._f, 0.0, y, dt_s, self._tol, self._control, self._k1
        )
        self.phi_rad, self.omega_rad_s = y
        self._k1_at = y
