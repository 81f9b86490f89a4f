// What the virtual board sets at run time in its build of the sketch's logic (native_board.cpp).
//
// The sketch takes these from config.h at compile time; the simulator's build of the same files
// (-include native_hooks.h and -DECCB_BAUD=eccb_host_baud() etc., sim_backend/device/
// native_device.py) asks the board being run instead, so that one library serves every baud rate
// and identity, and the HELLO_REPLY and the telemetry rate cap are those of the Python port.
#ifndef ECCB_NATIVE_HOOKS_H
#define ECCB_NATIVE_HOOKS_H

#include <stdint.h>

uint32_t eccb_host_baud();
uint8_t eccb_host_board();
uint32_t eccb_host_capabilities();
// SET_TELEMETRY's rate cap for its ground_truth flag, which the board records.
uint16_t eccb_host_telemetry_cap(uint8_t ground_truth);

#endif  // ECCB_NATIVE_HOOKS_H
