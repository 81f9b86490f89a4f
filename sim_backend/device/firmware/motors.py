"""``motors.h`` / ``motors.cpp``: the duty each H-bridge applies.

``motors_apply``: the 8-bit PWM of the tick's duty, its direction flipped for a motor whose
``motor*_reverse`` setting is 1, everything off while the emergency stop is latched.
"""

from __future__ import annotations

import math

from .control import lt0, pwm8


def motor_duty(duty: float, reverse: bool) -> float:
    """``to_pwm``: the signed fraction of full drive the bridge applies for ``duty``."""
    pwm = pwm8(duty)
    if pwm == 0:
        return 0.0
    return math.copysign(pwm / 255.0, -1.0 if lt0(duty) != reverse else 1.0)
