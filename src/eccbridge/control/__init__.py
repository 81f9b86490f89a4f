"""Host-side control with the device in the loop: the fixed-rate loop and built-in controllers.

::

    from eccbridge.control import ControlLoop, WheelCommand, goto
    from eccbridge.rig import Rig

    with Rig.open("sim://?lockstep=1&mu=0.3") as rig:
        result = goto(rig, 0.05)            # drive to +5 cm, stop within 5 mm
        print(result.reached_m, result.loop.summary())
"""

from eccbridge.control.errors import GotoError
from eccbridge.control.goto import (
    MODEL_PLUS_X_DUTY_SIGN,
    GotoController,
    GotoResult,
    GotoSettings,
    goto,
    require_pose_source,
)
from eccbridge.control.loop import (
    STOPPED,
    Controller,
    ControlLoop,
    LoopStats,
    Pose,
    PoseSource,
    Tick,
    WheelCommand,
    truth_pose,
)

__all__ = [
    "MODEL_PLUS_X_DUTY_SIGN",
    "STOPPED",
    "ControlLoop",
    "Controller",
    "GotoController",
    "GotoError",
    "GotoResult",
    "GotoSettings",
    "LoopStats",
    "Pose",
    "PoseSource",
    "Tick",
    "WheelCommand",
    "goto",
    "require_pose_source",
    "truth_pose",
]
