// Speed estimate, wheel angle, PID speed controller and the control-tick scheduler.
//
// Plain C++ (no Arduino or AVR headers): the sketch runs it at ECCB_CONTROL_RATE_HZ and the host's
// unit tests (firmware/tests) run it against a motor model. Everything is fixed-size, no heap.
// Floats are single precision; the per-tick path avoids divisions (reciprocals are precomputed)
// because the AVR has no FPU and a float division costs ~30 us there, and the PID runs in fixed
// point (see Pid).
#ifndef ECCB_CONTROL_H
#define ECCB_CONTROL_H

#include <stdint.h>

#include "config.h"

static const float ECCB_TWO_PI = 6.28318530718f;

// The tick period, fixed at compile time so that the compiler folds it into constants.
static const float ECCB_RATE_HZ = (float)ECCB_CONTROL_RATE_HZ;
static const float ECCB_DT = 1.0f / (float)ECCB_CONTROL_RATE_HZ;

// What one encoder count means, for the settings' counts per revolution (docs/protocol.md 3.2):
// computed once when the counts per revolution change, never per tick (a float division costs
// ~30 us on the AVR). set() computes exactly the expressions the compiler once folded.
struct CountScale {
    uint16_t cpr;            // counts per wheel revolution
    float rad_per_count;     // 2*pi / cpr
    float speed_scale;       // the speed estimate's rad/s per count of difference over the window
    float counts_per_rad_s;  // its inverse: counts of difference per rad/s (the PID's speed unit)

    void set(uint16_t counts_per_rev);
};

// Out of line on purpose: inlined, each float comparison is a library call plus register moves,
// and these helpers are used often enough for that to cost flash.
float eccb_clampf(float v, float lo, float hi);

// Float tests on the IEEE 754 bit pattern: integer compares of a few cycles instead of the AVR
// float library's ~50-cycle comparison calls, on the control tick's hot path. Exact for every
// value except NaN (which never reaches them: all inputs are checked finite on arrival).
inline uint32_t eccb_bits(float v) {
    union {
        float f;
        uint32_t u;
    } c;
    c.f = v;
    return c.u;
}
inline bool eccb_gt0(float v) { return (int32_t)eccb_bits(v) > 0; }          // v > 0
inline bool eccb_lt0(float v) { return eccb_bits(v) > 0x80000000UL; }         // v < 0
inline bool eccb_gt1(float v) { return (int32_t)eccb_bits(v) > 0x3F800000L; }  // v > 1
inline bool eccb_ltm1(float v) { return eccb_bits(v) > 0xBF800000UL; }         // v < -1
// clamp to [-1, 1]
inline float eccb_clamp1(float v) { return eccb_gt1(v) ? 1.0f : (eccb_ltm1(v) ? -1.0f : v); }
// round(|v| * 255) for |v| <= 1, in integer arithmetic on the bits (the 8-bit PWM value).
uint8_t eccb_pwm8(float v);
// True for a finite float (not NaN, not +-inf), without libm: NaN - NaN and inf - inf are NaN.
bool eccb_finite(float v);
// The index of the first of `n` consecutive little-endian f32 gains at p that is not finite and
// >= 0 (SET_PID's and the settings' rule), or -1 if all are.
int8_t eccb_gains_check(const uint8_t* p, uint8_t n);

// Speed from encoder counts over a sliding window: w = (c[k] - c[k-N]) * 2*pi / (cpr * N * dt).
//
// Why a window and not edge timing: at 1 kHz one count of a 1920-count wheel is 3.3 rad/s, so a
// one-tick difference is useless; a 16-tick window gives 0.2 rad/s resolution at a delay of 8 ms,
// small against the 90 ms mechanical time constant and the ~480 ms period of a wheel turn, and it
// costs one subtraction and one multiplication per tick, no timestamps in the interrupt.
// The history keeps only the low 16 bits of each count: the difference over a window is far below
// 2^15 at any speed the motor reaches, so 16-bit wrapping arithmetic is exact and halves the RAM.
// It takes raw (never reset) counts, so RESET_ENCODERS does not disturb it.
// The tick stores only the integer count difference, which the PID takes as it is; the float
// speed is computed only for telemetry and the bumpless switch into closed loop.
struct SpeedEstimator {
    uint16_t hist[ECCB_SPEED_WINDOW];  // low 16 bits of the counts of the last N ticks
    uint8_t idx;                       // slot of the oldest count (= the next to overwrite)
    int16_t diff;                      // counts over the window at the last update

