/* One Dormand-Prince 5(4) step of the planar model (sim_backend/model/planar.py), in C.
 *
 * A line-by-line port of PlanarRig._step and the right-hand sides it calls (_affine,
 * _slip_dy, _pivot_solve, _stick_rhs, _pin_to_pivot, _solve3): the Python is the reference
 * and the fallback, tests/test_planar_native.py holds the two to the last few ulps. The mode
 * logic (events, captures, pivots) stays in Python; this file only makes a step cheap.
 */
#include <math.h>

typedef struct {
    /* constants: the order of PlanarRig._consts */
    double m0, m1, m2, a1, a2, g, cx, cy, hc, p1x, p1y, h1, p2x, p2y, h2, ic;
    double mu, k_damp, mga1, mga2, j1, j2;
    double feet_w[4][4]; /* x_j, y_j, x_j/Lx^2, y_j/Ly^2 */
    double pivot_sums[4][2][9];
    double v_reg, atol, rtol, xi, r_feet, sc_pos, sc_ang;
    /* state of the mode, set by Python when it changes */
    double torque1, torque2;
    double reg_feet[4][2];
    int mode; /* 0 stick, 1 slip, 2 pivot */
    int pivot;
    double pivot_sense;
    double pivot_x, pivot_y;
} Planar;

enum { IX, IY, ITH, IVX, IVY, IW, IP1, IO1, IP2, IO2, N_STATE };

static const double A21 = 1.0 / 5;
static const double A31 = 3.0 / 40, A32 = 9.0 / 40;
static const double A41 = 44.0 / 45, A42 = -56.0 / 15, A43 = 32.0 / 9;
static const double A51 = 19372.0 / 6561, A52 = -25360.0 / 2187, A53 = 64448.0 / 6561,
                    A54 = -212.0 / 729;
static const double A61 = 9017.0 / 3168, A62 = -355.0 / 33, A63 = 46732.0 / 5247,
                    A64 = 49.0 / 176, A65 = -5103.0 / 18656;
static const double B1 = 35.0 / 384, B3 = 500.0 / 1113, B4 = 125.0 / 192, B5 = -2187.0 / 6784,
                    B6 = 11.0 / 84;

/* rows: px, py, lz, fz, mx, my, e1, e2; each [ax, ay, eps, phi1'', phi2'', const] */
static void affine(const Planar *P, const double *y, double w, double r[8][6])
{
    double m0 = P->m0, m1 = P->m1, m2 = P->m2, a1 = P->a1, a2 = P->a2, g = P->g;
    double ph1 = y[IP1], om1 = y[IO1], ph2 = y[IP2], om2 = y[IO2];
    double s1 = sin(ph1), c1 = cos(ph1), s2 = sin(ph2), c2 = cos(ph2);
    double w2 = w * w;
    double rx0 = P->cx, ry0 = P->cy, z0 = P->hc;
    double axc0 = -w2 * rx0, ayc0 = -w2 * ry0, vc0 = g;
    double rx1 = P->p1x + a1 * s1, ry1 = P->p1y, z1 = P->h1 - a1 * c1;
    double a1c1 = a1 * c1, a1s1 = a1 * s1;
    double zdc1 = a1c1 * om1 * om1;
    double axc1 = -a1s1 * om1 * om1 - w2 * rx1, ayc1 = 2.0 * w * a1c1 * om1 - w2 * ry1,
           vc1 = zdc1 + g;
    double rx2 = P->p2x, ry2 = P->p2y + a2 * s2, z2 = P->h2 - a2 * c2;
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
    lz[2] = P->ic + m0 * (rx0 * rx0 + ry0 * ry0) + m1 * (rx1 * rx1 + ry1 * ry1)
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
    double torque1 = P->torque1 - P->k_damp * om1;
    double torque2 = P->torque2 - P->k_damp * om2;
    double ma1 = m1 * a1, ma2 = m2 * a2;
    e1[0] = ma1 * c1; e1[1] = 0.0; e1[2] = -ma1 * c1 * ry1; e1[3] = ma1 * (c1 * a1c1 + s1 * a1s1);
    e1[4] = 0.0; e1[5] = ma1 * (c1 * axc1 + s1 * zdc1) - (torque1 - m1 * g * a1s1);
    e2[0] = 0.0; e2[1] = ma2 * c2; e2[2] = ma2 * c2 * rx2; e2[3] = 0.0;
    e2[4] = ma2 * (c2 * a2c2 + s2 * a2s2);
    e2[5] = ma2 * (c2 * ayc2 + s2 * zdc2) - (torque2 - m2 * g * a2s2);
}

