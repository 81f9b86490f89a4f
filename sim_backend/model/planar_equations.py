"""The planar model's equations of motion in each contact mode, on plain floats.

Unknowns ``q = (ax, ay, eps, phi1'', phi2'')``: the body-frame acceleration of the feet's
centre O, the yaw acceleration and the two wheels' angular accelerations. With ``a_i`` the
absolute accelerations of the case (0) and the wheels' point masses (1, 2) (rigid-body
kinematics, with the Coriolis terms of the spinning wheels):

* horizontal momentum: ``sum_i m_i a_i = sum_j F_j`` (the planar form of eq. 1's first line);
* yaw about O: ``Ic*eps + sum_i m_i (rho_i x a_i)_z = sum_j (r_j x F_j)_z``;
* each wheel about its axle: ``m_k a_k (t_k . acc_k) = M_k - m_k g a_k sin(phi_k)``, t_k the
  tangent of its circle; for a case moving along x only this is eq. (5)'s third line; the motor
  is eq. (4) with a signed duty, ``M_k = d_k*M0 - k*omega_k``;
* normal forces: the vertical balance and the two tilting-moment balances about O (the case does
  not tilt or lift) fix the linear law ``N_j = c0 + c1*x_j + c2*y_j`` (A. P. Ivanov's linear
  dynamically consistent model, the paper's refs [11], [12]); for the rectangle of feet centred
  on O, ``N_j = Fz/4 + x_j*My/Lx**2 + y_j*Mx/Ly**2``. With the transversal wheel still and the
  case symmetric, ``sum_j N_j`` is eq. (2).

Every balance is affine in q (:func:`affine_rows`), friction ``-mu*N_j*s_j`` is linear in N and
hence in q, so a slide is one 5x5 linear system; the wheel rows hold no ay, phi2'' (wheel 1) or
ax, phi1'' (wheel 2) terms, so they are solved for the wheel accelerations and substituted,
leaving 3x3 in (ax, ay, eps), solved by Cramer's rule. In stick the body does not move and only
the wheels' equations remain (:func:`stick_deriv`); a pivot is one equation in eps
(:func:`pivot_solve`). ``planar_native.c`` is a line-by-line port of this module.

The state ``y`` is ``(X, Y, theta, vX, vY, omega, phi1, omega1, phi2, omega2)``: world position
and velocity of O, heading and yaw rate, wheel angles (from the downward vertical, as the
paper's) and speeds. ``torque1``/``torque2`` are the motors' ``d_k*M0``.
"""

from __future__ import annotations

import math

from sim_backend.model.errors import ModelError

from .planar_constants import PlanarConstants

Vec = list[float]
Row = list[float]
"""Coefficients of one equation, affine in q: ``(ax, ay, eps, phi1'', phi2'', 1)``."""
Normals = tuple[float, float, float, float]
Offsets = tuple[tuple[float, float], ...]
"""Per foot, the regularisation's offset ``v_reg*u_j`` of its sliding velocity."""

IX, IY, ITH, IVX, IVY, IW, IP1, IO1, IP2, IO2 = range(10)
_AX, _AY, _EPS, _P1, _P2, _C = range(6)


