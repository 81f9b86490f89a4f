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
  slides). Friction is linear in N, N is linear in q, so q solves one 5x5 linear system.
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

import numpy as np
import numpy.typing as npt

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

Vec = npt.NDArray[np.float64]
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
        y = np.array(
            [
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
            ],
            dtype=np.float64,
        )
        if not np.all(np.isfinite(y)) or not math.isfinite(st.t_s):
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
        if not (np.all(y[IVX : IW + 1] == 0.0)):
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
        y = [float(v) for v in self._y]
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

    def _affine(self, y: Vec, w: float) -> tuple[Vec, Vec, Vec, Vec, Vec, Vec, Vec, Vec]:
        """Px, Py, Lz, Fz, Mx, My and the two wheel equations, affine in q (6 coefficients).

        ``w`` is the yaw rate in the body's equations (0 in stick).
        """
        p = self.params
        g = p.g_m_s2
        ph1, om1, ph2, om2 = float(y[IP1]), float(y[IO1]), float(y[IP2]), float(y[IO2])
        s1, c1, s2, c2 = math.sin(ph1), math.cos(ph1), math.sin(ph2), math.cos(ph2)
        w2 = w * w
        px = np.zeros(6)
        py = np.zeros(6)
        lz = np.zeros(6)
        fz = np.zeros(6)
        mx = np.zeros(6)
        my = np.zeros(6)
        lz[_EPS] = p.Ic_kg_m2
        e1 = np.zeros(6)
        e2 = np.zeros(6)
        # (mass, rho_x, rho_y, z, extra_x, extra_y, zdd) of case, wheel 1, wheel 2
        a1, a2 = p.a1_m, p.a2_m
        ex1 = np.zeros(6)
        ex1[_P1] = a1 * c1
        ex1[_C] = -a1 * s1 * om1 * om1
        ey1 = np.zeros(6)
        ey1[_C] = 2.0 * w * a1 * c1 * om1
        zd1 = np.zeros(6)
        zd1[_P1] = a1 * s1
        zd1[_C] = a1 * c1 * om1 * om1
        ex2 = np.zeros(6)
        ex2[_C] = -2.0 * w * a2 * c2 * om2
        ey2 = np.zeros(6)
        ey2[_P2] = a2 * c2
        ey2[_C] = -a2 * s2 * om2 * om2
        zd2 = np.zeros(6)
        zd2[_P2] = a2 * s2
        zd2[_C] = a2 * c2 * om2 * om2
        zero = np.zeros(6)
        masses = (
            (p.m_case_kg, p.cx_m, p.cy_m, p.hc_m, zero, zero, zero),
            (p.m1_kg, p.p1x_m + a1 * s1, p.p1y_m, p.h1_m - a1 * c1, ex1, ey1, zd1),
            (p.m2_kg, p.p2x_m, p.p2y_m + a2 * s2, p.h2_m - a2 * c2, ex2, ey2, zd2),
        )
        acc: list[tuple[Vec, Vec, Vec]] = []
        for m, rx, ry, z, exx, eyy, zdd in masses:
            ax = exx.copy()
            ax[_AX] += 1.0
            ax[_EPS] -= ry
            ax[_C] -= w2 * rx
            ay = eyy.copy()
            ay[_AY] += 1.0
            ay[_EPS] += rx
            ay[_C] -= w2 * ry
            vert = zdd.copy()
            vert[_C] += g
            px += m * ax
            py += m * ay
            lz += m * (rx * ay - ry * ax)
            fz += m * vert
            mx += m * (ry * vert - z * ay)
            my += m * (rx * vert - z * ax)
            acc.append((ax, ay, vert))
        m1, m2 = p.m1_kg, p.m2_kg
        torque1 = self._d1 * p.M0_n_m - p.k_n_m_s * om1
        torque2 = self._d2 * p.M0_n_m - p.k_n_m_s * om2
        # m_k a_k (t_k . acc_k) - (M_k - m_k g a_k sin phi_k) = 0, acc_k's vertical part is zdd
        e1 = m1 * a1 * (c1 * acc[1][0] + s1 * zd1)
        e1[_C] -= torque1 - m1 * g * a1 * s1
        e2 = m2 * a2 * (c2 * acc[2][1] + s2 * zd2)
        e2[_C] -= torque2 - m2 * g * a2 * s2
        return px, py, lz, fz, mx, my, e1, e2

    def _normals(self, fz: Vec, mx: Vec, my: Vec) -> list[Vec]:
        lx2, ly2 = self._lx * self._lx, self._ly * self._ly
        return [0.25 * fz + (fx / lx2) * my + (fy / ly2) * mx for fx, fy in self._feet]

    def _slip_rhs(self, y: Vec) -> tuple[Vec, tuple[float, float, float, float]]:
        p = self.params
        w = float(y[IW])
        px, py, lz, fz, mx, my, e1, e2 = self._affine(y, w)
        ux, uy, _ = self._body_twist(y)
        drx, dry, drw = self._dref
        vr = self._v_reg
        nj = self._normals(fz, mx, my)
        fx_t = np.zeros(6)
        fy_t = np.zeros(6)
        tz_t = np.zeros(6)
        for (fx, fy), n in zip(self._feet, nj, strict=True):
            vx = ux - w * fy + vr * (drx - drw * fy)
            vy = uy + w * fx + vr * (dry + drw * fx)
            sp = math.hypot(vx, vy)
            sx, sy = vx / sp, vy / sp
            fx_t -= (p.mu * sx) * n
            fy_t -= (p.mu * sy) * n
            tz_t -= (p.mu * (fx * sy - fy * sx)) * n
        rows = np.stack((px - fx_t, py - fy_t, lz - tz_t, e1, e2))
        q = np.linalg.solve(rows[:, :5], -rows[:, 5])
        qa = np.append(q, 1.0)
        c, s = math.cos(y[ITH]), math.sin(y[ITH])
        dy = np.array(
            [
                y[IVX],
                y[IVY],
                y[IW],
                c * q[0] - s * q[1],
                s * q[0] + c * q[1],
                q[2],
                y[IO1],
                q[3],
                y[IO2],
                q[4],
            ]
        )
        nv = tuple(float(v @ qa) for v in nj)
        return dy, (nv[0], nv[1], nv[2], nv[3])

    def _stick_pdd(self, y: Vec) -> tuple[float, float]:
        p = self.params
        ph1, om1, ph2, om2 = float(y[IP1]), float(y[IO1]), float(y[IP2]), float(y[IO2])
        t1 = self._d1 * p.M0_n_m - p.k_n_m_s * om1 - p.m1_kg * p.g_m_s2 * p.a1_m * math.sin(ph1)
        t2 = self._d2 * p.M0_n_m - p.k_n_m_s * om2 - p.m2_kg * p.g_m_s2 * p.a2_m * math.sin(ph2)
        return t1 / (p.m1_kg * p.a1_m**2), t2 / (p.m2_kg * p.a2_m**2)

    def _stick_rhs(self, y: Vec) -> Vec:
        p1, p2 = self._stick_pdd(y)
        dy = np.zeros(10)
        dy[IP1] = y[IO1]
        dy[IO1] = p1
        dy[IP2] = y[IO2]
        dy[IO2] = p2
        return dy

    def _stick_load(
        self, y: Vec
    ) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """Required friction wrench (Px, Py, Lz) and the normal forces with the body at rest."""
        px, py, lz, fz, mx, my, _e1, _e2 = self._affine(y, 0.0)
        p1, p2 = self._stick_pdd(y)
        qa = np.array([0.0, 0.0, 0.0, p1, p2, 1.0])
        nj = self._normals(fz, mx, my)
        n = tuple(float(v @ qa) for v in nj)
        return (float(px @ qa), float(py @ qa), float(lz @ qa)), (n[0], n[1], n[2], n[3])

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
            gm = np.array([[g00, 0.0, g02], [0.0, g11, g12], [g02, g12, g22]])
            dn = np.linalg.solve(gm, np.array([wx, wy, wz]))
            dw = float(dn[0] * wx + dn[1] * wy + dn[2] * wz)
            d = (float(dn[0]) / dw, float(dn[1]) / dw, float(dn[2]) / dw)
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
        f = self._rhs
        k2 = f(y + h * (A21 * k1))
        k3 = f(y + h * (A31 * k1 + A32 * k2))
        k4 = f(y + h * (A41 * k1 + A42 * k2 + A43 * k3))
        k5 = f(y + h * (A51 * k1 + A52 * k2 + A53 * k3 + A54 * k4))
        k6 = f(y + h * (A61 * k1 + A62 * k2 + A63 * k3 + A64 * k4 + A65 * k5))
        y5 = y + h * (B1 * k1 + B3 * k3 + B4 * k4 + B5 * k5 + B6 * k6)
        k7 = f(y5)
        err_v = h * (E1 * k1 + E3 * k3 + E4 * k4 + E5 * k5 + E6 * k6 + E7 * k7)
        sc = np.empty(10)
        a1 = self.params.a1_m
        vsc = math.hypot(float(y[IVX]), float(y[IVY])) + self._xi * abs(float(y[IO1]))
        sc[IX] = sc[IY] = a1
        sc[ITH] = sc[IP1] = sc[IP2] = 1.0
        sc[IVX] = sc[IVY] = vsc
        sc[IW] = vsc / self._r_feet
        sc[IO1] = abs(float(y[IO1])) + 1.0
        sc[IO2] = abs(float(y[IO2])) + 1.0
        err = float(np.max(np.abs(err_v) / (self._atol + self._rtol * sc)))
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
        self._y[IVX : IW + 1] = 0.0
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
                if n_fresh == 0 and not np.any(y[IVX : IW + 1])
                else self._twist_world(y)
            )
            g_end = _dot(self._twist_world(y5), ref)
            if g_end <= 0.0:
                if not np.any(y[IVX : IW + 1]):
                    # the slide does not develop in this step: shorter steps, else a graze
                    self._h = h / 8.0
                    if self._h < 1e-9:
                        self._stick = True
                        self._y[IVX : IW + 1] = 0.0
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
                self._y[IVX : IW + 1] = 0.0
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
                self._y[IVX : IW + 1] = 0.0
                self._needs_resolve = True
                n_fresh = 0

    def _holds_at_rest(self) -> bool:
        yy = self._y.copy()
        yy[IVX : IW + 1] = 0.0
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


def _dot(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
