// Quadrature encoders: x4 decoding in interrupts, 32-bit counts. AVR only.
//
// Channel A of each wheel is on an external interrupt (INT0/INT1 on the Uno, pins 2 and 3), set
// to fire on any edge (not low level, which the simavr emulator polls every cycle); channel B
// fires a pin-change interrupt (Uno) or two more external interrupts (Mega). Every interrupt
// reads both channels and steps the count through the table in quadrature.h, so each edge of
// either channel counts (the settings' counts_per_rev per wheel turn).
// The counts are raw (never reset, wrapping at 2^32); RESET_ENCODERS is an offset kept by the
// logic (device.h), so the speed estimate never sees a jump. The settings' polarity (which way a
// wheel counts) is applied to the edges counted since the last read, so changing it makes no jump
// either.
#ifndef ECCB_ENCODERS_H
#define ECCB_ENCODERS_H

#include <stdint.h>

#include "config.h"

void encoders_init();
// Both raw counts: the interrupts' 16-bit accumulators, taken and cleared with interrupts masked,
// added to the 32-bit counts (subtracted for a wheel whose reverse[i] is 1: the settings'
// enc0_reverse, enc1_reverse). Main code only (not from an interrupt).
void encoders_read(int32_t raw[ECCB_N_WHEELS], const uint8_t reverse[ECCB_N_WHEELS]);

#endif  // ECCB_ENCODERS_H
