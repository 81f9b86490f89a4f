// The sync output's pattern (see sync.h). Plain C++.
#include "sync.h"

static_assert(SYNC_MIN_TICKS + SYNC_SPAN_MASK <= 0xFF, "SyncOutput::countdown is 8 bits");

__attribute__((noinline, noclone)) void SyncOutput::tick(uint32_t t_us, EventQueue* q) {
    if (out != pin) {
        pin = out;
        q->push(t_us, EV_SYNC_EDGE, 0, edges);
        ++edges;
    }
    if (countdown != 0 && --countdown == 0) {
        out = (uint8_t)(out ^ 1u);
        state = sync_next_state(state);
        countdown = (uint8_t)(SYNC_MIN_TICKS + (state & SYNC_SPAN_MASK));
    }
}
