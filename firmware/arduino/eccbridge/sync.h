// The sync output: an LED in the camera's view, switched at control ticks in a pseudo-random
// pattern whose every edge is reported with its device time (docs/protocol.md section 3.1), so
// that a video can be put on device time. Plain C++ (host-tested); the sketch writes `out` to the
// pin (board_sync) first thing in each control tick, then runs device_tick(), whose call of
// tick() reports the edge that write made and decides the next tick's level.
#ifndef ECCB_SYNC_H
#define ECCB_SYNC_H

#include <stdint.h>

#include "protocol.h"
#include "report.h"

// The pattern's generator (xorshift16, period 65535): the next state of x != 0.
inline uint16_t sync_next_state(uint16_t x) {
    x = (uint16_t)(x ^ (uint16_t)(x << 7));
    x = (uint16_t)(x ^ (uint16_t)(x >> 9));
    return (uint16_t)(x ^ (uint16_t)(x << 8));
}

struct SyncOutput {
    uint16_t state;      // the generator's state (never 0)
    uint8_t countdown;   // ticks until the next edge is decided; 0 = stopped
    uint16_t edges;      // number of the next edge (EVENT(SYNC_EDGE).detail), from 0 at boot
    uint8_t out;         // level for the pin from the start of the next tick on
    uint8_t pin;         // level written at the start of the current tick

    void init() {
        state = SYNC_BOOT_STATE;
        countdown = 0;
        edges = 0;
        out = 0;
        pin = 0;
    }
    // SET_SYNC(1, seed): starts the pattern if it is stopped (the first edge two ticks later);
    // a seed other than 0 replaces the generator's state.
    void enable(uint16_t seed) {
        if (seed != 0) {
            state = seed;
        }
        if (countdown == 0) {
            countdown = 1;
        }
    }
    // SET_SYNC(0): off from the next tick on.
    void disable() {
        countdown = 0;
        out = 0;
    }
    // A control tick at t_us, after the sketch wrote `out` to the pin: EVENT(SYNC_EDGE) if that
    // changed it, then the next tick's level.
    void tick(uint32_t t_us, EventQueue* q);
};

#endif  // ECCB_SYNC_H
