// eccbridge firmware: compile-time options, all in one place (as Grbl's config.h).
//
// Every option can be overridden from the compiler command line (-DNAME=value, e.g.
// `make -C firmware/arduino BAUD=1000000`) or by editing the line here (the Arduino IDE and
// arduino-cli users' way). This header is plain C++: the host's unit tests include it too, so it
// must not include Arduino or AVR headers. Pin assignments live in cpu_map.h.
#ifndef ECCB_CONFIG_H
#define ECCB_CONFIG_H

#include <stdint.h>

// ---- Identity -------------------------------------------------------------------------------
#define ECCB_FW_MAJOR 0
#define ECCB_FW_MINOR 1
#define ECCB_FW_PATCH 0

// HELLO_REPLY.board (docs/protocol.md section 4): 1 Arduino Uno, 2 Arduino Mega 2560. Host builds
// (unit tests) report the Uno.
#ifndef ECCB_BOARD_ID
#if defined(__AVR_ATmega2560__)
#define ECCB_BOARD_ID 2
#else
#define ECCB_BOARD_ID 1
#endif
#endif
// HELLO_REPLY.capabilities (docs/protocol.md section 4).
#ifndef ECCB_CAPABILITIES
#define ECCB_CAPABILITIES \
    (CAP_CLOSED_LOOP_SPEED | CAP_TIME_PROFILES | CAP_ANGLE_PROFILES | CAP_HW_WATCHDOG | CAP_RT_ESTOP)
#endif

// ---- Serial line ----------------------------------------------------------------------------
// 115200 baud by default. For 1 Mbaud (exact at 16 MHz, U2X with UBRR 1) uncomment the next line,
// or build with -DECCB_BAUD=1000000 (make ... BAUD=1000000). The host must use the same rate.
// #define ECCB_BAUD 1000000UL
#ifndef ECCB_BAUD
#define ECCB_BAUD 115200UL
#endif

// ---- Control loop ---------------------------------------------------------------------------
// Control ticks per second. Must divide 1000000 (the scheduler counts whole microseconds).
#ifndef ECCB_CONTROL_RATE_HZ
#define ECCB_CONTROL_RATE_HZ 1000
#endif
#define ECCB_CONTROL_PERIOD_US (1000000UL / ECCB_CONTROL_RATE_HZ)

// Speed estimate: counts over a sliding window of this many ticks (16 ms at 1 kHz). Longer is
// smoother (resolution 2*pi / (cpr * window * dt)) but lags by window/2 ticks. 1..64.
#ifndef ECCB_SPEED_WINDOW
#define ECCB_SPEED_WINDOW 16
#endif

// Highest |speed| accepted by SET_SPEED and speed profiles, rad/s (docs/protocol.md 4).
#ifndef ECCB_MAX_SPEED_RAD_S
#define ECCB_MAX_SPEED_RAD_S 40.0f
#endif

// Default speed-controller gains, duty units (SET_PID changes them at run time). Tuned for the
// paper's motor (M = M0 - k|w|, M0 = 0.341 N m, k = 0.02 N m s, so about 17 rad/s at full duty)
// driving the eccentric (J = m1 a^2 = 0.0018 kg m^2, time constant J/k = 90 ms): the feed-forward
// is 1/17 duty per rad/s, and the PI puts the closed-loop time constant near 30-50 ms.
#ifndef ECCB_PID_KP
#define ECCB_PID_KP 0.10f
#endif
#ifndef ECCB_PID_KI
#define ECCB_PID_KI 1.00f
#endif
#ifndef ECCB_PID_KD
#define ECCB_PID_KD 0.0f
#endif
#ifndef ECCB_PID_KFF
#define ECCB_PID_KFF 0.058f
#endif