/* q with sum_k r_i[k]*q_k + r_i[3] = 0, Cramer's rule; 0 on success, -1 singular */
static int solve3(const double *r0, const double *r1, const double *r2, double *x)
{
    double a00 = r0[0], a01 = r0[1], a02 = r0[2], b0 = r0[3];
    double a10 = r1[0], a11 = r1[1], a12 = r1[2], b1 = r1[3];
    double a20 = r2[0], a21 = r2[1], a22 = r2[2], b2 = r2[3];
    double c00 = a11 * a22 - a12 * a21;
    double c01 = a12 * a20 - a10 * a22;
    double c02 = a10 * a21 - a11 * a20;
    double det = a00 * c00 + a01 * c01 + a02 * c02;
    if (det == 0.0 || !isfinite(det))
        return -1;
    double inv = -1.0 / det;
    x[0] = (b0 * c00 + a01 * (b2 * a12 - b1 * a22) + a02 * (b1 * a21 - b2 * a11)) * inv;
    x[1] = (a00 * (b1 * a22 - b2 * a12) + b0 * c01 + a02 * (b2 * a10 - b1 * a20)) * inv;
    x[2] = (a00 * (b2 * a11 - b1 * a21) + a01 * (b1 * a20 - b2 * a10) + b0 * c02) * inv;
    return 0;
}

/* extra (optional): N_0..N_3, foot j's friction (pivot, body axes), the total friction (body) */
static void fill_extra(double r[8][6], const double *q, const double *fj, const Planar *P,
                       double *extra)
{
    double ffz = r[3][5], fmx = r[4][5], fmy = r[5][5], fpx = r[0][5], fpy = r[1][5];
    for (int i = 0; i < 5; i++) {
        ffz += r[3][i] * q[i];
        fmx += r[4][i] * q[i];
        fmy += r[5][i] * q[i];
        fpx += r[0][i] * q[i];
        fpy += r[1][i] * q[i];
    }
    for (int j = 0; j < 4; j++)
        extra[j] = 0.25 * ffz + P->feet_w[j][2] * fmy + P->feet_w[j][3] * fmx;
    extra[4] = fj[0];
    extra[5] = fj[1];
    extra[6] = fpx;
    extra[7] = fpy;
}

static int slip_dy(const Planar *P, const double *y, double *dy, double *extra)
{
    double w = y[IW];
    double r[8][6];
    affine(P, y, w, r);
    double *px = r[0], *py = r[1], *lz = r[2], *fz = r[3], *mx = r[4], *my = r[5], *e1 = r[6],
           *e2 = r[7];
    double th = y[ITH];
    double c = cos(th), s = sin(th);
    double vxw = y[IVX], vyw = y[IVY];
    double ux = c * vxw + s * vyw, uy = -s * vxw + c * vyw;
    double vr = P->v_reg;
    double sx_f = 0, sx_x = 0, sx_y = 0, sy_f = 0, sy_x = 0, sy_y = 0, tz_f = 0, tz_x = 0,
           tz_y = 0;
    for (int j = 0; j < 4; j++) {
        double fx = P->feet_w[j][0], fy = P->feet_w[j][1], gx = P->feet_w[j][2],
               gy = P->feet_w[j][3];
        double vx = ux - w * fy + P->reg_feet[j][0];
        double vy = uy + w * fx + P->reg_feet[j][1];
        double sp = hypot(vx, vy);
        if (sp < vr)
            sp = vr;
        double sx = vx / sp, sy = vy / sp;
        double tz = fx * sy - fy * sx;
        sx_f += sx; sx_x += sx * gx; sx_y += sx * gy;
        sy_f += sy; sy_x += sy * gx; sy_y += sy * gy;
        tz_f += tz; tz_x += tz * gx; tz_y += tz * gy;
    }
    double mu = P->mu;
    sx_f *= 0.25 * mu; sy_f *= 0.25 * mu; tz_f *= 0.25 * mu;
    sx_x *= mu; sy_x *= mu; tz_x *= mu;
    sx_y *= mu; sy_y *= mu; tz_y *= mu;
    double rr[3][6];
    for (int i = 0; i < 6; i++) {
        rr[0][i] = px[i] + sx_f * fz[i] + sx_x * my[i] + sx_y * mx[i];
        rr[1][i] = py[i] + sy_f * fz[i] + sy_x * my[i] + sy_y * mx[i];
        rr[2][i] = lz[i] + tz_f * fz[i] + tz_x * my[i] + tz_y * mx[i];
    }
    double i1 = 1.0 / e1[3], i2 = 1.0 / e2[4];
    double b1x = e1[0] * i1, b1e = e1[2] * i1, b1c = e1[5] * i1;
    double b2y = e2[1] * i2, b2e = e2[2] * i2, b2c = e2[5] * i2;
    double rows[3][4];
    for (int k = 0; k < 3; k++) {
        double *q = rr[k];
        rows[k][0] = q[0] - q[3] * b1x;
        rows[k][1] = q[1] - q[4] * b2y;
        rows[k][2] = q[2] - q[3] * b1e - q[4] * b2e;
        rows[k][3] = q[5] - q[3] * b1c - q[4] * b2c;
    }
    double x[3];
    if (solve3(rows[0], rows[1], rows[2], x))
        return -1;
    double q0 = x[0], q1 = x[1], q2 = x[2];
    double q3 = -(b1x * q0 + b1e * q2 + b1c), q4 = -(b2y * q1 + b2e * q2 + b2c);
    dy[0] = vxw; dy[1] = vyw; dy[2] = w;
    dy[3] = c * q0 - s * q1; dy[4] = s * q0 + c * q1; dy[5] = q2;
    dy[6] = y[IO1]; dy[7] = q3; dy[8] = y[IO2]; dy[9] = q4;
    if (extra) {
        double q[5] = {q0, q1, q2, q3, q4}, fj[2] = {0.0, 0.0};
        fill_extra(r, q, fj, P, extra);
    }
    return 0;
}