    // `raw` the current count: the history is filled with it, so the estimate starts at 0 (as if
    // the wheel had been still). One update per tick.
    void init(int32_t raw);
    // One tick: the new count in.
    void update(int32_t raw);
    // The speed estimate, rad/s (`scale`: CountScale::speed_scale).
    float w(float scale) const { return diff == 0 ? 0.0f : (float)diff * scale; }
};

// The wheel's angle in whole counts, 0 <= pos < cpr, tracked incrementally from the (resettable)
// count so that no 32-bit division runs per tick. Angle = 2*pi*pos/cpr = 2*pi*(count mod cpr)/cpr
// with the modulo toward minus infinity (docs/protocol.md section 3). It starts where the count
// is 0 (boot, RESET_ENCODERS). A tick moves the count by far less than a turn (at most ~420
// counts even for a 65535-count wheel at 40 rad/s), so one add or subtract of cpr normalises it.
struct WheelAngle {
    int32_t last;   // count at the last update
    uint16_t pos;   // count mod cpr

    void init() {  // count 0, angle 0
        last = 0;
        pos = 0;
    }
    void update(int32_t count, uint16_t cpr);
    // The counts per revolution changed: pos for the count of the last update, modulo the new cpr.
    void rescale(uint16_t cpr);
    float rad(const CountScale& s) const { return (float)pos * s.rad_per_count; }
};

struct PidGains {
    float kp;   // duty per rad/s of error
    float ki;   // duty per rad of integrated error (duty per rad/s per s)
    float kd;   // duty per rad/s^2 (on the measurement, see Pid)
    float kff;  // feed-forward duty per rad/s of setpoint
};

// Speed PID with feed-forward, output a duty in [-1, 1]:
//
//   u = kff*sp + kp*e + I - kd*dw/dt,    e = sp - w,    I += ki*e*dt
//
// - The integrator I is kept in duty units, so changing ki at run time does not bump the output.
// - The derivative acts on the measurement, not the error: a setpoint step gives no kick.
// - Anti-windup by conditional integration: the integrator does not grow while the output is
//   saturated and the error would drive it further into saturation, and |I| <= 1. So after a long
//   saturation the output leaves the limit as soon as the error changes sign.
// - Bumpless switching from open loop: start() sets I so that the controller would hold the
//   present operating point with the duty in force: I = duty - kff*w (= the duty when kff = 0).
//
// Fixed point, because an AVR float addition or multiplication costs 100-150 cycles and a 32-bit
// integer one a few to ~40. Formats:
//   speed, error   Q8 counts per window (SpeedEstimator::diff * 256; 1 LSB = 0.0008 rad/s)
//   duty, I, terms Q24 (1.0 = 2^24), int32
//   kp_q           duty Q26 per Q8 count (kp * speed_scale * 2^18): kp*e = (e*kp_q) >> 2
//   ki_q           duty Q30 per Q8 count and tick (ki * dt * speed_scale * 2^22): >> 6
// Products saturate instead of overflowing (the gains may be any finite value >= 0): e*kp_q at
// +-2^30 (16 duty), e*ki_q at +-2^30 (one full duty per tick); the feed-forward and derivative
// terms at 16 duty. Since the output is clamped to [-1, 1] and |I| <= 1, a term beyond those
// limits only differs from the exact controller if another term of opposite sign cancels more
// than 15 duty of it. Rounded shifts (half up) keep the terms unbiased.
// The feed-forward kff*sp and the setpoint's conversion to Q8 counts are done in float once per
// setpoint (cached, compared by bit pattern). The derivative term, when kd != 0 (not the default),
// stays in float on the measurement in counts per window. The output is converted to float once
// (exactly: |u| <= 2^24), which the motor outputs and telemetry take.
struct Pid {
    float kp;         // as set (duty per rad/s), for reading back
    float kff;        // duty per rad/s of setpoint
    float kd_c;       // kd / dt * speed_scale: duty per count per window of change per tick
    float q8_per_rad_s;  // counts_per_rad_s * 256: the setpoint's conversion to Q8 counts
    int32_t kp_q;     // see above
    int32_t ki_q;
    int32_t kp_lim;   // |e| above which e * kp_q saturates (2^30 / kp_q)
    int32_t ki_lim;   // the same for ki_q
    int32_t integ;    // I, duty Q24, |I| <= 2^24
    float prev_meas;  // measurement at the previous update (counts per window), for the derivative
    bool have_prev;   // false on the first update after reset/start: no derivative term
    bool saturated;   // the last output was at its limit: |u| >= 1 before clamping
    // For the setpoint whose IEEE 754 bits are sp_bits (valid while sp_valid): kff * sp in Q24
    // and the setpoint in Q8 counts per window.
    bool sp_valid;
    uint32_t sp_bits;
    int32_t ff_q;
    int32_t sp_q;

