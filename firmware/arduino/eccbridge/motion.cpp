// Per-wheel motion state and the control tick (see motion.h). Plain C++.
#include "motion.h"

#include <string.h>

void Motion::init(const int32_t raw[ECCB_N_WHEELS]) {
    // All zero is: idle, open loop, duties and setpoints 0, PID reset, no table, no run
    // (IEEE 754 0.0f is all zero bits).
    memset(w, 0, sizeof w);
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        w[i].est.init(raw[i]);
    }
}

void Motion::set_counts_per_rev(uint16_t cpr) {
    scale.set(cpr);
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        w[i].angle.rescale(cpr);
    }
}

void Motion::abort_profile(uint8_t i, EventQueue* q, uint32_t t_us) {
    if (w[i].run.running) {
        w[i].run.running = false;
        q->push(t_us, EV_PROFILE_ABORTED, i, 0);
    }
}

void Motion::enter_closed(uint8_t i) {
    Wheel& h = w[i];
    if (!h.closed) {
        h.pid.start(h.duty_out, h.est.w(scale.speed_scale));
        h.closed = true;
    }
}

void Motion::set_duty(uint8_t i, float duty, EventQueue* q, uint32_t t_us) {
    abort_profile(i, q, t_us);
    Wheel& h = w[i];
    h.mode = MODE_DUTY;
    h.closed = false;
    h.duty_cmd = duty;
    h.setpoint = 0.0f;
}

void Motion::set_speed(uint8_t i, float sp, EventQueue* q, uint32_t t_us) {
    abort_profile(i, q, t_us);
    enter_closed(i);
    Wheel& h = w[i];
    h.mode = MODE_SPEED;
    h.setpoint = sp;
}

void Motion::idle(uint8_t i, EventQueue* q, uint32_t t_us) {
    abort_profile(i, q, t_us);
    Wheel& h = w[i];
    h.mode = MODE_IDLE;
    h.closed = false;
    h.duty_cmd = 0.0f;
    h.setpoint = 0.0f;
    h.pid.reset();
}

void Motion::begin_profile(uint8_t i, uint8_t kind, uint8_t n_points, uint8_t options,
                           float duration_s, EventQueue* q, uint32_t t_us) {
    if (w[i].run.running) {
        idle(i, q, t_us);
    }
    profile_begin(&w[i].table, kind, n_points, options, duration_s);
}

void Motion::start_profile(uint8_t i, EventQueue* q, uint32_t t_us) {
    abort_profile(i, q, t_us);
    Wheel& h = w[i];
    if (h.table.is_speed()) {
        enter_closed(i);
        h.setpoint = h.table.y[0];
    } else {
        h.closed = false;
        h.setpoint = 0.0f;
        h.duty_cmd = h.table.y[0];
    }
    h.mode = MODE_PROFILE;
    profile_start(&h.run, h.table);
}

bool Motion::profile_running() const {
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        if (w[i].run.running) {
            return true;
        }
    }
    return false;
}

// Out of line: inlined into loop() (LTO) it shares main's register pressure and stack frame, and
// every access to a spilled value costs a pointer adjustment; alone it is faster and smaller.
__attribute__((noinline)) void Motion::tick(const int32_t raw[ECCB_N_WHEELS],
                                            const int32_t count[ECCB_N_WHEELS], EventQueue* q,
                                            uint32_t t_us) {
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        Wheel& h = w[i];
        h.est.update(raw[i]);
        h.angle.update(count[i], scale.cpr);
        if (h.mode == MODE_PROFILE && h.run.running) {
            float v;
            const bool more = profile_step(&h.run, h.table, h.angle.rad(scale), &v);
            if (h.closed) {
                h.setpoint = v;
            } else {
                h.duty_cmd = v;
            }
            if (!more) {
                q->push(t_us, EV_PROFILE_DONE, i, 0);
                if (h.table.options & PO_HOLD) {
                    h.mode = h.closed ? MODE_SPEED : MODE_DUTY;  // the last value stays in force
                } else {
                    h.mode = MODE_IDLE;
                    h.closed = false;
                    h.duty_cmd = 0.0f;
                    h.setpoint = 0.0f;
                    h.pid.reset();
                }
            }
        }
        if (h.closed) {
            h.duty_out = h.pid.update(h.setpoint, h.est.diff);
        } else {
            // duty_cmd is within [-1, 1]: commands and profile tables are checked on arrival.
            h.duty_out = h.mode == MODE_IDLE ? 0.0f : h.duty_cmd;
        }
    }
}