// ---- Encoders -------------------------------------------------------------------------------
// Counts per wheel revolution after x4 quadrature decoding: 4 x encoder lines x gear ratio
// (default: a 16-line motor encoder behind a 30:1 gearbox). Reported in HELLO_REPLY; <= 65535.
#ifndef ECCB_ENCODER_CPR
#define ECCB_ENCODER_CPR 1920
#endif
// Set to 1 to flip a wheel's count direction so that positive = phi increasing (docs/protocol.md
// 4) without rewiring. Likewise for the motor outputs.
#ifndef ECCB_ENC0_REVERSE
#define ECCB_ENC0_REVERSE 0
#endif
#ifndef ECCB_ENC1_REVERSE
#define ECCB_ENC1_REVERSE 0
#endif
#ifndef ECCB_MOTOR0_REVERSE
#define ECCB_MOTOR0_REVERSE 0
#endif
#ifndef ECCB_MOTOR1_REVERSE
#define ECCB_MOTOR1_REVERSE 0
#endif
// 1: enable the AVR's internal pull-ups on the encoder inputs (open-collector encoders).
#ifndef ECCB_ENCODER_PULLUPS
#define ECCB_ENCODER_PULLUPS 1
#endif

// ---- Profiles -------------------------------------------------------------------------------
// Points per wheel table (HELLO_REPLY.max_profile_points). Each point costs 8 bytes of RAM per
// wheel (two f32, stored exactly as received). 24 on the Mega; 16 on the Uno, where 24 would
// take static RAM from 876 to 1004 of 2048 bytes (49%, at the edge of the 50% budget, with no
// room left for future work; docs/firmware.md). The host reads the value from HELLO_REPLY and
// splits longer profiles itself.
#ifndef ECCB_MAX_PROFILE_POINTS
#if defined(__AVR_ATmega328P__)
#define ECCB_MAX_PROFILE_POINTS 16
#else
#define ECCB_MAX_PROFILE_POINTS 24
#endif
#endif

// ---- Safety ---------------------------------------------------------------------------------
// Host watchdog default (SET_WATCHDOG changes it, 50..10000 ms).
#ifndef ECCB_WATCHDOG_MS
#define ECCB_WATCHDOG_MS 500
#endif

// ---- Diagnostics ----------------------------------------------------------------------------
// 1: D13 shows the control tick (high while a tick runs) instead of the fault LED, for timing the
// loop with a scope or in simavr (duty cycle of the pin = CPU share of the control tick).
#ifndef ECCB_TICK_PIN
#define ECCB_TICK_PIN 0
#endif

// ---- Derived values (do not edit) -----------------------------------------------------------
#define ECCB_N_WHEELS 2
// docs/protocol.md section 6: 80% of the line for 56-byte TELEMETRY frames at 10 bits per byte,
// rounded down, and not above the control rate: 164 Hz at 115200 baud, 1000 Hz at 1 Mbaud.
#define ECCB_MAX_TELEMETRY_HZ_LINE ((uint32_t)ECCB_BAUD * 8UL / 5600UL)
#define ECCB_MAX_TELEMETRY_HZ                                                                  \
    (ECCB_MAX_TELEMETRY_HZ_LINE < ECCB_CONTROL_RATE_HZ ? (uint16_t)ECCB_MAX_TELEMETRY_HZ_LINE \
                                                       : (uint16_t)ECCB_CONTROL_RATE_HZ)
// The rate cap SET_TELEMETRY applies, given the frame's ground_truth flag (validated, else unused
// by the firmware). The simulator's build of this code (sim_backend/device/native_board.cpp)
// defines it to record the flag and to lower the cap for the GROUND_TRUTH frame that follows each
// telemetry frame there; the identity above and ECCB_BAUD it sets at run time likewise.
#ifndef ECCB_TELEMETRY_CAP
#define ECCB_TELEMETRY_CAP(ground_truth) ECCB_MAX_TELEMETRY_HZ
#endif

#if (1000000UL % ECCB_CONTROL_RATE_HZ) != 0
#error "ECCB_CONTROL_RATE_HZ must divide 1000000"
#endif
#if ECCB_SPEED_WINDOW < 1 || ECCB_SPEED_WINDOW > 64
#error "ECCB_SPEED_WINDOW must be 1..64"
#endif
#if ECCB_ENCODER_CPR < 4 || ECCB_ENCODER_CPR > 65535
#error "ECCB_ENCODER_CPR must be 4..65535"
#endif
#if ECCB_MAX_PROFILE_POINTS < 2 || ECCB_MAX_PROFILE_POINTS > 255
#error "ECCB_MAX_PROFILE_POINTS must be 2..255"
#endif

#endif  // ECCB_CONFIG_H
