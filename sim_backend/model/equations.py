"""The paper's equations (1)-(7) written out plainly, one function per quantity.

These are the readable statement of the model; the integrators in :mod:`.line` and
:mod:`.prescribed` inline the same formulas for speed, and the tests check both against each other
and against an independent formulation. Notation: ``A = m1*a``, ``J = m1*a**2`` (the eccentric's
moment of inertia about its axle), ``Mt = m + m1``. The eccentric's mass sits at
``(x + a*sin(phi), -a*cos(phi))`` relative to the axle height, phi measured from the downward
vertical.

Friction ``F = -mu*N*sign(v)`` (eq. 1) holds while the case slides; while it sticks (v = 0), F is
whatever keeps the case at rest, :func:`stick_friction`, allowed while ``|F| <= mu*N``.
"""

from __future__ import annotations

import math

from .params import Params


def normal_force(p: Params, phi: float, omega: float, phiddot: float) -> float:
    """Eq. (2): ``N = (m+m1)*g + m1*a*(phiddot*sin(phi) + omega**2*cos(phi))``."""
    return (p.m_kg + p.m1_kg) * p.g_m_s2 + p.m1_kg * p.a_m * (
        phiddot * math.sin(phi) + omega * omega * math.cos(phi)
    )


def stick_phiddot(p: Params, phi: float, torque: float) -> float:
    """Third of eq. (5) with vdot = 0 (stick): ``m1*a**2*phiddot = M - m1*a*g*sin(phi)``."""
    return (torque - p.m1_kg * p.a_m * p.g_m_s2 * math.sin(phi)) / (p.m1_kg * p.a_m**2)


def stick_friction(p: Params, phi: float, omega: float, phiddot: float) -> float:
    """The friction that holds the case still (first of eq. 5 with vdot = 0).

    ``F = m1*a*(phiddot*cos(phi) - omega**2*sin(phi))``: the horizontal inertial force of the
    eccentric, which the floor must balance for the case not to move.
    """
    return p.m1_kg * p.a_m * (phiddot * math.cos(phi) - omega * omega * math.sin(phi))


def determinant(p: Params, phi: float, s: int) -> float:
    """Eq. (7), Delta: the determinant of the sliding system for ``s = sign(v)``."""
    m, m1, a, mu = p.m_kg, p.m1_kg, p.a_m, p.mu
    sn, cs = math.sin(phi), math.cos(phi)
    return m * m1 * a * a + a * a * m1 * m1 * sn * sn - mu * a * a * m1 * m1 * sn * cs * s


def slip_accelerations(
    p: Params, phi: float, omega: float, torque: float, s: int
) -> tuple[float, float]:
    """Eqs. (6)-(7): ``(vdot, phiddot) = (Delta1/Delta, Delta2/Delta)`` sliding with sign s."""
    m, m1, a, mu, g = p.m_kg, p.m1_kg, p.a_m, p.mu, p.g_m_s2
    sn, cs = math.sin(phi), math.cos(phi)
    drive = torque - m1 * a * g * sn
    common = -mu * (m + m1) * g * s + a * m1 * omega * omega * (sn - mu * cs * s)
    delta = determinant(p, phi, s)
    delta1 = common * m1 * a * a - a * m1 * (cs + mu * sn * s) * drive
    delta2 = (m + m1) * drive - common * m1 * a * cs
    return delta1 / delta, delta2 / delta


def kinetic_energy(p: Params, v: float, phi: float, omega: float) -> float:
    """T of eq. (1) with ydot = 0."""
    m1, a = p.m1_kg, p.a_m
    return 0.5 * (p.m_kg + m1) * v * v + 0.5 * m1 * (
        a * a * omega * omega + 2.0 * a * v * omega * math.cos(phi)
    )


def potential_energy(p: Params, phi: float) -> float:
    """Pi of eq. (1): ``-m1*a*g*cos(phi)`` (the case's own weight does not change height)."""
    return -p.m1_kg * p.a_m * p.g_m_s2 * math.cos(phi)


def centre_of_mass_x(p: Params, x: float, phi: float) -> float:
    """Horizontal position of the centre of mass of case and eccentric."""
    return x + p.m1_kg * p.a_m / (p.m_kg + p.m1_kg) * math.sin(phi)


def centre_of_mass_velocity(p: Params, v: float, phi: float, omega: float) -> float:
    """v0 of eq. (3): ``v + xi*omega*cos(phi)`` with ``xi = m1*a/(m+m1)``.

    The paper prints ``v0 = xdot + a*xi*phidot*cos(phi)`` with the same xi, which has an extra
    factor a (wrong units); the derivative of :func:`centre_of_mass_x` gives the form used here.
    """
    return v + p.m1_kg * p.a_m / (p.m_kg + p.m1_kg) * omega * math.cos(phi)


def stick_threshold_rad_s(p: Params) -> float:
    """Closed-form wheel speed below which a case at rest never slides under constant speed.

    With ``phi = omega*t`` and v = 0, eqs. (1)-(2) give the holding force
    ``F = -m1*a*omega**2*sin(phi)`` and ``N = (m+m1)*g + m1*a*omega**2*cos(phi)``. Stick for every
    phi means ``m1*a*omega**2*(|sin(phi)| - mu*cos(phi)) <= mu*(m+m1)*g``; the bracket peaks at
    ``sqrt(1 + mu**2)``, so ``omega*^2 = mu*(m+m1)*g / (m1*a*sqrt(1 + mu**2))``.
    """
    return math.sqrt(
        p.mu * (p.m_kg + p.m1_kg) * p.g_m_s2 / (p.m1_kg * p.a_m * math.sqrt(1.0 + p.mu**2))
    )


def min_determinant_ratio(p: Params) -> float:
    """``min over phi, s of Delta / (m*m1*a**2)``; the sliding equations are regular iff > 0.

    ``Delta/(m1*a**2) = m + m1*(sin^2 - mu*s*sin*cos)`` and the bracket's minimum over phi is
    ``(1 - sqrt(1 + mu**2))/2``.
    """
    return 1.0 + p.m1_kg * (1.0 - math.sqrt(1.0 + p.mu**2)) / (2.0 * p.m_kg)
