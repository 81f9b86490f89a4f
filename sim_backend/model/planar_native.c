/* The planar model's engine in C: a whole advance (steps, event location, mode changes).
 *
 * A port, function by function and in the same order of evaluation, of the Python engine:
 *   1. the integrator core     sim_backend/model/dopri/ (step, dense output, PI control,
 *                              Illinois, event location on the step length)
 *   2. the equations           sim_backend/model/planar_equations.py (paper eqs. 1, 2, 4, 5)
 *   3. the friction gauge      sim_backend/model/planar_gauge.py
 *   4. the contact modes       sim_backend/model/planar_contact.py (PlanarEngine)
 * The Python is the reference and the fallback; tests/test_planar_native.py holds the two to
 * the same mode sequence and to tight tolerances. The constants come from Python's
 * PlanarConstants (planar_constants.py), field for field; the run's state lives in PlanarRun,
 * which Python reads. Errors (singular equations, lift-off, limits) end the advance with a
 * code, the time and a value, from which Python words the ModelError.
 */
#include <math.h>
#include <setjmp.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* ------------------------------------------------------------------ shared structs */

typedef struct {
    double m0, m1, m2, a1, a2, g, cx, cy, hc, p1x, p1y, h1, p2x, p2y, h2, ic;
    double mu, k_damp, m0_torque, mga1, mga2, j1, j2;
    double feet[4][2];
    double feet_w[4][4]; /* x_j, y_j, x_j/Lx^2, y_j/Ly^2 */
    double pivot_sums[4][2][9];
    double r_feet, xi, v_reg, atol, rtol, sc_pos, sc_ang, max_step_s;
} PlanarConstants;

typedef struct {
    const PlanarConstants *c;
    /* the arguments of planar_advance that seldom change, set by Python when they do (a
     * foreign call from Python costs more with every argument) */
    double req_duty1, req_duty2;
    int64_t req_budget;
    double t, y[10], k1[10];
    double h, err_old; /* the step-size controller */
    double duty1, duty2, torque1, torque2;
    double pivot_sense, pivot_x, pivot_y;
    double dref[3], offsets[4][2], warm[3];
    double burst_t0, pivot_time_s, stick_time_s, max_capture_m_s, min_normal_n;
    double error_t, error_value;
    int64_t burst_n0, captures, grazes, pivots, transition_count, steps, rejected, max_steps;
    int32_t k1_valid, mode, needs_resolve, pivot, warm_valid, gauge_foot, n_fresh;
    int32_t graze_pending, error;
} PlanarRun;

enum { STICK = 0, SLIP = 1, PIVOT = 2 }; /* PlanarMode */
enum { E_OK, E_SINGULAR, E_SINGULAR_PIVOT, E_LIFT_OFF, E_STEP_LIMIT, E_ZENO, E_UNDERFLOW };
enum { IX, IY, ITH, IVX, IVY, IW, IP1, IO1, IP2, IO2, N };

#define EPS 2.220446049250313e-16
#define ZENO_CHANGES 1000

typedef struct {
    const PlanarConstants *c;
    PlanarRun *r;
    jmp_buf jb;
} Ctx;

static void fail(Ctx *X, int code, double value)
{
    X->r->error = code;
    X->r->error_t = X->r->t;
    X->r->error_value = value;
    longjmp(X->jb, 1);
}

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* ================================================================== 2. equations */

/* rows: px, py, lz, fz, mx, my, e1, e2; each [ax, ay, eps, phi1'', phi2'', const] */
static void affine_rows(const PlanarConstants *c, double torque1, double torque2, const double *y,
                        double w, double r[8][6])
{
    double m0 = c->m0, m1 = c->m1, m2 = c->m2, a1 = c->a1, a2 = c->a2, g = c->g;
    double ph1 = y[IP1], om1 = y[IO1], ph2 = y[IP2], om2 = y[IO2];
    double s1 = sin(ph1), c1 = cos(ph1), s2 = sin(ph2), c2 = cos(ph2);
    double w2 = w * w;
    double rx0 = c->cx, ry0 = c->cy, z0 = c->hc;
    double axc0 = -w2 * rx0, ayc0 = -w2 * ry0, vc0 = g;
    double rx1 = c->p1x + a1 * s1, ry1 = c->p1y, z1 = c->h1 - a1 * c1;
    double a1c1 = a1 * c1, a1s1 = a1 * s1;
    double zdc1 = a1c1 * om1 * om1;
    double axc1 = -a1s1 * om1 * om1 - w2 * rx1, ayc1 = 2.0 * w * a1c1 * om1 - w2 * ry1,
           vc1 = zdc1 + g;
    double rx2 = c->p2x, ry2 = c->p2y + a2 * s2, z2 = c->h2 - a2 * c2;
    double a2c2 = a2 * c2, a2s2 = a2 * s2;
    double zdc2 = a2c2 * om2 * om2;
    double axc2 = -2.0 * w * a2c2 * om2 - w2 * rx2, ayc2 = -a2s2 * om2 * om2 - w2 * ry2,
           vc2 = zdc2 + g;
    double mtot = m0 + m1 + m2;
    double srx = m0 * rx0 + m1 * rx1 + m2 * rx2;
    double sry = m0 * ry0 + m1 * ry1 + m2 * ry2;
    double sz = m0 * z0 + m1 * z1 + m2 * z2;
    double *px = r[0], *py = r[1], *lz = r[2], *fz = r[3], *mx = r[4], *my = r[5], *e1 = r[6],
           *e2 = r[7];
    px[0] = mtot; px[1] = 0.0; px[2] = -sry; px[3] = m1 * a1c1; px[4] = 0.0;
    px[5] = m0 * axc0 + m1 * axc1 + m2 * axc2;
    py[0] = 0.0; py[1] = mtot; py[2] = srx; py[3] = 0.0; py[4] = m2 * a2c2;
    py[5] = m0 * ayc0 + m1 * ayc1 + m2 * ayc2;
    lz[0] = -sry; lz[1] = srx;
    lz[2] = c->ic + m0 * (rx0 * rx0 + ry0 * ry0) + m1 * (rx1 * rx1 + ry1 * ry1)
            + m2 * (rx2 * rx2 + ry2 * ry2);
    lz[3] = -m1 * ry1 * a1c1; lz[4] = m2 * rx2 * a2c2;
    lz[5] = m0 * (rx0 * ayc0 - ry0 * axc0) + m1 * (rx1 * ayc1 - ry1 * axc1)
            + m2 * (rx2 * ayc2 - ry2 * axc2);
    fz[0] = 0.0; fz[1] = 0.0; fz[2] = 0.0; fz[3] = m1 * a1s1; fz[4] = m2 * a2s2;
    fz[5] = m0 * vc0 + m1 * vc1 + m2 * vc2;
    mx[0] = 0.0; mx[1] = -sz; mx[2] = -(m0 * z0 * rx0 + m1 * z1 * rx1 + m2 * z2 * rx2);
    mx[3] = m1 * ry1 * a1s1; mx[4] = m2 * (ry2 * a2s2 - z2 * a2c2);
    mx[5] = m0 * (ry0 * vc0 - z0 * ayc0) + m1 * (ry1 * vc1 - z1 * ayc1)
            + m2 * (ry2 * vc2 - z2 * ayc2);
    my[0] = -sz; my[1] = 0.0; my[2] = m0 * z0 * ry0 + m1 * z1 * ry1 + m2 * z2 * ry2;
    my[3] = m1 * (rx1 * a1s1 - z1 * a1c1); my[4] = m2 * rx2 * a2s2;
    my[5] = m0 * (rx0 * vc0 - z0 * axc0) + m1 * (rx1 * vc1 - z1 * axc1)
            + m2 * (rx2 * vc2 - z2 * axc2);
    double motor1 = torque1 - c->k_damp * om1; /* eq. (4) with a signed duty */
    double motor2 = torque2 - c->k_damp * om2;
    double ma1 = m1 * a1, ma2 = m2 * a2;
    e1[0] = ma1 * c1; e1[1] = 0.0; e1[2] = -ma1 * c1 * ry1; e1[3] = ma1 * (c1 * a1c1 + s1 * a1s1);
    e1[4] = 0.0; e1[5] = ma1 * (c1 * axc1 + s1 * zdc1) - (motor1 - m1 * g * a1s1);
    e2[0] = 0.0; e2[1] = ma2 * c2; e2[2] = ma2 * c2 * rx2; e2[3] = 0.0;
    e2[4] = ma2 * (c2 * a2c2 + s2 * a2s2);
    e2[5] = ma2 * (c2 * ayc2 + s2 * zdc2) - (motor2 - m2 * g * a2s2);
}

