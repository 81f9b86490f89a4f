"""The paper's single-eccentric model (section 3, eqs. 1-7): pure physics, no bytes, no protocol.

- :mod:`.params`: the constants, Table 3 defaults, validation, TOML and NAME=VALUE loading;
- :mod:`.equations`: eqs. (1)-(7) written out plainly, energies, centre of mass, closed forms;
- :mod:`.motor`: eq. (4) and the duty-commanded DC motor;
- :mod:`.line`: :class:`LineRig`, the exact stick/slip integrator with a stepping API;
- :mod:`.prescribed`: :class:`PrescribedRig`, the eccentric on an exactly given phi(t);
- :mod:`.encoder`: wheel angle to integer counts.
"""

from .encoder import Encoder
from .line import (
    Forces,
    LineRig,
    Mode,
    RigState,
    Trajectory,
    Transition,
    TransitionKind,
    simulate,
)
from .params import Params
from .prescribed import ConstantSpeed, PrescribedRig, find_stick_threshold

__all__ = [
    "ConstantSpeed",
    "Encoder",
    "Forces",
    "LineRig",
    "Mode",
    "Params",
    "PrescribedRig",
    "RigState",
    "Trajectory",
    "Transition",
    "TransitionKind",
    "find_stick_threshold",
    "simulate",
]
