// Safety timing: the host watchdog and the emergency-stop latch (docs/protocol.md section 3).
//
// Plain C++ so the host's tests can check the timing exactly; the AVR hardware watchdog and the
// reset cause are in board.h, the interrupt-time motor cut in serial.cpp / motors.cpp.
#ifndef ECCB_SAFETY_H
#define ECCB_SAFETY_H

#include <stdint.h>

// Host watchdog. Armed by the first valid frame after boot (before it the motors are off anyway,
// and an unconnected board should not report a timeout nobody caused); from then on it trips
// when no valid frame arrived for `timeout` microseconds. check() runs every control tick, so it
// trips at the first tick at or after last_frame + timeout: never early, at most one tick late.
// It trips once per silence; the next valid frame (feed) clears `tripped` and restarts it.
struct HostWatchdog {
    uint32_t timeout_us;
    uint32_t last_us;  // time of the last valid frame
    bool armed;
    bool tripped;      // TELEMETRY flag HOST_TIMEOUT

    void init(uint16_t timeout_ms) {
        set_timeout(timeout_ms);
        last_us = 0;
        armed = false;
        tripped = false;
    }
    void set_timeout(uint16_t timeout_ms) { timeout_us = (uint32_t)timeout_ms * 1000UL; }
    uint16_t timeout_ms() const { return (uint16_t)(timeout_us / 1000UL); }
    void feed(uint32_t now_us) {
        last_us = now_us;
        armed = true;
        tripped = false;
    }
    // True exactly once, at the tick that trips it.
    bool check(uint32_t now_us) {
        if (!armed || tripped) {
            return false;
        }
        if ((uint32_t)(now_us - last_us) >= timeout_us) {
            tripped = true;
            return true;
        }
        return false;
    }
};

// The emergency-stop latch. The UART receive interrupt calls trigger_isr() the moment an ESTOP
// frame's delimiter arrives (after cutting the motors itself); the parser calls trigger() when it
// decodes the frame; only CLEAR_ESTOP (clear) releases it. The interrupt only ever increments
// `isr_hits` and the main code only compares it with its own copy, so clear() can never lose an
// ESTOP that arrives while it runs (no interrupt masking needed, single-byte accesses).
// take_new() returns true once per latch, whichever path set it: the main loop's cue for the
// bookkeeping (abort profiles, reset controllers, EVENT(ESTOP)).
struct EstopLatch {
    volatile uint8_t isr_hits;  // written by the interrupt only
    uint8_t seen_hits;          // main code: isr_hits already folded into `latched`
    uint8_t latched;            // main code
    uint8_t acknowledged;       // main code: bookkeeping done for the current latch

    void init() {
        isr_hits = 0;
        seen_hits = 0;
        latched = 0;
        acknowledged = 0;
    }
    void trigger_isr() { isr_hits = (uint8_t)(isr_hits + 1); }
    void trigger() { latched = 1; }
    bool is_latched() const { return latched != 0 || isr_hits != seen_hits; }
    bool take_new() {
        const uint8_t h = isr_hits;
        if (h != seen_hits) {
            seen_hits = h;
            latched = 1;
        }
        if (latched && !acknowledged) {
            acknowledged = 1;
            return true;
        }
        return false;
    }
    // Releases the latch; returns whether it was latched.
    bool clear() {
        const uint8_t h = isr_hits;
        const bool was = latched != 0 || h != seen_hits;
        seen_hits = h;
        latched = 0;
        acknowledged = 0;
        return was;
    }
};

#endif  // ECCB_SAFETY_H
