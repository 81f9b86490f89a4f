// Profile tables and the profile executor (docs/protocol.md section 4.1).
//
// A wheel's table of up to ECCB_MAX_PROFILE_POINTS (x, y) points is uploaded in chunks and then
// followed by the device itself, tick by tick, so that host latency does not shape the motion:
// duty or speed against time (optionally repeating), or against the wheel's own angle
// (phase-locked, periodic in 2*pi). Plain C++ (host-testable), fixed storage, no heap.
//
// Timing is counted in control ticks: tick k of a run (k = 0 is the first tick after
// PROFILE_START) is at time t = k * dt. A run ends at tick end_tick = ceil(T * rate - 0.001),
// where T is the end time (see ProfileRun), so a profile of exact length T always ends at the
// same tick on every device that uses these rules.
#ifndef ECCB_PROFILE_H
#define ECCB_PROFILE_H

#include <stdint.h>

#include "config.h"
#include "protocol.h"

struct ProfileTable {
    uint8_t kind;      // ProtoProfileKind
    uint8_t options;   // PO_REPEAT | PO_HOLD
    uint8_t n_points;  // announced by PROFILE_BEGIN; 0 = no table
    uint8_t received;  // points stored so far (chunks arrive in order)
    float duration_s;
    float x[ECCB_MAX_PROFILE_POINTS];
    float y[ECCB_MAX_PROFILE_POINTS];

    void clear() {
        n_points = 0;
        received = 0;
    }
    bool complete() const { return n_points != 0 && received == n_points; }
    bool is_angle() const { return kind == PK_SPEED_ANGLE || kind == PK_DUTY_ANGLE; }
    bool is_speed() const { return kind == PK_SPEED_TIME || kind == PK_SPEED_ANGLE; }
};

// Validation of PROFILE_BEGIN's fields, in this order (first failure wins; *detail per
// docs/protocol.md section 4): kind <= 3 else E_BAD_KIND (0); 1 <= n_points <= max else
// E_PROFILE_TOO_LONG (0); options only bits 0-1 else E_OUT_OF_RANGE (3, the field index);
// duration finite and >= 0, and > 0 for angle kinds and repeating time kinds, else E_OUT_OF_RANGE
// (4). Returns 0 if valid. The wheel number is the caller's to check.
uint8_t profile_check_begin(uint8_t kind, uint8_t n_points, uint8_t options, float duration_s,
                            int32_t* detail);
// Clears the table and stores the header (after profile_check_begin passed).
void profile_begin(ProfileTable* t, uint8_t kind, uint8_t n_points, uint8_t options,
                   float duration_s);
// One PROFILE_DATA chunk, all or nothing. Checks, in order:
//   no table (no PROFILE_BEGIN)            E_PROFILE_ORDER   detail first_index
//   count not 1..6                          E_OUT_OF_RANGE    detail 2 (field `count`)
//   first_index != points received so far  E_PROFILE_ORDER   detail first_index
//   first_index + count > n_points          E_OUT_OF_RANGE    detail 2
//   then per point i (global index j = first_index + i), x before y:
//   x not finite, time kinds: x[0] != 0 or x not strictly increasing, angle kinds: x outside
//   [0, 2*pi) or not strictly increasing   E_PROFILE_ORDER   detail j
//   y not finite, |y| > 1 (duty kinds) or > ECCB_MAX_SPEED_RAD_S (speed kinds)
//                                           E_OUT_OF_RANGE    detail 4 + 2*i + 1 (field of y)
// Returns 0 and stores the points if valid.
uint8_t profile_add(ProfileTable* t, uint8_t first_index, uint8_t count, const ProtoPoint* pts,
                    int32_t* detail);

// A running profile on one wheel.
struct ProfileRun {
    bool running;
    uint32_t k;         // ticks since start
    uint32_t end_tick;  // the run ends at this tick
    float span;         // time kinds: the period (repeating) or the end time (<= last x)
    float offset;       // repeating: time at tick k0 within the period
    uint32_t k0;        // repeating: tick at which the current period started
    uint8_t seg;        // cached segment index (interpolation between seg and seg+1)
    uint8_t slope_seg;  // segment whose slope is in `slope` (0xFF: none)
    float slope;        // dy/dx of slope_seg
};

// Starts `r` on the complete table `t` (a value is produced from the next step on).
void profile_start(ProfileRun* r, const ProfileTable& t);
// One control tick: writes the profile's value (duty or rad/s) to *value and returns true while
// the profile runs. At the end tick it writes the final value (the one HOLD keeps: y at the end
// time for non-repeating time kinds, else the value at this tick's time or angle), sets
// running = false and returns false. `angle_rad` is the wheel's angle (angle kinds only).
bool profile_step(ProfileRun* r, const ProfileTable& t, float angle_rad, float* value);

// end_tick for an end time of `seconds`: ceil(seconds * rate - 0.001), clamped to uint32.
uint32_t profile_ticks_ceil(float seconds);

#endif  // ECCB_PROFILE_H
