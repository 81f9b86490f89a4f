"""The simulated rig's body: what the motors drive and the encoders read, for every device core.

Both device cores, the virtual device (:mod:`.core`) and the real firmware in simavr
(:mod:`sim_backend.avr.device`), hold one :class:`Body` and use it the same way: ``advance(dt,
duty0, duty1)`` with the duties the H-bridges applied (zero-order hold), :attr:`Body.wheel_angles`
for the encoders, :meth:`Body.truth` for ``GROUND_TRUTH``. Two models:

* :class:`PlanarBody` (``model=planar``, the default): :class:`~sim_backend.model.planar.PlanarRig`
  drives the body with both wheels, wheel 0 the longitudinal eccentric (the planar model's
  phi1), wheel 1 the transversal one (phi2). Wheel 1 turns and shifts the body.
* :class:`LineBody` (``model=line``): the paper's 1-D model,
  :class:`~sim_backend.model.line.LineRig` for wheel 0 and the body, wheel 1 on a fixed axle
  (:class:`~.axle.AxleWheel`) that does not move the body.

When the model cannot continue (:class:`~eccbridge.errors.ModelError`: lift-off, an unmodelled
contact case), the body keeps its last state for good and :attr:`Body.model_error` says why: the
wheels the model carries stop (their encoders freeze), the ground truth reports NaN forces. The
fixed axle of :class:`LineBody` has no such limit and keeps turning.
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

from sim_backend.model.errors import ModelError
from sim_backend.model.line import LineRig, Mode, RigState
from sim_backend.model.params import Params
from sim_backend.model.planar import PlanarMode, PlanarRig, PlanarState
from sim_backend.model.planar_params import PlanarParams

from .axle import AxleParams, AxleWheel

log = logging.getLogger(__name__)

CONTACT_STICK = 0
CONTACT_SLIP = 1
CONTACT_PIVOT = 2
"""``GROUND_TRUTH.contact`` codes (docs/protocol.md)."""

CONTACT_OF_PLANAR = {
    PlanarMode.STICK: CONTACT_STICK,
    PlanarMode.SLIP: CONTACT_SLIP,
    PlanarMode.PIVOT: CONTACT_PIVOT,
}
"""The ``GROUND_TRUTH.contact`` code of each planar contact mode."""


class Truth(NamedTuple):
    """The body's true state now, in the units and order of ``GROUND_TRUTH`` (world frame)."""

    x_m: float
    y_m: float
    theta_rad: float
    vx_m_s: float
    vy_m_s: float
    wz_rad_s: float
    normal_n: float
    friction_x_n: float
    friction_y_n: float
    phi0_rad: float
    phi1_rad: float
    contact: int


class Body(ABC):
    """The physics behind both wheels; subclasses supply the model's own advance and readings."""

    model: ClassVar[str]
    """The ``model=`` option's value for this body."""

    def __init__(self) -> None:
        self.model_error: str | None = None
        """Why the model stopped, or None while it runs."""

    def advance(self, dt_s: float, duty0: float, duty1: float) -> None:
        """Integrate over ``dt_s`` with the signed duties held; a ModelError stops the model."""
        if self.model_error is None:
            try:
                self._advance_model(dt_s, duty0, duty1)
            except ModelError as exc:
                self.stop(str(exc))
        self._advance_free(dt_s, duty1)

    def stop(self, reason: str) -> None:
        """The model cannot continue, for ``reason``: it keeps its last state from now on (an
        engine advanced elsewhere, the native device's, reports its error here)."""
        self.model_error = reason
        log.warning("simulated body (model=%s): the model stopped: %s", self.model, reason)

    @property
    @abstractmethod
    def wheel_angles(self) -> tuple[float, float]:
        """The true angles of wheel 0 and wheel 1 (rad), what the encoders count."""

    @abstractmethod
    def truth(self) -> Truth:
        """The ground truth now; forces at the duties of the last advance (NaN once stopped)."""

    @abstractmethod
    def _advance_model(self, dt_s: float, duty0: float, duty1: float) -> None: ...

    def _advance_free(self, dt_s: float, duty1: float) -> None:  # noqa: B027 (optional hook)
        """What moves whether or not the model runs (nothing, unless a body has a free wheel)."""


