"""The DC motor that turns the eccentric: the paper's eq. (4) and its duty-commanded form.

The paper models the motor by a torque falling linearly with speed, eq. (4):
``M = M0 - k*|omega|`` with ``M0, k > 0``. A real DC motor behind an H-bridge is commanded by a
signed duty ``d`` in [-1, 1]; averaged over a PWM period its torque is the same straight line
scaled in voltage, ``M = d*M0 - k*omega``: ``d*M0`` is the stall torque at that duty and the
back-EMF term ``k*omega`` always opposes the motion. The two laws coincide for ``d = 1`` and
``omega >= 0``, which is the paper's run (the reproduction checks that omega never goes negative).
Written with ``-k*omega`` rather than ``-k*|omega|`` the law is smooth in omega and odd under
``(d, omega) -> (-d, -omega)``, which is what makes a reversed motor mirror the motion exactly.
"""

from __future__ import annotations

import math

from eccbridge.errors import UsageError

from .params import Params


def paper_torque_n_m(params: Params, omega_rad_s: float) -> float:
    """Eq. (4): ``M = M0 - k*|omega|``."""
    return params.M0_n_m - params.k_n_m_s * abs(omega_rad_s)


def dc_torque_n_m(params: Params, duty: float, omega_rad_s: float) -> float:
    """The duty-commanded DC motor, ``M = d*M0 - k*omega`` (eq. (4) for d = 1, omega >= 0)."""
    return duty * params.M0_n_m - params.k_n_m_s * omega_rad_s


def no_load_speed_rad_s(params: Params, duty: float) -> float:
    """Speed at which the motor gives no torque, ``d*M0/k`` (infinite if k = 0)."""
    if params.k_n_m_s == 0.0:
        return math.copysign(math.inf, duty) if duty else 0.0
    return duty * params.M0_n_m / params.k_n_m_s


def check_duty(duty: float) -> float:
    """Return ``duty`` as a float if it is a finite number in [-1, 1], else a UsageError."""
    if isinstance(duty, bool) or not isinstance(duty, int | float):
        raise UsageError(f"duty must be a number in [-1, 1], got {duty!r}")
    if not -1.0 <= duty <= 1.0:  # also rejects NaN
        raise UsageError(f"duty must be in [-1, 1], got {duty}")
    return float(duty)