static int pivot_dy(const Planar *P, const double *y, double *dy, double *extra)
{
    int j = P->pivot;
    double w = y[IW];
    double r[8][6];
    affine(P, y, w, r);
    double *px = r[0], *py = r[1], *lz = r[2], *fz = r[3], *mx = r[4], *my = r[5], *e1 = r[6],
           *e2 = r[7];
    const double *t = P->pivot_sums[j][P->pivot_sense > 0.0 ? 0 : 1];
    double jx = P->feet_w[j][0], jy = P->feet_w[j][1];
    double rr[6], r0[6], r1[6];
    for (int i = 0; i < 6; i++) {
        double c0 = px[i] + t[0] * fz[i] + t[1] * my[i] + t[2] * mx[i];
        double c1 = py[i] + t[3] * fz[i] + t[4] * my[i] + t[5] * mx[i];
        double c2 = lz[i] + t[6] * fz[i] + t[7] * my[i] + t[8] * mx[i];
        r0[i] = c0;
        r1[i] = c1;
        rr[i] = c2 - jx * c1 + jy * c0;
    }
    double i1 = 1.0 / e1[3], i2 = 1.0 / e2[4];
    double b1x = e1[0] * i1, b1e = e1[2] * i1, b1c = e1[5] * i1;
    double b2y = e2[1] * i2, b2e = e2[2] * i2, b2c = e2[5] * i2;
    double w2 = w * w;
    double ax_k = jy, ax_c = w2 * jx;
    double ay_k = -jx, ay_c = w2 * jy;
    double p1_k = -(b1x * ax_k + b1e), p1_c = -(b1x * ax_c + b1c);
    double p2_k = -(b2y * ay_k + b2e), p2_c = -(b2y * ay_c + b2c);
    double den = rr[0] * ax_k + rr[1] * ay_k + rr[2] + rr[3] * p1_k + rr[4] * p2_k;
    double num = rr[0] * ax_c + rr[1] * ay_c + rr[3] * p1_c + rr[4] * p2_c + rr[5];
    if (den == 0.0 || !isfinite(den))
        return -1;
    double eps = -num / den;
    double q0 = ax_k * eps + ax_c, q1 = ay_k * eps + ay_c;
    double th = y[ITH];
    double c = cos(th), s = sin(th);
    dy[0] = y[IVX]; dy[1] = y[IVY]; dy[2] = w;
    dy[3] = c * q0 - s * q1; dy[4] = s * q0 + c * q1; dy[5] = eps;
    dy[6] = y[IO1]; dy[7] = p1_k * eps + p1_c; dy[8] = y[IO2]; dy[9] = p2_k * eps + p2_c;
    if (extra) {
        double q[5] = {q0, q1, eps, dy[7], dy[9]};
        double fj[2] = {r0[5], r1[5]};
        for (int i = 0; i < 5; i++) {
            fj[0] += r0[i] * q[i];
            fj[1] += r1[i] * q[i];
        }
        fill_extra(r, q, fj, P, extra);
    }
    return 0;
}

