// USART0 driver with the real-time emergency stop (see serial.h). AVR only.
#include "serial.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <string.h>

#include "config.h"
#include "cpu_map.h"
#include "motors.h"
#include "protocol.h"

namespace {

const uint8_t RX_SIZE = ECCB_RX_RING;  // power of two, dividing 256 (config.h checks)
// ECCB_TX_RING slots, one kept empty: 95 bytes by default, room for a TELEMETRY frame (56) and a
// few answers. Not a power of two to spare the Uno's RAM, so its indices wrap explicitly.
const uint8_t TX_SIZE = ECCB_TX_RING;
const uint8_t SHADOW = PROTO_MIN_RAW + 1;  // an ESTOP frame is 7 COBS bytes

// Receive: free-running 8-bit indices, fill = head - tail (mod 256), slot = index & (SIZE - 1).
uint8_t g_rx_buf[RX_SIZE];
volatile uint8_t g_rx_head;  // written by the interrupt
volatile uint8_t g_rx_tail;  // written by the main code
volatile uint16_t g_rx_overflows;

// Transmit: indices 0..TX_SIZE-1, empty when equal.
uint8_t g_tx_buf[TX_SIZE];
volatile uint8_t g_tx_head;  // written by the main code
volatile uint8_t g_tx_tail;  // written by the interrupt

inline uint8_t tx_next(uint8_t i) { return (uint8_t)(i + 1 == TX_SIZE ? 0 : i + 1); }

uint8_t g_shadow[SHADOW];
uint8_t g_shadow_n;  // bytes of the current frame so far; SHADOW + 1 = too long to be ESTOP
EstopLatch* g_estop;

}  // namespace

// flatten: inline what the interrupt calls (the ESTOP check, the motor cut), so that the
// prologue saves only the registers the handler itself uses, on every received byte.
ISR(ECCB_UART_RX_vect, __attribute__((flatten))) {
    const uint8_t status = UCSR0A;
    const uint8_t b = UDR0;
    if (status & _BV(DOR0)) {
        ++g_rx_overflows;  // the hardware lost at least one byte before this one
    }
    // Real-time ESTOP shadow.
    if (b == 0) {
        if (g_shadow_n == SHADOW && proto_is_estop_frame(g_shadow, SHADOW)) {
            motors_kill_from_isr();
            g_estop->trigger_isr();
        }
        g_shadow_n = 0;
    } else if (g_shadow_n <= SHADOW) {
        if (g_shadow_n < SHADOW) {
            g_shadow[g_shadow_n] = b;
        }
        ++g_shadow_n;
    }
    const uint8_t head = g_rx_head;
    if ((uint8_t)(head - g_rx_tail) >= RX_SIZE) {
        ++g_rx_overflows;
        return;
    }
    g_rx_buf[head & (RX_SIZE - 1)] = b;
    g_rx_head = (uint8_t)(head + 1);
}

// Transmit: one byte from the ring per interrupt, or the interrupt off when the ring is empty.
// In assembly: it runs once per byte sent (8000 times a second at 115200 baud with telemetry,
// 56000 at 1 Mbaud), and avr-gcc 5.4's prologue saves r0, r1 and more registers than the handler
// needs (~62 cycles with entry and reti; this one ~43). The C equivalent:
//     const uint8_t tail = g_tx_tail;
//     if (tail == g_tx_head) { UCSR0B &= ~_BV(UDRIE0); return; }
//     UDR0 = g_tx_buf[tail];
//     g_tx_tail = tx_next(tail);
ISR(ECCB_UART_UDRE_vect, ISR_NAKED) {
    asm volatile(
        "push r24\n\t"
        "in r24, %[sreg]\n\t"
        "push r24\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "lds r30, %[tail]\n\t"
        "lds r24, %[head]\n\t"
        "cp r30, r24\n\t"
        "breq 1f\n\t"
        "mov r24, r30\n\t"
        "ldi r31, 0\n\t"
        "subi r30, lo8(-(%[buf]))\n\t"
        "sbci r31, hi8(-(%[buf]))\n\t"
        "ld r30, Z\n\t"
        "sts %[udr], r30\n\t"
        "inc r24\n\t"
        "cpi r24, %[size]\n\t"
        "brne 2f\n\t"
        "clr r24\n\t"
        "2:\n\t"
        "sts %[tail], r24\n\t"
        "pop r31\n\t"  // the epilogue twice: no jump on the usual path
        "pop r30\n\t"
        "pop r24\n\t"
        "out %[sreg], r24\n\t"
        "pop r24\n\t"
        "reti\n\t"
        "1:\n\t"
        "lds r24, %[ucsrb]\n\t"
        "andi r24, %[mask]\n\t"
        "sts %[ucsrb], r24\n\t"
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r24\n\t"
        "out %[sreg], r24\n\t"
        "pop r24\n\t"
        "reti\n\t" ::[sreg] "I"(_SFR_IO_ADDR(SREG)),
        [tail] "i"(&g_tx_tail), [head] "i"(&g_tx_head), [buf] "i"(g_tx_buf),
        [udr] "n"(_SFR_MEM_ADDR(UDR0)), [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)), [size] "n"(TX_SIZE),
        [mask] "n"(0xFF & ~_BV(UDRIE0)));
}