static void friction_rows(double r[8][6], const double *sums, double rr[3][6])
{
    for (int i = 0; i < 6; i++) {
        rr[0][i] = r[0][i] + sums[0] * r[3][i] + sums[1] * r[5][i] + sums[2] * r[4][i];
        rr[1][i] = r[1][i] + sums[3] * r[3][i] + sums[4] * r[5][i] + sums[5] * r[4][i];
        rr[2][i] = r[2][i] + sums[6] * r[3][i] + sums[7] * r[5][i] + sums[8] * r[4][i];
    }
}

/* b1x, b1e, b1c, b2y, b2e, b2c: phi1'' = -(b1x*ax + b1e*eps + b1c), phi2'' likewise */
static void wheel_elimination(double r[8][6], double *b)
{
    double i1 = 1.0 / r[6][3], i2 = 1.0 / r[7][4];
    b[0] = r[6][0] * i1; b[1] = r[6][2] * i1; b[2] = r[6][5] * i1;
    b[3] = r[7][1] * i2; b[4] = r[7][2] * i2; b[5] = r[7][5] * i2;
}

/* q with sum_k r_i[k]*q_k + r_i[3] = 0, Cramer's rule */
static void solve3(Ctx *X, const double *r0, const double *r1, const double *r2, double *x)
{
    double a00 = r0[0], a01 = r0[1], a02 = r0[2], b0 = r0[3];
    double a10 = r1[0], a11 = r1[1], a12 = r1[2], b1 = r1[3];
    double a20 = r2[0], a21 = r2[1], a22 = r2[2], b2 = r2[3];
    double c00 = a11 * a22 - a12 * a21;
    double c01 = a12 * a20 - a10 * a22;
    double c02 = a10 * a21 - a11 * a20;
    double det = a00 * c00 + a01 * c01 + a02 * c02;
    if (det == 0.0 || !isfinite(det))
        fail(X, E_SINGULAR, det);
    double inv = -1.0 / det;
    x[0] = (b0 * c00 + a01 * (b2 * a12 - b1 * a22) + a02 * (b1 * a21 - b2 * a11)) * inv;
    x[1] = (a00 * (b1 * a22 - b2 * a12) + b0 * c01 + a02 * (b2 * a10 - b1 * a20)) * inv;
    x[2] = (a00 * (b2 * a11 - b1 * a21) + a01 * (b1 * a20 - b2 * a10) + b0 * c02) * inv;
}

static double row_at(const double *row, const double *q)
{
    return row[0] * q[0] + row[1] * q[1] + row[2] * q[2] + row[3] * q[3] + row[4] * q[4] + row[5];
}

/* What a slip or pivot evaluation yields besides the derivative (Contact in Python). */
typedef struct {
    double r[8][6];
    double q[5];
} Contact;

static void contact_normals(const PlanarConstants *c, const Contact *ct, double *n)
{
    const double *fz = ct->r[3], *mx = ct->r[4], *my = ct->r[5], *q = ct->q;
    double ffz = fz[0] * q[0] + fz[1] * q[1] + fz[2] * q[2] + fz[3] * q[3] + fz[4] * q[4] + fz[5];
    double fmx = mx[0] * q[0] + mx[1] * q[1] + mx[2] * q[2] + mx[3] * q[3] + mx[4] * q[4] + mx[5];
    double fmy = my[0] * q[0] + my[1] * q[1] + my[2] * q[2] + my[3] * q[3] + my[4] * q[4] + my[5];
    for (int j = 0; j < 4; j++)
        n[j] = 0.25 * ffz + c->feet_w[j][2] * fmy + c->feet_w[j][3] * fmx;
}

static void slip_solve(Ctx *X, const double *y, double *dy, Contact *ct)
{
    const PlanarConstants *c = X->c;
    const PlanarRun *R = X->r;
    double w = y[IW];
    affine_rows(c, R->torque1, R->torque2, y, w, ct->r);
    double th = y[ITH];
    double cs = cos(th), sn = sin(th);
    double vxw = y[IVX], vyw = y[IVY];
    double ux = cs * vxw + sn * vyw, uy = -sn * vxw + cs * vyw;
    double vr = c->v_reg;
    double sx_f = 0, sx_x = 0, sx_y = 0, sy_f = 0, sy_x = 0, sy_y = 0, tz_f = 0, tz_x = 0,
           tz_y = 0;
    for (int j = 0; j < 4; j++) {
        double fx = c->feet_w[j][0], fy = c->feet_w[j][1], gx = c->feet_w[j][2],
               gy = c->feet_w[j][3];
        double vx = ux - w * fy + R->offsets[j][0];
        double vy = uy + w * fx + R->offsets[j][1];
        double sp = fmax(hypot(vx, vy), vr);
        double sx = vx / sp, sy = vy / sp;
        double tz = fx * sy - fy * sx;
        sx_f += sx; sx_x += sx * gx; sx_y += sx * gy;
        sy_f += sy; sy_x += sy * gx; sy_y += sy * gy;
        tz_f += tz; tz_x += tz * gx; tz_y += tz * gy;
    }
    double mu = c->mu;
    double sums[9] = {0.25 * mu * sx_f, mu * sx_x, mu * sx_y, 0.25 * mu * sy_f, mu * sy_x,
                      mu * sy_y, 0.25 * mu * tz_f, mu * tz_x, mu * tz_y};
    double rr[3][6], b[6], rows[3][4];
    friction_rows(ct->r, sums, rr);
    wheel_elimination(ct->r, b);
    for (int k = 0; k < 3; k++) {
        const double *q = rr[k];
        rows[k][0] = q[0] - q[3] * b[0];
        rows[k][1] = q[1] - q[4] * b[3];
        rows[k][2] = q[2] - q[3] * b[1] - q[4] * b[4];
        rows[k][3] = q[5] - q[3] * b[2] - q[4] * b[5];
    }
    double x[3];
    solve3(X, rows[0], rows[1], rows[2], x);
    double q0 = x[0], q1 = x[1], q2 = x[2];
    double q3 = -(b[0] * q0 + b[1] * q2 + b[2]), q4 = -(b[3] * q1 + b[4] * q2 + b[5]);
    ct->q[0] = q0; ct->q[1] = q1; ct->q[2] = q2; ct->q[3] = q3; ct->q[4] = q4;
    dy[0] = vxw; dy[1] = vyw; dy[2] = w;
    dy[3] = cs * q0 - sn * q1; dy[4] = sn * q0 + cs * q1; dy[5] = q2;
    dy[6] = y[IO1]; dy[7] = q3; dy[8] = y[IO2]; dy[9] = q4;
}

