// Speed estimate, wheel angle, PID (step response, anti-windup, bumpless), PWM conversion,
// quadrature decoding and the tick scheduler.
#include <math.h>

#include "check.h"
#include "control.h"
#include "motion.h"
#include "quadrature.h"
#include "rig_model.h"
#include "support.h"

static const double kCountsPerRad = ECCB_ENCODER_CPR / (2.0 * M_PI);

TEST(speed_estimate_constant_speed_is_exact) {
    SpeedEstimator e;
    e.init(1000);
    CHECK_EQ(e.w(default_scale().speed_scale), 0.0);
    // 4 counts per tick = 4000 counts/s = 13.09 rad/s at 1920 counts per turn.
    int32_t c = 1000;
    for (int k = 0; k < ECCB_SPEED_WINDOW - 1; ++k) {
        c += 4;
        e.update(c);
        // The window fills: the estimate ramps while the history still holds the start count.
        CHECK_NEAR(e.w(default_scale().speed_scale), 4.0 * (k + 1) * default_scale().speed_scale, 1e-4);
    }
    for (int k = 0; k < 100; ++k) {
        c += 4;
        e.update(c);
    }
    CHECK_NEAR(e.w(default_scale().speed_scale), 4.0 * ECCB_CONTROL_RATE_HZ * 2.0 * M_PI / ECCB_ENCODER_CPR, 1e-4);
}

TEST(speed_estimate_resolution_and_sign) {
    SpeedEstimator e;
    e.init(0);
    int32_t c = 0;
    for (int k = 0; k < 200; ++k) {
        c -= (k % 3 == 0) ? 2 : 1;  // 4/3 counts per tick backwards
        e.update(c);
    }
    const double expected = -(4.0 / 3.0) * ECCB_CONTROL_RATE_HZ / kCountsPerRad;
    // One count over the window is the resolution.
    CHECK_NEAR(e.w(default_scale().speed_scale), expected, default_scale().speed_scale + 1e-6);
    CHECK(e.w(default_scale().speed_scale) < 0.0f);
}

TEST(speed_estimate_survives_count_wrap) {
    SpeedEstimator e;
    int32_t c = 0x7FFFFF00;  // near the int32 limit: the raw counts wrap
    e.init(c);
    for (int k = 0; k < 300; ++k) {
        c = (int32_t)((uint32_t)c + 10u);
        e.update(c);
    }
    CHECK_NEAR(e.w(default_scale().speed_scale), 10.0 * ECCB_SPEED_WINDOW * default_scale().speed_scale, 1e-4);
}

TEST(wheel_angle_modulo_toward_minus_infinity) {
    WheelAngle a;
    a.init();
    CHECK_EQ(a.pos, 0);
    a.update(-1, ECCB_ENCODER_CPR);
    CHECK_EQ(a.pos, ECCB_ENCODER_CPR - 1);  // count -1 is just below a full turn
    a.update(ECCB_ENCODER_CPR + 5, ECCB_ENCODER_CPR);
    CHECK_EQ(a.pos, 5);
    int32_t c = ECCB_ENCODER_CPR + 5;
    for (int k = 0; k < 10000; ++k) {  // many turns backwards in steps of 7
        c -= 7;
        a.update(c, ECCB_ENCODER_CPR);
        int32_t m = c % ECCB_ENCODER_CPR;
        if (m < 0) {
            m += ECCB_ENCODER_CPR;
        }
        if (a.pos != m) {
            CHECK_EQ(a.pos, m);
            break;
        }
    }
    CHECK_NEAR(a.rad(default_scale()), a.pos * 2.0 * M_PI / ECCB_ENCODER_CPR, 1e-5);
    CHECK(a.rad(default_scale()) < 2.0 * M_PI);
}

TEST(float_bit_helpers_match_float_compares) {
    const float vals[] = {0.0f,  -0.0f, 1.0f,  -1.0f, 1.0000001f, -1.0000001f, 0.9999999f,
                          -0.9999999f, 2.5f, -2.5f, 1e-30f, -1e-30f, 3e38f, -3e38f, 0.5f};
    for (float v : vals) {
        CHECK_EQ(eccb_gt0(v), v > 0.0f);
        CHECK_EQ(eccb_lt0(v), v < 0.0f);
        CHECK_EQ(eccb_gt1(v), v > 1.0f);
        CHECK_EQ(eccb_ltm1(v), v < -1.0f);
        CHECK_EQ(eccb_clamp1(v), v > 1.0f ? 1.0f : (v < -1.0f ? -1.0f : v));
    }
    CHECK(eccb_finite(1.0f));
    CHECK(!eccb_finite(INFINITY));
    CHECK(!eccb_finite(-INFINITY));
    CHECK(!eccb_finite(NAN));
}

