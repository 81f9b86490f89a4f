"""The Butcher tableau of the Dormand-Prince 5(4) pair and Shampine's dense output.

J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta formulae", J. Comput. Appl. Math.
6 (1980) 19-26; L. F. Shampine, "Some practical Runge-Kutta formulas", Math. Comp. 46 (1986)
135-150. Seven stages, the last evaluated at the new point (first same as last), fifth-order
solution, fourth-order error estimate, quartic continuous extension. The coefficients are plain
module floats (the step works on lists of floats); ``planar_native.c`` holds the same numbers.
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