/* Turning about foot j: dy, foot j's friction fj (body axes), the contact. */
static void pivot_solve(Ctx *X, const double *y, int j, double sense, double *dy, double *fj,
                        Contact *ct)
{
    const PlanarConstants *c = X->c;
    double w = y[IW];
    affine_rows(c, X->r->torque1, X->r->torque2, y, w, ct->r);
    double rr3[3][6], rr[6], b[6];
    friction_rows(ct->r, c->pivot_sums[j][sense > 0.0 ? 0 : 1], rr3);
    double jx = c->feet_w[j][0], jy = c->feet_w[j][1];
    for (int i = 0; i < 6; i++)
        rr[i] = rr3[2][i] - jx * rr3[1][i] + jy * rr3[0][i];
    wheel_elimination(ct->r, b);
    double w2 = w * w;
    double ax_k = jy, ax_c = w2 * jx;
    double ay_k = -jx, ay_c = w2 * jy;
    double p1_k = -(b[0] * ax_k + b[1]), p1_c = -(b[0] * ax_c + b[2]);
    double p2_k = -(b[3] * ay_k + b[4]), p2_c = -(b[3] * ay_c + b[5]);
    double den = rr[0] * ax_k + rr[1] * ay_k + rr[2] + rr[3] * p1_k + rr[4] * p2_k;
    double num = rr[0] * ax_c + rr[1] * ay_c + rr[3] * p1_c + rr[4] * p2_c + rr[5];
    if (den == 0.0 || !isfinite(den))
        fail(X, E_SINGULAR_PIVOT, den);
    double eps = -num / den;
    double *q = ct->q;
    q[0] = ax_k * eps + ax_c; q[1] = ay_k * eps + ay_c; q[2] = eps;
    q[3] = p1_k * eps + p1_c; q[4] = p2_k * eps + p2_c;
    double th = y[ITH];
    double cs = cos(th), sn = sin(th);
    dy[0] = y[IVX]; dy[1] = y[IVY]; dy[2] = w;
    dy[3] = cs * q[0] - sn * q[1]; dy[4] = sn * q[0] + cs * q[1]; dy[5] = eps;
    dy[6] = y[IO1]; dy[7] = q[3]; dy[8] = y[IO2]; dy[9] = q[4];
    fj[0] = row_at(rr3[0], q);
    fj[1] = row_at(rr3[1], q);
}

static void stick_wheel_accelerations(const PlanarConstants *c, const PlanarRun *R,
                                      const double *y, double *p1, double *p2)
{
    double k = c->k_damp;
    double t1 = R->torque1 - k * y[IO1] - c->mga1 * sin(y[IP1]);
    double t2 = R->torque2 - k * y[IO2] - c->mga2 * sin(y[IP2]);
    *p1 = t1 / c->j1;
    *p2 = t2 / c->j2;
}

static void stick_deriv(Ctx *X, const double *y, double *dy)
{
    double p1, p2;
    stick_wheel_accelerations(X->c, X->r, y, &p1, &p2);
    for (int i = 0; i < 6; i++)
        dy[i] = 0.0;
    dy[6] = y[IO1]; dy[7] = p1; dy[8] = y[IO2]; dy[9] = p2;
}

/* Required friction wrench (Px, Py, Lz) and the normal forces with the body at rest. */
static void stick_load(Ctx *X, const double *y, double *wr, double *n)
{
    Contact ct;
    affine_rows(X->c, X->r->torque1, X->r->torque2, y, 0.0, ct.r);
    double p1, p2;
    stick_wheel_accelerations(X->c, X->r, y, &p1, &p2);
    ct.q[0] = 0.0; ct.q[1] = 0.0; ct.q[2] = 0.0; ct.q[3] = p1; ct.q[4] = p2;
    for (int k = 0; k < 3; k++)
        wr[k] = ct.r[k][3] * p1 + ct.r[k][4] * p2 + ct.r[k][5];
    contact_normals(X->c, &ct, n);
}

static void body_twist(const double *y, double *tw)
{
    double cs = cos(y[ITH]), sn = sin(y[ITH]);
    tw[0] = cs * y[IVX] + sn * y[IVY];
    tw[1] = -sn * y[IVX] + cs * y[IVY];
    tw[2] = y[IW];
}

static void foot_world_velocity(const double *y, double fx, double fy, double *vx, double *vy)
{
    double cs = cos(y[ITH]), sn = sin(y[ITH]);
    double w = y[IW];
    *vx = y[IVX] - w * (sn * fx + cs * fy);
    *vy = y[IVY] + w * (cs * fx - sn * fy);
}

static void pin_to_pivot(const PlanarConstants *c, double *y, int j, double pivot_x,
                         double pivot_y)
{
    double jx = c->feet_w[j][0], jy = c->feet_w[j][1];
    double th = y[ITH], w = y[IW];
    double cs = cos(th), sn = sin(th);
    double rx = cs * jx - sn * jy, ry = sn * jx + cs * jy;
    y[IX] = pivot_x - rx;
    y[IY] = pivot_y - ry;
    y[IVX] = w * ry;
    y[IVY] = -w * rx;
}

/* ================================================================== 3. gauge */

/* _minimise_power: gamma of a wrench of order 1, d the minimising twist; `warm` (if
 * warm_valid) the warm start, replaced by the new one; sets gauge_foot */
static double minimise_power(Ctx *X, const double *wr, const double *n, double *warm,
                             int warm_valid, double *d_out)
{
    const PlanarConstants *c = X->c;
    PlanarRun *R = X->r;
    double wx = wr[0], wy = wr[1], wz = wr[2];
    double mu = c->mu;
    double r2 = c->r_feet * c->r_feet;
    double h_piv = INFINITY, d_piv[3] = {0.0, 0.0, 0.0};
    int foot = -1;
    for (int j = 0; j < 4; j++) {
        double jx = c->feet[j][0], jy = c->feet[j][1];
        double dw = jy * wx - jx * wy + wz;
        if (dw == 0.0)
            continue;
        double om = 1.0 / dw;
        double s = 0.0;
        for (int i = 0; i < 4; i++)
            s += mu * n[i] * hypot(c->feet[i][0] - jx, c->feet[i][1] - jy);
        double hj = fabs(om) * s;
        if (hj < h_piv) {
            h_piv = hj; d_piv[0] = om * jy; d_piv[1] = -om * jx; d_piv[2] = om;
            foot = j;
        }
    }
    double d[3];
    if (!warm_valid || warm[0] * wx + warm[1] * wy + warm[2] * wz <= 0.0) {
        d[0] = wx; d[1] = wy; d[2] = wz / r2;
    } else {
        memcpy(d, warm, sizeof d);
    }
    double h_old = INFINITY, h = INFINITY;
    for (int it = 0; it < 200; it++) {
        double g00 = 0, g11 = 0, g22 = 0, g02 = 0, g12 = 0;
        double floor = 1e-14 * sqrt(d[0] * d[0] + d[1] * d[1] + 1e-30);
        for (int i = 0; i < 4; i++) {
            double fx = c->feet[i][0], fy = c->feet[i][1];
            double ux = d[0] - fy * d[2];
            double uy = d[1] + fx * d[2];
            double cj = mu * n[i] / fmax(hypot(ux, uy), floor);
            g00 += cj;
            g11 += cj;
            g22 += cj * (fx * fx + fy * fy);
            g02 -= cj * fy;
            g12 += cj * fx;
        }
        double r0[4] = {g00, 0.0, g02, -wx}, r1[4] = {0.0, g11, g12, -wy},
               rz[4] = {g02, g12, g22, -wz}, dn[3];
        solve3(X, r0, r1, rz, dn);
        double dw = dn[0] * wx + dn[1] * wy + dn[2] * wz;
        if (dw == 0.0 || !isfinite(dw))
            fail(X, E_SINGULAR, dw);
        d[0] = dn[0] / dw; d[1] = dn[1] / dw; d[2] = dn[2] / dw;
        h = 0.0;
        for (int i = 0; i < 4; i++) {
            double fx = c->feet[i][0], fy = c->feet[i][1];
            h += mu * n[i] * hypot(d[0] - fy * d[2], d[1] + fx * d[2]);
        }
        if (h_old - h <= 1e-11 * h || h - h_piv <= 1e-11 * h_piv)
            break;
        h_old = h;
    }
    memcpy(warm, d, sizeof d);
    if (h_piv <= h * (1.0 + 1e-9)) {
        memcpy(d_out, d_piv, sizeof d_piv);
        R->gauge_foot = foot;
        return 1.0 / h_piv;
    }
    memcpy(d_out, d, sizeof d);
    return 1.0 / h;
}

