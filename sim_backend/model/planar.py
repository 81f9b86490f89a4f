"""The planar two-eccentric rig on four feet with 2-D Coulomb friction, event-driven stick/slip.

Generalised coordinates: the position (X, Y) of the feet's centre O on the floor, the heading
theta of the case, and the wheel angles phi1 (longitudinal wheel, spinning in the case's vertical
x-z plane) and phi2 (transversal wheel, in the y-z plane), both from the downward vertical as in
the paper's Fig. 6. Each wheel is the paper's mathematical pendulum (eq. 1): a point mass m_k at
eccentricity a_k about an axle at body point (p_kx, p_ky) and height h_k; the case is a rigid
body of mass m_case with its own centre of mass at (cx, cy, hc) and yaw inertia Ic.

Equations (Newton-Euler, body-frame components; unknowns ``q = (ax, ay, eps, phi1'', phi2'')``
with (ax, ay) the acceleration of O and eps = theta''):

* horizontal momentum: ``sum_i m_i a_i = sum_j F_j`` (the planar form of eq. 1's first line);
* yaw about O: ``Ic*eps + sum_i m_i (rho_i x a_i)_z = sum_j (r_j x F_j)_z``;
* each wheel about its axle: ``m_k a_k (t_k . acc_k) = M_k - m_k g a_k sin(phi_k)``, with t_k the
  tangent of its circle; for a case moving along x only this is eq. (5)'s third line;
* normal forces: vertical balance and the two tilting-moment balances about O (the case does not
  tilt or lift), with each foot's share from the linear law ``N_j = c0 + c1*x_j + c2*y_j``
  (A. P. Ivanov's linear dynamically consistent model, used by the paper's refs [11] Sakharov,
  RCD 20:4 (2015) 428-440, and [12]). For the rectangle of feet centred on O this gives
  ``N_j = Fz/4 + x_j*My/Lx**2 + y_j*Mx/Ly**2``. It is the minimum-norm solution of the statically
  indeterminate support problem, i.e. four equally stiff feet under a rigid case whose tilt is
  negligible; with the transversal wheel still and the case symmetric, ``sum_j N_j`` is eq. (2).
* friction, slip: ``F_j = -mu*N_j*s_j`` with s_j the unit sliding direction of foot j (every foot
  slides). Friction is linear in N, N is linear in q, so q solves one 5x5 linear system; the
  wheel rows hold no ay, phi2'' (wheel 1) or ax, phi1'' (wheel 2) terms, so they are solved for
  the wheel accelerations and substituted, leaving 3x3 in (ax, ay, eps) (Cramer's rule).
* friction, stick: the body is at rest exactly (X, Y, theta, their rates frozen bit for bit); the
  required friction wrench w = (Px, Py, Lz) is feasible iff ``gamma(w) <= 1``, where gamma is the
  gauge of the set ``{sum_j B_j f_j : |f_j| <= mu N_j}``; ``1/gamma = min h(d)`` over twists d
  with ``d.w = 1``, ``h(d) = sum_j mu N_j |v_j(d)|`` (the friction power of twist d), solved by
  iteratively reweighted least squares (Weiszfeld's iteration). The minimiser is the direction in
  which a slide starts (the slide goes along ``-d``, maximal dissipation), including a pivot about
  one foot.

Contact events: stick -> slip where ``1 - gamma`` crosses 0; slip -> stick where the body's twist
(VX, VY, R*omega_z) turns against its direction at the start of the step (its projection on it
crosses 0), located on the step length by Illinois regula falsi; the small perpendicular rest of
the twist at that point is set to 0 ("capture") and recorded as ``max_capture_m_s``. In 1-D this
is exactly the paper's ``v = 0``. Near a foot's zero velocity (pivoting) its sliding direction is
regularised as ``(v_j + v_reg*u_j)/|...|`` with u_j the foot's velocity in the remembered slide
direction and ``v_reg`` = 1e-6 m/s by default; this is the only approximation in slip.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from eccbridge.errors import ModelError, UsageError

from .dopri import (
    A21,
    A31,
    A32,
    A41,
    A42,
    A43,
    A51,
    A52,
    A53,
    A54,
    A61,
    A62,
    A63,
    A64,
    A65,
    B1,
    B3,
    B4,
    B5,
    B6,
    E1,
    E3,
    E4,
    E5,
    E6,
    E7,
)
from .motor import check_duty
from .planar_params import PlanarParams

Vec = list[float]  # the 10-component state or its derivative, plain floats
Row = list[float]  # coefficients of one equation, affine in q: (ax, ay, eps, phi1'', phi2'', 1)
# indices of the state vector
IX, IY, ITH, IVX, IVY, IW, IP1, IO1, IP2, IO2 = range(10)
_AX, _AY, _EPS, _P1, _P2, _C = range(6)


class PlanarMode(enum.Enum):
    """Contact mode of the body: all feet at rest, or all sliding."""

    STICK = "stick"
    SLIP = "slip"


@dataclass(frozen=True, slots=True)
class PlanarState:
    """The planar model's state; world frame for position and velocity, heading from +X."""

    t_s: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    omega_z_rad_s: float = 0.0
    phi1_rad: float = 0.0
    omega1_rad_s: float = 0.0
    phi2_rad: float = 0.0
    omega2_rad_s: float = 0.0
    mode: PlanarMode = PlanarMode.STICK