class PlanarBody(Body):
    """Both wheels on :class:`~sim_backend.model.planar.PlanarRig`.

    A device advances it by 1 ms at a time, which takes a few integrator steps; a contact case
    the model can only crawl through (thousands of steps per millisecond) would stall the device,
    so each advance has a budget of :attr:`step_budget` steps, beyond which the model stops with
    its ModelError as for any other limit.
    """

    model = "planar"
    step_budget = 5_000

    def __init__(self, params: PlanarParams | None = None, state: PlanarState | None = None):
        super().__init__()
        self.rig = PlanarRig(params or PlanarParams(), state)

    def _advance_model(self, dt_s: float, duty0: float, duty1: float) -> None:
        self.rig.advance(dt_s, duty0, duty1, max_steps=self.step_budget)

    @property
    def wheel_angles(self) -> tuple[float, float]:
        return self.rig.wheel_angles

    def truth(self) -> Truth:
        st = self.rig.state
        if self.model_error is None:
            normal, fx, fy = self.rig.contact_forces()
        else:
            normal = fx = fy = math.nan
        return Truth(
            st.x_m, st.y_m, st.theta_rad, st.vx_m_s, st.vy_m_s, st.omega_z_rad_s,
            normal, fx, fy, st.phi1_rad, st.phi2_rad, CONTACT_OF_PLANAR[st.mode],
        )  # fmt: skip


class LineBody(Body):
    """The paper's 1-D model for wheel 0 and the body; wheel 1 on a fixed axle."""

    model = "line"

    def __init__(
        self,
        params: Params | None = None,
        axle: AxleParams | None = None,
        state: RigState | None = None,
    ) -> None:
        super().__init__()
        self.rig = LineRig(params or Params(), state or RigState())
        self.axle = AxleWheel(axle or AxleParams())

    def _advance_model(self, dt_s: float, duty0: float, duty1: float) -> None:
        self.rig.advance(dt_s, duty0)

    def _advance_free(self, dt_s: float, duty1: float) -> None:
        self.axle.advance(dt_s, duty1)

    @property
    def wheel_angles(self) -> tuple[float, float]:
        return self.rig.state.phi_rad, self.axle.phi_rad

    def truth(self) -> Truth:
        st = self.rig.state
        if self.model_error is None:
            forces = self.rig.forces()
            normal, friction = forces.N_n, forces.F_n
        else:
            normal = friction = math.nan
        contact = CONTACT_STICK if st.mode is Mode.STICK else CONTACT_SLIP
        return Truth(
            st.x_m, 0.0, 0.0, st.v_m_s, 0.0, 0.0, normal, friction, 0.0,
            st.phi_rad, self.axle.phi_rad, contact,
        )  # fmt: skip


MODELS = ("planar", "line")
"""The values of the ``model`` option, the default first."""


@dataclass(frozen=True, slots=True)
class PlanarModel:
    """How to build a :class:`PlanarBody` (a device builds a fresh one at every boot)."""

    params: PlanarParams = field(default_factory=PlanarParams)
    initial: PlanarState | None = None
    name: ClassVar[str] = "planar"

    def build(self) -> PlanarBody:
        """A body at the initial state."""
        return PlanarBody(self.params, self.initial)


@dataclass(frozen=True, slots=True)
class LineModel:
    """How to build a :class:`LineBody`."""

    params: Params = field(default_factory=Params)
    axle: AxleParams = field(default_factory=AxleParams)
    initial: RigState | None = None
    name: ClassVar[str] = "line"

    def build(self) -> LineBody:
        """A body at the initial state."""
        return LineBody(self.params, self.axle, self.initial)


BodyModel = PlanarModel | LineModel
"""Either model's description: what a device core is built with."""