/* gamma of the wrench, d the minimising twist; updates the warm start, sets gauge_foot
 * (planar_gauge.gauge: the minimisation on the wrench scaled by a power of two to order 1) */
static double gauge(Ctx *X, const double *wr, const double *n, double *d_out)
{
    PlanarRun *R = X->r;
    double wx = wr[0], wy = wr[1], wz = wr[2];
    R->gauge_foot = -1;
    if (wx == 0.0 && wy == 0.0 && wz == 0.0) {
        if (R->warm_valid) {
            memcpy(d_out, R->warm, sizeof R->warm);
        } else {
            d_out[0] = 1.0; d_out[1] = 0.0; d_out[2] = 0.0;
        }
        return 0.0;
    }
    if (X->c->mu == 0.0) {
        d_out[0] = wx; d_out[1] = wy; d_out[2] = wz / (X->c->r_feet * X->c->r_feet);
        return INFINITY;
    }
    int e;
    frexp(fmax(fmax(fabs(wx), fabs(wy)), fabs(wz)), &e);
    double scaled[3] = {ldexp(wx, -e), ldexp(wy, -e), ldexp(wz, -e)}, warm[3], d[3];
    for (int i = 0; i < 3; i++)
        warm[i] = ldexp(R->warm[i], e);
    double gam = minimise_power(X, scaled, n, warm, R->warm_valid, d);
    int finite = 1;
    for (int i = 0; i < 3; i++) {
        d_out[i] = ldexp(d[i], -e);
        R->warm[i] = ldexp(warm[i], -e);
        finite &= isfinite(R->warm[i]) != 0;
    }
    R->warm_valid = finite;
    return ldexp(gam, e);
}

static int surely_holds(const PlanarConstants *c, Ctx *X, const double *wr, const double *n)
{
    double mu = c->mu;
    double g00 = 0, g22 = 0, g02 = 0, g12 = 0;
    for (int i = 0; i < 4; i++) {
        double fx = c->feet[i][0], fy = c->feet[i][1];
        double cj = mu * n[i];
        g00 += cj;
        g22 += cj * (fx * fx + fy * fy);
        g02 -= cj * fy;
        g12 += cj * fx;
    }
    if (g00 <= 0.0)
        return 0;
    double r0[4] = {g00, 0.0, g02, -wr[0]}, r1[4] = {0.0, g00, g12, -wr[1]},
           rz[4] = {g02, g12, g22, -wr[2]}, lam[3];
    solve3(X, r0, r1, rz, lam);
    double worst = -INFINITY;
    for (int i = 0; i < 4; i++) {
        double fx = c->feet[i][0], fy = c->feet[i][1];
        double v = hypot(lam[0] - fy * lam[2], lam[1] + fx * lam[2]);
        if (v > worst)
            worst = v;
    }
    return worst < 0.98;
}

/* ================================================================== 1. integrator core */

static const double C2 = 1.0 / 5, C3 = 3.0 / 10, C4 = 4.0 / 5, C5 = 8.0 / 9;
static const double A21 = 1.0 / 5;
static const double A31 = 3.0 / 40, A32 = 9.0 / 40;
static const double A41 = 44.0 / 45, A42 = -56.0 / 15, A43 = 32.0 / 9;
static const double A51 = 19372.0 / 6561, A52 = -25360.0 / 2187, A53 = 64448.0 / 6561,
                    A54 = -212.0 / 729;
static const double A61 = 9017.0 / 3168, A62 = -355.0 / 33, A63 = 46732.0 / 5247,
                    A64 = 49.0 / 176, A65 = -5103.0 / 18656;
static const double B1 = 35.0 / 384, B3 = 500.0 / 1113, B4 = 125.0 / 192, B5 = -2187.0 / 6784,
                    B6 = 11.0 / 84;
static const double E1 = 71.0 / 57600, E3 = -71.0 / 16695, E4 = 71.0 / 1920,
                    E5 = -17253.0 / 339200, E6 = 22.0 / 525, E7 = -1.0 / 40;
/* dense output, rows for stages 1, 3, 4, 5, 6, 7 (tableau.py) */
static const double P[6][4] = {
    {1.0, -8048581381.0 / 2820520608, 8663915743.0 / 2820520608, -12715105075.0 / 11282082432},
    {0.0, 131558114200.0 / 32700410799, -68118460800.0 / 10900136933,
     87487479700.0 / 32700410799},
    {0.0, -1754552775.0 / 470086768, 14199869525.0 / 1410260304, -10690763975.0 / 1880347072},
    {0.0, 127303824393.0 / 49829197408, -318862633887.0 / 49829197408,
     701980252875.0 / 199316789632},
    {0.0, -282668133.0 / 205662961, 2019193451.0 / 616988883, -1453857185.0 / 822651844},
    {0.0, 40617522.0 / 29380423, -110615467.0 / 29380423, 69997945.0 / 29380423},
};

typedef struct {
    double t, h, err;
    double y0[N], y[N];
    double k[6][N]; /* k1, k3, k4, k5, k6, k7 */
    /* the slip or pivot solution at y (from k7's evaluation): the events' normal forces and the
     * pivot foot's friction without a second solve (Python solves again: the same numbers) */
    Contact ct7;
    double fj7[2];
} Step;

/* the right-hand side in the current mode (PlanarEngine.deriv), and the contact of slip or
 * pivot with the pivot foot's friction */
static void deriv_contact(Ctx *X, const double *y, double *dy, Contact *ct, double *fj)
{
    if (X->r->mode == STICK)
        stick_deriv(X, y, dy);
    else if (X->r->mode == PIVOT)
        pivot_solve(X, y, X->r->pivot, X->r->pivot_sense, dy, fj, ct);
    else
        slip_solve(X, y, dy, ct);
}

static void deriv(Ctx *X, const double *y, double *dy)
{
    Contact ct;
    double fj[2];
    deriv_contact(X, y, dy, &ct, fj);
}

static void project(Ctx *X, double *y)
{
    if (X->r->mode == PIVOT)
        pin_to_pivot(X->c, y, X->r->pivot, X->r->pivot_x, X->r->pivot_y);
}

/* PlanarEngine.tol */
static void tol(const PlanarConstants *c, const double *y0, double *sc)
{
    double vsc = hypot(y0[IVX], y0[IVY]) + c->xi * fabs(y0[IO1]);
    double tv = c->atol + c->rtol * vsc;
    sc[IX] = c->sc_pos; sc[IY] = c->sc_pos; sc[ITH] = c->sc_ang;
    sc[IVX] = tv; sc[IVY] = tv; sc[IW] = c->atol + c->rtol * (vsc / c->r_feet);
    sc[IP1] = c->sc_ang; sc[IO1] = c->atol + c->rtol * (fabs(y0[IO1]) + 1.0);
    sc[IP2] = c->sc_ang; sc[IO2] = c->atol + c->rtol * (fabs(y0[IO2]) + 1.0);
}

