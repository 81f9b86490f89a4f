"""What the planar model's two engines share: the mode codes and one constants struct.

:class:`PlanarConstants` is derived once from :class:`~.planar_params.PlanarParams` and the
numerical options (tolerances, regularisation, largest step): the parameters as the equations
use them, plus the quantities computed from them (the feet and their weights in the normal-force
law, the pivot tables, the error scales). The Python engine (:mod:`.planar_contact`) reads this
object; the C engine (``planar_native.c``) reads the same values from its ``PlanarConstants``
struct, which :mod:`.planar_native` fills field by field from this dataclass (same names, same
order; ``tests/test_planar_native.py`` checks the layout against the C compiler's).

:class:`PlanarMode` is the contact mode, with the codes the C engine uses.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from .planar_params import PlanarParams

Feet = tuple[tuple[float, float], ...]


class PlanarMode(enum.IntEnum):
    """Contact mode of the body: all feet at rest, all sliding, or turning about one foot.

    The values are the C engine's codes (``planar_native.c``).
    """

    STICK = 0
    SLIP = 1
    PIVOT = 2


def _shape(*dims: int) -> dict[str, tuple[int, ...]]:
    return {"shape": dims}


@dataclass(frozen=True, slots=True)
class PlanarConstants:
    """The planar model's constants in SI units, as both engines read them.

    Names follow the equations' notation (docs/planar-model.md): the case (index 0, mass m0,
    own centre of mass (cx, cy, hc), yaw inertia ic), the longitudinal wheel (1) and the
    transversal wheel (2) with point masses m1, m2 at eccentricities a1, a2 about axles at
    (p1x, p1y, h1) and (p2x, p2y, h2). Array fields carry their C shape in ``metadata``.
    """

    m0: float
    m1: float
    m2: float
    a1: float
    a2: float
    g: float
    cx: float
    cy: float
    hc: float
    p1x: float
    p1y: float
    h1: float
    p2x: float
    p2y: float
    h2: float
    ic: float
    mu: float
    k_damp: float
    """The motors' torque loss per unit speed, eq. (4)."""
    m0_torque: float
    """The motors' stall torque at full duty, eq. (4)."""
    mga1: float
    """``m1*g*a1``: the longitudinal pendulum's gravity torque amplitude."""
    mga2: float
    j1: float
    """``m1*a1**2``: the longitudinal eccentric's moment of inertia about its axle."""
    j2: float
    feet: Feet = field(metadata=_shape(4, 2))
    """The feet's places ``(x_j, y_j)`` in body axes: FL, FR, RL, RR."""
    feet_w: tuple[tuple[float, float, float, float], ...] = field(metadata=_shape(4, 4))
    """Per foot ``(x_j, y_j, x_j/Lx**2, y_j/Ly**2)``: its place and its weights in N_j."""
    pivot_sums: tuple[tuple[tuple[float, ...], ...], ...] = field(metadata=_shape(4, 2, 9))
    """Per pivot foot and sense (+, -): the other feet's friction weights (:func:`pivot_sums`)."""
    r_feet: float
    """Distance of a foot from O: the length that turns a yaw rate into a foot speed."""
    xi: float
    """``m1*a1/M``: the body's speed scale per unit of the longitudinal wheel's speed."""
    v_reg: float
    """Radius of the slide's regularisation band (m/s)."""
    atol: float
    rtol: float
    sc_pos: float
    """``atol + rtol*a1``: the error scale of a position."""
    sc_ang: float
    """``atol + rtol``: the error scale of an angle (1 rad)."""
    max_step_s: float

    @classmethod
    def derive(
        cls,
        p: PlanarParams,
        *,
        rtol: float,
        atol: float,
        v_reg_m_s: float,
        max_step_s: float,
    ) -> PlanarConstants:
        """The constants of the rig ``p`` at the given numerical options."""
        hx, hy = 0.5 * p.foot_dx_m, 0.5 * p.foot_dy_m
        lx2, ly2 = p.foot_dx_m**2, p.foot_dy_m**2
        feet = ((hx, hy), (hx, -hy), (-hx, hy), (-hx, -hy))
        feet_w = tuple((fx, fy, fx / lx2, fy / ly2) for fx, fy in feet)
        return cls(
            m0=p.m_case_kg, m1=p.m1_kg, m2=p.m2_kg, a1=p.a1_m, a2=p.a2_m, g=p.g_m_s2,
            cx=p.cx_m, cy=p.cy_m, hc=p.hc_m, p1x=p.p1x_m, p1y=p.p1y_m, h1=p.h1_m,
            p2x=p.p2x_m, p2y=p.p2y_m, h2=p.h2_m, ic=p.Ic_kg_m2,
            mu=p.mu, k_damp=p.k_n_m_s, m0_torque=p.M0_n_m,
            mga1=p.m1_kg * p.g_m_s2 * p.a1_m, mga2=p.m2_kg * p.g_m_s2 * p.a2_m,
            j1=p.m1_kg * p.a1_m**2, j2=p.m2_kg * p.a2_m**2,
            feet=feet, feet_w=feet_w, pivot_sums=pivot_sums(feet_w, p.mu),
            r_feet=math.hypot(hx, hy), xi=p.m1_kg * p.a1_m / p.total_mass_kg,
            v_reg=v_reg_m_s, atol=atol, rtol=rtol,
            sc_pos=atol + rtol * p.a1_m, sc_ang=atol + rtol * 1.0, max_step_s=max_step_s,
        )  # fmt: skip


def pivot_sums(
    feet_w: tuple[tuple[float, float, float, float], ...], mu: float
) -> tuple[tuple[tuple[float, ...], ...], ...]:
    """Per pivot foot j and sense (+, -): the other feet's friction weights in the slide rows.

    Turning about foot j at rate w, foot i moves along ``sign(w) * z x (r_i - r_j)``: its
    direction is fixed in the body, so the weights of ``sum_i -mu*N_i*s_i`` in the momentum and
    yaw rows (:func:`.planar_equations.friction_rows`) are constants.
    """
    tables = []
    for jx, jy, _gx, _gy in feet_w:
        per_sense = []
        for sense in (1.0, -1.0):
            acc = [0.0] * 9
            for fx, fy, gx, gy in feet_w:
                dx, dy = fx - jx, fy - jy
                dist = math.hypot(dx, dy)
                if dist == 0.0:
                    continue  # foot j itself
                sx, sy = -sense * dy / dist, sense * dx / dist
                tz = fx * sy - fy * sx
                terms = (sx, sx * gx, sx * gy, sy, sy * gx, sy * gy, tz, tz * gx, tz * gy)
                acc = [a + t for a, t in zip(acc, terms, strict=True)]
            per_sense.append(
                (
                    0.25 * mu * acc[0], mu * acc[1], mu * acc[2],
                    0.25 * mu * acc[3], mu * acc[4], mu * acc[5],
                    0.25 * mu * acc[6], mu * acc[7], mu * acc[8],
                )
            )  # fmt: skip
        tables.append((per_sense[0], per_sense[1]))
    return tuple(tables)