def affine_rows(
    c: PlanarConstants, torque1: float, torque2: float, y: Vec, w: float
) -> tuple[Row, Row, Row, Row, Row, Row, Row, Row]:
    """Px, Py, Lz, Fz, Mx, My and the two wheel equations, affine in q (6 coefficients each).

    The horizontal momentum, yaw and tilting balances and the wheels' eq. (1)/(5) rows of the
    module docstring. ``w`` is the yaw rate in the body's equations (0 in stick).
    """
    m0, m1, m2, a1, a2, g = c.m0, c.m1, c.m2, c.a1, c.a2, c.g
    ph1, om1, ph2, om2 = y[IP1], y[IO1], y[IP2], y[IO2]
    s1, c1, s2, c2 = math.sin(ph1), math.cos(ph1), math.sin(ph2), math.cos(ph2)
    w2 = w * w
    # body-frame accelerations of the case (0) and the two wheel masses (1, 2): ax_i and
    # ay_i are (ax + extra) - eps*ry_i - w**2*rx_i etc., vertical g + z''; written out
    # entry by entry below as the sums over the three masses (q-independent parts *c)
    rx0, ry0, z0 = c.cx, c.cy, c.hc
    axc0, ayc0, vc0 = -w2 * rx0, -w2 * ry0, g
    rx1, ry1, z1 = c.p1x + a1 * s1, c.p1y, c.h1 - a1 * c1
    a1c1, a1s1 = a1 * c1, a1 * s1
    zdc1 = a1c1 * om1 * om1
    axc1, ayc1, vc1 = -a1s1 * om1 * om1 - w2 * rx1, 2.0 * w * a1c1 * om1 - w2 * ry1, zdc1 + g
    rx2, ry2, z2 = c.p2x, c.p2y + a2 * s2, c.h2 - a2 * c2
    a2c2, a2s2 = a2 * c2, a2 * s2
    zdc2 = a2c2 * om2 * om2
    axc2, ayc2, vc2 = -2.0 * w * a2c2 * om2 - w2 * rx2, -a2s2 * om2 * om2 - w2 * ry2, zdc2 + g
    mtot = m0 + m1 + m2
    srx = m0 * rx0 + m1 * rx1 + m2 * rx2
    sry = m0 * ry0 + m1 * ry1 + m2 * ry2
    sz = m0 * z0 + m1 * z1 + m2 * z2
    px = [mtot, 0.0, -sry, m1 * a1c1, 0.0, m0 * axc0 + m1 * axc1 + m2 * axc2]
    py = [0.0, mtot, srx, 0.0, m2 * a2c2, m0 * ayc0 + m1 * ayc1 + m2 * ayc2]
    lz = [
        -sry,
        srx,
        c.ic + m0 * (rx0 * rx0 + ry0 * ry0) + m1 * (rx1 * rx1 + ry1 * ry1)
        + m2 * (rx2 * rx2 + ry2 * ry2),
        -m1 * ry1 * a1c1,
        m2 * rx2 * a2c2,
        m0 * (rx0 * ayc0 - ry0 * axc0) + m1 * (rx1 * ayc1 - ry1 * axc1)
        + m2 * (rx2 * ayc2 - ry2 * axc2),
    ]  # fmt: skip
    fz = [0.0, 0.0, 0.0, m1 * a1s1, m2 * a2s2, m0 * vc0 + m1 * vc1 + m2 * vc2]
    mx = [
        0.0,
        -sz,
        -(m0 * z0 * rx0 + m1 * z1 * rx1 + m2 * z2 * rx2),
        m1 * ry1 * a1s1,
        m2 * (ry2 * a2s2 - z2 * a2c2),
        m0 * (ry0 * vc0 - z0 * ayc0) + m1 * (ry1 * vc1 - z1 * ayc1)
        + m2 * (ry2 * vc2 - z2 * ayc2),
    ]  # fmt: skip
    my = [
        -sz,
        0.0,
        m0 * z0 * ry0 + m1 * z1 * ry1 + m2 * z2 * ry2,
        m1 * (rx1 * a1s1 - z1 * a1c1),
        m2 * rx2 * a2s2,
        m0 * (rx0 * vc0 - z0 * axc0) + m1 * (rx1 * vc1 - z1 * axc1)
        + m2 * (rx2 * vc2 - z2 * axc2),
    ]  # fmt: skip
    k = c.k_damp
    motor1 = torque1 - k * om1  # eq. (4) with a signed duty
    motor2 = torque2 - k * om2
    # m_k a_k (t_k . acc_k) - (M_k - m_k g a_k sin phi_k) = 0, acc_k's vertical part is zdd
    ma1, ma2 = m1 * a1, m2 * a2
    e1 = [
        ma1 * c1,
        0.0,
        -ma1 * c1 * ry1,
        ma1 * (c1 * a1c1 + s1 * a1s1),
        0.0,
        ma1 * (c1 * axc1 + s1 * zdc1) - (motor1 - m1 * g * a1s1),
    ]
    e2 = [
        0.0,
        ma2 * c2,
        ma2 * c2 * rx2,
        0.0,
        ma2 * (c2 * a2c2 + s2 * a2s2),
        ma2 * (c2 * ayc2 + s2 * zdc2) - (motor2 - m2 * g * a2s2),
    ]
    return px, py, lz, fz, mx, my, e1, e2


