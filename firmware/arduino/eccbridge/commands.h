// Received frames: the no-double-application rule, validation, dispatch, ACK/NACK
// (docs/protocol.md sections 2-5). Plain C++ over Device (device.h).
//
// Order of checks for every motion command: wheel mask (E_BAD_WHEEL), emergency stop
// (E_ESTOP_ACTIVE), then the values in payload order (E_OUT_OF_RANGE, detail = field index),
// then profile state. A refused command changes nothing.
#ifndef ECCB_COMMANDS_H
#define ECCB_COMMANDS_H

#include <stdint.h>

#include "device.h"
#include "protocol.h"

// Handles one valid frame received at now_us; `raw` are the encoder counts read just before (for
// RESET_ENCODERS). Feeds the host watchdog, answers (HELLO_REPLY, ACK or NACK), queues events.
void commands_handle(Device* d, const ProtoFrame& f, uint32_t now_us,
                     const int32_t raw[ECCB_N_WHEELS]);

// SET_TELEMETRY's rule (section 3): tick divider n = max(1, round-half-up(rate / rate_hz)),
// raised to the smallest n with control_rate / n <= max_hz; the granted rate is
// floor(control_rate / n). rate_hz 0: n = 0 (off), granted 0.
uint16_t commands_telemetry_divider(uint16_t rate_hz, uint16_t control_rate_hz, uint16_t max_hz,
                                    uint16_t* granted_hz);

// The HELLO_REPLY this firmware sends (hello_seq 0).
MsgHelloReply commands_hello_reply(const Device& d);

#endif  // ECCB_COMMANDS_H
