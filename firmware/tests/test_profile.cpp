// Profile tables and executor: validation, time tables, repeat, hold, angle tables with
// wraparound, chunk order, and the modes a profile leaves behind.
#include <math.h>

#include "check.h"
#include "support.h"
#include "motion.h"
#include "profile.h"

namespace {

ProtoPoint pt(float x, float y) {
    ProtoPoint p;
    p.x = x;
    p.y = y;
    return p;
}

// A table of `n` points from xs/ys, uploaded in chunks of up to 6; returns the first error.
uint8_t load(ProfileTable* t, uint8_t kind, uint8_t options, float duration, int n,
             const float* xs, const float* ys) {
    int32_t detail;
    uint8_t e = profile_check_begin(kind, (uint8_t)n, options, duration, &detail);
    if (e) {
        return e;
    }
    profile_begin(t, kind, (uint8_t)n, options, duration);
    for (int first = 0; first < n; first += 6) {
        ProtoPoint pts[6];
        const int c = n - first < 6 ? n - first : 6;
        for (int i = 0; i < c; ++i) {
            pts[i] = pt(xs[first + i], ys[first + i]);
        }
        e = profile_add(t, (uint8_t)first, (uint8_t)c, pts, &detail);
        if (e) {
            return e;
        }
    }
    return 0;
}

// Runs the table from start; values[k] = value at tick k; returns the end tick (or -1).
int run(const ProfileTable& t, int max_ticks, float* values, float angle = 0.0f) {
    ProfileRun r;
    profile_start(&r, t);
    for (int k = 0; k < max_ticks; ++k) {
        float v;
        const bool more = profile_step(&r, t, angle, &v);
        values[k] = v;
        if (!more) {
            return k;
        }
    }
    return -1;
}

float g_vals[20000];

}  // namespace

TEST(profile_time_table_interpolates_and_ends_at_last_point) {
    ProfileTable t;
    const float xs[] = {0.0f, 0.5f, 1.0f};
    const float ys[] = {0.0f, 1.0f, -0.5f};
    CHECK_EQ(load(&t, PK_DUTY_TIME, 0, 0.0f, 3, xs, ys), 0);
    CHECK(t.complete());
    const int end = run(t, 5000, g_vals);
    CHECK_EQ(end, 1000);  // t = 1.000 s, the last point
    CHECK_NEAR(g_vals[0], 0.0, 1e-6);
    CHECK_NEAR(g_vals[250], 0.5, 1e-4);
    CHECK_NEAR(g_vals[500], 1.0, 1e-4);
    CHECK_NEAR(g_vals[750], 0.25, 1e-4);
    CHECK_NEAR(g_vals[1000], -0.5, 1e-6);  // the end tick carries the last value
}

TEST(profile_duration_cuts_a_time_table) {
    ProfileTable t;
    const float xs[] = {0.0f, 2.0f};
    const float ys[] = {0.0f, 10.0f};
    CHECK_EQ(load(&t, PK_SPEED_TIME, PO_HOLD, 0.5f, 2, xs, ys), 0);
    const int end = run(t, 5000, g_vals);
    CHECK_EQ(end, 500);
    CHECK_NEAR(g_vals[500], 2.5, 1e-4);  // the value at the cut is what HOLD keeps
}

TEST(profile_repeat_has_period_of_last_x) {
    ProfileTable t;
    const float xs[] = {0.0f, 0.1f, 0.2f};
    const float ys[] = {0.0f, 1.0f, 0.0f};
    CHECK_EQ(load(&t, PK_DUTY_TIME, PO_REPEAT, 1.0f, 3, xs, ys), 0);
    const int end = run(t, 5000, g_vals);
    CHECK_EQ(end, 1000);
    for (int period = 0; period < 5; ++period) {
        const int k0 = period * 200;
        CHECK_NEAR(g_vals[k0 + 0], 0.0, 1e-3);
        CHECK_NEAR(g_vals[k0 + 50], 0.5, 1e-3);
        CHECK_NEAR(g_vals[k0 + 100], 1.0, 1e-3);
        CHECK_NEAR(g_vals[k0 + 150], 0.5, 1e-3);
    }
}