static int stick_dy(const Planar *P, const double *y, double *dy)
{
    double t1 = P->torque1 - P->k_damp * y[IO1] - P->mga1 * sin(y[IP1]);
    double t2 = P->torque2 - P->k_damp * y[IO2] - P->mga2 * sin(y[IP2]);
    for (int i = 0; i < 6; i++)
        dy[i] = 0.0;
    dy[6] = y[IO1]; dy[7] = t1 / P->j1; dy[8] = y[IO2]; dy[9] = t2 / P->j2;
    return 0;
}

int planar_rhs(const Planar *P, const double *y, double *dy)
{
    if (P->mode == 0)
        return stick_dy(P, y, dy);
    if (P->mode == 2)
        return pivot_dy(P, y, dy, 0);
    return slip_dy(P, y, dy, 0);
}

/* The contact values at y in slip or pivot (see fill_extra), 8 values. */
int planar_contact(const Planar *P, const double *y, double *extra)
{
    double dy[N_STATE];
    if (P->mode == 2)
        return pivot_dy(P, y, dy, extra);
    return slip_dy(P, y, dy, extra);
}

static void pin_to_pivot(const Planar *P, double *y)
{
    double jx = P->feet_w[P->pivot][0], jy = P->feet_w[P->pivot][1];
    double th = y[ITH], w = y[IW];
    double c = cos(th), s = sin(th);
    double rx = c * jx - s * jy, ry = s * jx + c * jy;
    y[IX] = P->pivot_x - rx;
    y[IY] = P->pivot_y - ry;
    y[IVX] = w * ry;
    y[IVY] = -w * rx;
}

/* One step: y5, k7 = f(y5), the stages k1, k3, k4, k5, k6 (50 values) and the error norm.
 * Returns 0, or -1 if the equations were singular at some stage. */
int planar_step(const Planar *P, const double *y, double h, const double *k1, double *y5,
                double *k7, double *stages, double *err)
{
    double k2[N_STATE], k3[N_STATE], k4[N_STATE], k5[N_STATE], k6[N_STATE], z[N_STATE];
    int bad = 0;
    for (int i = 0; i < N_STATE; i++)
        z[i] = y[i] + h * (A21 * k1[i]);
    bad |= planar_rhs(P, z, k2);
    for (int i = 0; i < N_STATE; i++)
        z[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
    bad |= planar_rhs(P, z, k3);
    for (int i = 0; i < N_STATE; i++)
        z[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    bad |= planar_rhs(P, z, k4);
    for (int i = 0; i < N_STATE; i++)
        z[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    bad |= planar_rhs(P, z, k5);
    for (int i = 0; i < N_STATE; i++)
        z[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    bad |= planar_rhs(P, z, k6);
    for (int i = 0; i < N_STATE; i++)
        y5[i] = y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
    for (int i = 0; i < N_STATE; i++) {
        stages[i] = k1[i];
        stages[N_STATE + i] = k3[i];
        stages[2 * N_STATE + i] = k4[i];
        stages[3 * N_STATE + i] = k5[i];
        stages[4 * N_STATE + i] = k6[i];
    }
    if (P->mode == 0) {
        for (int i = 0; i <= IW; i++)
            y5[i] = y[i];
    } else if (P->mode == 2) {
        pin_to_pivot(P, y5);
    }
    bad |= planar_rhs(P, y5, k7);
    if (bad) {
        *err = NAN;
        return -1;
    }
    static const double E1 = 71.0 / 57600, E3 = -71.0 / 16695, E4 = 71.0 / 1920,
                        E5 = -17253.0 / 339200, E6 = 22.0 / 525, E7 = -1.0 / 40;
    double vsc = hypot(y[IVX], y[IVY]) + P->xi * fabs(y[IO1]);
    double tol = P->atol, rt = P->rtol;
    double sc[N_STATE] = {P->sc_pos, P->sc_pos, P->sc_ang, 0, 0, 0, P->sc_ang, 0, P->sc_ang, 0};
    sc[IVX] = sc[IVY] = tol + rt * vsc;
    sc[IW] = tol + rt * (vsc / P->r_feet);
    sc[IO1] = tol + rt * (fabs(y[IO1]) + 1.0);
    sc[IO2] = tol + rt * (fabs(y[IO2]) + 1.0);
    double e = 0.0;
    for (int i = 0; i < N_STATE; i++) {
        double v = fabs(h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i]
                             + E7 * k7[i])) / sc[i];
        if (isnan(v)) {
            *err = NAN;
            return 0;
        }
        if (v > e)
            e = v;
    }
    *err = e;
    return 0;
}