    // Keeps the controller state. `s`: what a count means (the gains act on counts per window).
    void set_gains(const PidGains& g, const CountScale& s);
    void reset();                                // I = 0, no derivative history
    void start(float duty_in_force, float meas);  // bumpless entry into closed loop; meas rad/s
    // One tick (dt = ECCB_DT): setpoint sp in rad/s, the measurement as the estimator's count
    // difference over the window (SpeedEstimator::diff). The firmware's path.
    float update(float sp, int16_t diff) { return update_q(sp, (int32_t)diff * 256, 0); }
    // The same with the measurement in rad/s, rounded to Q8 counts for P and I and unrounded for
    // the derivative: for the host tests, which state their cases in rad/s.
    float update_rad_s(float sp, float meas) {
        const float meas_c = meas * q8_per_rad_s * (1.0f / 256.0f);
        return update_q(sp, q8_counts(meas), &meas_c);
    }
    float integ_duty() const { return (float)integ * (1.0f / 16777216.0f); }  // I as a duty

    // round(v * q8_per_rad_s), half away from zero; |v| well below 2^20 rad/s.
    int32_t q8_counts(float v) const;

   private:
    // meas_q: Q8 counts per window; meas_c: the same in float if finer than meas_q (host tests),
    // else null (the derivative then uses meas_q / 256, exact for the firmware's whole counts).
    float update_q(float sp, int32_t meas_q, const float* meas_c);
};

// A micros()-driven fixed-rate scheduler. poll(now) says whether a tick is due; ticks are spaced
// exactly `period` apart on average (due += period), so jitter in the main loop does not change
// the rate. A tick that starts one full period late or later has lost ticks: it counts as an
// overrun and the schedule restarts from `now` (no burst of catch-up ticks). A tick whose own
// execution exceeded the period is an overrun too (at most one count per tick).
struct TickScheduler {
    uint32_t due;        // start time of the next tick, us (wrapping); period ECCB_CONTROL_PERIOD_US
    uint16_t overruns;   // cumulative, wraps at 2^16
    uint16_t loop_max;   // longest execution since clear_max(), us
    bool overran;        // an overrun since clear_max()
    bool late;           // the current tick started a period late (set by poll)

    void init(uint32_t now);
    bool poll(uint32_t now);
    void finish(uint32_t exec_us);  // after the tick: its execution time
    void clear_max() {
        loop_max = 0;
        overran = false;
    }
};

#endif  // ECCB_CONTROL_H
