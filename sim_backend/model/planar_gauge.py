"""Whether four feet at rest can hold a load: the gauge of the friction set.

The body at rest needs the friction wrench ``w = (Px, Py, Lz)`` (the momentum and yaw balances
of :mod:`.planar_equations` with the body's accelerations 0). The feet can supply exactly the
set ``{sum_j B_j f_j : |f_j| <= mu N_j}`` (Coulomb's law at each foot, eq. 1's friction in the
plane); stick is feasible iff the gauge ``gamma(w)`` of that set is <= 1. By duality
``1/gamma = min h(d)`` over twists d with ``d.w = 1``, where ``h(d) = sum_j mu N_j |v_j(d)|`` is
the friction power of twist d. Its minimiser is the direction in which a slide starts (along
``-d``, maximal dissipation), possibly a turn about one foot (a kink of h).

For a longitudinal load on the symmetric case this is exactly the paper's ``|F| <= mu*N``; for
a pure moment it is ``mu*sum(N)*r`` (both tested).
"""

from __future__ import annotations

import math

from sim_backend.model.errors import ModelError

from .planar_constants import PlanarConstants
from .planar_equations import Normals, solve3

Twist = tuple[float, float, float]


def gauge(
    c: PlanarConstants,
    wrench: tuple[float, float, float],
    normals: Normals,
    warm: Twist | None,
) -> tuple[float, Twist, int, Twist | None]:
    """``(gamma, d, foot, warm)``: the load factor of ``wrench``, the minimising twist, the
    foot it turns about (or -1), and the warm start for the next call.

    ``d`` (with ``d.w = 1``) minimises the friction power (:func:`_minimise_power`). The gauge
    is positively homogeneous, ``gamma(s*w) = s*gamma(w)`` with twist ``d(w)/s``, so the
    minimisation runs on the wrench scaled by a power of two to order 1: that is exact (the
    same digits as unscaled), and a load near the floats' underflow (a denormal duty) or
    overflow cannot break the iteration.
    """
    wx, wy, wz = wrench
    if wx == 0.0 and wy == 0.0 and wz == 0.0:
        return 0.0, warm or (1.0, 0.0, 0.0), -1, warm
    if c.mu == 0.0:
        return math.inf, (wx, wy, wz / c.r_feet**2), -1, warm
    e = math.frexp(max(abs(wx), abs(wy), abs(wz)))[1]
    ldexp = math.ldexp
    scaled = (ldexp(wx, -e), ldexp(wy, -e), ldexp(wz, -e))
    warm_s = None if warm is None else (ldexp(warm[0], e), ldexp(warm[1], e), ldexp(warm[2], e))
    gam_s, d_s, foot, warm_s = _minimise_power(c, scaled, normals, warm_s)
    d = (ldexp(d_s[0], -e), ldexp(d_s[1], -e), ldexp(d_s[2], -e))
    back = (ldexp(warm_s[0], -e), ldexp(warm_s[1], -e), ldexp(warm_s[2], -e))
    return ldexp(gam_s, e), d, foot, back if all(math.isfinite(v) for v in back) else None


def _minimise_power(
    c: PlanarConstants,
    wrench: tuple[float, float, float],
    normals: Normals,
    warm: Twist | None,
) -> tuple[float, Twist, int, Twist]:
    """``(gamma, d, foot, warm)`` of :func:`gauge` for a wrench of order 1.

    Weiszfeld's iteratively reweighted least squares from ``warm`` (the last minimiser). Each
    iterate's power is an upper bound of the minimum, so gamma is approached from below. The
    four pivot twists (turns about one foot, where h has kinks and Weiszfeld converges slowly)
    are evaluated exactly first.
    """
    wx, wy, wz = wrench
    mu = c.mu
    r2 = c.r_feet**2
    feet = c.feet
    h_piv, d_piv, foot = math.inf, (0.0, 0.0, 0.0), -1
    for j, (jx, jy) in enumerate(feet):
        dw = jy * wx - jx * wy + wz
        if dw == 0.0:
            continue
        om = 1.0 / dw
        hj = abs(om) * sum(
            mu * n * math.hypot(fx - jx, fy - jy) for (fx, fy), n in zip(feet, normals, strict=True)
        )
        if hj < h_piv:
            h_piv, d_piv, foot = hj, (om * jy, -om * jx, om), j
    d = warm
    if d is None or d[0] * wx + d[1] * wy + d[2] * wz <= 0.0:
        d = (wx, wy, wz / r2)
    h_old = math.inf
    h = math.inf
    for _ in range(200):
        g00 = g11 = g22 = g02 = g12 = 0.0
        floor = 1e-14 * math.sqrt(d[0] ** 2 + d[1] ** 2 + 1e-30)
        for (fx, fy), n in zip(feet, normals, strict=True):
            ux = d[0] - fy * d[2]
            uy = d[1] + fx * d[2]
            cj = mu * n / max(math.hypot(ux, uy), floor)
            g00 += cj
            g11 += cj
            g22 += cj * (fx * fx + fy * fy)
            g02 -= cj * fy
            g12 += cj * fx
        dn = solve3((g00, 0.0, g02, -wx), (0.0, g11, g12, -wy), (g02, g12, g22, -wz))
        dw = dn[0] * wx + dn[1] * wy + dn[2] * wz
        if dw == 0.0 or not math.isfinite(dw):
            raise ModelError("planar model: singular equations of motion")
        d = (dn[0] / dw, dn[1] / dw, dn[2] / dw)
        h = sum(
            mu * n * math.hypot(d[0] - fy * d[2], d[1] + fx * d[2])
            for (fx, fy), n in zip(feet, normals, strict=True)
        )
        # converged, or creeping towards the best pivot (which is then the minimiser); a
        # relative 1e-11 in gamma moves a located stick -> slip event by ~1e-12 s
        if h_old - h <= 1e-11 * h or h - h_piv <= 1e-11 * h_piv:
            break
        h_old = h
    warm = d  # the warm start stays off the kinks, where its weights blow up
    if h_piv <= h * (1.0 + 1e-9):
        return 1.0 / h_piv, d_piv, foot, warm
    return 1.0 / h, d, -1, warm


def surely_holds(c: PlanarConstants, wrench: tuple[float, float, float], n: Normals) -> bool:
    """A cheap certificate that the body at rest stays at rest, far from the cone's edge.

    The weighted least-norm friction distribution (``f_j = mu*N_j*B_j^T lambda``, one 3x3
    solve) carries the load; if every foot needs under 98 % of its cone, gamma is at most
    that, so the exact gauge (:func:`gauge`) is only needed near the edge.
    """
    wx, wy, wz = wrench
    mu = c.mu
    feet = c.feet
    g00 = g22 = g02 = g12 = 0.0
    for (fx, fy), nj in zip(feet, n, strict=True):
        cj = mu * nj
        g00 += cj
        g22 += cj * (fx * fx + fy * fy)
        g02 -= cj * fy
        g12 += cj * fx
    if g00 <= 0.0:
        return False
    lam = solve3((g00, 0.0, g02, -wx), (0.0, g00, g12, -wy), (g02, g12, g22, -wz))
    worst = max(math.hypot(lam[0] - fy * lam[2], lam[1] + fx * lam[2]) for fx, fy in feet)
    return worst < 0.98