TEST(profile_repeat_period_not_a_multiple_of_the_tick) {
    ProfileTable t;
    const float xs[] = {0.0f, 0.0333f};
    const float ys[] = {0.0f, 1.0f};
    CHECK_EQ(load(&t, PK_DUTY_TIME, PO_REPEAT, 100.0f, 2, xs, ys), 0);
    CHECK_EQ(run(t, 20000, g_vals), -1);  // 100 s: still running after 20 s
    // Phase after 19999 ticks: 19.999 s mod 0.0333 s, without drift from accumulated rounding.
    const double tt = fmod(19.999, 0.0333);
    CHECK_NEAR(g_vals[19999], tt / 0.0333, 2e-3);
}

TEST(profile_angle_table_wraps_through_two_pi) {
    ProfileTable t;
    const float xs[] = {1.0f, 3.0f, 5.0f};
    const float ys[] = {2.0f, 6.0f, 10.0f};
    CHECK_EQ(load(&t, PK_SPEED_ANGLE, 0, 1.0f, 3, xs, ys), 0);
    ProfileRun r;
    profile_start(&r, t);
    float v;
    const double two_pi = 2.0 * M_PI;
    const double wrap_span = 1.0 + two_pi - 5.0;  // from x=5 to x=1+2*pi
    struct {
        float a;
        double want;
    } cases[] = {
        {2.0f, 4.0},
        {4.0f, 8.0},
        {5.5f, 10.0 + (0.5 / wrap_span) * (2.0 - 10.0)},
        {0.5f, 10.0 + ((0.5 + two_pi - 5.0) / wrap_span) * (2.0 - 10.0)},  // below x0: wrap
        {1.0f, 2.0},
        {6.283f, 10.0 + ((6.283 - 5.0) / wrap_span) * (2.0 - 10.0)},
        {0.0f, 10.0 + ((two_pi - 5.0) / wrap_span) * (2.0 - 10.0)},
        {2.9f, 5.8},  // backwards rotation
        {1.5f, 3.0},
    };
    for (const auto& c : cases) {
        CHECK(profile_step(&r, t, c.a, &v));
        CHECK_NEAR(v, c.want, 1e-4);
    }
}

TEST(profile_angle_table_ends_after_duration) {
    ProfileTable t;
    const float xs[] = {0.0f, 3.14159f};
    const float ys[] = {0.2f, 0.8f};
    CHECK_EQ(load(&t, PK_DUTY_ANGLE, 0, 0.25f, 2, xs, ys), 0);
    const int end = run(t, 5000, g_vals, 1.0f);
    CHECK_EQ(end, 250);
}

TEST(profile_single_point_tables) {
    ProfileTable t;
    const float xs[] = {0.0f};
    const float ys[] = {0.7f};
    CHECK_EQ(load(&t, PK_DUTY_TIME, 0, 0.0f, 1, xs, ys), 0);
    CHECK_EQ(run(t, 10, g_vals), 0);  // ends at once, with its value
    CHECK_NEAR(g_vals[0], 0.7, 1e-6);
    CHECK_EQ(load(&t, PK_DUTY_TIME, PO_REPEAT, 0.01f, 1, xs, ys), 0);
    CHECK_EQ(run(t, 100, g_vals), 10);
    CHECK_NEAR(g_vals[5], 0.7, 1e-6);
}