def friction_rows(
    px: Row, py: Row, lz: Row, fz: Row, mx: Row, my: Row, sums: tuple[float, ...]
) -> tuple[Row, Row, Row]:
    """Px, Py, Lz with the sliding feet's friction ``-mu*N_i*s_i`` moved to the left side.

    N_i = Fz/4 + x_i*My/Lx**2 + y_i*Mx/Ly**2 is linear in q, so each row gains three multiples
    of the Fz, My, Mx rows; ``sums`` are those nine weights (x, y, moment; each Fz, My, Mx).
    """
    sx_f, sx_x, sx_y, sy_f, sy_x, sy_y, tz_f, tz_x, tz_y = sums
    z = zip(fz, my, mx, strict=True)
    r0 = [a + sx_f * f + sx_x * b + sx_y * d for a, (f, b, d) in zip(px, z, strict=True)]
    z = zip(fz, my, mx, strict=True)
    r1 = [a + sy_f * f + sy_x * b + sy_y * d for a, (f, b, d) in zip(py, z, strict=True)]
    z = zip(fz, my, mx, strict=True)
    r2 = [a + tz_f * f + tz_x * b + tz_y * d for a, (f, b, d) in zip(lz, z, strict=True)]
    return r0, r1, r2


def wheel_elimination(e1: Row, e2: Row) -> tuple[float, float, float, float, float, float]:
    """``(b1x, b1e, b1c, b2y, b2e, b2c)`` with ``phi1'' = -(b1x*ax + b1e*eps + b1c)`` and
    ``phi2'' = -(b2y*ay + b2e*eps + b2c)``.

    The block structure: wheel 1's row has no ay, phi2'' terms and wheel 2's no ax, phi1'', so
    each is solved for its wheel's acceleration (coefficient m_k a_k**2 > 0).
    """
    i1, i2 = 1.0 / e1[_P1], 1.0 / e2[_P2]
    return (
        e1[_AX] * i1, e1[_EPS] * i1, e1[_C] * i1,
        e2[_AY] * i2, e2[_EPS] * i2, e2[_C] * i2,
    )  # fmt: skip


def solve3(
    r0: tuple[float, float, float, float],
    r1: tuple[float, float, float, float],
    r2: tuple[float, float, float, float],
) -> tuple[float, float, float]:
    """q with ``sum_k r_i[k]*q_k + r_i[3] = 0`` for a 3x3 system, by Cramer's rule."""
    a00, a01, a02, b0 = r0
    a10, a11, a12, b1 = r1
    a20, a21, a22, b2 = r2
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0 or not math.isfinite(det):
        raise ModelError("planar model: singular equations of motion")
    inv = -1.0 / det
    x0 = (b0 * c00 + a01 * (b2 * a12 - b1 * a22) + a02 * (b1 * a21 - b2 * a11)) * inv
    x1 = (a00 * (b1 * a22 - b2 * a12) + b0 * c01 + a02 * (b2 * a10 - b1 * a20)) * inv
    x2 = (a00 * (b2 * a11 - b1 * a21) + a01 * (b1 * a20 - b2 * a10) + b0 * c02) * inv
    return x0, x1, x2


def row_at(row: Row, q: Row) -> float:
    """The value of an affine row (6 coefficients) at the accelerations ``q``."""
    return row[0] * q[0] + row[1] * q[1] + row[2] * q[2] + row[3] * q[3] + row[4] * q[4] + row[5]


def normals_at(c: PlanarConstants, fz: Row, mx: Row, my: Row, q: Row) -> Normals:
    """The four N_j of the linear law (module docstring) at the accelerations ``q``."""
    q0, q1, q2, q3, q4 = q
    ffz = fz[0] * q0 + fz[1] * q1 + fz[2] * q2 + fz[3] * q3 + fz[4] * q4 + fz[5]
    fmx = mx[0] * q0 + mx[1] * q1 + mx[2] * q2 + mx[3] * q3 + mx[4] * q4 + mx[5]
    fmy = my[0] * q0 + my[1] * q1 + my[2] * q2 + my[3] * q3 + my[4] * q4 + my[5]
    n = [0.25 * ffz + gx * fmy + gy * fmx for _fx, _fy, gx, gy in c.feet_w]
    return n[0], n[1], n[2], n[3]


class Contact:
    """What a slip or pivot evaluation yields besides the derivative (for forces and events)."""

    __slots__ = ("fz", "mx", "my", "px", "py", "q")

    def __init__(self, px: Row, py: Row, fz: Row, mx: Row, my: Row, q: Row) -> None:
        self.px, self.py, self.fz, self.mx, self.my, self.q = px, py, fz, mx, my, q

    def normals(self, c: PlanarConstants) -> Normals:
        """The four feet's normal forces."""
        return normals_at(c, self.fz, self.mx, self.my, self.q)

    def friction_body(self) -> tuple[float, float]:
        """The total friction force in body axes: what the momentum balance requires."""
        return row_at(self.px, self.q), row_at(self.py, self.q)


