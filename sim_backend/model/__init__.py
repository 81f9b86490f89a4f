"""The paper's models (section 3, eqs. 1-7, and the planar rig): pure physics, no bytes.

- :mod:`.dopri`: the integrator core every model steps with (Dormand-Prince 5(4), dense
  output, PI step control, the root finder and event location);
- :mod:`.params`: the constants, Table 3 defaults, validation, TOML and NAME=VALUE loading;
- :mod:`.equations`: eqs. (1)-(7) written out plainly, energies, centre of mass, closed forms;
- :mod:`.motor`: eq. (4) and the duty-commanded DC motor;
- :mod:`.line`: :class:`LineRig`, the exact stick/slip integrator with a stepping API;
- :mod:`.prescribed`: :class:`PrescribedRig`, the eccentric on an exactly given phi(t);
- :mod:`.planar`: the planar two-eccentric rig (its concerns in the ``planar_*`` modules);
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
