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
    """Motor plus pendulum on a fixed axle, integrated with classical RK4 at the control tick.

    With the defaults the fastest time constant is ``J/k`` = 7.8 ms and the pendulum's natural
    frequency ``sqrt(g/a)`` = 20 rad/s, so two RK4 substeps per 1 ms tick are accurate to well
    below an encoder count.
    """

    __slots__ = ("_ag", "_inv_j", "_k", "_m0", "omega_rad_s", "phi_rad", "substeps")

    def __init__(self, params: AxleParams, phi_rad: float = 0.0, omega_rad_s: float = 0.0) -> None:
        j = params.w1_m1_kg * params.w1_a_m**2
        self._inv_j = 1.0 / j
        self._ag = params.w1_m1_kg * params.w1_a_m * params.w1_g_m_s2
        self._m0 = params.w1_M0_n_m
        self._k = params.w1_k_n_m_s
        self.phi_rad = phi_rad
        self.omega_rad_s = omega_rad_s
        self.substeps = 2

    def _acc(self, phi: float, omega: float, dm0: float) -> float:
        return (dm0 - self._k * omega - self._ag * math.sin(phi)) * self._inv_j

    def torque_n_m(self, duty: float) -> float:
        """The motor torque now at ``duty``."""
        return duty * self._m0 - self._k * self.omega_rad_s

    def advance(self, dt_s: float, duty: float) -> None:
        """Integrate over ``dt_s`` with the duty held (zero-order hold, as the PWM does)."""
        dm0 = duty * self._m0
        h = dt_s / self.substeps
        ph, om = self.phi_rad, self.omega_rad_s
        acc = self._acc
        for _ in range(self.substeps):
            k1p, k1w = om, acc(ph, om, dm0)
            k2p, k2w = om + 0.5 * h * k1w, acc(ph + 0.5 * h * k1p, om + 0.5 * h * k1w, dm0)
            k3p, k3w = om + 0.5 * h * k2w, acc(ph + 0.5 * h * k2p, om + 0.5 * h * k2w, dm0)
            k4p, k4w = om + h * k3w, acc(ph + h * k3p, om + h * k3w, dm0)
            ph += h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
            om += h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
        self.phi_rad, self.omega_rad_s = ph, om
