// Reset cause, hardware watchdog, LEDs (see board.h). AVR only.
#include "board.h"

#include <Arduino.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>

#include "cpu_map.h"
#include "motors.h"

namespace {
const uint32_t WDT_MARKER = 0xEC0BD06FUL;
}

// .noinit: not cleared by the C runtime, so the values survive a watchdog reset.
uint32_t g_wdt_marker __attribute__((section(".noinit")));
uint8_t g_mcusr_at_boot __attribute__((section(".noinit")));

// Runs before the C runtime clears .bss (section .init3): reads and clears MCUSR and stops the
// watchdog, which stays enabled after a watchdog reset and would otherwise reset the MCU again
// during setup() when there is no bootloader to turn it off.
extern "C" void eccb_capture_reset_cause() __attribute__((naked, used, section(".init3")));
extern "C" void eccb_capture_reset_cause() {
    g_mcusr_at_boot = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

uint16_t board_reset_cause() {
    uint16_t cause = g_mcusr_at_boot;
    // A marker left by the watchdog interrupt, unless this is a power-on (RAM content random).
    if (g_wdt_marker == WDT_MARKER && !(cause & _BV(PORF))) {
        cause |= _BV(WDRF);
    }
    g_wdt_marker = 0;
    return cause;
}

void board_wdt_start() {
    cli();
    wdt_reset();
    // Timed sequence: WDCE | WDE, then within 4 cycles the configuration: interrupt and reset
    // mode (WDIE | WDE), 120 ms (WDP1 | WDP0 = WDTO_120MS).
    WDTCSR = _BV(WDCE) | _BV(WDE);
    WDTCSR = _BV(WDIE) | _BV(WDE) | _BV(WDP1) | _BV(WDP0);
    sei();
}

void board_wdt_kick() { wdt_reset(); }

// First watchdog timeout: the main loop is hung. Motors off, leave the marker, then reset at
// once (15 ms) rather than returning to the hung code.
ISR(WDT_vect) {
    motors_kill_from_isr();
    g_wdt_marker = WDT_MARKER;
    wdt_enable(WDTO_15MS);
    for (;;) {
    }
}

void board_led_init() {
    ECCB_OUT_LOW(LED_PORT, LED_BIT);
    const uint8_t sreg = SREG;
    cli();  // as pinMode(PIN_FAULT_LED, OUTPUT), without the core's pin tables
    LED_DDR |= (uint8_t)LED_BIT;
    SREG = sreg;
}

void board_led(bool on) {
    const uint8_t sreg = SREG;
    cli();  // the port is shared with the motor outputs, written from interrupts too
    ECCB_OUT_SET(LED_PORT, LED_BIT, on);
    SREG = sreg;
}

void board_sync_init() {
    ECCB_OUT_LOW(SYNC_PORT, SYNC_BIT);
    SYNC_DDR |= (uint8_t)SYNC_BIT;  // nothing else uses this port: no interrupt masking
}

// A single sbi/cbi: the port is in the I/O space on both boards.
void board_sync(bool on) { ECCB_OUT_SET(SYNC_PORT, SYNC_BIT, on); }