void serial_init(uint32_t baud, EstopLatch* estop) {
    g_estop = estop;
    g_rx_head = g_rx_tail = 0;
    g_tx_head = g_tx_tail = 0;
    g_rx_overflows = 0;
    g_shadow_n = 0;
    // Double speed: 115200 is 2.1% fast (as Arduino's Serial), 1000000 exact at 16 MHz.
    const uint16_t ubrr = (uint16_t)((F_CPU / 4UL / baud - 1UL) / 2UL);
    UCSR0A = _BV(U2X0);
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

int16_t serial_read() {
    const uint8_t tail = g_rx_tail;
    if (tail == g_rx_head) {
        return -1;
    }
    const uint8_t b = g_rx_buf[tail & (RX_SIZE - 1)];
    g_rx_tail = (uint8_t)(tail + 1);
    return b;
}

uint16_t serial_tx_space() {
    const uint8_t head = g_tx_head;
    const uint8_t tail = g_tx_tail;
    const uint8_t used = (uint8_t)(head >= tail ? head - tail : head + TX_SIZE - tail);
    return (uint16_t)(TX_SIZE - 1 - used);
}

void serial_write(const uint8_t* data, uint8_t n) {
    if (serial_tx_space() >= n) {
        // The usual case: room for all of it, copied in at most two pieces (a whole telemetry
        // frame costs a few microseconds instead of a loop iteration per byte).
        const uint8_t head = g_tx_head;
        const uint8_t first = (uint8_t)(TX_SIZE - head) < n ? (uint8_t)(TX_SIZE - head) : n;
        memcpy(g_tx_buf + head, data, first);
        memcpy(g_tx_buf, data + first, (uint8_t)(n - first));
        const uint8_t end = (uint8_t)(head + n);
        g_tx_head = end >= TX_SIZE ? (uint8_t)(end - TX_SIZE) : end;
        UCSR0B |= _BV(UDRIE0);
        return;
    }
    uint8_t head = g_tx_head;
    for (uint8_t i = 0; i < n; ++i) {
        const uint8_t next = tx_next(head);
        if (next == g_tx_tail) {
            g_tx_head = head;  // publish what is queued, then wait for room
            UCSR0B |= _BV(UDRIE0);
            while (next == g_tx_tail) {
                // With interrupts masked (never the case in this sketch, but cheap to allow)
                // move a byte by hand.
                if (!(SREG & _BV(SREG_I)) && (UCSR0A & _BV(UDRE0))) {
                    const uint8_t tail = g_tx_tail;
                    UDR0 = g_tx_buf[tail];
                    g_tx_tail = tx_next(tail);
                }
            }
        }
        g_tx_buf[head] = data[i];
        head = next;
    }
    g_tx_head = head;
    UCSR0B |= _BV(UDRIE0);
}

bool serial_rx_pending() { return g_rx_head != g_rx_tail; }

uint16_t serial_rx_overflows() {
    const uint8_t sreg = SREG;
    cli();
    const uint16_t v = g_rx_overflows;
    SREG = sreg;
    return v;
}