TEST(profile_begin_validation) {
    int32_t d;
    CHECK_EQ(profile_check_begin(4, 2, 0, 0.0f, &d), E_BAD_KIND);
    CHECK_EQ(profile_check_begin(PK_DUTY_TIME, 0, 0, 0.0f, &d), E_PROFILE_TOO_LONG);
    CHECK_EQ(profile_check_begin(PK_DUTY_TIME, ECCB_MAX_PROFILE_POINTS + 1, 0, 0.0f, &d),
             E_PROFILE_TOO_LONG);
    CHECK_EQ(profile_check_begin(PK_DUTY_TIME, ECCB_MAX_PROFILE_POINTS, 0, 0.0f, &d), 0);
    CHECK_EQ(profile_check_begin(PK_DUTY_TIME, 2, 4, 0.0f, &d), E_OUT_OF_RANGE);
    CHECK_EQ(d, 3);
    CHECK_EQ(profile_check_begin(PK_SPEED_ANGLE, 2, 0, 0.0f, &d), E_OUT_OF_RANGE);
    CHECK_EQ(d, 4);
    CHECK_EQ(profile_check_begin(PK_DUTY_TIME, 2, PO_REPEAT, 0.0f, &d), E_OUT_OF_RANGE);
    CHECK_EQ(profile_check_begin(PK_DUTY_TIME, 2, 0, -1.0f, &d), E_OUT_OF_RANGE);
    CHECK_EQ(profile_check_begin(PK_DUTY_TIME, 2, 0, NAN, &d), E_OUT_OF_RANGE);
    CHECK_EQ(profile_check_begin(PK_DUTY_TIME, 2, 0, 0.0f, &d), 0);
}

TEST(profile_chunk_order_and_point_errors) {
    ProfileTable t;
    t.clear();
    int32_t d;
    ProtoPoint p[6] = {pt(0.0f, 0.1f), pt(0.5f, 0.2f), pt(1.0f, 0.3f), pt(1.5f, 0.4f),
                       pt(2.0f, 0.5f), pt(2.5f, 0.6f)};
    CHECK_EQ(profile_add(&t, 0, 6, p, &d), E_PROFILE_ORDER);  // no PROFILE_BEGIN
    profile_begin(&t, PK_DUTY_TIME, 8, 0, 0.0f);
    CHECK_EQ(profile_add(&t, 0, 0, p, &d), E_OUT_OF_RANGE);
    CHECK_EQ(d, 2);
    CHECK_EQ(profile_add(&t, 0, 7, p, &d), E_OUT_OF_RANGE);
    CHECK_EQ(profile_add(&t, 6, 2, p, &d), E_PROFILE_ORDER);  // chunk out of order
    CHECK_EQ(d, 6);
    CHECK_EQ(profile_add(&t, 0, 6, p, &d), 0);
    CHECK_EQ(t.received, 6);
    CHECK_EQ(profile_add(&t, 0, 6, p, &d), E_PROFILE_ORDER);  // the same chunk again
    CHECK_EQ(d, 0);
    ProtoPoint q[3] = {pt(3.0f, 0.0f), pt(3.5f, 0.0f), pt(4.0f, 0.0f)};
    CHECK_EQ(profile_add(&t, 6, 3, q, &d), E_OUT_OF_RANGE);  // beyond n_points = 8
    CHECK_EQ(d, 2);
    ProtoPoint r[2] = {pt(2.5f, 0.0f), pt(3.0f, 0.0f)};  // x not strictly increasing
    CHECK_EQ(profile_add(&t, 6, 2, r, &d), E_PROFILE_ORDER);
    CHECK_EQ(d, 6);
    CHECK_EQ(t.received, 6);  // a refused chunk changes nothing
    ProtoPoint s[2] = {pt(3.0f, 0.0f), pt(3.5f, 1.5f)};  // |duty| > 1 in slot 1
    CHECK_EQ(profile_add(&t, 6, 2, s, &d), E_OUT_OF_RANGE);
    CHECK_EQ(d, 4 + 2 * 1 + 1);
    ProtoPoint u[2] = {pt(3.0f, 0.0f), pt(INFINITY, 0.0f)};
    CHECK_EQ(profile_add(&t, 6, 2, u, &d), E_PROFILE_ORDER);
    CHECK_EQ(d, 7);
    ProtoPoint ok2[2] = {pt(3.0f, 0.0f), pt(3.5f, -1.0f)};
    CHECK_EQ(profile_add(&t, 6, 2, ok2, &d), 0);
    CHECK(t.complete());
    // Time tables start at x = 0.
    profile_begin(&t, PK_SPEED_TIME, 2, 0, 0.0f);
    ProtoPoint v[2] = {pt(0.1f, 1.0f), pt(0.2f, 2.0f)};
    CHECK_EQ(profile_add(&t, 0, 2, v, &d), E_PROFILE_ORDER);
    CHECK_EQ(d, 0);
    ProtoPoint w[2] = {pt(0.0f, 1.0f), pt(0.2f, ECCB_MAX_SPEED_RAD_S + 1.0f)};
    CHECK_EQ(profile_add(&t, 0, 2, w, &d), E_OUT_OF_RANGE);
    CHECK_EQ(d, 7);
    // Angle tables: x in [0, 2*pi).
    profile_begin(&t, PK_SPEED_ANGLE, 2, 0, 1.0f);
    ProtoPoint a[2] = {pt(0.5f, 1.0f), pt(6.2831855f, 2.0f)};  // float(2*pi) itself is out
    CHECK_EQ(profile_add(&t, 0, 2, a, &d), E_PROFILE_ORDER);
    CHECK_EQ(d, 1);
    ProtoPoint b[1] = {pt(-0.1f, 1.0f)};
    CHECK_EQ(profile_add(&t, 0, 1, b, &d), E_PROFILE_ORDER);
    CHECK_EQ(d, 0);
}

