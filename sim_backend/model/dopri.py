"""Coefficients of the Dormand-Prince 5(4) pair with Shampine's dense output.

J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta formulae", J. Comput. Appl. Math.
6 (1980) 19-26; L. F. Shampine, "Some practical Runge-Kutta formulas", Math. Comp. 46 (1986)
135-150. Seven stages, the last evaluated at the new point (first same as last), fifth-order
solution, fourth-order error estimate, quartic continuous extension. The integrators unroll the
stages by hand, so the coefficients are plain module floats rather than arrays.
"""

from __future__ import annotations

C2, C3, C4, C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9

A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656

# Fifth-order weights (b2 = 0); they are also the seventh stage's row, hence FSAL.
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84

# Fifth minus fourth order weights (e2 = 0): the local error estimate.
E1, E3, E4, E5, E6, E7 = (
    71 / 57600,
    -71 / 16695,
    71 / 1920,
    -17253 / 339200,
    22 / 525,
    -1 / 40,
)

# Dense output: y(t0 + theta*h) = y0 + h * sum_i k_i * (P_i1*theta + ... + P_i4*theta**4),
# rows for stages 1, 3, 4, 5, 6, 7 (stage 2's row is zero).
P1 = (1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432)
P3 = (0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799)
P4 = (0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072)
P5 = (
    0.0,
    127303824393 / 49829197408,
    -318862633887 / 49829197408,
    701980252875 / 199316789632,
)
P6 = (0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844)
P7 = (0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423)


def dense_weights(theta: float) -> tuple[float, float, float, float, float, float]:
    """Weights of k1, k3, k4, k5, k6, k7 for the continuous extension at ``theta`` in [0, 1]."""
    out = []
    for p in (P1, P3, P4, P5, P6, P7):
        out.append(theta * (p[0] + theta * (p[1] + theta * (p[2] + theta * p[3]))))
    return out[0], out[1], out[2], out[3], out[4], out[5]


def hermite_minimum(
    h: float, g0: float, g1: float, d0: float, d1: float
) -> tuple[float, float] | None:
    """Interior minimum ``(tau, value)`` of the cubic Hermite interpolant of g on [0, h], if any.

    Used to spot an event function that dips below zero and comes back within one step, which a
    sign test at the step ends would miss (a grazing stick-slip or a velocity that touches zero).
    Only called when ``d0 < 0 < d1``, so a minimum lies strictly inside.
    """
    # g(s) = g0 + s*(d0*h) + s^2*c2 + s^3*c3 with s in [0, 1]
    dd0, dd1 = d0 * h, d1 * h
    c2 = 3.0 * (g1 - g0) - 2.0 * dd0 - dd1
    c3 = 2.0 * (g0 - g1) + dd0 + dd1
    # g'(s) = dd0 + 2*c2*s + 3*c3*s^2 ; take the root where g' goes from - to +.
    qa, qb, qc = 3.0 * c3, 2.0 * c2, dd0
    if abs(qa) < 1e-300:
        if qb <= 0.0:
            return None
        s = -qc / qb
    else:
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0.0:
            return None
        root = disc**0.5
        # the root with g'' = 2*c2 + 6*c3*s > 0
        s1 = (-qb + root) / (2.0 * qa)
        s2 = (-qb - root) / (2.0 * qa)
        s = s1 if qb + 2.0 * qa * s1 > 0.0 else s2
    if not 0.0 < s < 1.0:
        return None
    return s * h, g0 + s * (dd0 + s * (c2 + s * c3))
