// Per-wheel motion state: idle / open-loop duty / closed-loop speed / profile, and the control
// tick that turns encoder counts into duties. Plain C++ (host-tested); commands.cpp validates
// requests before calling it, the sketch writes `duty_out` to the H-bridge after each tick.
//
// Modes (TELEMETRY.mode):
//   IDLE    duty 0, not commanded: boot, STOP, host timeout, ESTOP, a profile ending without HOLD,
//           PROFILE_BEGIN on a wheel whose profile was running.
//   DUTY    open-loop duty (SET_DUTY; a duty profile ending with HOLD).
//   SPEED   closed-loop speed (SET_SPEED; a speed profile ending with HOLD).
//   PROFILE a profile runs (duty kinds open loop, speed kinds closed loop).
// Entering closed loop from open loop is bumpless (Pid::start from the duty in force); changing
// the setpoint while already in closed loop keeps the integrator.
#ifndef ECCB_MOTION_H
#define ECCB_MOTION_H

#include <stdint.h>

#include "config.h"
#include "control.h"
#include "profile.h"
#include "report.h"

struct Wheel {
    uint8_t mode;     // ProtoMode
    bool closed;      // the PID computes duty_out
    float duty_cmd;   // open-loop duty (DUTY, duty profiles)
    float setpoint;   // rad/s while closed
    float duty_out;   // duty of the last tick, [-1, 1]
    Pid pid;
    SpeedEstimator est;
    WheelAngle angle;
    ProfileTable table;
    ProfileRun run;

    float speed_setpoint() const { return closed ? setpoint : 0.0f; }
    bool saturated() const { return closed && pid.saturated; }
};

struct Motion {
    Wheel w[ECCB_N_WHEELS];
    CountScale scale;  // both wheels' encoders (the settings' counts_per_rev)

    // raw: the never-reset counts now (speed); the host's counts start at 0 (angle 0). The
    // device sets the counts per revolution and the gains next (device_apply_settings).
    void init(const int32_t raw[ECCB_N_WHEELS]);
    // New counts per revolution: the angles follow; the gains must be set again after (they
    // act on counts per speed window).
    void set_counts_per_rev(uint16_t cpr);

    // Commands (arguments already validated). Events go to q with time t_us.
    void set_duty(uint8_t i, float duty, EventQueue* q, uint32_t t_us);
    void set_speed(uint8_t i, float sp, EventQueue* q, uint32_t t_us);
    void idle(uint8_t i, EventQueue* q, uint32_t t_us);  // also resets the PID
    void idle_all(EventQueue* q, uint32_t t_us) {
        for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
            idle(i, q, t_us);
        }
    }
    void set_gains(uint8_t i, const PidGains& g) { w[i].pid.set_gains(g, scale); }
    // PROFILE_BEGIN: aborts a profile running on the wheel (which goes idle), new empty table.
    void begin_profile(uint8_t i, uint8_t kind, uint8_t n_points, uint8_t options,
                       float duration_s, EventQueue* q, uint32_t t_us);
    // PROFILE_START for one wheel whose table is complete; restarting a running profile reports
    // it as aborted first.
    void start_profile(uint8_t i, EventQueue* q, uint32_t t_us);
    // RESET_ENCODERS: the wheel's count is now 0 (angle 0); the speed estimate is untouched.
    void encoder_zeroed(uint8_t i) { w[i].angle.init(); }
    bool profile_running() const;

    // One control tick at time t_us: speed estimates, profiles, PIDs; leaves duty_out per wheel.
    void tick(const int32_t raw[ECCB_N_WHEELS], const int32_t count[ECCB_N_WHEELS],
              EventQueue* q, uint32_t t_us);

   private:
    void abort_profile(uint8_t i, EventQueue* q, uint32_t t_us);
    void enter_closed(uint8_t i);
};

#endif  // ECCB_MOTION_H
