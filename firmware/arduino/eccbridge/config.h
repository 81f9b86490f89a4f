// eccbridge firmware: compile-time options, all in one place (as Grbl's config.h).
//
// Every option can be overridden from the compiler command line (-DNAME=value, e.g.
// `make -C firmware/arduino BAUD=1000000`) or by defining it below (the Arduino IDE and
// arduino-cli users' way). This header is plain C++: the host's unit tests include it too, so it
// must not include Arduino or AVR headers. Pin assignments live in cpu_map.h.
#ifndef ECCB_CONFIG_H
#define ECCB_CONFIG_H

#include <stdint.h>

// ---- Your options ----------------------------------------------------------------------------
// Define an option here to change it; every option and its default is in config_defaults.h
// (generated from src/eccbridge/protocol/firmware_options.py, which documents them all). E.g. for
// 1 Mbaud (exact at 16 MHz; the host must use the same rate):
// #define ECCB_BAUD 1000000UL

#include "config_defaults.h"
#include "protocol_defs.h"

// HELLO_REPLY.board (docs/protocol.md section 4). Host builds (unit tests) report the Uno.
#ifndef ECCB_BOARD_ID
#if defined(__AVR_ATmega2560__)
#define ECCB_BOARD_ID BOARD_MEGA2560
#else
#define ECCB_BOARD_ID BOARD_UNO
#endif
#endif
// HELLO_REPLY.capabilities (docs/protocol.md section 4).
#ifndef ECCB_CAPABILITIES
#define ECCB_CAPABILITIES                                                                        \
    (CAP_CLOSED_LOOP_SPEED | CAP_TIME_PROFILES | CAP_ANGLE_PROFILES | CAP_HW_WATCHDOG |          \
     CAP_RT_ESTOP | CAP_SYNC_OUTPUT | CAP_SETTINGS)
#endif

// ---- Derived values (do not edit) -----------------------------------------------------------
#define ECCB_N_WHEELS 2
#define ECCB_CONTROL_PERIOD_US (1000000UL / ECCB_CONTROL_RATE_HZ)
// docs/protocol.md section 6: 80% of the line for 56-byte TELEMETRY frames at 10 bits per byte,
// rounded down, and not above the control rate: 164 Hz at 115200 baud, 1000 Hz at 1 Mbaud.
#define ECCB_MAX_TELEMETRY_HZ_LINE \
    ((uint32_t)ECCB_BAUD * 8UL / (100UL * (PROTO_MIN_RAW + 2UL + PL_TELEMETRY)))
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
#if ECCB_RX_RING < 2 || ECCB_RX_RING > 128 || (ECCB_RX_RING & (ECCB_RX_RING - 1)) != 0
#error "ECCB_RX_RING must be a power of two, 2..128"
#endif
#if ECCB_TX_RING < 64 || ECCB_TX_RING > 255
#error "ECCB_TX_RING must be 64..255 (a TELEMETRY frame and an answer must fit)"
#endif
#if ECCB_WATCHDOG_MS < 50 || ECCB_WATCHDOG_MS > 10000
#error "ECCB_WATCHDOG_MS must be 50..10000"
#endif

#endif  // ECCB_CONFIG_H
