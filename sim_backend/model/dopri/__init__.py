"""The integrator core every model uses: Dormand-Prince 5(4) with events.

- :mod:`.tableau`: the coefficients and the dense-output weights;
- :mod:`.step`: :func:`dopri_step`, one step over ``f(t, y)``, and :class:`Step` with its
  continuous extension;
- :mod:`.control`: :class:`StepControl`, the one step-size controller (PI), and
  :func:`integrate_plain`, the driver of a system without events;
- :mod:`.events`: :func:`illinois`, the one root finder; :func:`locate`, an event on the step
  length; :func:`find_dip`, a switching function that dips below zero inside one step.

The models supply only their equations, error scales and switching functions: the line model
(:mod:`..line`), the prescribed motion (:mod:`..prescribed`), the planar model's Python engine
(:mod:`..planar_engine`) and the fixed axle (:mod:`sim_backend.device.axle`). The planar
model's C engine (``planar_native.c``) is the same core written out in C and is checked
against the Python one.
"""

from .control import StepControl, integrate_plain
from .events import find_dip, hermite_minimum, illinois, locate
from .step import Deriv, Project, Step, StepFn, Tolerance, Vec, dopri_step, stepper
from .tableau import dense_weights

__all__ = [
    "Deriv",
    "Project",
    "Step",
    "StepControl",
    "StepFn",
    "Tolerance",
    "Vec",
    "dense_weights",
    "dopri_step",
    "find_dip",
    "hermite_minimum",
    "illinois",
    "integrate_plain",
    "locate",
    "stepper",
]
