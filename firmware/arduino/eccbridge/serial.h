// The UART driver: interrupt-driven receive and transmit rings on USART0. AVR only.
//
// Arduino's Serial is not used (as in Grbl): this driver owns the USART's interrupts so that the
// receive interrupt can act on an emergency stop itself. Every received byte also goes to a
// 7-byte shadow of the current frame; at a delimiter the shadow is checked with
// proto_is_estop_frame() and, for an ESTOP frame, the motors are cut and the latch set right in
// the interrupt, before any queue or parser (docs/protocol.md section 3). The shadow sees every
// byte even when the receive ring is full, so an ESTOP still acts if the main loop is stuck.
// Receive ring: 64 bytes (one largest frame). Transmit ring: 95 bytes.
#ifndef ECCB_SERIAL_H
#define ECCB_SERIAL_H

#include <stdint.h>

#include "safety.h"

void serial_init(uint32_t baud, EstopLatch* estop);
// Next received byte, or -1 if none.
int16_t serial_read();
// Free bytes in the transmit ring.
uint16_t serial_tx_space();
// Queues n bytes for sending, waiting for room when the ring is full.
void serial_write(const uint8_t* data, uint8_t n);
// Whether received bytes wait in the ring.
bool serial_rx_pending();
// Received bytes lost to a full ring or a hardware overrun (cumulative, wrapping).
uint16_t serial_rx_overflows();

#endif  // ECCB_SERIAL_H