def slip_solve(
    c: PlanarConstants, torque1: float, torque2: float, offsets: Offsets, y: Vec
) -> tuple[Vec, Contact]:
    """Slip: friction ``-mu*N_j*s_j`` on every foot, q from the 5x5 system (module doc).

    ``s_j = (v_j + o_j)/max(|v_j + o_j|, v_reg)`` with o_j the foot's regularisation offset:
    full friction along the slide's direction at its start, a linear band next to zero speed.
    """
    w = y[IW]
    px, py, lz, fz, mx, my, e1, e2 = affine_rows(c, torque1, torque2, y, w)
    th = y[ITH]
    cs, sn = math.cos(th), math.sin(th)
    vxw, vyw = y[IVX], y[IVY]
    ux, uy = cs * vxw + sn * vyw, -sn * vxw + cs * vyw
    vr = c.v_reg
    # N_j = Fz/4 + x_j*My/Lx**2 + y_j*Mx/Ly**2, so sum_j k_j N_j needs three weights
    sx_f = sx_x = sx_y = sy_f = sy_x = sy_y = tz_f = tz_x = tz_y = 0.0
    for (fx, fy, gx, gy), (ox, oy) in zip(c.feet_w, offsets, strict=True):
        vx = ux - w * fy + ox
        vy = uy + w * fx + oy
        sp = max(math.hypot(vx, vy), vr)
        sx, sy = vx / sp, vy / sp
        tz = fx * sy - fy * sx
        sx_f += sx
        sx_x += sx * gx
        sx_y += sx * gy
        sy_f += sy
        sy_x += sy * gx
        sy_y += sy * gy
        tz_f += tz
        tz_x += tz * gx
        tz_y += tz * gy
    mu = c.mu
    sums = (
        0.25 * mu * sx_f, mu * sx_x, mu * sx_y,
        0.25 * mu * sy_f, mu * sy_x, mu * sy_y,
        0.25 * mu * tz_f, mu * tz_x, mu * tz_y,
    )  # fmt: skip
    r0, r1, r2 = friction_rows(px, py, lz, fz, mx, my, sums)
    # leaving a 3x3 system in (ax, ay, eps) once the wheel rows are substituted
    b1x, b1e, b1c, b2y, b2e, b2c = wheel_elimination(e1, e2)
    rows = [
        (
            r[0] - r[3] * b1x,
            r[1] - r[4] * b2y,
            r[2] - r[3] * b1e - r[4] * b2e,
            r[5] - r[3] * b1c - r[4] * b2c,
        )
        for r in (r0, r1, r2)
    ]
    q0, q1, q2 = solve3(rows[0], rows[1], rows[2])
    q3, q4 = -(b1x * q0 + b1e * q2 + b1c), -(b2y * q1 + b2e * q2 + b2c)
    q = [q0, q1, q2, q3, q4]
    dy = [vxw, vyw, w, cs * q0 - sn * q1, sn * q0 + cs * q1, q2, y[IO1], q3, y[IO2], q4]
    return dy, Contact(px, py, fz, mx, my, q)


