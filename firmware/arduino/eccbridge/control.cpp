// Speed estimate, wheel angle, PID and tick scheduler (see control.h). Plain C++.
#include "control.h"

#include <string.h>

__attribute__((noinline)) float eccb_clampf(float v, float lo, float hi) {
    return v < lo ? lo : (v > hi ? hi : v);
}

__attribute__((noinline)) bool eccb_finite(float v) { return (v - v) == 0.0f; }

int8_t eccb_gains_check(const uint8_t* p, uint8_t n) {
    for (uint8_t k = 0; k < n; ++k) {
        float g;
        memcpy(&g, p + 4 * k, 4);
        if (!eccb_finite(g) || g < 0.0f) {
            return (int8_t)k;
        }
    }
    return -1;
}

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

// Out of line, as WheelAngle::update: inlined into Motion::tick they were slower (register
// pressure, spills) and larger.
__attribute__((noinline)) void SpeedEstimator::update(int32_t raw) {
    const uint16_t now = (uint16_t)raw;
    // Wrapping 16-bit difference, reinterpreted as signed (exact while |diff| < 2^15).
    const uint16_t du = (uint16_t)(now - hist[idx]);
    diff = du < 0x8000u ? (int16_t)du : (int16_t)(-(int16_t)(uint16_t)(0xFFFFu - du) - 1);
    hist[idx] = now;
    idx = (uint8_t)(idx + 1 >= ECCB_SPEED_WINDOW ? 0 : idx + 1);
}

void CountScale::set(uint16_t counts_per_rev) {
    cpr = counts_per_rev;
    const float c = (float)counts_per_rev;
    rad_per_count = ECCB_TWO_PI / c;
    speed_scale = ECCB_TWO_PI * (float)ECCB_CONTROL_RATE_HZ / (c * (float)ECCB_SPEED_WINDOW);
    counts_per_rad_s = 1.0f / speed_scale;
}

void WheelAngle::rescale(uint16_t cpr) {
    const int32_t m = last % (int32_t)cpr;  // toward zero in C++: then into [0, cpr)
    pos = (uint16_t)(m < 0 ? m + cpr : m);
}

__attribute__((noinline)) void WheelAngle::update(int32_t count, uint16_t counts_per_rev) {
    const int32_t delta = (int32_t)((uint32_t)count - (uint32_t)last);
    last = count;
    if (delta == 0) {
        return;
    }
    const int32_t cpr = counts_per_rev;
    int32_t p = (int32_t)pos + delta;
    while (p >= cpr) {
        p -= cpr;
    }
    while (p < 0) {
        p += cpr;
    }
    pos = (uint16_t)p;
}

namespace {

const int32_t Q24_ONE = 16777216L;     // 1.0 in Q24
const int32_t TERM_LIM = 268435456L;  // 16 duty in Q24: the feed-forward and derivative limits
const int32_t PROD_LIM = 1073741824L;  // 2^30: the saturation of e * kp_q and e * ki_q

// A gain g >= 0 (float, already in its fixed-point scale) to int32, rounded, at most 2^30.
int32_t gain_q(float g) {
    if (!(g < 1073741824.0f)) {
        return PROD_LIM;
    }
    return (int32_t)(g + 0.5f);
}

// |e| above which e * g overflows PROD_LIM.
int32_t gain_lim(int32_t g) { return g == 0 ? PROD_LIM : PROD_LIM / g; }

// e * g, saturated at +-PROD_LIM (g >= 0; lim = gain_lim(g)).
inline int32_t mul_sat(int32_t e, int32_t g, int32_t lim) {
    if (e > lim) {
        return PROD_LIM;
    }
    if (e < -lim) {
        return -PROD_LIM;
    }
    return e * g;
}

// A duty in float to Q24, truncated toward zero, saturated at +-16 (TERM_LIM). Out of line, as
// q8_counts: used off the per-tick path (setpoint changes, start, derivative), where flash
// matters more than a call.
__attribute__((noinline)) int32_t duty_q24(float v) {
    if (!(v < 16.0f)) {
        return TERM_LIM;
    }
    if (!(v > -16.0f)) {
        return -TERM_LIM;
    }
    return (int32_t)(v * 16777216.0f);  // exact product, then truncation
}

int32_t clamp_q24(int32_t v) { return v > Q24_ONE ? Q24_ONE : (v < -Q24_ONE ? -Q24_ONE : v); }

// u (|u| <= 2^24) as a float: the conversion is exact, and so is the scaling by 2^-24, done on
// the exponent instead of by a float multiplication.
float q24_float(int32_t u) {
    if (u == 0) {
        return 0.0f;
    }
    // At the limit (flat out, a common case): skips the ~60-cycle integer conversion.
    if (u == Q24_ONE) {
        return 1.0f;
    }
    if (u == -Q24_ONE) {
        return -1.0f;
    }
    union {
        float f;
        uint32_t b;
    } c;
    c.f = (float)u;
    c.b -= (uint32_t)24 << 23;
    return c.f;
}

}  // namespace

__attribute__((noinline)) int32_t Pid::q8_counts(float v) const {
    const float c = v * q8_per_rad_s;
    return (int32_t)(c >= 0.0f ? c + 0.5f : c - 0.5f);
}

void Pid::set_gains(const PidGains& g, const CountScale& s) {
    kp = g.kp;
    kff = g.kff;
    const float scale = s.speed_scale;
    q8_per_rad_s = s.counts_per_rad_s * 256.0f;
    kd_c = (g.kd * ECCB_RATE_HZ) * scale;
    kp_q = gain_q(g.kp * (scale * 262144.0f));                 // * 2^18
    ki_q = gain_q((g.ki * ECCB_DT) * (scale * 4194304.0f));    // * 2^22
    kp_lim = gain_lim(kp_q);
    ki_lim = gain_lim(ki_q);
    sp_valid = false;  // kff changed: kff * sp must be recomputed
}

void Pid::reset() {
    integ = 0;
    prev_meas = 0.0f;
    have_prev = false;
    saturated = false;
}

void Pid::start(float duty_in_force, float meas) {
    integ = duty_q24(eccb_clampf(duty_in_force - kff * meas, -1.0f, 1.0f));
    have_prev = false;
    saturated = false;
}

float Pid::update_q(float sp, int32_t meas_q, const float* meas_c) {
    const uint32_t b = eccb_bits(sp);
    if (!sp_valid || b != sp_bits) {
        ff_q = duty_q24(kff * sp);
        sp_q = q8_counts(sp);
        sp_bits = b;
        sp_valid = true;
    }
    const int32_t e = sp_q - meas_q;  // Q8 counts per window
    int32_t base = ff_q + ((mul_sat(e, kp_q, kp_lim) + 2) >> 2);
    if ((eccb_bits(kd_c) & 0x7FFFFFFFUL) != 0) {  // kd != 0 (+0 and -0 alike)
        const float m = meas_c != 0 ? *meas_c : (float)(meas_q / 256);
        if (have_prev) {
            base -= duty_q24(kd_c * (m - prev_meas));
        }
        prev_meas = m;
        have_prev = true;
    }
    const int32_t i_new = clamp_q24(integ + ((mul_sat(e, ki_q, ki_lim) + 32) >> 6));
    int32_t u = base + i_new;
    // Conditional integration: no integration that pushes further into saturation.
    if (u > Q24_ONE ? e > 0 : (u < -Q24_ONE && e < 0)) {
        u = base + integ;  // hold I
    } else {
        integ = i_new;
    }
    saturated = u >= Q24_ONE || u <= -Q24_ONE;  // |u| >= 1: at the limit
    return q24_float(clamp_q24(u));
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