TEST(pwm8_is_round_of_abs_duty_times_255) {
    int bad = 0;
    for (int i = -200000; i <= 200000; ++i) {
        const float d = (float)i / 200000.0f;
        const double ref = floor(fabs((double)d) * 255.0 + 0.5);
        if (eccb_pwm8(d) != (uint8_t)ref) {
            // Exactly-half cases may differ by float rounding of d*255 in the reference.
            const double frac = fabs((double)d) * 255.0 - floor(fabs((double)d) * 255.0);
            if (fabs(frac - 0.5) > 1e-6 && ++bad < 5) {
                FAIL_AT("pwm8(%.7f) = %d, expected %d", d, eccb_pwm8(d), (int)ref);
            }
        }
    }
    CHECK_EQ(bad, 0);
    CHECK_EQ(eccb_pwm8(1.5f), 255);
    CHECK_EQ(eccb_pwm8(-1.0f), 255);
    CHECK_EQ(eccb_pwm8(0.0f), 0);
    CHECK_EQ(eccb_pwm8(0.5f), 128);  // 127.5 rounds half up
}

TEST(quadrature_truth_table) {
    // (A << 1) | B; A leading B: 00 -> 10 -> 11 -> 01 -> 00 counts +1 per step.
    const uint8_t fwd[4] = {0, 2, 3, 1};
    for (int i = 0; i < 4; ++i) {
        const uint8_t a = fwd[i];
        const uint8_t b = fwd[(i + 1) % 4];
        CHECK_EQ(eccb_quad_step(a, b), 1);
        CHECK_EQ(eccb_quad_step(b, a), -1);
        CHECK_EQ(eccb_quad_step(a, a), 0);
        CHECK_EQ(eccb_quad_step(a, fwd[(i + 2) % 4]), 0);  // both channels changed: lost edge
    }
}

TEST(quadrature_table_matches_step) {
    // The interrupts' table (ECCB_QUAD_TABLE_INIT) is eccb_quad_step for every transition.
    const int8_t table[16] = ECCB_QUAD_TABLE_INIT;
    for (uint8_t prev = 0; prev < 4; ++prev) {
        for (uint8_t s = 0; s < 4; ++s) {
            CHECK_EQ(table[(prev << 2) | s], eccb_quad_step(prev, s));
        }
    }
}

namespace {

struct LoopResult {
    double overshoot;    // peak beyond the setpoint (in the sense of motion), rad/s
    double t_settle;     // last time outside +-band, s
    double final_w;      // mean of the last 0.2 s, rad/s
    double ripple;       // max |w - sp| over the last 0.2 s
};

// Closed loop through the firmware's Motion (estimator + PID) against the motor model: wheel 0
// starts at rest, SET_SPEED(sp) at t = 0, run for `seconds`.
LoopResult closed_loop_step(float sp, double seconds, double band) {
    WheelModel m;
    Motion mo;
    EventQueue q;
    q.init();
    int32_t raw[2] = {0, 0};
    init_motion(&mo, raw);
    mo.set_speed(0, sp, &q, 0);
    LoopResult r = {0.0, 0.0, 0.0, 0.0};
    const int n = (int)(seconds * ECCB_CONTROL_RATE_HZ);
    const int tail = ECCB_CONTROL_RATE_HZ / 5;
    for (int k = 0; k < n; ++k) {
        raw[0] = m.counts();
        mo.tick(raw, raw, &q, (uint32_t)k * 1000u);
        m.step(mo.w[0].duty_out, ECCB_DT);
        const double t = (k + 1) * (double)ECCB_DT;
        const double beyond = sp >= 0 ? m.w - sp : sp - m.w;  // past the setpoint
        if (beyond > r.overshoot) {
            r.overshoot = beyond;
        }
        if (fabs(m.w - sp) > band) {
            r.t_settle = t;
        }
        if (k >= n - tail) {
            r.final_w += m.w / tail;
            if (fabs(m.w - sp) > r.ripple) {
                r.ripple = fabs(m.w - sp);
            }
        }
    }
    return r;
}

}  // namespace

TEST(pid_step_response_default_gains) {
    // 0 -> 10 rad/s (the rig's ~125 rpm is 13 rad/s), default gains, true wheel speed.
    const LoopResult r = closed_loop_step(10.0f, 2.0, 0.2);
    NOTE("overshoot %.3f rad/s, 2%% settling %.3f s, final %.3f rad/s, ripple %.3f rad/s",
         r.overshoot, r.t_settle, r.final_w, r.ripple);
    CHECK(r.overshoot <= 0.5);   // at most 5% overshoot
    CHECK(r.t_settle <= 0.40);   // within 2% (0.2 rad/s) by 0.4 s
    CHECK_NEAR(r.final_w, 10.0, 0.05);
    CHECK(r.ripple <= 0.2);
}