@dataclass(slots=True)
class PlanarTrajectory:
    """Samples of a run, one list per column."""

    t_s: list[float] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    y_m: list[float] = field(default_factory=list)
    theta_rad: list[float] = field(default_factory=list)
    phi1_rad: list[float] = field(default_factory=list)
    phi2_rad: list[float] = field(default_factory=list)
    mode: list[PlanarMode] = field(default_factory=list)


class PlanarRig:
    """The planar rig, advanced through stick/slip events: ``advance(dt_s, duty1, duty2)``.

    Dormand-Prince 5(4) steps (same coefficients as :mod:`.line`), error per component below
    ``atol + rtol*scale`` (scales: a1 for positions, 1 rad for angles, ``|v| + xi*|omega1|`` for
    velocities, ``|omega| + 1`` for wheel speeds).
    """

    def __init__(
        self,
        params: PlanarParams,
        state: PlanarState | None = None,
        *,
        rtol: float = 1e-8,
        atol: float = 1e-10,
        max_step_s: float = 0.01,
        v_reg_m_s: float = 1e-7,
        max_steps: int | None = None,
    ) -> None:
        if not (rtol > 0.0 and atol > 0.0 and max_step_s > 0.0 and v_reg_m_s > 0.0):
            raise UsageError("rtol, atol, max_step_s and v_reg_m_s must be > 0")
        p = params
        self.params = p
        st = state if state is not None else PlanarState()
        y = [
            float(v)
            for v in (
                st.x_m,
                st.y_m,
                st.theta_rad,
                st.vx_m_s,
                st.vy_m_s,
                st.omega_z_rad_s,
                st.phi1_rad,
                st.omega1_rad_s,
                st.phi2_rad,
                st.omega2_rad_s,
            )
        ]
        if not all(math.isfinite(v) for v in y) or not math.isfinite(st.t_s):
            raise UsageError("initial planar state must be finite")
        self._y: Vec = y
        self._t = float(st.t_s)
        self._rtol, self._atol = rtol, atol
        self._h = min(1e-3, max_step_s)
        self._h_max = max_step_s
        self._v_reg = v_reg_m_s
        self._v_cap = 2.0 * v_reg_m_s
        self._max_steps = max_steps
        self._burst_t0 = -math.inf
        self._burst_n0 = 0
        self.captures = 0
        self._lx, self._ly = p.foot_dx_m, p.foot_dy_m
        hx, hy = 0.5 * p.foot_dx_m, 0.5 * p.foot_dy_m
        self._feet = ((hx, hy), (hx, -hy), (-hx, hy), (-hx, -hy))
        self._r_feet = math.hypot(hx, hy)
        self._xi = p.m1_kg * p.a1_m / p.total_mass_kg
        self._d1 = 0.0
        self._d2 = 0.0
        self._stick = True
        self._needs_resolve = True
        # remembered slide direction: body-frame twist (vx, vy, wz), feet speeds of order 1
        self._dref = (1.0, 0.0, 0.0)
        self._gauge_d: tuple[float, float, float] | None = None
        self._k1: Vec | None = None
        self.stick_time_s = 0.0
        self.transition_count = 0
        self.steps = 0
        self.rejected = 0
        self.max_capture_m_s = 0.0
        self.min_normal_n = math.inf
        # constants of the right-hand side, hoisted out of the hot path
        self._consts = (
            p.m_case_kg, p.m1_kg, p.m2_kg, p.a1_m, p.a2_m, p.g_m_s2,
            p.cx_m, p.cy_m, p.hc_m, p.p1x_m, p.p1y_m, p.h1_m, p.p2x_m, p.p2y_m, p.h2_m,
            p.Ic_kg_m2,
        )  # fmt: skip
        self._mu = p.mu
        self._k_damp = p.k_n_m_s
        self._mga1 = p.m1_kg * p.g_m_s2 * p.a1_m
        self._mga2 = p.m2_kg * p.g_m_s2 * p.a2_m
        self._j1 = p.m1_kg * p.a1_m**2
        self._j2 = p.m2_kg * p.a2_m**2
        self._torque1 = 0.0  # duty * M0 of each motor
        self._torque2 = 0.0
        lx2, ly2 = p.foot_dx_m**2, p.foot_dy_m**2
        # each foot: position (x_j, y_j) and its weights x_j/Lx**2, y_j/Ly**2 in N_j
        self._feet_w = tuple((fx, fy, fx / lx2, fy / ly2) for fx, fy in self._feet)
        # error tolerances atol + rtol*scale; positions and angles have fixed scales
        pos_t, ang_t = atol + rtol * p.a1_m, atol + rtol * 1.0
        self._sc_fixed = [pos_t, pos_t, ang_t, 0.0, 0.0, 0.0, ang_t, 0.0, ang_t, 0.0]
        if any(y[IVX : IW + 1]):
            self._stick = False
            self._needs_resolve = False
            self._dref = self._body_twist(y)
            self._normalise_dref()

    # ------------------------------------------------------------------ public API

    @property
    def t_s(self) -> float:
        """Current time."""
        return self._t

    @property
    def mode(self) -> PlanarMode:
        """Current contact mode."""
        return PlanarMode.STICK if self._stick else PlanarMode.SLIP

    @property
    def state(self) -> PlanarState:
        """The current state."""
        y = self._y
        return PlanarState(
            self._t, y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9], self.mode
        )

    def normal_forces(self) -> tuple[float, float, float, float]:
        """The four feet's normal forces now (front-left, front-right, rear-left, rear-right)."""
        if self._stick:
            _w, n = self._stick_load(self._y)
        else:
            _dy, n = self._slip_rhs(self._y)
        return n

    def advance(self, dt_s: float, duty1: float, duty2: float = 0.0) -> PlanarState:
        """Integrate over ``dt_s`` seconds with the motors at the two duties (signed, [-1, 1])."""
        if not 0.0 <= dt_s < math.inf:
            raise UsageError(f"advance: dt_s must be finite and >= 0, got {dt_s}")
        d1, d2 = check_duty(duty1), check_duty(duty2)
        if d1 != self._d1 or d2 != self._d2:
            self._d1, self._d2 = d1, d2
            self._torque1 = d1 * self.params.M0_n_m
            self._torque2 = d2 * self.params.M0_n_m
            self._k1 = None
            if self._stick:
                self._needs_resolve = True
        self._integrate(self._t + dt_s)
        return self.state

    def run(
        self, duration_s: float, duty1: float, duty2: float = 0.0, rate_hz: float = 100.0
    ) -> PlanarTrajectory:
        """Advance for ``duration_s`` and sample at ``rate_hz`` (first sample: the start)."""
        if not (rate_hz > 0.0 and duration_s >= 0.0):
            raise UsageError("run: rate_hz must be > 0 and duration_s >= 0")
        tr = PlanarTrajectory()
        n = round(duration_s * rate_hz)
        t0 = self._t
        self._sample(tr)
        for i in range(1, n + 1):
            self.advance(t0 + i / rate_hz - self._t, duty1, duty2)
            self._sample(tr)
        return tr

    # ------------------------------------------------------------------ physics

    def _sample(self, tr: PlanarTrajectory) -> None:
        y = self._y
        tr.t_s.append(self._t)
        tr.x_m.append(float(y[IX]))
        tr.y_m.append(float(y[IY]))
        tr.theta_rad.append(float(y[ITH]))
        tr.phi1_rad.append(float(y[IP1]))
        tr.phi2_rad.append(float(y[IP2]))
        tr.mode.append(self.mode)

    def _body_twist(self, y: Vec) -> tuple[float, float, float]:
        c, s = math.cos(y[ITH]), math.sin(y[ITH])
        return (c * y[IVX] + s * y[IVY], -s * y[IVX] + c * y[IVY], float(y[IW]))

    def _normalise_dref(self) -> None:
        ux, uy, w = self._dref
        speed = max(math.hypot(ux - w * fy, uy + w * fx) for fx, fy in self._feet)
        if speed > 0.0:
            self._dref = (ux / speed, uy / speed, w / speed)

    def _affine(self, y: Vec, w: float) -> tuple[Row, Row, Row, Row, Row, Row, Row, Row]:
        """Px, Py, Lz, Fz, Mx, My and the two wheel equations, affine in q (6 coefficients).

        Each is a list ``[c_ax, c_ay, c_eps, c_phi1'', c_phi2'', c_const]`` of plain floats
        (the horizontal momentum, yaw and tilting balances and the wheels' eq. (1)/(5) rows of
        the module docstring). ``w`` is the yaw rate in the body's equations (0 in stick).
        """
        (m0, m1, m2, a1, a2, g, cx, cy, hc, p1x, p1y, h1, p2x, p2y, h2, ic) = self._consts
        ph1, om1, ph2, om2 = y[IP1], y[IO1], y[IP2], y[IO2]
        s1, c1, s2, c2 = math.sin(ph1), math.cos(ph1), math.sin(ph2), math.cos(ph2)
        w2 = w * w
        # body-frame accelerations of the case (0) and the two wheel masses (1, 2): ax_i and
        # ay_i are (ax + extra) - eps*ry_i - w**2*rx_i etc., vertical g + z''; written out
        # entry by entry below as the sums over the three masses (q-independent parts *c)
        rx0, ry0, z0 = cx, cy, hc
        axc0, ayc0, vc0 = -w2 * rx0, -w2 * ry0, g
        rx1, ry1, z1 = p1x + a1 * s1, p1y, h1 - a1 * c1
        a1c1, a1s1 = a1 * c1, a1 * s1
        zdc1 = a1c1 * om1 * om1
        axc1, ayc1, vc1 = -a1s1 * om1 * om1 - w2 * rx1, 2.0 * w * a1c1 * om1 - w2 * ry1, zdc1 + g
        rx2, ry2, z2 = p2x, p2y + a2 * s2, h2 - a2 * c2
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
            ic + m0 * (rx0 * rx0 + ry0 * ry0) + m1 * (rx1 * rx1 + ry1 * ry1)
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
        k = self._k_damp
        torque1 = self._torque1 - k * om1
        torque2 = self._torque2 - k * om2
        # m_k a_k (t_k . acc_k) - (M_k - m_k g a_k sin phi_k) = 0, acc_k's vertical part is zdd
        ma1, ma2 = m1 * a1, m2 * a2
        e1 = [
            ma1 * c1,
            0.0,
            -ma1 * c1 * ry1,
            ma1 * (c1 * a1c1 + s1 * a1s1),
            0.0,
            ma1 * (c1 * axc1 + s1 * zdc1) - (torque1 - m1 * g * a1s1),
        ]
        e2 = [
            0.0,
            ma2 * c2,
            ma2 * c2 * rx2,
            0.0,
            ma2 * (c2 * a2c2 + s2 * a2s2),
            ma2 * (c2 * ayc2 + s2 * zdc2) - (torque2 - m2 * g * a2s2),
        ]
        return px, py, lz, fz, mx, my, e1, e2

    def _slip_rhs(self, y: Vec) -> tuple[Vec, tuple[float, float, float, float]]:
        """Slip: friction ``-mu*N_j*s_j`` on every foot, q from the 5x5 system (module doc)."""
        w = y[IW]
        px, py, lz, fz, mx, my, e1, e2 = self._affine(y, w)
        th = y[ITH]
        c, s = math.cos(th), math.sin(th)
        vxw, vyw = y[IVX], y[IVY]
        ux, uy = c * vxw + s * vyw, -s * vxw + c * vyw
        drx, dry, drw = self._dref
        vr = self._v_reg
        # N_j = Fz/4 + x_j*My/Lx**2 + y_j*Mx/Ly**2, so sum_j k_j N_j needs three weights
        sx_f = sx_x = sx_y = sy_f = sy_x = sy_y = tz_f = tz_x = tz_y = 0.0
        for fx, fy, gx, gy in self._feet_w:
            vx = ux - w * fy + vr * (drx - drw * fy)
            vy = uy + w * fx + vr * (dry + drw * fx)
            sp = math.hypot(vx, vy)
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
        mu = self._mu
        sx_f, sy_f, tz_f = 0.25 * mu * sx_f, 0.25 * mu * sy_f, 0.25 * mu * tz_f
        sx_x, sy_x, tz_x = mu * sx_x, mu * sy_x, mu * tz_x
        sx_y, sy_y, tz_y = mu * sx_y, mu * sy_y, mu * tz_y
        r0 = [a + sx_f * f + sx_x * b + sx_y * d for a, f, b, d in zip(px, fz, my, mx, strict=True)]
        r1 = [a + sy_f * f + sy_x * b + sy_y * d for a, f, b, d in zip(py, fz, my, mx, strict=True)]
        r2 = [a + tz_f * f + tz_x * b + tz_y * d for a, f, b, d in zip(lz, fz, my, mx, strict=True)]
        # block structure: wheel 1's row has no ay, phi2'' terms and wheel 2's no ax, phi1'';
        # solve each for its wheel's acceleration (coefficient m_k a_k**2 > 0) and substitute,
        # leaving a 3x3 system in (ax, ay, eps)
        i1, i2 = 1.0 / e1[_P1], 1.0 / e2[_P2]
        b1x, b1e, b1c = e1[_AX] * i1, e1[_EPS] * i1, e1[_C] * i1  # phi1'' = -(b1x ax + ...)
        b2y, b2e, b2c = e2[_AY] * i2, e2[_EPS] * i2, e2[_C] * i2
        rows = [
            (
                r[0] - r[3] * b1x,
                r[1] - r[4] * b2y,
                r[2] - r[3] * b1e - r[4] * b2e,
                r[5] - r[3] * b1c - r[4] * b2c,
            )
            for r in (r0, r1, r2)
        ]
        q0, q1, q2 = _solve3(rows[0], rows[1], rows[2])
        q = [q0, q1, q2, -(b1x * q0 + b1e * q2 + b1c), -(b2y * q1 + b2e * q2 + b2c)]
        q0, q1, q2, q3, q4 = q
        dy = [vxw, vyw, w, c * q0 - s * q1, s * q0 + c * q1, q2, y[IO1], q3, y[IO2], q4]
        return dy, self._normals_at(fz, mx, my, q)

    def _normals_at(self, fz: Row, mx: Row, my: Row, q: Row) -> tuple[float, float, float, float]:
        """The four N_j (linear law of the module docstring) at the accelerations ``q``."""
        q0, q1, q2, q3, q4 = q
        ffz = fz[0] * q0 + fz[1] * q1 + fz[2] * q2 + fz[3] * q3 + fz[4] * q4 + fz[5]
        fmx = mx[0] * q0 + mx[1] * q1 + mx[2] * q2 + mx[3] * q3 + mx[4] * q4 + mx[5]
        fmy = my[0] * q0 + my[1] * q1 + my[2] * q2 + my[3] * q3 + my[4] * q4 + my[5]
        n = [0.25 * ffz + gx * fmy + gy * fmx for _fx, _fy, gx, gy in self._feet_w]
        return n[0], n[1], n[2], n[3]

    def _stick_pdd(self, y: Vec) -> tuple[float, float]:
        """Wheel accelerations with the case at rest: eq. (1) for a fixed axle."""
        k = self._k_damp
        t1 = self._torque1 - k * y[IO1] - self._mga1 * math.sin(y[IP1])
        t2 = self._torque2 - k * y[IO2] - self._mga2 * math.sin(y[IP2])
        return t1 / self._j1, t2 / self._j2

    def _stick_rhs(self, y: Vec) -> Vec:
        p1, p2 = self._stick_pdd(y)
        return [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, y[IO1], p1, y[IO2], p2]

    def _stick_load(
        self, y: Vec
    ) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """Required friction wrench (Px, Py, Lz) and the normal forces with the body at rest."""
        px, py, lz, fz, mx, my, _e1, _e2 = self._affine(y, 0.0)
        p1, p2 = self._stick_pdd(y)
        q = [0.0, 0.0, 0.0, p1, p2]
        wr = (
            px[3] * p1 + px[4] * p2 + px[5],
            py[3] * p1 + py[4] * p2 + py[5],
            lz[3] * p1 + lz[4] * p2 + lz[5],
        )
        return wr, self._normals_at(fz, mx, my, q)

    def gauge(
        self, wrench: tuple[float, float, float], normals: tuple[float, float, float, float]
    ) -> tuple[float, tuple[float, float, float]]:
        """``(gamma, d)``: the load factor of ``wrench`` on the friction set and its twist.

        Stick is feasible iff gamma <= 1. ``d`` (with ``d.w = 1``) minimises the friction power
        ``sum_j mu*N_j*|v_j(d)|``; Weiszfeld/IRLS iterations from the last minimiser. Each
        iterate's power is an upper bound of the minimum, so gamma is approached from below.
        """
        wx, wy, wz = wrench
        mu = self.params.mu
        r2 = self._r_feet**2
        if wx == 0.0 and wy == 0.0 and wz == 0.0:
            return 0.0, self._gauge_d or (1.0, 0.0, 0.0)
        if mu == 0.0:
            return math.inf, (wx, wy, wz / r2)
        d = self._gauge_d
        if d is None or d[0] * wx + d[1] * wy + d[2] * wz <= 0.0:
            d = (wx, wy, wz / r2)
        h_old = math.inf
        h = math.inf
        for _ in range(200):
            g00 = g11 = g22 = g02 = g12 = 0.0
            for (fx, fy), n in zip(self._feet, normals, strict=True):
                ux = d[0] - fy * d[2]
                uy = d[1] + fx * d[2]
                cj = (
                    mu
                    * n
                    / max(math.hypot(ux, uy), 1e-14 * math.sqrt(d[0] ** 2 + d[1] ** 2 + 1e-30))
                )
                g00 += cj
                g11 += cj
                g22 += cj * (fx * fx + fy * fy)
                g02 -= cj * fy
                g12 += cj * fx
            dn = _solve3((g00, 0.0, g02, -wx), (0.0, g11, g12, -wy), (g02, g12, g22, -wz))
            dw = dn[0] * wx + dn[1] * wy + dn[2] * wz
            d = (dn[0] / dw, dn[1] / dw, dn[2] / dw)
            h = sum(
                mu * n * math.hypot(d[0] - fy * d[2], d[1] + fx * d[2])
                for (fx, fy), n in zip(self._feet, normals, strict=True)
            )
            if h_old - h <= 1e-14 * h:
                break
            h_old = h
        self._gauge_d = d
        return 1.0 / h, d

    def _stick_sigma(self, y: Vec) -> tuple[float, tuple[float, float, float]]:
        wr, n = self._stick_load(y)
        self._check_lift(n)
        gam, d = self.gauge(wr, n)
        return 1.0 - gam, d

    def _check_lift(self, n: tuple[float, float, float, float]) -> None:
        low = min(n)
        self.min_normal_n = min(self.min_normal_n, low)
        if low <= 0.0:
            raise ModelError(
                f"t = {self._t:.6f} s: a foot's normal force reached {low:.3g} N "
                "(lift-off; not modelled)"
            )

    # ------------------------------------------------------------------ integration

    def _rhs(self, y: Vec) -> Vec:
        if self._stick:
            return self._stick_rhs(y)
        return self._slip_rhs(y)[0]

    def _step(self, y: Vec, h: float, k1: Vec) -> tuple[Vec, Vec, float]:
        """One Dormand-Prince 5(4) step on plain float lists: (y5, k7 = f(y5), error norm)."""
        f = self._rhs
        z = zip
        k2 = f([u + h * (A21 * a) for u, a in z(y, k1)])
        k3 = f([u + h * (A31 * a + A32 * b) for u, a, b in z(y, k1, k2)])
        k4 = f([u + h * (A41 * a + A42 * b + A43 * c) for u, a, b, c in z(y, k1, k2, k3)])
        k5 = f(
            [
                u + h * (A51 * a + A52 * b + A53 * c + A54 * d)
                for u, a, b, c, d in z(y, k1, k2, k3, k4)
            ]
        )
        k6 = f(
            [
                u + h * (A61 * a + A62 * b + A63 * c + A64 * d + A65 * e)
                for u, a, b, c, d, e in z(y, k1, k2, k3, k4, k5)
            ]
        )
        y5 = [
            u + h * (B1 * a + B3 * c + B4 * d + B5 * e + B6 * g)
            for u, a, c, d, e, g in z(y, k1, k3, k4, k5, k6)
        ]
        k7 = f(y5)
        vsc = math.hypot(y[IVX], y[IVY]) + self._xi * abs(y[IO1])
        tol = self._atol
        rt = self._rtol
        sc = self._sc_fixed
        sc[IVX] = sc[IVY] = tol + rt * vsc
        sc[IW] = tol + rt * (vsc / self._r_feet)
        sc[IO1] = tol + rt * (abs(y[IO1]) + 1.0)
        sc[IO2] = tol + rt * (abs(y[IO2]) + 1.0)
        err = max(
            [
                abs(h * (E1 * a + E3 * c + E4 * d + E5 * e + E6 * g + E7 * o)) / t
                for a, c, d, e, g, o, t in z(k1, k3, k4, k5, k6, k7, sc)
            ]
        )
        if self._stick:
            y5[: IW + 1] = y[: IW + 1]  # the body does not move at all
        return y5, k7, err

    def _twist_world(self, y: Vec) -> tuple[float, float, float]:
        return (float(y[IVX]), float(y[IVY]), float(y[IW]) * self._r_feet)

    def _resolve_at_rest(self) -> None:
        """Decide the mode of a body at rest: stick if the friction set holds the load."""
        sig, d = self._stick_sigma(self._y)
        if sig >= 0.0:
            if not self._stick:
                self.transition_count += 1
            self._stick = True
        else:
            self._start_slide(d)
        self._k1 = None
        self._needs_resolve = False

    def _start_slide(self, d: tuple[float, float, float]) -> None:
        self._stick = False
        self._dref = (-d[0], -d[1], -d[2])
        self._normalise_dref()
        self._y[IVX : IW + 1] = _REST
        self.transition_count += 1
        self._k1 = None

    def _ref_world(self) -> tuple[float, float, float]:
        c, s = math.cos(self._y[ITH]), math.sin(self._y[ITH])
        bx, by, bw = self._dref
        return (c * bx - s * by, s * bx + c * by, bw * self._r_feet)

    def _integrate(self, t_end: float) -> None:
        n_fresh = 0
        while self._t < t_end:
            if self._needs_resolve:
                self._resolve_at_rest()
            y = self._y
            if self._k1 is None:
                self._k1 = self._rhs(y)
            k1 = self._k1
            if t_end - self._t <= 1e-15 * max(1.0, abs(self._t)):
                self._t = t_end
                break
            h = min(self._h, t_end - self._t, self._h_max)
            if self.transition_count != self._burst_n0:
                if self._t - self._burst_t0 > 1e-3:
                    self._burst_t0, self._burst_n0 = self._t, self.transition_count
                elif self.transition_count - self._burst_n0 > 1000:
                    raise ModelError(
                        f"t = {self._t:.6f} s: more than 1000 mode changes within 1 ms (Zeno)"
                    )
            y5, k7, err = self._step(y, h, k1)
            self.steps += 1
            if self._max_steps is not None and self.steps > self._max_steps:
                raise ModelError(
                    f"t = {self._t:.6f} s: more than {self._max_steps} steps (a foot pivoting: "
                    "the one-foot-sticking mode is not modelled, its regularisation is stiff)"
                )
            if not math.isfinite(err) or err > 1.0:
                self.rejected += 1
                fac = 0.2 if not math.isfinite(err) else max(0.2, 0.9 * err**-0.2)
                self._h = h * fac
                if self._h < 1e-14:
                    raise ModelError(f"t = {self._t:.6f} s: step size underflow")
                continue
            self._h = min(self._h_max, h * min(5.0, 0.9 * max(err, 1e-10) ** -0.2))
            if self._stick:
                sig_end, _d = self._stick_sigma(y5)
                if sig_end < 0.0:
                    hs = self._locate(y, k1, h, self._sig_of)
                    y5, _k7, _e = self._step(y, hs, k1)
                    self._accept(y5, hs, None)
                    _s, d = self._stick_sigma(y5)
                    self._start_slide(d)
                    n_fresh = 0
                    continue
                self._accept(y5, h, k7)
                continue
            ref = (
                self._ref_world()
                if n_fresh == 0 and not any(y[IVX : IW + 1])
                else self._twist_world(y)
            )
            g_end = _dot(self._twist_world(y5), ref)
            if g_end <= 0.0:
                if not any(y[IVX : IW + 1]):
                    # the slide does not develop in this step: shorter steps, else a graze
                    self._h = h / 8.0
                    if self._h < 1e-9:
                        self._stick = True
                        self._y[IVX : IW + 1] = _REST
                        self._k1 = None
                        self._h = 1e-4
                        self.transition_count += 1
                    continue

                def g_of(yy: Vec, ref: tuple[float, float, float] = ref) -> float:
                    return _dot(self._twist_world(yy), ref)

                hs = self._locate(y, k1, h, g_of)
                y5, _k7, _e = self._step(y, hs, k1)
                _dy, n = self._slip_rhs(y5)
                self._check_lift(n)
                self._accept(y5, hs, None)
                tw = self._twist_world(self._y)
                rn = math.sqrt(_dot(ref, ref))
                along = _dot(tw, ref) / rn
                perp = math.sqrt(max(0.0, _dot(tw, tw) - along * along))
                self.max_capture_m_s = max(self.max_capture_m_s, perp)
                self._y[IVX : IW + 1] = _REST
                self._needs_resolve = True
                n_fresh = 0
                continue
            _dy, n = self._slip_rhs(y5)
            self._check_lift(n)
            self._accept(y5, h, k7)
            n_fresh += 1
            speed = self._max_foot_speed(self._y)
            if speed < self._v_cap and n_fresh > 1 and self._holds_at_rest():
                # velocity-threshold capture: the regularised friction would only let the twist
                # decay exponentially; the body is put at rest and the cone decides
                self.max_capture_m_s = max(self.max_capture_m_s, speed)
                self.captures += 1
                self._y[IVX : IW + 1] = _REST
                self._needs_resolve = True
                n_fresh = 0

    def _holds_at_rest(self) -> bool:
        yy = self._y.copy()
        yy[IVX : IW + 1] = _REST
        return self._stick_sigma(yy)[0] >= 0.0

    def _max_foot_speed(self, y: Vec) -> float:
        ux, uy, w = self._body_twist(y)
        return max(math.hypot(ux - w * fy, uy + w * fx) for fx, fy in self._feet)

    def _sig_of(self, yy: Vec) -> float:
        return self._stick_sigma(yy)[0]

    def _accept(self, y5: Vec, h: float, k7: Vec | None) -> None:
        if self._stick:
            self.stick_time_s += h
        self._y = y5
        self._t += h
        self._k1 = k7

    def _locate(self, y: Vec, k1: Vec, h: float, g: object) -> float:
        """Illinois regula falsi on the step length for the root of ``g(step(y, hh))``."""
        assert callable(g)
        lo, hi = 0.0, h
        glo = max(float(g(y)), 1e-300)
        ghi = float(g(self._step(y, h, k1)[0]))
        side = 0
        tol = 8.0 * 2.220446049250313e-16 * max(1.0, abs(self._t) + h)
        for _ in range(100):
            if hi - lo <= tol:
                break
            mid = (lo * ghi - hi * glo) / (ghi - glo)
            if not lo < mid < hi:
                mid = 0.5 * (lo + hi)
            gm = float(g(self._step(y, mid, k1)[0]))
            if gm > 0.0:
                lo, glo = mid, gm
                if side == 1:
                    ghi *= 0.5
                side = 1
            else:
                hi, ghi = mid, gm
                if side == -1:
                    glo *= 0.5
                side = -1
        return hi


_REST = (0.0, 0.0, 0.0)  # a body twist at rest, for slice assignment


def _solve3(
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


def _dot(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
