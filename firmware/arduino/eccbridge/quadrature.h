// Quadrature (x4) decoding: the count change for a transition between two channel states.
//
// Plain C++ so the host's tests check it against the truth table. A state is (A << 1) | B. With A
// leading B (A rises first) the states run 00 -> 10 -> 11 -> 01 -> 00 and each step counts +1;
// the reverse order counts -1. A transition of both channels at once (00 <-> 11, 10 <-> 01)
// means an edge was missed: the direction is unknown and it counts 0 (at the rig's speeds,
// < 13k edges/s per wheel, the few microseconds of interrupt latency never miss one).
//
// The definition, computed (the interrupts use the same as a table in flash, below): when exactly
// one channel changed, the step is forward iff the previous A equals the new B. The four forward
// steps have (A_prev, B_new) = 00->10: (0,0), 10->11: (1,1), 11->01: (1,1), 01->00: (0,0); the
// four backward steps all differ.
#ifndef ECCB_QUADRATURE_H
#define ECCB_QUADRATURE_H

#include <stdint.h>

inline int8_t eccb_quad_step(uint8_t prev_state, uint8_t new_state) {
    const uint8_t changed = (uint8_t)((prev_state ^ new_state) & 3u);
    if (changed == 0 || changed == 3) {
        return 0;  // no change, or both channels at once (a missed edge)
    }
    return (((prev_state >> 1) ^ new_state) & 1u) ? (int8_t)-1 : (int8_t)1;
}

// eccb_quad_step as a table indexed by (prev_state << 2) | new_state: what the interrupts use
// (encoders.cpp keeps it in flash; a lookup is shorter and faster than the branches, and uses
// fewer registers, so the handlers save fewer). firmware/tests checks it against eccb_quad_step.
#define ECCB_QUAD_TABLE_INIT {0, -1, 1, 0, 1, 0, 0, -1, -1, 0, 0, 1, 0, 1, -1, 0}

#endif  // ECCB_QUADRATURE_H
