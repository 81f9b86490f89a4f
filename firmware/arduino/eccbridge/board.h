// Board services: reset cause, the AVR hardware watchdog, the fault LED, the sync LED. AVR only.
//
// The hardware watchdog guards against a hung main loop: it runs in interrupt-then-reset mode
// with a 120 ms timeout. If the loop stops calling board_wdt_kick(), the first timeout's
// interrupt cuts the motors and leaves a marker in RAM that survives the reset, then the
// watchdog resets the MCU. The marker is needed because the Uno's optiboot bootloader clears
// MCUSR before the sketch can read it; with it, EVENT(BOOT) reports WDRF (bit 3) and the
// TELEMETRY flag MCU_WATCHDOG_RESET is set for resets by this watchdog on any bootloader.
#ifndef ECCB_BOARD_H
#define ECCB_BOARD_H

#include <stdint.h>

// MCUSR bits at boot (PORF 0, EXTRF 1, BORF 2, WDRF 3; 0 when a bootloader cleared them), with
// WDRF added when this firmware's watchdog caused the reset.
uint16_t board_reset_cause();
void board_wdt_start();
void board_wdt_kick();
void board_led_init();
void board_led(bool on);
// The sync output (docs/protocol.md 3.1): an LED for the camera on PIN_SYNC_LED, off at init.
void board_sync_init();
void board_sync(bool on);

#endif  // ECCB_BOARD_H