def pivot_solve(
    c: PlanarConstants, torque1: float, torque2: float, y: Vec, j: int, sense: float
) -> tuple[Vec, float, float, Contact]:
    """Turning about foot j: ``(dy, f_jx, f_jy, contact)``, foot j's friction in body axes.

    Foot j's velocity is held at 0, so O moves on a circle about it:
    ``(ax, ay) = eps*(r_jy, -r_jx) + w**2*(r_jx, r_jy)``. The other feet slide with
    ``-mu*N_i*s_i`` along ``sense * z x (r_i - r_j)``; foot j's friction is unknown. The yaw
    balance about foot j holds no unknown friction, so with the wheel rows substituted it is one
    linear equation in eps; the two momentum rows then give foot j's friction.
    """
    w = y[IW]
    px, py, lz, fz, mx, my, e1, e2 = affine_rows(c, torque1, torque2, y, w)
    sums = c.pivot_sums[j][0 if sense > 0.0 else 1]
    r0, r1, r2 = friction_rows(px, py, lz, fz, mx, my, sums)
    jx, jy = c.feet_w[j][0], c.feet_w[j][1]
    rr = [c2 - jx * c1 + jy * c0 for c0, c1, c2 in zip(r0, r1, r2, strict=True)]
    b1x, b1e, b1c, b2y, b2e, b2c = wheel_elimination(e1, e2)
    w2 = w * w
    # every unknown as (coefficient of eps, constant)
    ax_k, ax_c = jy, w2 * jx
    ay_k, ay_c = -jx, w2 * jy
    p1_k, p1_c = -(b1x * ax_k + b1e), -(b1x * ax_c + b1c)
    p2_k, p2_c = -(b2y * ay_k + b2e), -(b2y * ay_c + b2c)
    den = rr[0] * ax_k + rr[1] * ay_k + rr[2] + rr[3] * p1_k + rr[4] * p2_k
    num = rr[0] * ax_c + rr[1] * ay_c + rr[3] * p1_c + rr[4] * p2_c + rr[5]
    if den == 0.0 or not math.isfinite(den):
        raise ModelError("planar model: singular equations of motion (pivot)")
    eps = -num / den
    q = [ax_k * eps + ax_c, ay_k * eps + ay_c, eps, p1_k * eps + p1_c, p2_k * eps + p2_c]
    q0, q1, _q2, q3, q4 = q
    th = y[ITH]
    cs, sn = math.cos(th), math.sin(th)
    dy = [y[IVX], y[IVY], w, cs * q0 - sn * q1, sn * q0 + cs * q1, eps, y[IO1], q3, y[IO2], q4]
    return dy, row_at(r0, q), row_at(r1, q), Contact(px, py, fz, mx, my, q)


def stick_wheel_accelerations(
    c: PlanarConstants, torque1: float, torque2: float, y: Vec
) -> tuple[float, float]:
    """Wheel accelerations with the case at rest: eq. (1) for a fixed axle (eq. 5's third
    line with vdot = 0), the motors of eq. (4)."""
    k = c.k_damp
    t1 = torque1 - k * y[IO1] - c.mga1 * math.sin(y[IP1])
    t2 = torque2 - k * y[IO2] - c.mga2 * math.sin(y[IP2])
    return t1 / c.j1, t2 / c.j2


def stick_deriv(c: PlanarConstants, torque1: float, torque2: float, y: Vec) -> Vec:
    """Stick: the body's derivatives are exactly 0, so it does not move at all."""
    p1, p2 = stick_wheel_accelerations(c, torque1, torque2, y)
    return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, y[IO1], p1, y[IO2], p2]


def stick_load(
    c: PlanarConstants, torque1: float, torque2: float, y: Vec
) -> tuple[tuple[float, float, float], Normals]:
    """Required friction wrench (Px, Py, Lz) and the normal forces with the body at rest."""
    px, py, lz, fz, mx, my, _e1, _e2 = affine_rows(c, torque1, torque2, y, 0.0)
    p1, p2 = stick_wheel_accelerations(c, torque1, torque2, y)
    q = [0.0, 0.0, 0.0, p1, p2]
    wr = (
        px[3] * p1 + px[4] * p2 + px[5],
        py[3] * p1 + py[4] * p2 + py[5],
        lz[3] * p1 + lz[4] * p2 + lz[5],
    )
    return wr, normals_at(c, fz, mx, my, q)


def body_twist(y: Vec) -> tuple[float, float, float]:
    """The body's twist ``(vx, vy, omega)``, velocity of O in body axes."""
    cs, sn = math.cos(y[ITH]), math.sin(y[ITH])
    return (cs * y[IVX] + sn * y[IVY], -sn * y[IVX] + cs * y[IVY], float(y[IW]))


def foot_world_velocity(y: Vec, fx: float, fy: float) -> tuple[float, float]:
    """World velocity of the body point ``(fx, fy)`` (a foot)."""
    cs, sn = math.cos(y[ITH]), math.sin(y[ITH])
    w = y[IW]
    return y[IVX] - w * (sn * fx + cs * fy), y[IVY] + w * (cs * fx - sn * fy)


def pin_to_pivot(c: PlanarConstants, y: Vec, j: int, pivot_x: float, pivot_y: float) -> None:
    """Put O and its velocity where foot j's rest at ``(pivot_x, pivot_y)`` demands."""
    jx, jy = c.feet_w[j][0], c.feet_w[j][1]
    th, w = y[ITH], y[IW]
    cs, sn = math.cos(th), math.sin(th)
    rx, ry = cs * jx - sn * jy, sn * jx + cs * jy
    y[IX] = pivot_x - rx
    y[IY] = pivot_y - ry
    y[IVX] = w * ry
    y[IVY] = -w * rx
