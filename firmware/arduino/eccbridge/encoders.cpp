// Quadrature encoder interrupts (see encoders.h). AVR only.
#include "encoders.h"

#include <Arduino.h>
#include <avr/interrupt.h>
#include <avr/pgmspace.h>
#include <util/atomic.h>

#include "cpu_map.h"
#include "quadrature.h"

namespace {

// The interrupts count into 16-bit accumulators (two-byte increments, fewer registers to save per
// edge than a 32-bit count); encoders_read() folds them into the 32-bit raw counts g_raw (main
// code only). No accumulator can overflow between two reads: the loop reads them every control
// tick (1 ms), and even a stalled loop is reset by the AVR watchdog after 120 ms, far below the
// 2^15 edges that would take at the encoders' < 13k edges/s per wheel.
volatile int16_t g_acc[ECCB_N_WHEELS];
volatile uint8_t g_state[ECCB_N_WHEELS];
int32_t g_raw[ECCB_N_WHEELS];

const int8_t k_quad[16] PROGMEM = ECCB_QUAD_TABLE_INIT;

// One decoding step of wheel 0 / 1 to the new channel state `s`, in the wiring's direction (the
// settings' polarity is applied when the counts are read). Forced inline: a call from an
// interrupt would make it save every call-clobbered register.
inline void step(uint8_t i, uint8_t s) __attribute__((always_inline));
inline void step(uint8_t i, uint8_t s) {
    const int8_t d = (int8_t)pgm_read_byte(&k_quad[(uint8_t)((uint8_t)(g_state[i] << 2) | s)]);
    g_state[i] = s;
    g_acc[i] = (int16_t)(g_acc[i] + d);
}

}  // namespace

#if defined(ECCB_CPU_UNO)

// The handlers are in assembly: they run once per encoder edge (~8900 times a second with both
// motors flat out), and avr-gcc 5.4's prologue saves r0, r1 and every register the C body
// touches (13 pushes and pops, ~95 cycles per edge with entry and reti; these ~60 and ~80 for
// PCINT2). The C they replace (the port read once per edge: both channels of a state come from
// the same instant; PCINT2 serves channel B of both wheels, PD4 and PD7, and steps only a wheel
// whose state changed, an unchanged one would step by 0):
//     ISR(INT0_vect) { const uint8_t p = PIND; step(0, ENC0_STATE(p)); }
//     ISR(INT1_vect) { const uint8_t p = PIND; step(1, ENC1_STATE(p)); }
//     ISR(PCINT2_vect) {
//         const uint8_t p = PIND;
//         const uint8_t s0 = ENC0_STATE(p), s1 = ENC1_STATE(p);
//         if (s0 != g_state[0]) step(0, s0);
//         if (s1 != g_state[1]) step(1, s1);
//     }
// Registers: r24 the new state s, r30 the old one; ECCB_ENC_STEP leaves r24, r25, r30, r31
// clobbered. The table entry d (-1, 0, 1) is sign-extended into r31 and added to the 16-bit
// accumulator.
#define ECCB_ENC_STEP(st, acc)               \
    "lsl r30\n\t"                            \
    "lsl r30\n\t"                            \
    "or r30, r24\n\t"                        \
    "sts %[" st "], r24\n\t"                 \
    "ldi r31, 0\n\t"                         \
    "subi r30, lo8(-(%[tab]))\n\t"           \
    "sbci r31, hi8(-(%[tab]))\n\t"           \
    "lpm r30, Z\n\t"                         \
    "mov r31, r30\n\t"                       \
    "lsl r31\n\t"                            \
    "sbc r31, r31\n\t"                       \
    "lds r24, %[" acc "]\n\t"                \
    "lds r25, %[" acc "]+1\n\t"              \
    "add r24, r30\n\t"                       \
    "adc r25, r31\n\t"                       \
    "sts %[" acc "]+1, r25\n\t"              \
    "sts %[" acc "], r24\n\t"

#define ECCB_ENC_OPERANDS                                                                     \
    [sreg] "I"(_SFR_IO_ADDR(SREG)), [pin] "I"(_SFR_IO_ADDR(PIND)), [tab] "i"(k_quad),         \
        [st0] "i"(&g_state[0]), [st1] "i"(&g_state[1]), [acc0] "i"(&g_acc[0]),               \
        [acc1] "i"(&g_acc[1])