TEST(pid_step_response_reverse_and_high_speed) {
    const LoopResult r = closed_loop_step(-15.0f, 2.0, 0.3);
    NOTE("overshoot %.3f, settle %.3f s, final %.3f", r.overshoot, r.t_settle, r.final_w);
    CHECK_NEAR(r.final_w, -15.0, 0.1);
    CHECK(r.t_settle <= 0.6);
    CHECK(r.overshoot <= 0.75);  // 5%
}

TEST(pid_anti_windup_leaves_saturation_promptly) {
    // Ask for 30 rad/s, beyond the motor's 17 rad/s: the output sits at +1 for 5 s. Then ask
    // for 5 rad/s: the error changes sign and the output must leave the limit within a few ticks
    // (a wound-up integrator would hold it there for seconds), and the wheel must reach 5 rad/s.
    WheelModel m;
    Motion mo;
    EventQueue q;
    q.init();
    int32_t raw[2] = {0, 0};
    init_motion(&mo, raw);
    mo.set_speed(0, 30.0f, &q, 0);
    int k = 0;
    for (; k < 5 * ECCB_CONTROL_RATE_HZ; ++k) {
        raw[0] = m.counts();
        mo.tick(raw, raw, &q, 0);
        m.step(mo.w[0].duty_out, ECCB_DT);
    }
    CHECK_EQ(mo.w[0].duty_out, 1.0f);
    CHECK(mo.w[0].saturated());
    CHECK(mo.w[0].pid.integ_duty() <= 1.0f);
    mo.set_speed(0, 5.0f, &q, 0);
    int left_after = -1;
    for (int j = 0; j < 3 * ECCB_CONTROL_RATE_HZ; ++j) {
        raw[0] = m.counts();
        mo.tick(raw, raw, &q, 0);
        m.step(mo.w[0].duty_out, ECCB_DT);
        if (left_after < 0 && mo.w[0].duty_out < 1.0f) {
            left_after = j;
        }
    }
    NOTE("left saturation after %d ticks; speed after 3 s %.3f rad/s", left_after, m.w);
    CHECK(left_after >= 0 && left_after <= 3);
    CHECK(!mo.w[0].saturated());
    CHECK_NEAR(m.w, 5.0, 0.2);
}

TEST(pid_integrator_does_not_wind_up) {
    // Pure integral controller, error +13 rad/s for 5 s: an unguarded integrator would reach
    // 65 duty and need 5 s of opposite error to come back. Here it stops at the limit and the
    // output leaves +1 within a tick of the error changing sign.
    Pid p;
    PidGains g = {0.0f, 1.0f, 0.0f, 0.0f};
    p.set_gains(g, default_scale());
    p.reset();
    for (int k = 0; k < 5000; ++k) {
        p.update_rad_s(30.0f, 17.0f);
    }
    CHECK(p.saturated);
    CHECK(p.integ_duty() <= 1.0f + 1e-6f);
    int ticks = 0;
    while (p.update_rad_s(5.0f, 17.0f) >= 1.0f && ticks < 10000) {
        ++ticks;
    }
    NOTE("left +1 after %d ticks", ticks);
    CHECK(ticks <= 1);
}

TEST(pid_holds_integrator_while_feedforward_saturates) {
    // Conditional integration: the feed-forward alone saturates the output (kff*30 = 1.74), so
    // the integrator must not grow at all, and after the setpoint drops the output follows
    // feed-forward + P at once instead of carrying a wound-up integral.
    Pid p;
    PidGains g = {0.1f, 1.0f, 0.0f, 0.058f};
    p.set_gains(g, default_scale());
    p.reset();
    for (int k = 0; k < 5000; ++k) {
        CHECK_EQ(p.update_rad_s(30.0f, 17.0f), 1.0f);
    }
    CHECK_EQ(p.integ_duty(), 0.0f);
    CHECK_NEAR(p.update_rad_s(5.0f, 5.0f), 0.058f * 5.0f, 1e-3);
}

TEST(pid_integrator_bounded_to_duty_range) {
    // Error positive while the output is saturated negative (feed-forward -5 duty): integrating
    // is allowed (it pulls out of saturation) but the integrator stays within [-1, 1].
    Pid p;
    PidGains g = {0.0f, 1.0f, 0.0f, 1.0f};
    p.set_gains(g, default_scale());
    p.reset();
    for (int k = 0; k < 10000; ++k) {
        p.update_rad_s(-5.0f, -10.0f);
    }
    CHECK(p.integ_duty() <= 1.0f);
    CHECK(p.integ_duty() >= 0.99f);
}