TEST(profile_end_modes_through_motion) {
    // HOLD on a speed table leaves closed-loop SPEED at the last value; without HOLD the wheel
    // goes idle; both report PROFILE_DONE once.
    Motion mo;
    EventQueue q;
    q.init();
    int32_t raw[2] = {0, 0};
    init_motion(&mo, raw);
    ProtoPoint p[2] = {pt(0.0f, 2.0f), pt(0.1f, 4.0f)};
    int32_t d;
    mo.begin_profile(0, PK_SPEED_TIME, 2, PO_HOLD, 0.0f, &q, 0);
    CHECK_EQ(profile_add(&mo.w[0].table, 0, 2, p, &d), 0);
    mo.begin_profile(1, PK_DUTY_TIME, 2, 0, 0.0f, &q, 0);
    ProtoPoint pd[2] = {pt(0.0f, 0.5f), pt(0.1f, 0.5f)};
    CHECK_EQ(profile_add(&mo.w[1].table, 0, 2, pd, &d), 0);
    mo.start_profile(0, &q, 0);
    mo.start_profile(1, &q, 0);
    CHECK_EQ(mo.w[0].mode, MODE_PROFILE);
    CHECK(mo.profile_running());
    for (int k = 0; k < 100; ++k) {
        mo.tick(raw, raw, &q, 0);
    }
    CHECK_EQ(mo.w[0].mode, MODE_PROFILE);
    CHECK_NEAR(mo.w[0].setpoint, 2.0 + 2.0 * 99 / 100.0, 1e-3);
    CHECK_NEAR(mo.w[1].duty_out, 0.5, 1e-6);
    CHECK_EQ(q.count, 0);
    mo.tick(raw, raw, &q, 0);  // tick 100 = t 0.1 s: both end
    CHECK_EQ(q.count, 2);
    CHECK_EQ(q.ev[0].event, EV_PROFILE_DONE);
    CHECK_EQ(mo.w[0].mode, MODE_SPEED);
    CHECK_NEAR(mo.w[0].speed_setpoint(), 4.0, 1e-6);
    CHECK_EQ(mo.w[1].mode, MODE_IDLE);
    CHECK_EQ(mo.w[1].duty_out, 0.0f);
    CHECK(!mo.profile_running());
    // Restarting the table replays it; a command on the wheel aborts it.
    mo.start_profile(1, &q, 0);
    mo.tick(raw, raw, &q, 0);
    mo.set_duty(1, 0.1f, &q, 0);
    CHECK_EQ(q.count, 3);
    CHECK_EQ(q.ev[2].event, EV_PROFILE_ABORTED);
    CHECK_EQ(q.ev[2].wheel, 1);
    CHECK_EQ(mo.w[1].mode, MODE_DUTY);
}