// Wheel 0: A = PD2 (state bit 1), B = PD4 (bit 0).
ISR(INT0_vect, ISR_NAKED) {
    asm volatile(
        "push r24\n\t"
        "in r24, %[sreg]\n\t"
        "push r24\n\t"
        "push r25\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "in r30, %[pin]\n\t"
        "mov r24, r30\n\t"
        "lsr r24\n\t"
        "andi r24, 2\n\t"
        "bst r30, 4\n\t"
        "bld r24, 0\n\t"
        "lds r30, %[st0]\n\t"
        ECCB_ENC_STEP("st0", "acc0")
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r25\n\t"
        "pop r24\n\t"
        "out %[sreg], r24\n\t"
        "pop r24\n\t"
        "reti\n\t" ::ECCB_ENC_OPERANDS);
}

// Wheel 1: A = PD3 (state bit 1), B = PD7 (bit 0).
ISR(INT1_vect, ISR_NAKED) {
    asm volatile(
        "push r24\n\t"
        "in r24, %[sreg]\n\t"
        "push r24\n\t"
        "push r25\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "in r30, %[pin]\n\t"
        "mov r24, r30\n\t"
        "lsr r24\n\t"
        "lsr r24\n\t"
        "andi r24, 2\n\t"
        "bst r30, 7\n\t"
        "bld r24, 0\n\t"
        "lds r30, %[st1]\n\t"
        ECCB_ENC_STEP("st1", "acc1")
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r25\n\t"
        "pop r24\n\t"
        "out %[sreg], r24\n\t"
        "pop r24\n\t"
        "reti\n\t" ::ECCB_ENC_OPERANDS);
}

// Channel B of both wheels: the port in r23 for both decodings.
ISR(PCINT2_vect, ISR_NAKED) {
    asm volatile(
        "push r24\n\t"
        "in r24, %[sreg]\n\t"
        "push r24\n\t"
        "push r23\n\t"
        "push r25\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "in r23, %[pin]\n\t"
        "mov r24, r23\n\t"
        "lsr r24\n\t"
        "andi r24, 2\n\t"
        "bst r23, 4\n\t"
        "bld r24, 0\n\t"
        "lds r30, %[st0]\n\t"
        "cp r24, r30\n\t"
        "breq 1f\n\t"
        ECCB_ENC_STEP("st0", "acc0")
        "1:\n\t"
        "mov r24, r23\n\t"
        "lsr r24\n\t"
        "lsr r24\n\t"
        "andi r24, 2\n\t"
        "bst r23, 7\n\t"
        "bld r24, 0\n\t"
        "lds r30, %[st1]\n\t"
        "cp r24, r30\n\t"
        "breq 2f\n\t"
        ECCB_ENC_STEP("st1", "acc1")
        "2:\n\t"
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r25\n\t"
        "pop r23\n\t"
        "pop r24\n\t"
        "out %[sreg], r24\n\t"
        "pop r24\n\t"
        "reti\n\t" ::ECCB_ENC_OPERANDS);
}

#elif defined(ECCB_CPU_MEGA)

ISR(INT4_vect) { step(0, ENC0_STATE_M()); }
ISR(INT3_vect, ISR_ALIASOF(INT4_vect));
ISR(INT5_vect) { step(1, ENC1_STATE_M()); }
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
        g_acc[0] = 0;
        g_acc[1] = 0;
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

void encoders_read(int32_t raw[ECCB_N_WHEELS], const uint8_t reverse[ECCB_N_WHEELS]) {
    int16_t acc[ECCB_N_WHEELS];
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        acc[0] = g_acc[0];
        acc[1] = g_acc[1];
        g_acc[0] = 0;
        g_acc[1] = 0;
    }
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        const int16_t d = reverse[i] ? (int16_t)-acc[i] : acc[i];  // |acc| < 2^15 (see above)
        g_raw[i] = (int32_t)((uint32_t)g_raw[i] + (uint32_t)(int32_t)d);  // wraps at 2^32
        raw[i] = g_raw[i];
    }
}