TEST(pid_anti_windup_negative_side) {
    Pid p;
    PidGains g = {0.1f, 1.0f, 0.0f, 0.0f};
    p.set_gains(g, default_scale());
    p.reset();
    for (int k = 0; k < 10000; ++k) {
        CHECK_EQ(p.update_rad_s(-40.0f, 0.0f), -1.0f);  // error -40 rad/s for 10 s
    }
    CHECK(p.saturated);
    CHECK(p.integ_duty() >= -1.0f);
    // Error sign change: +1 rad/s. u = kp*1 + I, and I has not wound beyond -1.
    float u = p.update_rad_s(1.0f, 0.0f);
    int ticks = 0;
    while (u <= -1.0f && ticks < 1000) {
        u = p.update_rad_s(1.0f, 0.0f);
        ++ticks;
    }
    NOTE("left -1 after %d more ticks", ticks);
    CHECK(ticks <= 1);
}

TEST(pid_bumpless_switch_from_open_loop) {
    // Open loop at duty 0.5 until steady, then SET_SPEED to the speed it runs at: the duty must
    // not jump (the integrator starts from the duty in force), and it stays smooth afterwards.
    WheelModel m;
    Motion mo;
    EventQueue q;
    q.init();
    int32_t raw[2] = {0, 0};
    init_motion(&mo, raw);
    mo.set_duty(0, 0.5f, &q, 0);
    for (int k = 0; k < 1000; ++k) {
        raw[0] = m.counts();
        mo.tick(raw, raw, &q, 0);
        m.step(mo.w[0].duty_out, ECCB_DT);
    }
    CHECK_EQ(mo.w[0].duty_out, 0.5f);
    const float w_now = mo.w[0].est.w(default_scale().speed_scale);
    mo.set_speed(0, w_now, &q, 0);
    float prev = 0.5f;
    float max_step = 0.0f;
    for (int k = 0; k < 200; ++k) {
        raw[0] = m.counts();
        mo.tick(raw, raw, &q, 0);
        m.step(mo.w[0].duty_out, ECCB_DT);
        const float step = fabsf(mo.w[0].duty_out - prev);
        if (k == 0) {
            CHECK_NEAR(mo.w[0].duty_out, 0.5f, 0.02f);
        }
        if (step > max_step) {
            max_step = step;
        }
        prev = mo.w[0].duty_out;
    }
    NOTE("largest duty step after the switch: %.4f", max_step);
    CHECK(max_step < 0.03f);
    CHECK_NEAR(m.w, w_now, 0.3);
    // With feed-forward the integrator takes the rest: I = duty - kff*w.
    Pid p;
    PidGains g = {0.1f, 1.0f, 0.0f, 0.05f};
    p.set_gains(g, default_scale());
    p.start(0.6f, 8.0f);
    CHECK_NEAR(p.integ_duty(), 0.6f - 0.05f * 8.0f, 1e-6);
    CHECK_NEAR(p.update_rad_s(8.0f, 8.0f), 0.6f, 1e-3);
}

TEST(pid_derivative_on_measurement) {
    Pid p;
    PidGains g = {0.0f, 0.0f, 0.01f, 0.0f};
    p.set_gains(g, default_scale());
    p.reset();
    CHECK_EQ(p.update_rad_s(5.0f, 0.0f), 0.0f);  // first update: no derivative history, no kick
    // Measurement up 0.001 rad/s in one tick = 1 rad/s^2: -kd * 1 = -0.01.
    CHECK_NEAR(p.update_rad_s(5.0f, 0.001f), -0.01f, 1e-6);
    CHECK_EQ(p.update_rad_s(100.0f, 0.001f), 0.0f);  // a setpoint step alone gives no derivative
}

TEST(scheduler_rate_and_overruns) {
    TickScheduler s;
    s.init(0);
    int ticks = 0;
    // Poll every 7 us for 1 s: exactly 1000 ticks, no overrun.
    for (uint32_t t = 0; t < 1000000 + 7; t += 7) {
        if (s.poll(t)) {
            ++ticks;
            s.finish(100);
        }
    }
    CHECK_EQ(ticks, 1000);
    CHECK_EQ(s.overruns, 0);
    CHECK_EQ(s.loop_max, 100);
    // A tick that runs 1.2 ms counts as an overrun; a poll 3 ms late drops the lost ticks.
    s.finish(1200);
    CHECK_EQ(s.overruns, 1);
    CHECK(s.overran);
    s.clear_max();
    CHECK(!s.overran);
    CHECK_EQ(s.loop_max, 0);
    const uint32_t late = s.due + 3000;
    CHECK(s.poll(late));
    s.finish(10);
    CHECK_EQ(s.overruns, 2);
    CHECK_EQ(s.due, late + ECCB_CONTROL_PERIOD_US);  // restarted from now: no burst
    CHECK(!s.poll(late + 10));
    // Wrap of the microsecond clock.
    s.init(0xFFFFFF00UL);
    CHECK(!s.poll(0xFFFFFF10UL));
    CHECK(s.poll((uint32_t)(0xFFFFFF00UL + 1000u)));
}