/* dopri/step.py: one step of length h from (t, y) with k1 = f(t, y) */
static void dopri_step(Ctx *X, double t, const double *y, double h, const double *k1, Step *st)
{
    double k2[N], z[N];
    double *k3 = st->k[1], *k4 = st->k[2], *k5 = st->k[3], *k6 = st->k[4], *k7 = st->k[5];
    (void)C2; (void)C3; (void)C4; (void)C5; /* autonomous: the stage times do not enter */
    st->t = t;
    st->h = h;
    memcpy(st->y0, y, sizeof st->y0);
    memcpy(st->k[0], k1, sizeof st->k[0]);
    for (int i = 0; i < N; i++)
        z[i] = y[i] + h * (A21 * k1[i]);
    deriv(X, z, k2);
    for (int i = 0; i < N; i++)
        z[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
    deriv(X, z, k3);
    for (int i = 0; i < N; i++)
        z[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    deriv(X, z, k4);
    for (int i = 0; i < N; i++)
        z[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    deriv(X, z, k5);
    for (int i = 0; i < N; i++)
        z[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    deriv(X, z, k6);
    for (int i = 0; i < N; i++)
        st->y[i] = y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
    project(X, st->y);
    deriv_contact(X, st->y, k7, &st->ct7, st->fj7);
    double sc[N];
    tol(X->c, y, sc);
    double err = 0.0;
    for (int i = 0; i < N; i++) {
        double v = fabs(h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i]
                             + E7 * k7[i])) / sc[i];
        if (v > err || v != v) {
            err = v;
            if (v != v)
                break;
        }
    }
    st->err = err;
}

/* Step.at: the continuous extension at t + tau */
static void step_at(Ctx *X, const Step *st, double tau, double *out)
{
    double theta = tau / st->h, w[6];
    for (int s = 0; s < 6; s++)
        w[s] = theta * (P[s][0] + theta * (P[s][1] + theta * (P[s][2] + theta * P[s][3])));
    for (int i = 0; i < N; i++)
        out[i] = st->y0[i] + st->h * (w[0] * st->k[0][i] + w[1] * st->k[1][i]
                                      + w[2] * st->k[2][i] + w[3] * st->k[3][i]
                                      + w[4] * st->k[4][i] + w[5] * st->k[5][i]);
    project(X, out);
}

/* PlanarEngine.trial: a step of length h from the current point */
static void trial(Ctx *X, double h, Step *st)
{
    dopri_step(X, X->r->t, X->r->y, h, X->r->k1, st);
}

/* dopri/control.py: StepControl (PI) */
static void control_accepted(Ctx *X, double h, double err, double h_wanted)
{
    PlanarRun *R = X->r;
    double fac = err < 1e-12 ? 5.0 : fmin(5.0, 0.9 * pow(err, -0.17) * pow(R->err_old, 0.04));
    R->err_old = err > 1e-4 ? err : 1e-4;
    double h_next = fmin(X->c->max_step_s, h * fac);
    if (h_wanted > 0.0 && h_next < h_wanted)
        h_next = h_wanted;
    R->h = h_next;
}

static void control_rejected(Ctx *X, double h, double err)
{
    double fac = err != err ? 0.2 : fmax(0.2, 0.9 * pow(err, -0.2));
    X->r->h = h * fac;
    if (X->r->h < 64.0 * EPS * fmax(1.0, fabs(X->r->t)))
        fail(X, E_UNDERFLOW, X->r->h);
}

/* ------------------------------------------------------------------ event functions */

enum { G_SIGMA, G_TURN, G_HOLD, G_BODY, G_FOOT };

/* A switching function of planar_contact.py: kind and its parameters. */
typedef struct {
    int kind, foot;
    double sense, fx, fy;
    double ref[3];
} EventFn;

static double stick_sigma(Ctx *X, const double *y, double *d);
static double pivot_margin(Ctx *X, const double *y, int j, double sense, double *n);

static void twist_world(const PlanarConstants *c, const double *y, double *tw)
{
    tw[0] = y[IVX];
    tw[1] = y[IVY];
    tw[2] = y[IW] * c->r_feet;
}

static double event_value(Ctx *X, const EventFn *g, const double *y)
{
    double d[3], n[4], tw[3], vx, vy;
    switch (g->kind) {
    case G_SIGMA:
        return stick_sigma(X, y, d);
    case G_TURN:
        return y[IW] * g->sense;
    case G_HOLD:
        return pivot_margin(X, y, g->foot, g->sense, n);
    case G_BODY:
        twist_world(X->c, y, tw);
        return dot3(tw, g->ref);
    default:
        foot_world_velocity(y, g->fx, g->fy, &vx, &vy);
        return vx * g->ref[0] + vy * g->ref[1];
    }
}

/* dopri/events.py: illinois on [lo, hi] with f(lo) > 0 >= f(hi); f is g on the extension of
 * `full` (on_steps = 0) or at the end of real steps (on_steps = 1, the step at hi in *best) */
static double illinois(Ctx *X, const EventFn *g, const Step *full, int on_steps, double lo,
                       double flo, double hi, double fhi, double width, int iterations,
                       Step *best)
{
    int side = 0;
    for (int it = 0; it < iterations; it++) {
        if (hi - lo <= width || fhi == 0.0)
            break;
        double mid = (lo * fhi - hi * flo) / (fhi - flo);
        if (!(lo < mid && mid < hi))
            mid = 0.5 * (lo + hi);
        double fm;
        Step st;
        if (on_steps) {
            trial(X, mid, &st);
            fm = event_value(X, g, st.y);
        } else {
            double yd[N];
            step_at(X, full, mid, yd);
            fm = event_value(X, g, yd);
        }
        if (fm > 0.0) {
            lo = mid;
            flo = fm;
            if (side == 1)
                fhi *= 0.5;
            side = 1;
        } else {
            hi = mid;
            fhi = fm;
            if (on_steps)
                *best = st;
            if (side == -1)
                flo *= 0.5;
            side = -1;
        }
    }
    return hi;
}

/* dopri/events.py: locate (the step from full's start just past the first zero of g) */
static void locate(Ctx *X, const EventFn *g, const Step *full, double g0, Step *out)
{
    double h_full = full->h;
    double lo = 0.0, glo = g0 > 1e-300 ? g0 : 1e-300;
    double h_hi = full->h, ghi = event_value(X, g, full->y);
    double yd[N];
    *out = *full;
    step_at(X, full, h_hi, yd);
    double gd = event_value(X, g, yd);
    double gb = gd < ghi ? gd : ghi;
    if (gb <= 0.0) {
        double b = illinois(X, g, full, 0, 0.0, glo, h_hi, gb, 1e-9 * h_full, 60, NULL);
        double d = 1e-6 * h_full;
        double edges[2] = {fmax(lo, b - d), fmin(h_hi, b + d)};
        for (int e = 0; e < 2; e++) {
            double edge = edges[e];
            if (lo < edge && edge < h_hi) {
                Step st;
                trial(X, edge, &st);
                double ge = event_value(X, g, st.y);
                if (ge > 0.0) {
                    lo = edge;
                    glo = ge;
                } else {
                    h_hi = edge;
                    ghi = ge;
                    *out = st;
                    break;
                }
            }
        }
    }
    double tolerance = 8.0 * EPS * fmax(1.0, fabs(full->t) + h_full);
    illinois(X, g, full, 1, lo, glo, h_hi, ghi, tolerance, 100, out);
}

/* ================================================================== 4. contact modes */

static void check_lift(Ctx *X, const double *n)
{
    double low = n[0];
    for (int j = 1; j < 4; j++)
        if (n[j] < low)
            low = n[j];
    if (low < X->r->min_normal_n)
        X->r->min_normal_n = low;
    if (low <= 0.0)
        fail(X, E_LIFT_OFF, low);
}

static double stick_sigma(Ctx *X, const double *y, double *d)
{
    double wr[3], n[4];
    stick_load(X, y, wr, n);
    check_lift(X, n);
    return 1.0 - gauge(X, wr, n, d);
}

static double pivot_margin(Ctx *X, const double *y, int j, double sense, double *n)
{
    double dy[N], fj[2];
    Contact ct;
    pivot_solve(X, y, j, sense, dy, fj, &ct);
    contact_normals(X->c, &ct, n);
    return X->c->mu * n[j] - hypot(fj[0], fj[1]);
}

static int pivot_holds(Ctx *X, const double *y, int j, double sense)
{
    double dy[N], fj[2], n[4];
    Contact ct;
    pivot_solve(X, y, j, sense, dy, fj, &ct);
    contact_normals(X->c, &ct, n);
    if (X->c->mu * n[j] < hypot(fj[0], fj[1]))
        return 0;
    return y[IW] * sense > 0.0 || dy[IW] * sense > 0.0;
}

static void set_dref(Ctx *X, const double *dref, int foot, double fdx, double fdy)
{
    const PlanarConstants *c = X->c;
    PlanarRun *R = X->r;
    double ux = dref[0], uy = dref[1], w = dref[2];
    double speed = -INFINITY;
    for (int i = 0; i < 4; i++) {
        double v = hypot(ux - w * c->feet[i][1], uy + w * c->feet[i][0]);
        if (v > speed)
            speed = v;
    }
    if (speed > 0.0) {
        ux /= speed;
        uy /= speed;
        w /= speed;
    }
    R->dref[0] = ux; R->dref[1] = uy; R->dref[2] = w;
    double vr = c->v_reg;
    for (int i = 0; i < 4; i++) {
        double vx, vy;
        if (i == foot) {
            vx = fdx;
            vy = fdy;
        } else {
            vx = ux - w * c->feet[i][1];
            vy = uy + w * c->feet[i][0];
        }
        double sp = hypot(vx, vy);
        R->offsets[i][0] = sp > 0.0 ? vr * vx / sp : 0.0;
        R->offsets[i][1] = sp > 0.0 ? vr * vy / sp : 0.0;
    }
}

static void set_duties(Ctx *X, double d1, double d2)
{
    PlanarRun *R = X->r;
    if (d1 != R->duty1 || d2 != R->duty2) {
        R->duty1 = d1;
        R->duty2 = d2;
        R->torque1 = d1 * X->c->m0_torque;
        R->torque2 = d2 * X->c->m0_torque;
        R->k1_valid = 0;
        if (R->mode == STICK)
            R->needs_resolve = 1;
    }
}

static void start_slide(Ctx *X, const double *dref, int foot, double ffx, double ffy)
{
    X->r->mode = SLIP;
    X->r->pivot = -1;
    set_dref(X, dref, foot, -ffx, -ffy);
    X->r->transition_count += 1;
    X->r->k1_valid = 0;
}

static void start_pivot(Ctx *X, int j, double sense)
{
    PlanarRun *R = X->r;
    double *y = R->y;
    double jx = X->c->feet[j][0], jy = X->c->feet[j][1];
    double cs = cos(y[ITH]), sn = sin(y[ITH]);
    R->pivot_x = y[IX] + cs * jx - sn * jy;
    R->pivot_y = y[IY] + sn * jx + cs * jy;
    R->mode = PIVOT;
    R->pivot = j;
    R->pivot_sense = sense;
    project(X, y);
    R->pivots += 1;
    R->transition_count += 1;
    R->k1_valid = 0;
}

static void to_rest(Ctx *X)
{
    PlanarRun *R = X->r;
    R->y[IVX] = 0.0;
    R->y[IVY] = 0.0;
    R->y[IW] = 0.0;
    R->pivot = -1;
    if (R->mode == PIVOT)
        R->mode = SLIP;
    R->needs_resolve = 1;
}

static void start_moving(Ctx *X, const double *d)
{
    PlanarRun *R = X->r;
    double mind[3] = {-d[0], -d[1], -d[2]};
    R->pivot = -1;
    int foot = R->gauge_foot;
    if (foot >= 0) {
        double sense = d[2] > 0.0 ? -1.0 : 1.0;
        if (pivot_holds(X, R->y, foot, sense)) {
            start_pivot(X, foot, sense);
        } else {
            double dy[N], fj[2];
            Contact ct;
            pivot_solve(X, R->y, foot, sense, dy, fj, &ct);
            start_slide(X, mind, foot, fj[0], fj[1]);
        }
    } else {
        start_slide(X, mind, -1, 0.0, 0.0);
    }
    R->k1_valid = 0;
    R->needs_resolve = 0;
}

static void resolve_at_rest(Ctx *X)
{
    PlanarRun *R = X->r;
    double d[3];
    R->pivot = -1;
    if (R->mode == PIVOT)
        R->mode = SLIP;
    double sig = stick_sigma(X, R->y, d);
    if (sig > 0.0) {
        if (R->mode != STICK)
            R->transition_count += 1;
        R->mode = STICK;
        R->k1_valid = 0;
        R->needs_resolve = 0;
    } else {
        start_moving(X, d);
    }
}

static void accept(Ctx *X, const Step *st, int exact, double t_exact, int fsal)
{
    PlanarRun *R = X->r;
    if (R->mode == STICK)
        R->stick_time_s += st->h;
    else if (R->mode == PIVOT)
        R->pivot_time_s += st->h;
    memcpy(R->y, st->y, sizeof R->y);
    R->t = exact ? t_exact : R->t + st->h;
    if (fsal) {
        memcpy(R->k1, st->k[5], sizeof R->k1);
        R->k1_valid = 1;
    } else {
        R->k1_valid = 0;
    }
}

static void engine_locate(Ctx *X, const EventFn *g, const Step *st, Step *out)
{
    locate(X, g, st, event_value(X, g, X->r->y), out);
}

static void not_developing(Ctx *X, double h)
{
    PlanarRun *R = X->r;
    R->h = h / 8.0;
    if (R->h >= 1e-9)
        return;
    R->mode = STICK;
    to_rest(X);
    R->needs_resolve = 0;
    R->graze_pending = 1;
    R->grazes += 1;
    R->k1_valid = 0;
    R->h = 1e-4;
    R->transition_count += 1;
}

static void after_stick_step(Ctx *X, const Step *st, int exact, double t_exact)
{
    PlanarRun *R = X->r;
    if (R->graze_pending) {
        R->graze_pending = 0;
        accept(X, st, exact, t_exact, 1);
        R->needs_resolve = 1;
        return;
    }
    double wr[3], n[4], d[3];
    stick_load(X, st->y, wr, n);
    check_lift(X, n);
    if (surely_holds(X->c, X, wr, n) || gauge(X, wr, n, d) <= 1.0) {
        accept(X, st, exact, t_exact, 1);
        return;
    }
    EventFn g = {G_SIGMA, -1, 0.0, 0.0, 0.0, {0.0, 0.0, 0.0}};
    Step ev;
    engine_locate(X, &g, st, &ev);
    accept(X, &ev, 0, 0.0, 0);
    stick_sigma(X, R->y, d);
    start_moving(X, d);
    R->n_fresh = 0;
}

static void after_pivot_step(Ctx *X, const Step *st, int exact, double t_exact)
{
    PlanarRun *R = X->r;
    int j = R->pivot;
    double sense = R->pivot_sense, n[4];
    int turning = st->y[IW] * sense > 0.0;
    contact_normals(X->c, &st->ct7, n); /* pivot_margin(st->y, j, sense) */
    int holds = X->c->mu * n[j] - hypot(st->fj7[0], st->fj7[1]) >= 0.0;
    if (turning && holds) {
        check_lift(X, n);
        accept(X, st, exact, t_exact, 1);
        R->n_fresh += 1;
        return;
    }
    if (!turning && R->y[IW] == 0.0) {
        not_developing(X, st->h);
        return;
    }
    Step ev, ev_slide;
    int have = 0, rest = 0;
    if (!turning) {
        EventFn g = {G_TURN, -1, sense, 0.0, 0.0, {0.0, 0.0, 0.0}};
        engine_locate(X, &g, st, &ev);
        have = rest = 1;
    }
    if (!holds) {
        EventFn g = {G_HOLD, j, sense, 0.0, 0.0, {0.0, 0.0, 0.0}};
        engine_locate(X, &g, st, &ev_slide);
        if (!have || ev_slide.h < ev.h) {
            ev = ev_slide;
            rest = 0;
        }
    }
    double fj[2] = {ev.fj7[0], ev.fj7[1]}; /* pivot_solve(ev.y, j, sense) */
    contact_normals(X->c, &ev.ct7, n);
    check_lift(X, n);
    accept(X, &ev, 0, 0.0, 0);
    R->n_fresh = 0;
    if (rest) {
        double v = fabs(R->y[IW]) * X->c->r_feet;
        if (v > R->max_capture_m_s)
            R->max_capture_m_s = v;
        to_rest(X);
    } else {
        double tw[3];
        body_twist(R->y, tw);
        start_slide(X, tw, j, fj[0], fj[1]);
    }
}

static int try_pivot(Ctx *X, int i)
{
    PlanarRun *R = X->r;
    const double *y = R->y;
    double w = y[IW];
    if (w == 0.0)
        return 0;
    double sense = w > 0.0 ? 1.0 : -1.0;
    double fx = X->c->feet[i][0], fy = X->c->feet[i][1];
    double tr[N];
    memcpy(tr, y, sizeof tr);
    double cs = cos(y[ITH]), sn = sin(y[ITH]);
    double rx = cs * fx - sn * fy, ry = sn * fx + cs * fy;
    tr[IVX] = w * ry;
    tr[IVY] = -w * rx;
    if (!pivot_holds(X, tr, i, sense))
        return 0;
    double vx, vy;
    foot_world_velocity(y, fx, fy, &vx, &vy);
    double v = hypot(vx, vy);
    if (v > R->max_capture_m_s)
        R->max_capture_m_s = v;
    start_pivot(X, i, sense);
    return 1;
}

static int holds_at_rest(Ctx *X)
{
    double yy[N], d[3];
    memcpy(yy, X->r->y, sizeof yy);
    yy[IVX] = 0.0;
    yy[IVY] = 0.0;
    yy[IW] = 0.0;
    return stick_sigma(X, yy, d) >= 0.0;
}

static void capture_slow_feet(Ctx *X)
{
    PlanarRun *R = X->r;
    if (R->n_fresh <= 1)
        return;
    double tw[3];
    body_twist(R->y, tw);
    double vr = X->c->v_reg, speeds[4], fastest = -INFINITY;
    int banded[4], any = 0;
    for (int i = 0; i < 4; i++) {
        double fx = X->c->feet[i][0], fy = X->c->feet[i][1];
        double vx = tw[0] - tw[2] * fy, vy = tw[1] + tw[2] * fx;
        speeds[i] = hypot(vx, vy);
        if (speeds[i] > fastest)
            fastest = speeds[i];
        banded[i] = hypot(vx + R->offsets[i][0], vy + R->offsets[i][1]) < vr;
        any |= banded[i];
    }
    if (!any)
        return;
    if (fastest < 2.0 * vr && holds_at_rest(X)) {
        if (fastest > R->max_capture_m_s)
            R->max_capture_m_s = fastest;
        R->captures += 1;
        to_rest(X);
        R->n_fresh = 0;
        return;
    }
    int order[4] = {0, 1, 2, 3}; /* by speed, stable (Python's sorted) */
    for (int a = 1; a < 4; a++)
        for (int b = a; b > 0 && speeds[order[b]] < speeds[order[b - 1]]; b--) {
            int tmp = order[b];
            order[b] = order[b - 1];
            order[b - 1] = tmp;
        }
    for (int k = 0; k < 4; k++) {
        int i = order[k];
        if (banded[i] && try_pivot(X, i)) {
            R->captures += 1;
            R->n_fresh = 0;
            return;
        }
    }
}

static void after_slip_step(Ctx *X, const Step *st, int exact, double t_exact)
{
    PlanarRun *R = X->r;
    const PlanarConstants *c = X->c;
    double y[N], ref[3], tw[3], n[4];
    memcpy(y, R->y, sizeof y);
    int at_rest = !(y[IVX] != 0.0 || y[IVY] != 0.0 || y[IW] != 0.0);
    if (R->n_fresh == 0 && at_rest) {
        double cs = cos(y[ITH]), sn = sin(y[ITH]);
        ref[0] = cs * R->dref[0] - sn * R->dref[1];
        ref[1] = sn * R->dref[0] + cs * R->dref[1];
        ref[2] = R->dref[2] * c->r_feet;
    } else {
        twist_world(c, y, ref);
    }
    twist_world(c, st->y, tw);
    int body_stops = dot3(tw, ref) <= 0.0;
    if (body_stops && at_rest) {
        not_developing(X, st->h);
        return;
    }
    double vr = c->v_reg, refs[4][2];
    int feet_stop[4], n_stop = 0;
    for (int i = 0; i < 4; i++)
        foot_world_velocity(y, c->feet[i][0], c->feet[i][1], &refs[i][0], &refs[i][1]);
    for (int i = 0; i < 4; i++) {
        double rx = refs[i][0], ry = refs[i][1], vx, vy;
        if (rx * rx + ry * ry <= vr * vr)
            continue;
        foot_world_velocity(st->y, c->feet[i][0], c->feet[i][1], &vx, &vy);
        if (vx * rx + vy * ry <= 0.0)
            feet_stop[n_stop++] = i;
    }
    if (!body_stops && n_stop == 0) {
        contact_normals(c, &st->ct7, n); /* slip_normals(st->y) */
        check_lift(X, n);
        accept(X, st, exact, t_exact, 1);
        R->n_fresh += 1;
        capture_slow_feet(X);
        return;
    }
    /* the earliest event; on a tie the whole body stops there (all feet at once, as in 1-D) */
    Step best, ev;
    int which = -2;
    double h_body = INFINITY;
    if (body_stops) {
        EventFn g = {G_BODY, -1, 0.0, 0.0, 0.0, {ref[0], ref[1], ref[2]}};
        engine_locate(X, &g, st, &best);
        which = -1;
        h_body = best.h;
    }
    for (int k = 0; k < n_stop; k++) {
        int i = feet_stop[k];
        EventFn g = {G_FOOT, i, 0.0, c->feet[i][0], c->feet[i][1], {refs[i][0], refs[i][1], 0.0}};
        engine_locate(X, &g, st, &ev);
        if (which == -2 || ev.h < best.h) { /* min over (h, index): the first of equals */
            best = ev;
            which = i;
        }
    }
    if (body_stops && which != -1 && h_body <= best.h * (1.0 + 1e-9))
        which = -1;
    contact_normals(c, &best.ct7, n); /* slip_normals(best.y) */
    check_lift(X, n);
    accept(X, &best, 0, 0.0, 0);
    R->n_fresh = 0;
    if (which == -1) {
        twist_world(c, R->y, tw);
        double rn = sqrt(dot3(ref, ref));
        double along = dot3(tw, ref) / rn;
        double perp = sqrt(fmax(0.0, dot3(tw, tw) - along * along));
        if (perp > R->max_capture_m_s)
            R->max_capture_m_s = perp;
        to_rest(X);
        return;
    }
    try_pivot(X, which);
}

/* ------------------------------------------------------------------ the entry points */

/* The prologue of an entry point: the context, and where fail() lands (returning its code). */
#define ENTER(run)                                                                               \
    Ctx X;                                                                                       \
    X.c = (run)->c;                                                                              \
    X.r = (run);                                                                                 \
    (run)->error = E_OK;                                                                         \
    if (setjmp(X.jb))                                                                            \
    return (run)->error


/* PlanarEngine.__init__ */
void planar_init(PlanarRun *r, const PlanarConstants *c, double t, const double *y,
                 int64_t max_steps)
{
    Ctx X;
    X.c = c;
    X.r = r;
    memset(r, 0, sizeof *r);
    r->c = c;
    r->t = t;
    memcpy(r->y, y, sizeof r->y);
    r->max_steps = max_steps;
    r->h = fmin(1e-3, c->max_step_s);
    r->err_old = 1e-4;
    r->mode = STICK;
    r->needs_resolve = 1;
    r->pivot = -1;
    r->pivot_sense = 1.0;
    r->dref[0] = 1.0;
    r->gauge_foot = -1;
    r->burst_t0 = -INFINITY;
    r->min_normal_n = INFINITY;
    if (y[IVX] != 0.0 || y[IVY] != 0.0 || y[IW] != 0.0) {
        double tw[3];
        r->mode = SLIP;
        r->needs_resolve = 0;
        body_twist(y, tw);
        set_dref(&X, tw, -1, 0.0, 0.0);
    }
}

/* PlanarEngine.advance_by: over dt at the duties req_duty1/2, at most req_budget steps (< 0: no
 * bound). Returns 0, or an error code (E_*) with r->error_t and r->error_value set. */
int planar_advance(PlanarRun *r, double dt)
{
    ENTER(r);
    double t_end = r->t + dt;
    double d1 = r->req_duty1, d2 = r->req_duty2;
    int64_t budget = r->req_budget;
    set_duties(&X, d1, d2);
    r->n_fresh = 0;
    int64_t limit = r->max_steps;
    if (budget >= 0)
        limit = limit < 0 ? r->steps + budget
                          : (limit < r->steps + budget ? limit : r->steps + budget);
    while (r->t < t_end) {
        if (r->needs_resolve)
            resolve_at_rest(&X);
        if (!r->k1_valid) {
            deriv(&X, r->y, r->k1);
            r->k1_valid = 1;
        }
        double rem = t_end - r->t;
        if (rem <= 1e-15 * fmax(1.0, fabs(r->t))) {
            r->t = t_end;
            break;
        }
        if (r->transition_count != r->burst_n0) {
            if (r->t - r->burst_t0 > 1e-3) {
                r->burst_t0 = r->t;
                r->burst_n0 = r->transition_count;
            } else if (r->transition_count - r->burst_n0 > ZENO_CHANGES) {
                fail(&X, E_ZENO, 0.0);
            }
        }
        double h_want = r->h;
        int truncated = h_want >= rem;
        double h = truncated ? rem : h_want;
        Step st;
        trial(&X, h, &st);
        r->steps += 1;
        if (limit >= 0 && r->steps > limit)
            fail(&X, E_STEP_LIMIT, (double)r->steps);
        if (!(st.err <= 1.0)) {
            r->rejected += 1;
            control_rejected(&X, h, st.err);
            continue;
        }
        control_accepted(&X, h, st.err, truncated ? h_want : -1.0);
        if (r->mode == STICK)
            after_stick_step(&X, &st, truncated, t_end);
        else if (r->mode == PIVOT)
            after_pivot_step(&X, &st, truncated, t_end);
        else
            after_slip_step(&X, &st, truncated, t_end);
    }
    return E_OK;
}

/* PlanarEngine.contact_forces: the four N_j and the total friction (body axes) now */
int planar_contact_forces(PlanarRun *r, double *out)
{
    const PlanarConstants *c = r->c;
    ENTER(r);
    if (r->mode == STICK) {
        double wr[3];
        stick_load(&X, r->y, wr, out);
        out[4] = wr[0];
        out[5] = wr[1];
        return E_OK;
    }
    double dy[N], fj[2];
    Contact ct;
    if (r->mode == PIVOT)
        pivot_solve(&X, r->y, r->pivot, r->pivot_sense, dy, fj, &ct);
    else
        slip_solve(&X, r->y, dy, &ct);
    contact_normals(c, &ct, out);
    out[4] = row_at(ct.r[0], ct.q);
    out[5] = row_at(ct.r[1], ct.q);
    return E_OK;
}

/* For the tests: the derivative at y, and one step from the run's state (k1 = f there). */
int planar_deriv(PlanarRun *r, const double *y, double *dy)
{
    ENTER(r);
    deriv(&X, y, dy);
    return E_OK;
}

int planar_trial(PlanarRun *r, double h, double *y5, double *stages, double *err)
{
    ENTER(r);
    deriv(&X, r->y, r->k1);
    r->k1_valid = 1;
    Step st;
    trial(&X, h, &st);
    memcpy(y5, st.y, sizeof st.y);
    memcpy(stages, st.k, sizeof st.k);
    *err = st.err;
    return E_OK;
}

/* The layout of the two structs, for the check against Python's (sizeof, offsets). */
#define OC(f) offsetof(PlanarConstants, f)
#define OR(f) offsetof(PlanarRun, f)
size_t planar_layout(int which, size_t *off)
{
    if (which == 0) {
        size_t o[] = {
            OC(m0), OC(m1), OC(m2), OC(a1), OC(a2), OC(g), OC(cx), OC(cy), OC(hc), OC(p1x),
            OC(p1y), OC(h1), OC(p2x), OC(p2y), OC(h2), OC(ic), OC(mu), OC(k_damp), OC(m0_torque),
            OC(mga1), OC(mga2), OC(j1), OC(j2), OC(feet), OC(feet_w), OC(pivot_sums), OC(r_feet),
            OC(xi), OC(v_reg), OC(atol), OC(rtol), OC(sc_pos), OC(sc_ang), OC(max_step_s),
        };
        memcpy(off, o, sizeof o);
        return sizeof(PlanarConstants);
    }
    size_t o[] = {
        OR(c), OR(req_duty1), OR(req_duty2), OR(req_budget), OR(t), OR(y), OR(k1), OR(h),
        OR(err_old), OR(duty1), OR(duty2), OR(torque1), OR(torque2), OR(pivot_sense),
        OR(pivot_x), OR(pivot_y), OR(dref), OR(offsets), OR(warm), OR(burst_t0),
        OR(pivot_time_s), OR(stick_time_s), OR(max_capture_m_s), OR(min_normal_n),
        OR(error_t), OR(error_value), OR(burst_n0), OR(captures), OR(grazes), OR(pivots),
        OR(transition_count), OR(steps), OR(rejected), OR(max_steps), OR(k1_valid), OR(mode),
        OR(needs_resolve), OR(pivot), OR(warm_valid), OR(gauge_foot), OR(n_fresh),
        OR(graze_pending), OR(error),
    };
    memcpy(off, o, sizeof o);
    return sizeof(PlanarRun);
}

int planar_mode_code(int which) { return which == 0 ? STICK : which == 1 ? SLIP : PIVOT; }
