"""Parameters of the planar two-eccentric model (paper, section 2, Table 1; section 3, Table 3).

Where the paper gives a number it is used; where it is silent a plausible value is chosen and
marked ``choice`` in :data:`PLANAR_SPEC`. Reading of the tables:

* Table 1: total mass 1.825 kg, "weight of wheels 0.5 kg" (read as *per wheel*), eccentricities
  3.5 cm (longitudinal) and 2.5 cm (transversal), feet 13.1 cm apart along the case and 11.3 cm
  across it.
* Table 3 (the paper's own 1-D simulation): case 1.325 kg, pendulum 0.5 kg with reduced length
  0.06 m. The longitudinal wheel takes Table 3's values (``m1_kg = 0.5``, ``a1_m = 0.06``) so that
  the planar model with the transversal wheel still reduces to the paper's eqs. (5)-(7); the case
  itself is ``1.825 - 2*0.5 = 0.825 kg``, so case + still transversal wheel = Table 3's 1.325 kg.
  The transversal eccentricity keeps Table 1's ratio 2.5/3.5 to the longitudinal one:
  ``a2_m = 0.06*2.5/3.5``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from eccbridge.errors import UsageError

from .params import FieldSpec, Params, ParamSet

# name -> (unit, description, source, lower bound, bound allowed)
PLANAR_SPEC: dict[str, tuple[str, str, str, float, bool]] = {
    "m_case_kg": (
        "kg",
        "mass of the case without the two wheels",
        "Table 1 (1.825 - 2*0.5)",
        0.0,
        False,
    ),
    "m1_kg": (
        "kg",
        "longitudinal eccentric's point mass",
        "Table 3 (Table 1: 0.5 per wheel)",
        0.0,
        False,
    ),
    "a1_m": ("m", "longitudinal eccentricity", "Table 3 (Table 1: 0.035)", 0.0, False),
    "m2_kg": ("kg", "transversal eccentric's point mass", "Table 1, 0.5 per wheel", 0.0, False),
    "a2_m": ("m", "transversal eccentricity", "Table 1 ratio 2.5/3.5 of a1", 0.0, False),
    "foot_dx_m": ("m", "distance between the feet along the case", "Table 1", 0.0, False),
    "foot_dy_m": ("m", "distance between the feet across the case", "Table 1", 0.0, False),
    "mu": ("-", "Coulomb friction coefficient (static = kinetic)", "Table 3 / Table 2", 0.0, True),
    "g_m_s2": ("m/s^2", "acceleration of gravity", "Table 3", 0.0, False),
    "M0_n_m": ("N*m", "stall torque of each motor at full duty, eq. (4)", "Table 3", 0.0, True),
    "k_n_m_s": (
        "N*m*s/rad",
        "torque loss per unit speed of each motor, eq. (4)",
        "Table 3",
        0.0,
        True,
    ),
    "p1x_m": (
        "m",
        "longitudinal axle, position along the case from the feet's centre",
        "choice",
        -math.inf,
        True,
    ),
    "p1y_m": ("m", "longitudinal axle, position across the case", "choice", -math.inf, True),
    "h1_m": ("m", "longitudinal axle height above the floor", "choice", 0.0, False),
    "p2x_m": ("m", "transversal axle, position along the case", "choice", -math.inf, True),
    "p2y_m": ("m", "transversal axle, position across the case", "choice", -math.inf, True),
    "h2_m": ("m", "transversal axle height above the floor", "choice", 0.0, False),
    "cx_m": (
        "m",
        "case's own centre of mass along the case (imbalance)",
        "choice",
        -math.inf,
        True,
    ),
    "cy_m": (
        "m",
        "case's own centre of mass across the case (imbalance)",
        "choice",
        -math.inf,
        True,
    ),
    "hc_m": ("m", "height of the case's own centre of mass", "choice", 0.0, True),
    "Ic_kg_m2": (
        "kg*m^2",
        "case's yaw inertia about its own centre of mass",
        "choice (box 0.16 x 0.13 m)",
        0.0,
        True,
    ),
}

_FIELDS: FieldSpec = {name: (u, d, lo, inc) for name, (u, d, _src, lo, inc) in PLANAR_SPEC.items()}
"""The validation view of :data:`PLANAR_SPEC` (without the sources), shared with the 1-D model."""


@dataclass(frozen=True, slots=True)
class PlanarParams(ParamSet):
    """All constants of the planar model in SI units; see :data:`PLANAR_SPEC` for sources.

    Body frame: origin O at the centre of the four feet (a rectangle ``foot_dx_m`` by
    ``foot_dy_m``), x along the case (the longitudinal wheel's plane), y across it, z up from the
    floor. ``cx_m``/``cy_m`` put the case's own centre of mass off that centre: the
    mass-imbalance parameter of the paper's remark at the end of section 3. Validation and the
    override API are :class:`~sim_backend.model.params.ParamSet`'s.
    """

    SPEC: ClassVar[FieldSpec] = _FIELDS
    KIND: ClassVar[str] = "planar parameter"

    m_case_kg: float = 0.825
    m1_kg: float = 0.5
    a1_m: float = 0.06
    m2_kg: float = 0.5
    a2_m: float = 0.06 * 2.5 / 3.5
    foot_dx_m: float = 0.131
    foot_dy_m: float = 0.113
    mu: float = 0.3
    g_m_s2: float = 9.8
    M0_n_m: float = 0.341
    k_n_m_s: float = 0.020
    p1x_m: float = 0.0
    p1y_m: float = 0.0
    h1_m: float = 0.065
    p2x_m: float = 0.05
    p2y_m: float = 0.0
    h2_m: float = 0.05
    cx_m: float = -0.5 * 0.05 / 0.825  # balanced: the whole rig's centre of mass over O
    cy_m: float = 0.0
    hc_m: float = 0.03
    Ic_kg_m2: float = 0.825 * (0.16**2 + 0.13**2) / 12.0

    def __post_init__(self) -> None:
        ParamSet.__post_init__(self)  # (a slotted dataclass cannot use the bare super())
        if self.h1_m <= self.a1_m or self.h2_m <= self.a2_m:
            raise UsageError(
                "axle heights must exceed the eccentricities (h1_m > a1_m, h2_m > a2_m)"
            )

    @property
    def total_mass_kg(self) -> float:
        """Case plus both wheels."""
        return self.m_case_kg + self.m1_kg + self.m2_kg

    @classmethod
    def from_line(cls, line: Params, m2_kg: float = 0.5, **values: float) -> PlanarParams:
        """The planar rig whose straight run is the 1-D model ``line`` (transversal wheel still).

        The case takes ``line.m_kg - m2_kg`` so that case + still wheel weighs ``line.m_kg``.
        """
        if not 0.0 < m2_kg < line.m_kg:
            raise UsageError("m2_kg must lie between 0 and the line model's case mass")
        base = cls(
            m_case_kg=line.m_kg - m2_kg,
            m1_kg=line.m1_kg,
            a1_m=line.a_m,
            m2_kg=m2_kg,
            mu=line.mu,
            g_m_s2=line.g_m_s2,
            M0_n_m=line.M0_n_m,
            k_n_m_s=line.k_n_m_s,
        )
        return base.with_values(**values)
