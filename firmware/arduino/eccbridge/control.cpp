// Speed estimate, wheel angle, PID and tick scheduler (see control.h). Plain C++.
#include "control.h"

__attribute__((noinline)) float eccb_clampf(float v, float lo, float hi) {
    return v < lo ? lo : (v > hi ? hi : v);
}

__attribute__((noinline)) bool eccb_finite(float v) { return (v - v) == 0.0f; }

uint8_t eccb_pwm8(float v) {
    const uint32_t b = eccb_bits(v) & 0x7FFFFFFFUL;  // |v|
    if (b >= 0x3F800000UL) {
        return 255;  // |v| >= 1
    }
    // |v| = m * 2^(e - 150) with the 24-bit mantissa m (implicit 1) and the biased exponent e,
    // so |v| * 255 = m * 255 / 2^(150 - e), rounded half up; |v| < 2^-9 rounds to 0 (< 0.5/255).
    // Written with byte-sized shifts: avr-gcc -Os turns a 32-bit shift by n into an n-step loop.
    const uint8_t e = (uint8_t)((uint8_t)((uint8_t)(b >> 24) << 1) | (uint8_t)((uint8_t)(b >> 16) >> 7));
    if (e < 118) {
        return 0;
    }
    const uint32_t m = (b & 0x7FFFFFUL) | 0x800000UL;
    const uint32_t p = (m << 8) - m;  // m * 255 < 2^32
    // floor(p / 2^(shift - 1)) with shift = 150 - e in 24..32, from the top 16 bits of p (the
    // bits below 2^16 cannot matter for a divisor of 2^23 or more), then halve with rounding.
    const uint16_t q = (uint16_t)(p >> 16);
    const uint16_t r = (uint16_t)((q >> (uint8_t)(150 - e - 17)) + 1u);
    return (uint8_t)(r >> 1);
}

void SpeedEstimator::init(int32_t raw) {
    for (uint8_t i = 0; i < ECCB_SPEED_WINDOW; ++i) {
        hist[i] = (uint16_t)raw;
    }
    idx = 0;
    diff = 0;
}

void SpeedEstimator::update(int32_t raw) {
    const uint16_t now = (uint16_t)raw;
    // Wrapping 16-bit difference, reinterpreted as signed (exact while |diff| < 2^15).
    const uint16_t du = (uint16_t)(now - hist[idx]);
    diff = du < 0x8000u ? (int16_t)du : (int16_t)(-(int16_t)(uint16_t)(0xFFFFu - du) - 1);
    hist[idx] = now;
    idx = (uint8_t)(idx + 1 >= ECCB_SPEED_WINDOW ? 0 : idx + 1);
}

void WheelAngle::update(int32_t count) {
    const int32_t delta = (int32_t)((uint32_t)count - (uint32_t)last);
    last = count;
    if (delta == 0) {
        return;
    }
    const int32_t cpr = ECCB_ENCODER_CPR;
    int32_t p = (int32_t)pos + delta;
    while (p >= cpr) {
        p -= cpr;
    }
    while (p < 0) {
        p += cpr;
    }
    pos = (uint16_t)p;
}

void Pid::set_gains(const PidGains& g) {
    kp = g.kp;
    ki_dt = g.ki * ECCB_DT;
    kd_rate = g.kd * ECCB_RATE_HZ;
    kff = g.kff;
}

void Pid::reset() {
    integ = 0.0f;
    prev_meas = 0.0f;
    have_prev = false;
    saturated = false;
}

void Pid::start(float duty_in_force, float meas) {
    integ = eccb_clampf(duty_in_force - kff * meas, -1.0f, 1.0f);
    have_prev = false;
    saturated = false;
}

float Pid::update(float sp, float meas) {
    const float e = sp - meas;
    float base = kff * sp + kp * e;
    if (kd_rate != 0.0f) {
        if (have_prev) {
            base -= kd_rate * (meas - prev_meas);
        }
        prev_meas = meas;
        have_prev = true;
    }
    const float i_new = eccb_clamp1(integ + ki_dt * e);
    float u = base + i_new;
    // Conditional integration: no integration that pushes further into saturation.
    if (eccb_gt1(u) ? eccb_gt0(e) : (eccb_ltm1(u) && eccb_lt0(e))) {
        u = base + integ;  // hold I
    } else {
        integ = i_new;
    }
    saturated = (eccb_bits(u) & 0x7FFFFFFFUL) >= 0x3F800000UL;  // |u| >= 1: at the limit
    return eccb_clamp1(u);
}

void TickScheduler::init(uint32_t now) {
    due = now + ECCB_CONTROL_PERIOD_US;
    overruns = 0;
    loop_max = 0;
    overran = false;
    late = false;
}

bool TickScheduler::poll(uint32_t now) {
    const uint32_t lateness = now - due;
    if ((int32_t)lateness < 0) {
        return false;
    }
    late = lateness >= ECCB_CONTROL_PERIOD_US;
    if (late) {
        due = now;  // drop the lost ticks; restart the grid here
    }
    due += ECCB_CONTROL_PERIOD_US;
    return true;
}

void TickScheduler::finish(uint32_t exec_us) {
    const uint16_t e = exec_us > 0xFFFFu ? (uint16_t)0xFFFFu : (uint16_t)exec_us;
    if (e > loop_max) {
        loop_max = e;
    }
    if (late || exec_us > ECCB_CONTROL_PERIOD_US) {
        ++overruns;
        overran = true;
    }
    late = false;
}
