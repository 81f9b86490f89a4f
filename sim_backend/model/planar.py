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

* friction, pivot (one foot j at rest, the body turning about it): foot j's velocity is held at
  0, the other feet slide along ``sign(omega) * z x (r_i - r_j)``, foot j's friction is unknown;
  the yaw balance about foot j is one linear equation in eps (the wheel rows substituted), the
  momentum rows then give foot j's friction, which must stay within ``mu*N_j``.

Contact events (docs/planar-model.md has the full list): stick -> moving where ``1 - gamma``
crosses 0; pivot -> rest where omega crosses 0, pivot -> slide where foot j's friction reaches
its cone; slide -> rest where the body's twist turns against its direction at the start of the
step (in 1-D exactly the paper's ``v = 0``), slide -> pivot where one foot's velocity does and
the pivot holds there. Roots are located on the step's continuous extension, then by Illinois
regula falsi on the step length; the small rest of the velocity dropped there is recorded as
``max_capture_m_s``. The only approximation of the contact law is the slide's regularisation:
``s_j = (v_j + v_reg*u_j)/max(|v_j + v_reg*u_j|, v_reg)``, u_j the foot's direction when the
slide started, ``v_reg`` = 1e-4 m/s by default (measured effect in the docs).

The step itself runs in C when gcc is at hand (:mod:`.planar_native`); this module's Python step
is the reference.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from eccbridge.errors import UsageError
from sim_backend.model.errors import ModelError

from . import planar_native
from .dopri.tableau import (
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
    dense_weights,
)
from .motor import check_duty
from .planar_params import PlanarParams

Vec = list[float]  # the 10-component state or its derivative, plain floats
Row = list[float]  # coefficients of one equation, affine in q: (ax, ay, eps, phi1'', phi2'', 1)
# indices of the state vector
IX, IY, ITH, IVX, IVY, IW, IP1, IO1, IP2, IO2 = range(10)
_AX, _AY, _EPS, _P1, _P2, _C = range(6)


class PlanarMode(enum.Enum):
    """Contact mode of the body: all feet at rest, all sliding, or turning about one foot."""

    STICK = "stick"
    SLIP = "slip"
    PIVOT = "pivot"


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
        v_reg_m_s: float = 1e-4,
        max_steps: int | None = None,
        native: bool = True,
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
        self._reg_feet: tuple[tuple[float, float], ...] = ((0.0, 0.0),) * 4
        self._gauge_d: tuple[float, float, float] | None = None
        self._k1: Vec | None = None
        self._last_friction_body = (0.0, 0.0)
        self._last_normals = (0.0, 0.0, 0.0, 0.0)
        self._slip_last: tuple[Row, Row, Row, Row] = ([], [], [], [])
        self._stages: Vec = []  # k1, k3, k4, k5, k6 of the last step, flat
        self._full_step: tuple[float, Vec, Vec] = (0.0, [], [])
        self._gauge_foot = -1  # the foot the friction power's minimiser turns about, or -1
        self._pivot = -1  # the foot the body turns about, or -1
        self._pivot_sense = 1.0
        self._pivot_xy = (0.0, 0.0)
        self._n_fresh = 0
        self._graze_pending = False
        self.grazes = 0
        self.pivots = 0
        self.pivot_time_s = 0.0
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
        self._pivot_sums = self._pivot_tables()
        # error tolerances atol + rtol*scale; positions and angles have fixed scales
        pos_t, ang_t = atol + rtol * p.a1_m, atol + rtol * 1.0
        self._sc_fixed = [pos_t, pos_t, ang_t, 0.0, 0.0, 0.0, ang_t, 0.0, ang_t, 0.0]
        lib = planar_native.library() if native else None
        self._native = planar_native.NativeStep(lib, self) if lib is not None else None
        if any(y[IVX : IW + 1]):
            self._stick = False
            self._needs_resolve = False
            self._set_dref(self._body_twist(y))

    # ------------------------------------------------------------------ public API

    @property
    def t_s(self) -> float:
        """Current time."""
        return self._t

    @property
    def mode(self) -> PlanarMode:
        """Current contact mode."""
        if self._stick:
            return PlanarMode.STICK
        return PlanarMode.PIVOT if self._pivot >= 0 else PlanarMode.SLIP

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
        elif self._pivot >= 0:
            n = self._pivot_solve(self._y, self._pivot, self._pivot_sense)[3]
        else:
            _dy, n = self._slip_rhs(self._y)
        return n

    def contact_forces(self) -> tuple[float, float, float]:
        """``(N, Fx, Fy)``: the total normal force and the total friction force in world axes.

        The friction is what the horizontal momentum balance requires of the floor (eq. 1's
        first line in the plane), so it holds in every contact mode.
        """
        y = self._y
        if self._stick:
            (px, py, _lz), n = self._stick_load(y)
        else:
            n = self.normal_forces()
            px, py = self._last_friction_body
        c, s = math.cos(y[ITH]), math.sin(y[ITH])
        return sum(n), c * px - s * py, s * px + c * py

    def advance(
        self, dt_s: float, duty1: float, duty2: float = 0.0, *, max_steps: int | None = None
    ) -> PlanarState:
        """Integrate over ``dt_s`` seconds with the motors at the two duties (signed, [-1, 1]).

        ``max_steps`` bounds this advance's integrator steps (a real-time caller's budget);
        beyond it, or beyond the rig's own ``max_steps`` in total, a :class:`ModelError`.
        """
        if not 0.0 <= dt_s < math.inf:
            raise UsageError(f"advance: dt_s must be finite and >= 0, got {dt_s}")
        if max_steps is not None and max_steps < 1:
            raise UsageError(f"advance: max_steps must be >= 1, got {max_steps}")
        d1, d2 = check_duty(duty1), check_duty(duty2)
        if d1 != self._d1 or d2 != self._d2:
            self._d1, self._d2 = d1, d2
            self._torque1 = d1 * self.params.M0_n_m
            self._torque2 = d2 * self.params.M0_n_m
            self._k1 = None
            if self._stick:
                self._needs_resolve = True
        self._integrate(self._t + dt_s, max_steps)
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

    def _set_dref(
        self,
        dref: tuple[float, float, float],
        foot: int = -1,
        foot_dir: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        """Remember the slide's direction: the twist ``dref`` (body axes) and, per foot, the
        unit direction of its velocity in it, times v_reg (the regularisation's offsets).

        ``foot`` (at rest in ``dref``, leaving a pivot) slides along ``foot_dir`` instead.
        """
        ux, uy, w = dref
        speed = max(math.hypot(ux - w * fy, uy + w * fx) for fx, fy in self._feet)
        if speed > 0.0:
            ux, uy, w = ux / speed, uy / speed, w / speed
        self._dref = (ux, uy, w)
        vr = self._v_reg
        offsets = []
        for i, (fx, fy) in enumerate(self._feet):
            vx, vy = foot_dir if i == foot else (ux - w * fy, uy + w * fx)
            sp = math.hypot(vx, vy)
            offsets.append((vr * vx / sp, vr * vy / sp) if sp > 0.0 else (0.0, 0.0))
        self._reg_feet = tuple(offsets)
        if self._native is not None:
            self._native.set_regularisation(self._reg_feet)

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

    def _slip_normals(self, y: Vec) -> tuple[float, float, float, float]:
        """Slip: the normal forces at ``y`` (in C when built)."""
        if self._native is None:
            return self._slip_rhs(y)[1]
        out = self._native_contact(y)
        self._last_friction_body = (out[6], out[7])
        return out[0], out[1], out[2], out[3]

    def _slip_rhs(self, y: Vec) -> tuple[Vec, tuple[float, float, float, float]]:
        """Slip: the derivative and the normal forces (which the stages do not need)."""
        dy = self._slip_dy(y)
        fz, mx, my, q = self._slip_last
        return dy, self._normals_at(fz, mx, my, q)

    def _slip_dy(self, y: Vec) -> Vec:
        """Slip: friction ``-mu*N_j*s_j`` on every foot, q from the 5x5 system (module doc)."""
        w = y[IW]
        px, py, lz, fz, mx, my, e1, e2 = self._affine(y, w)
        th = y[ITH]
        c, s = math.cos(th), math.sin(th)
        vxw, vyw = y[IVX], y[IVY]
        ux, uy = c * vxw + s * vyw, -s * vxw + c * vyw
        vr = self._v_reg
        # N_j = Fz/4 + x_j*My/Lx**2 + y_j*Mx/Ly**2, so sum_j k_j N_j needs three weights
        sx_f = sx_x = sx_y = sy_f = sy_x = sy_y = tz_f = tz_x = tz_y = 0.0
        for (fx, fy, gx, gy), (ox, oy) in zip(self._feet_w, self._reg_feet, strict=True):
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
        mu = self._mu
        sums = (
            0.25 * mu * sx_f, mu * sx_x, mu * sx_y,
            0.25 * mu * sy_f, mu * sy_x, mu * sy_y,
            0.25 * mu * tz_f, mu * tz_x, mu * tz_y,
        )  # fmt: skip
        r0, r1, r2 = _friction_rows(px, py, lz, fz, mx, my, sums)
        # leaving a 3x3 system in (ax, ay, eps) once the wheel rows are substituted
        b1x, b1e, b1c, b2y, b2e, b2c = _wheel_elimination(e1, e2)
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
        q3, q4 = -(b1x * q0 + b1e * q2 + b1c), -(b2y * q1 + b2e * q2 + b2c)
        q = [q0, q1, q2, q3, q4]
        self._slip_last = (fz, mx, my, q)
        self._last_friction_body = (_row_at(px, q), _row_at(py, q))
        return [vxw, vyw, w, c * q0 - s * q1, s * q0 + c * q1, q2, y[IO1], q3, y[IO2], q4]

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
        # the minimiser may be a turn about one foot (a kink of h, where Weiszfeld's iteration
        # converges slowly): the four pivot twists with d.w = 1, evaluated exactly, first
        h_piv, d_piv, foot = math.inf, (0.0, 0.0, 0.0), -1
        for j, (jx, jy) in enumerate(self._feet):
            dw = jy * wx - jx * wy + wz
            if dw == 0.0:
                continue
            om = 1.0 / dw
            hj = abs(om) * sum(
                mu * n * math.hypot(fx - jx, fy - jy)
                for (fx, fy), n in zip(self._feet, normals, strict=True)
            )
            if hj < h_piv:
                h_piv, d_piv, foot = hj, (om * jy, -om * jx, om), j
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
            # converged, or creeping towards the best pivot (which is then the minimiser); a
            # relative 1e-11 in gamma moves a located stick -> slip event by ~1e-12 s
            if h_old - h <= 1e-11 * h or h - h_piv <= 1e-11 * h_piv:
                break
            h_old = h
        self._gauge_d = d  # the warm start stays off the kinks, where its weights blow up
        self._gauge_foot = -1
        if h_piv <= h * (1.0 + 1e-9):
            h, d = h_piv, d_piv
            self._gauge_foot = foot
        return 1.0 / h, d

    def _surely_holds(
        self, wrench: tuple[float, float, float], n: tuple[float, float, float, float]
    ) -> bool:
        """A cheap certificate that the body at rest stays at rest, far from the cone's edge.

        The weighted least-norm friction distribution (``f_j = mu*N_j*B_j^T lambda``, one 3x3
        solve) carries the load; if every foot needs under 98 % of its cone, gamma is at most
        that, so the exact gauge (Weiszfeld's iteration) is only needed near the edge.
        """
        wx, wy, wz = wrench
        mu = self._mu
        g00 = g22 = g02 = g12 = 0.0
        for (fx, fy), nj in zip(self._feet, n, strict=True):
            cj = mu * nj
            g00 += cj
            g22 += cj * (fx * fx + fy * fy)
            g02 -= cj * fy
            g12 += cj * fx
        if g00 <= 0.0:
            return False
        lam = _solve3((g00, 0.0, g02, -wx), (0.0, g00, g12, -wy), (g02, g12, g22, -wz))
        worst = max(math.hypot(lam[0] - fy * lam[2], lam[1] + fx * lam[2]) for fx, fy in self._feet)
        return worst < 0.98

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

    # ------------------------------------------------------------------ pivot

    def _pivot_tables(self) -> tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]:
        """Per pivot foot j and sense (+, -): the other feet's friction sums of :meth:`_slip_rhs`.

        Turning about foot j at rate w, foot i moves along ``sign(w) * z x (r_i - r_j)``: its
        direction is fixed in the body, so the weighted sums are constants.
        """
        mu = self._mu
        tables = []
        for jx, jy in self._feet:
            per_sense = []
            for sense in (1.0, -1.0):
                acc = [0.0] * 9
                for fx, fy, gx, gy in self._feet_w:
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

    def _pivot_solve(
        self, y: Vec, j: int, sense: float
    ) -> tuple[Vec, float, float, tuple[float, float, float, float]]:
        """Turning about foot j: ``(dy, f_jx, f_jy, N)``, foot j's friction in body axes.

        Foot j's velocity is held at 0, so O moves on a circle about it:
        ``(ax, ay) = eps*(r_jy, -r_jx) + w**2*(r_jx, r_jy)``. The other feet slide with
        ``-mu*N_i*s_i``; foot j's friction is unknown. The yaw balance about foot j holds no
        unknown friction, so with the wheel rows substituted it is one linear equation in eps;
        the two momentum rows then give foot j's friction.
        """
        w = y[IW]
        px, py, lz, fz, mx, my, e1, e2 = self._affine(y, w)
        sums = self._pivot_sums[j][0 if sense > 0.0 else 1]
        r0, r1, r2 = _friction_rows(px, py, lz, fz, mx, my, sums)
        jx, jy = self._feet[j]
        rr = [c2 - jx * c1 + jy * c0 for c0, c1, c2 in zip(r0, r1, r2, strict=True)]
        b1x, b1e, b1c, b2y, b2e, b2c = _wheel_elimination(e1, e2)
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
        c, s = math.cos(th), math.sin(th)
        dy = [y[IVX], y[IVY], w, c * q0 - s * q1, s * q0 + c * q1, eps, y[IO1], q3, y[IO2], q4]
        self._last_friction_body = (_row_at(px, q), _row_at(py, q))
        return dy, _row_at(r0, q), _row_at(r1, q), self._normals_at(fz, mx, my, q)

    def _pivot_margin(self, y: Vec, j: int, sense: float) -> float:
        """``mu*N_j - |f_j|``: >= 0 while foot j's friction can hold it (in C when built)."""
        if self._native is not None and j == self._pivot and sense == self._pivot_sense:
            out = self._native_contact(y)
            self._last_normals = (out[0], out[1], out[2], out[3])
            return self._mu * out[j] - math.hypot(out[4], out[5])
        _dy, fx, fy, n = self._pivot_solve(y, j, sense)
        self._last_normals = n
        return self._mu * n[j] - math.hypot(fx, fy)

    def _native_contact(self, y: Vec) -> list[float]:
        """The C model's contact values at ``y`` in the current mode (see NativeStep.contact)."""
        assert self._native is not None
        self._native.sync(self)
        out = self._native.contact(y)
        if out is None:
            raise ModelError("planar model: singular equations of motion")
        return out

    def _pivot_rhs(self, y: Vec) -> Vec:
        return self._pivot_solve(y, self._pivot, self._pivot_sense)[0]

    def _pin_to_pivot(self, y: Vec) -> None:
        """Put O and its velocity where the pivot foot's rest demands (no drift of that foot)."""
        jx, jy = self._feet[self._pivot]
        th, w = y[ITH], y[IW]
        c, s = math.cos(th), math.sin(th)
        rx, ry = c * jx - s * jy, s * jx + c * jy
        y[IX] = self._pivot_xy[0] - rx
        y[IY] = self._pivot_xy[1] - ry
        y[IVX] = w * ry
        y[IVY] = -w * rx

    def _start_pivot(self, j: int, sense: float) -> None:
        y = self._y
        jx, jy = self._feet[j]
        c, s = math.cos(y[ITH]), math.sin(y[ITH])
        self._pivot_xy = (y[IX] + c * jx - s * jy, y[IY] + s * jx + c * jy)
        self._stick = False
        self._pivot = j
        self._pivot_sense = sense
        self._pin_to_pivot(y)
        self.pivots += 1
        self.transition_count += 1
        self._k1 = None

    def _pivot_holds(self, y: Vec, j: int, sense: float) -> bool:
        """Whether turning about foot j in sense ``sense`` is consistent at ``y``.

        Foot j's friction within its cone and, from rest, the yaw acceleration in that sense.
        """
        dy, fx, fy, n = self._pivot_solve(y, j, sense)
        if self._mu * n[j] < math.hypot(fx, fy):
            return False
        return y[IW] * sense > 0.0 or dy[IW] * sense > 0.0

    def _foot_world_velocity(self, y: Vec, fx: float, fy: float) -> tuple[float, float]:
        c, s = math.cos(y[ITH]), math.sin(y[ITH])
        w = y[IW]
        return y[IVX] - w * (s * fx + c * fy), y[IVY] + w * (c * fx - s * fy)

    # ------------------------------------------------------------------ integration

    def _rhs(self, y: Vec) -> Vec:
        if self._stick:
            return self._stick_rhs(y)
        if self._pivot >= 0:
            return self._pivot_rhs(y)
        return self._slip_dy(y)

    def _step(self, y: Vec, h: float, k1: Vec) -> tuple[Vec, Vec, float]:
        """One Dormand-Prince 5(4) step: (y5, k7 = f(y5), error norm); in C when built."""
        nat = self._native
        if nat is not None:
            nat.sync(self)
            out = nat.step(y, h, k1)
            if out is None:
                raise ModelError("planar model: singular equations of motion")
            y5, k7, err, self._stages = out
            return y5, k7, err
        return self._py_step(y, h, k1)

    def _py_step(self, y: Vec, h: float, k1: Vec) -> tuple[Vec, Vec, float]:
        """One Dormand-Prince 5(4) step on plain float lists: (y5, k7 = f(y5), error norm)."""
        f = (
            self._stick_rhs
            if self._stick
            else self._pivot_rhs
            if self._pivot >= 0
            else self._slip_dy
        )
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
        self._stages = k1 + k3 + k4 + k5 + k6
        if self._stick:
            y5[: IW + 1] = y[: IW + 1]  # the body does not move at all
        elif self._pivot >= 0:
            self._pin_to_pivot(y5)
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
        return y5, k7, err

    def _twist_world(self, y: Vec) -> tuple[float, float, float]:
        return (float(y[IVX]), float(y[IVY]), float(y[IW]) * self._r_feet)

    def _resolve_at_rest(self) -> None:
        """Decide the mode of a body at rest: stick if the friction set holds the load.

        Otherwise the motion starts along the friction power's minimiser ``-d``: a turn about
        one foot when the minimiser is such a pivot and foot j's friction can hold it, else a
        slide of all four feet.
        """
        self._pivot = -1
        sig, d = self._stick_sigma(self._y)
        if sig > 0.0:
            if not self._stick:
                self.transition_count += 1
            self._stick = True
            self._k1 = None
            self._needs_resolve = False
        else:
            self._start_moving(d)

    def _start_moving(self, d: tuple[float, float, float]) -> None:
        """Leave rest along ``-d``, the friction power's minimiser (see _resolve_at_rest).

        Called without a second look at the cone after a located stick -> slip event: the
        gauge's last digits depend on its warm start, and a body that does not really move
        is caught by the graze rule instead.
        """
        y = self._y
        self._pivot = -1
        foot = self._gauge_foot
        if foot >= 0:
            sense = -1.0 if d[2] > 0.0 else 1.0
            if self._pivot_holds(y, foot, sense):
                self._start_pivot(foot, sense)
            else:
                _dy, fx, fy, _n = self._pivot_solve(y, foot, sense)
                self._start_slide((-d[0], -d[1], -d[2]), foot, (fx, fy))
        else:
            self._start_slide((-d[0], -d[1], -d[2]))
        self._k1 = None
        self._needs_resolve = False

    def _start_slide(
        self,
        dref: tuple[float, float, float],
        foot: int = -1,
        foot_friction: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        """Slip with the regularising twist ``dref`` (body axes), the twist unchanged.

        A foot at rest in ``dref`` (leaving a pivot) gets a sliding direction opposite to the
        friction it had, so that its friction is continuous.
        """
        self._stick = False
        self._pivot = -1
        self._set_dref(dref, foot, (-foot_friction[0], -foot_friction[1]))
        self.transition_count += 1
        self._k1 = None

    def _ref_world(self) -> tuple[float, float, float]:
        c, s = math.cos(self._y[ITH]), math.sin(self._y[ITH])
        bx, by, bw = self._dref
        return (c * bx - s * by, s * bx + c * by, bw * self._r_feet)

    def _to_rest(self) -> None:
        self._y[IVX : IW + 1] = _REST
        self._pivot = -1
        self._needs_resolve = True

    def _integrate(self, t_end: float, budget: int | None = None) -> None:
        self._n_fresh = 0
        limit = self._max_steps
        if budget is not None:
            limit = self.steps + budget if limit is None else min(limit, self.steps + budget)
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
            self._full_step = (h, self._stages, k7)
            self.steps += 1
            if limit is not None and self.steps > limit:
                raise ModelError(
                    f"t = {self._t:.6f} s: the integrator's step limit was reached "
                    f"({self.steps} steps)"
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
                self._after_stick_step(y, k1, h, y5, k7)
            elif self._pivot >= 0:
                self._after_pivot_step(y, k1, h, y5, k7)
            else:
                self._after_slip_step(y, k1, h, y5, k7)

    def _not_developing(self, h: float) -> None:
        """A motion from rest that reverses within its first step: shorter first steps (a very
        short slide), and below 1 ns a graze: the body sticks for 0.1 ms more without the
        stick -> slip event and the mode is decided again (near the cone's boundary the
        accelerations vanish, and their sense is round-off)."""
        self._h = h / 8.0
        if self._h >= 1e-9:
            return
        self._stick = True
        self._to_rest()
        self._needs_resolve = False
        self._graze_pending = True
        self.grazes += 1
        self._k1 = None
        self._h = 1e-4
        self.transition_count += 1

    def _after_stick_step(self, y: Vec, k1: Vec, h: float, y5: Vec, k7: Vec) -> None:
        if self._graze_pending:
            self._graze_pending = False
            self._accept(y5, h, k7)
            self._needs_resolve = True
            return
        wr, n = self._stick_load(y5)
        self._check_lift(n)
        if self._surely_holds(wr, n) or self.gauge(wr, n)[0] <= 1.0:
            self._accept(y5, h, k7)
            return
        hs = self._locate(y, k1, h, self._sig_of)
        y5, _k7, _e = self._step(y, hs, k1)
        self._accept(y5, hs, None)
        _sig, d = self._stick_sigma(self._y)
        self._start_moving(d)
        self._n_fresh = 0

    def _after_pivot_step(self, y: Vec, k1: Vec, h: float, y5: Vec, k7: Vec) -> None:
        """Events of a turn about one foot: the turn stops (w = 0) or the foot breaks loose."""
        j, sense = self._pivot, self._pivot_sense
        turning = y5[IW] * sense > 0.0
        holds = self._pivot_margin(y5, j, sense) >= 0.0
        if turning and holds:
            self._check_lift(self._last_normals)
            self._accept(y5, h, k7)
            self._n_fresh += 1
            return
        if not turning and y[IW] == 0.0:
            self._not_developing(h)  # the turn from rest does not develop in this step
            return
        candidates: list[tuple[float, str]] = []
        if not turning:

            def g_turn(yy: Vec) -> float:
                return yy[IW] * sense

            candidates.append((self._locate(y, k1, h, g_turn), "rest"))
        if not holds:

            def g_hold(yy: Vec) -> float:
                return self._pivot_margin(yy, j, sense)

            candidates.append((self._locate(y, k1, h, g_hold), "slide"))
        hs, what = min(candidates)
        y5, _k7, _e = self._step(y, hs, k1)
        _dy, fx, fy, n = self._pivot_solve(y5, j, sense)
        self._check_lift(n)
        self._accept(y5, hs, None)
        self._n_fresh = 0
        if what == "rest":
            self.max_capture_m_s = max(self.max_capture_m_s, abs(self._y[IW]) * self._r_feet)
            self._to_rest()
        else:
            self._start_slide(self._body_twist(self._y), j, (fx, fy))

    def _after_slip_step(self, y: Vec, k1: Vec, h: float, y5: Vec, k7: Vec) -> None:
        """Events of a slide: the body comes to rest, or one foot does (then it may pivot)."""
        at_rest = not any(y[IVX : IW + 1])
        ref = self._ref_world() if self._n_fresh == 0 and at_rest else self._twist_world(y)
        body_stops = _dot(self._twist_world(y5), ref) <= 0.0
        if body_stops and at_rest:
            self._not_developing(h)  # the slide from rest does not develop in this step
            return
        # each foot's velocity against its velocity at the step's start; a foot slower than
        # v_reg is in the regularised band, where the velocity-threshold capture acts instead
        vr = self._v_reg
        foot_refs = [self._foot_world_velocity(y, fx, fy) for fx, fy in self._feet]
        feet_stop = []
        for i, (fx, fy) in enumerate(self._feet):
            rx, ry = foot_refs[i]
            if rx * rx + ry * ry <= vr * vr:
                continue
            vx, vy = self._foot_world_velocity(y5, fx, fy)
            if vx * rx + vy * ry <= 0.0:
                feet_stop.append(i)
        if not body_stops and not feet_stop:
            self._check_lift(self._slip_normals(y5))
            self._accept(y5, h, k7)
            self._n_fresh += 1
            self._capture_slow_feet()
            return
        candidates: list[tuple[float, int]] = []
        if body_stops:

            def g_body(yy: Vec) -> float:
                return _dot(self._twist_world(yy), ref)

            candidates.append((self._locate(y, k1, h, g_body), -1))
        for i in feet_stop:
            fx, fy = self._feet[i]
            rx, ry = foot_refs[i]

            def g_foot(
                yy: Vec, fx: float = fx, fy: float = fy, rx: float = rx, ry: float = ry
            ) -> float:
                vx, vy = self._foot_world_velocity(yy, fx, fy)
                return vx * rx + vy * ry

            candidates.append((self._locate(y, k1, h, g_foot), i))
        hs, which = min(candidates)
        if body_stops and which != -1 and candidates[0][0] <= hs * (1.0 + 1e-9):
            which = -1  # a tie: the whole body stops (all feet at once, as in 1-D)
        y5, _k7, _e = self._step(y, hs, k1)
        self._check_lift(self._slip_normals(y5))
        self._accept(y5, hs, None)
        self._n_fresh = 0
        if which == -1:
            tw = self._twist_world(self._y)
            rn = math.sqrt(_dot(ref, ref))
            along = _dot(tw, ref) / rn
            perp = math.sqrt(max(0.0, _dot(tw, tw) - along * along))
            self.max_capture_m_s = max(self.max_capture_m_s, perp)
            self._to_rest()
            return
        self._try_pivot(which)

    def _try_pivot(self, i: int) -> bool:
        """Foot i has (nearly) stopped: turn about it if its friction holds it there."""
        y = self._y
        w = y[IW]
        if w == 0.0:
            return False
        sense = 1.0 if w > 0.0 else -1.0
        fx, fy = self._feet[i]
        trial = y.copy()
        c, s = math.cos(y[ITH]), math.sin(y[ITH])
        rx, ry = c * fx - s * fy, s * fx + c * fy
        trial[IVX], trial[IVY] = w * ry, -w * rx
        if not self._pivot_holds(trial, i, sense):
            return False
        vx, vy = self._foot_world_velocity(y, fx, fy)
        self.max_capture_m_s = max(self.max_capture_m_s, math.hypot(vx, vy))
        self._start_pivot(i, sense)
        return True

    def _capture_slow_feet(self) -> None:
        """Velocity-threshold capture: inside the regularised band (``|v_j + v_reg*u_j| <
        v_reg``, where friction grows linearly with speed) a held foot would only creep; it, or
        the whole body, is put at rest and the friction cone decides."""
        if self._n_fresh <= 1:
            return
        ux, uy, w = self._body_twist(self._y)
        vr = self._v_reg
        speeds: list[float] = []
        banded: list[bool] = []
        for (fx, fy), (ox, oy) in zip(self._feet, self._reg_feet, strict=True):
            vx, vy = ux - w * fy, uy + w * fx
            speeds.append(math.hypot(vx, vy))
            banded.append(math.hypot(vx + ox, vy + oy) < vr)
        if not any(banded):
            return
        if max(speeds) < 2.0 * vr and self._holds_at_rest():
            self.max_capture_m_s = max(self.max_capture_m_s, max(speeds))
            self.captures += 1
            self._to_rest()
            self._n_fresh = 0
            return
        for i in sorted(range(4), key=speeds.__getitem__):
            if banded[i] and self._try_pivot(i):
                self.captures += 1
                self._n_fresh = 0
                return

    def _holds_at_rest(self) -> bool:
        yy = self._y.copy()
        yy[IVX : IW + 1] = _REST
        return self._stick_sigma(yy)[0] >= 0.0

    def _sig_of(self, yy: Vec) -> float:
        return self._stick_sigma(yy)[0]

    def _accept(self, y5: Vec, h: float, k7: Vec | None) -> None:
        if self._stick:
            self.stick_time_s += h
        elif self._pivot >= 0:
            self.pivot_time_s += h
        self._y = y5
        self._t += h
        self._k1 = k7

    def _dense(self, y: Vec, tau: float) -> Vec:
        """The full step's continuous extension (Shampine's, 4th order) at ``t + tau``."""
        h, st, k7 = self._full_step
        w1, w3, w4, w5, w6, w7 = dense_weights(tau / h)
        out = [
            u
            + h
            * (
                w1 * st[i]
                + w3 * st[10 + i]
                + w4 * st[20 + i]
                + w5 * st[30 + i]
                + w6 * st[40 + i]
                + w7 * k7[i]
            )
            for i, u in enumerate(y)
        ]
        if self._pivot >= 0:
            self._pin_to_pivot(out)
        return out

    def _locate(self, y: Vec, k1: Vec, h: float, g: Callable[[Vec], float]) -> float:
        """The step length at which ``g(step(y, hh))`` crosses 0 (g > 0 at 0, <= 0 at ``h``).

        First the root of g on the full step's continuous extension (no Runge-Kutta steps),
        then Illinois regula falsi with real steps in a bracket of 1e-6*h around it (the whole
        step if that does not bracket). Returns a length just past the root, within a few ulps.
        """
        lo, hi = 0.0, h
        glo = max(float(g(y)), 1e-300)
        ghi = float(g(self._step(y, h, k1)[0]))
        gb = min(ghi, float(g(self._dense(y, h))))
        if gb <= 0.0:
            _a, _ga, b, _gb = _illinois(
                lambda tau: float(g(self._dense(y, tau))), 0.0, glo, h, gb, 1e-9 * h, 60
            )
            d = 1e-6 * h
            for edge in (max(lo, b - d), min(hi, b + d)):
                if lo < edge < hi:
                    ge = float(g(self._step(y, edge, k1)[0]))
                    if ge > 0.0:
                        lo, glo = edge, ge
                    else:
                        hi, ghi = edge, ge
                        break
        tol = 8.0 * 2.220446049250313e-16 * max(1.0, abs(self._t) + h)
        _lo, _glo, hi, _ghi = _illinois(
            lambda hh: float(g(self._step(y, hh, k1)[0])), lo, glo, hi, ghi, tol, 100
        )
        return hi


_REST = (0.0, 0.0, 0.0)  # a body twist at rest, for slice assignment


def _friction_rows(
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


def _wheel_elimination(e1: Row, e2: Row) -> tuple[float, float, float, float, float, float]:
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


def _illinois(
    f: Callable[[float], float],
    lo: float,
    flo: float,
    hi: float,
    fhi: float,
    width: float,
    iterations: int,
) -> tuple[float, float, float, float]:
    """Illinois regula falsi on ``[lo, hi]`` with ``f(lo) > 0 >= f(hi)``, until the bracket is
    at most ``width`` wide: the final ``(lo, f(lo), hi, f(hi))``."""
    side = 0
    for _ in range(iterations):
        if hi - lo <= width:
            break
        mid = (lo * fhi - hi * flo) / (fhi - flo)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        fm = f(mid)
        if fm > 0.0:
            lo, flo = mid, fm
            if side == 1:
                fhi *= 0.5
            side = 1
        else:
            hi, fhi = mid, fm
            if side == -1:
                flo *= 0.5
            side = -1
    return lo, flo, hi, fhi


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


def _row_at(row: Row, q: Row) -> float:
    """The value of an affine row (6 coefficients) at the accelerations ``q``."""
    return row[0] * q[0] + row[1] * q[1] + row[2] * q[2] + row[3] * q[3] + row[4] * q[4] + row[5]


def _dot(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
