// Quadrature encoder interrupts (see encoders.h). AVR only.
#include "encoders.h"

#include <Arduino.h>
#include <avr/interrupt.h>
#include <util/atomic.h>

#include "cpu_map.h"
#include "quadrature.h"

namespace {

volatile int32_t g_raw[ECCB_N_WHEELS];
volatile uint8_t g_state[ECCB_N_WHEELS];

// One decoding step of wheel 0 / 1 to the new channel state `s`. Forced inline: a call from an
// interrupt would make it save every call-clobbered register.
inline void step0(uint8_t s) __attribute__((always_inline));
inline void step1(uint8_t s) __attribute__((always_inline));

inline void step0(uint8_t s) {
    const int8_t d = eccb_quad_step(g_state[0], s);
    g_state[0] = s;
#if ECCB_ENC0_REVERSE
    g_raw[0] -= d;
#else
    g_raw[0] += d;
#endif
}

inline void step1(uint8_t s) {
    const int8_t d = eccb_quad_step(g_state[1], s);
    g_state[1] = s;
#if ECCB_ENC1_REVERSE
    g_raw[1] -= d;
#else
    g_raw[1] += d;
#endif
}

}  // namespace

#if defined(ECCB_CPU_UNO)

ISR(INT0_vect) { step0(ENC0_STATE(ENC_PORT_READ())); }
ISR(INT1_vect) { step1(ENC1_STATE(ENC_PORT_READ())); }
// Channel B of both wheels (PD4, PD7) share PCINT2: decode both from one read; a wheel whose
// state did not change steps by 0.
ISR(PCINT2_vect) {
    const uint8_t p = ENC_PORT_READ();
    step0(ENC0_STATE(p));
    step1(ENC1_STATE(p));
}

#elif defined(ECCB_CPU_MEGA)

ISR(INT4_vect) { step0(ENC0_STATE_M()); }
ISR(INT3_vect, ISR_ALIASOF(INT4_vect));
ISR(INT5_vect) { step1(ENC1_STATE_M()); }
ISR(INT2_vect, ISR_ALIASOF(INT5_vect));

#endif

void encoders_init() {
    // Inputs, with or without the pull-ups, as pinMode(pin, INPUT_PULLUP / INPUT) sets them
    // (direction bit clear, port bit = pull-up), without the core's pin tables.
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
#if defined(ECCB_CPU_UNO)
        ENC_DDR &= (uint8_t)~ENC_BITS;
#if ECCB_ENCODER_PULLUPS
        ENC_PORT |= (uint8_t)ENC_BITS;
#else
        ENC_PORT &= (uint8_t)~ENC_BITS;
#endif
#elif defined(ECCB_CPU_MEGA)
        ENC_A_DDR &= (uint8_t)~ENC_A_BITS;
        ENC_B_DDR &= (uint8_t)~ENC_B_BITS;
#if ECCB_ENCODER_PULLUPS
        ENC_A_PORT |= (uint8_t)ENC_A_BITS;
        ENC_B_PORT |= (uint8_t)ENC_B_BITS;
#else
        ENC_A_PORT &= (uint8_t)~ENC_A_BITS;
        ENC_B_PORT &= (uint8_t)~ENC_B_BITS;
#endif
#endif
    }
    delayMicroseconds(50);  // let the pull-ups charge the lines before the first read
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        g_raw[0] = 0;
        g_raw[1] = 0;
#if defined(ECCB_CPU_UNO)
        const uint8_t p = ENC_PORT_READ();
        g_state[0] = ENC0_STATE(p);
        g_state[1] = ENC1_STATE(p);
        // INT0 and INT1 on any logical change (ISCn1:0 = 01).
        EICRA = (uint8_t)((EICRA & ~0x0Fu) | _BV(ISC00) | _BV(ISC10));
        EIFR = _BV(INTF0) | _BV(INTF1);
        EIMSK |= _BV(INT0) | _BV(INT1);
        PCMSK2 |= _BV(PCINT20) | _BV(PCINT23);
        PCIFR = _BV(PCIF2);
        PCICR |= _BV(PCIE2);
#elif defined(ECCB_CPU_MEGA)
        g_state[0] = ENC0_STATE_M();
        g_state[1] = ENC1_STATE_M();
        // INT2, INT3 (EICRA) and INT4, INT5 (EICRB) on any logical change.
        EICRA = (uint8_t)((EICRA & 0x0Fu) | _BV(ISC20) | _BV(ISC30));
        EICRB = (uint8_t)((EICRB & 0xF0u) | _BV(ISC40) | _BV(ISC50));
        EIFR = _BV(INTF2) | _BV(INTF3) | _BV(INTF4) | _BV(INTF5);
        EIMSK |= _BV(INT2) | _BV(INT3) | _BV(INT4) | _BV(INT5);
#endif
    }
}

void encoders_read(int32_t raw[ECCB_N_WHEELS]) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        raw[0] = g_raw[0];
        raw[1] = g_raw[1];
    }
}
