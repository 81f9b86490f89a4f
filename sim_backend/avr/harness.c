// eccbridge firmware-in-the-loop harness: the sketch's ELF on simavr's ATmega328P, stepped in
// slices by Python (ctypes, sim_backend/avr/harness.py). No threads, no files, no stdout: each
// instance is one avr_t, so several can run at once, in one process or many.
//
// Per slice Python gives each wheel the encoder count it reaches at the slice's end (the edges are
// spread evenly over the slice, quadrature Gray sequence on D2/D4 and D3/D7) and the bytes that
// reached the UART; the harness runs the AVR to the slice's last cycle and returns the mean signed
// duty each H-bridge applied (OCR0B/OCR0A while the COM bit connects them, the sign from IN1/IN2,
// 0 while STBY is low) and the bytes the UART sent. It also keeps cycle statistics: the control
// tick (D13 in an ECCB_TICK_PIN build), interrupt latency (edge or byte to vector) and the time
// spent in interrupt handlers. The sync LED's pin (A0 = PC0, docs/protocol.md 3.1) is watched:
// each change with its cycle, for the simulated camera.
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_eeprom.h"
#include "avr_extint.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"

// ATmega328P data-space addresses.
#define R_PORTB 0x25
#define R_PORTD 0x2B
#define R_TCCR0A 0x44
#define R_OCR0A 0x47
#define R_OCR0B 0x48
#define R_UCSR0A 0xC0
#define R_UCSR0B 0xC1
#define R_UBRR0L 0xC4
#define R_UBRR0H 0xC5
// Vector byte addresses (2 words each): INT0, INT1, PCINT2, USART_RX.
#define V_INT0 0x04
#define V_INT1 0x08
#define V_PCINT2 0x14
#define V_USART_RX 0x48
#define N_VEC 4

#define RXQ_SIZE 4096
#define TXQ_SIZE 8192
#define SYNCQ_SIZE 256  // sync LED edges between two pulls (at least 50 ms apart)

typedef struct {
    int32_t count;    // count injected so far
    int32_t target;   // count at the end of the slice
    uint64_t t0;      // slice start cycle
    double per_edge;  // cycles between edges
    uint32_t done;    // edges injected in this slice
    uint32_t n;       // edges to inject in this slice
    uint64_t next;    // cycle of the next edge (UINT64_MAX: none)
    uint8_t a_bit, b_bit;
    avr_irq_t *a_irq, *b_irq;
} wheel_t;

typedef struct {
    uint64_t tick_n, tick_total, tick_max;      // control ticks (D13 high), cycles
    uint64_t isr_n, isr_total, isr_max;         // interrupt handlers, vector entry to reti
    uint64_t isr_outside;                       // handler cycles outside control ticks
    uint64_t lat_n[N_VEC], lat_total[N_VEC], lat_max[N_VEC];  // event to vector entry
    uint64_t edges, rx_bytes, tx_bytes;
} eh_stats_t;

typedef struct {
    avr_t* avr;
    wheel_t w[2];
    avr_irq_t* uart_in;
    uint8_t rxq[RXQ_SIZE];
    uint32_t rx_head, rx_tail;
    uint64_t rx_next;  // earliest cycle of the next injected byte
    uint8_t txq[TXQ_SIZE];
    uint32_t tx_n, tx_lost;
    // the sync LED: its level and the edges not yet pulled
    int sync_level;
    uint64_t sync_cycle[SYNCQ_SIZE];
    uint8_t sync_value[SYNCQ_SIZE];
    uint32_t sync_n;
    // duty accounting
    uint32_t out_key;
    double duty_now[2], duty_acc[2];
    uint64_t duty_last, duty_from;
    // measurements
    int measure;
    eh_stats_t st;
    uint64_t tick_start;
    int tick_high;
    uint64_t pend[N_VEC];  // cycle an interrupt became due (0: none)
    int in_isr;
    uint64_t isr_start;
} eh_t;

static const uint8_t k_gray[4] = {0, 2, 3, 1};  // (A << 1) | B, counting up (quadrature.h)

static void tx_hook(struct avr_irq_t* irq, uint32_t value, void* param) {
    (void)irq;
    eh_t* h = (eh_t*)param;
    if (h->tx_n < TXQ_SIZE) {
        h->txq[h->tx_n++] = (uint8_t)value;
    } else {
        ++h->tx_lost;
    }
    ++h->st.tx_bytes;
}

static void tick_hook(struct avr_irq_t* irq, uint32_t value, void* param) {
    (void)irq;
    eh_t* h = (eh_t*)param;
    const uint64_t now = h->avr->cycle;
    if (value && !h->tick_high) {
        h->tick_high = 1;
        h->tick_start = now;
    } else if (!value && h->tick_high) {
        h->tick_high = 0;
        const uint64_t d = now - h->tick_start;
        ++h->st.tick_n;
        h->st.tick_total += d;
        if (d > h->st.tick_max) h->st.tick_max = d;
    }
}

static void sync_hook(struct avr_irq_t* irq, uint32_t value, void* param) {
    (void)irq;
    eh_t* h = (eh_t*)param;
    const int level = value != 0;
    if (level == h->sync_level) return;
    h->sync_level = level;
    if (h->sync_n < SYNCQ_SIZE) {
        h->sync_cycle[h->sync_n] = h->avr->cycle;
        h->sync_value[h->sync_n] = (uint8_t)level;
        ++h->sync_n;
    }
}

static void wheel_edge(eh_t* h, wheel_t* w) {
    const int up = w->target > w->count;
    w->count += up ? 1 : -1;
    const uint8_t g = k_gray[(uint32_t)w->count & 3u];
    const uint8_t a = (g >> 1) & 1u, b = g & 1u;
    avr_ioport_external_t ext;
    memset(&ext, 0, sizeof ext);
    ext.name = 'D';
    ext.mask = (uint8_t)((1u << w->a_bit) | (1u << w->b_bit));
    ext.value = (uint8_t)((a << w->a_bit) | (b << w->b_bit));
    avr_ioctl(h->avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('D'), &ext);
    avr_raise_irq(w->a_irq, a);
    avr_raise_irq(w->b_irq, b);
    ++h->st.edges;
    if (h->measure) {
        // Which vector this edge makes due: A -> INT0/INT1, B -> PCINT2 (both wheels' B).
        const uint8_t before = k_gray[(uint32_t)(up ? w->count - 1 : w->count + 1) & 3u];
        const int vec = ((before ^ g) & 2u) ? (w == &h->w[0] ? 0 : 1) : 2;
        if (!h->pend[vec]) h->pend[vec] = h->avr->cycle;
    }
    ++w->done;
    w->next = w->done < w->n ? w->t0 + (uint64_t)llround(w->per_edge * (w->done + 0.5))
                             : UINT64_MAX;
}

static uint64_t byte_cycles(eh_t* h) {
    const uint8_t* d = h->avr->data;
    const uint32_t ubrr = ((uint32_t)(d[R_UBRR0H] & 0x0F) << 8) | d[R_UBRR0L];
    const uint32_t div = (d[R_UCSR0A] & 0x02) ? 8u : 16u;
    return 11ull * div * (ubrr + 1u);  // simavr counts 11 bits per byte
}

static void rx_inject(eh_t* h) {
    if (!(h->avr->data[R_UCSR0B] & 0x10)) {  // RXEN off: the byte is lost, as on the board
        h->rx_tail = (h->rx_tail + 1) % RXQ_SIZE;
        return;
    }
    avr_raise_irq(h->uart_in, h->rxq[h->rx_tail]);
    h->rx_tail = (h->rx_tail + 1) % RXQ_SIZE;
    h->rx_next = h->avr->cycle + byte_cycles(h);
    ++h->st.rx_bytes;
    if (h->measure && !h->pend[3]) h->pend[3] = h->avr->cycle + byte_cycles(h);
}

static double pwm_duty(const uint8_t* d, uint8_t com, uint8_t ocr, uint8_t in1, uint8_t in2) {
    if (!(d[R_PORTB] & 0x10) || !(d[R_TCCR0A] & com)) return 0.0;
    const double mag = (ocr + 1) / 256.0;  // fast PWM, non-inverting
    const uint8_t b = d[R_PORTB];
    const int p = (b & in1) != 0, n = (b & in2) != 0;
    return p && !n ? mag : (n && !p ? -mag : 0.0);
}

static void duty_update(eh_t* h) {
    const uint8_t* d = h->avr->data;
    const uint64_t now = h->avr->cycle;
    const double dt = (double)(now - h->duty_last);
    h->duty_acc[0] += h->duty_now[0] * dt;
    h->duty_acc[1] += h->duty_now[1] * dt;
    h->duty_last = now;
    const uint32_t key = (uint32_t)d[R_PORTB] | ((uint32_t)d[R_TCCR0A] << 8) |
                         ((uint32_t)d[R_OCR0A] << 16) | ((uint32_t)d[R_OCR0B] << 24);
    if (key != h->out_key) {
        h->out_key = key;
        h->duty_now[0] = pwm_duty(d, 0x20, d[R_OCR0B], 0x01, 0x02);  // D5: COM0B1, D8/D9
        h->duty_now[1] = pwm_duty(d, 0x80, d[R_OCR0A], 0x04, 0x08);  // D6: COM0A1, D10/D11
    }
}

static void measure_step(eh_t* h, uint32_t pc_before) {
    avr_t* avr = h->avr;
    const uint32_t pc = avr->pc;
    static const uint32_t vec[N_VEC] = {V_INT0, V_INT1, V_PCINT2, V_USART_RX};
    if (!h->in_isr && pc < 0x68 && pc_before >= 0x68) {
        h->in_isr = 1;
        h->isr_start = avr->cycle;
        for (int i = 0; i < N_VEC; ++i) {
            if (pc == vec[i] && h->pend[i]) {
                const uint64_t lat = avr->cycle > h->pend[i] ? avr->cycle - h->pend[i] : 0;
                ++h->st.lat_n[i];
                h->st.lat_total[i] += lat;
                if (lat > h->st.lat_max[i]) h->st.lat_max[i] = lat;
                h->pend[i] = 0;
            }
        }
    } else if (h->in_isr && avr->sreg[S_I]) {
        h->in_isr = 0;
        const uint64_t d = avr->cycle - h->isr_start;
        ++h->st.isr_n;
        h->st.isr_total += d;
        if (d > h->st.isr_max) h->st.isr_max = d;
        if (!h->tick_high) h->st.isr_outside += d;
    }
}

// simavr logs to stdout by default, which would corrupt `eccbridge sim`'s first line (the device
// path): errors go to stderr, everything else nowhere.
static void quiet_logger(avr_t* avr, const int level, const char* format, va_list ap) {
    (void)avr;
    if (level <= LOG_ERROR && level > LOG_NONE) vfprintf(stderr, format, ap);
}

// ------------------------------------------------------------------ the ctypes API

eh_t* eh_open(const char* elf_path, char* err, int err_len);
void eh_close(eh_t* h);
uint64_t eh_cycle(const eh_t* h);
uint32_t eh_frequency(const eh_t* h);
void eh_encoder_target(eh_t* h, int wheel, int32_t target, uint64_t until);
int eh_uart_push(eh_t* h, const uint8_t* data, int n);
int eh_uart_pull(eh_t* h, uint8_t* buf, int cap);
int eh_run_until(eh_t* h, uint64_t until);
void eh_take_duty(eh_t* h, double* out);
void eh_outputs(const eh_t* h, uint8_t* out);
void eh_set_measure(eh_t* h, int on);
int eh_sync_level(const eh_t* h);
int eh_eeprom_set(eh_t* h, const uint8_t* data, int n);
int eh_eeprom_get(eh_t* h, uint8_t* out, int n);
int eh_sync_pull(eh_t* h, uint64_t* cycles, uint8_t* levels, int cap);
void eh_get_stats(const eh_t* h, eh_stats_t* out);
int eh_stats_size(void);

eh_t* eh_open(const char* elf_path, char* err, int err_len) {
    avr_global_logger_set(quiet_logger);
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf_path, &fw) != 0) {
        snprintf(err, (size_t)err_len, "cannot read the firmware ELF %s", elf_path);
        return NULL;
    }
    if (!fw.mmcu[0]) strcpy(fw.mmcu, "atmega328p");
    if (!fw.frequency) fw.frequency = 16000000;
    if (strcmp(fw.mmcu, "atmega328p") != 0) {
        snprintf(err, (size_t)err_len, "only the ATmega328P (Uno) is supported, not %s", fw.mmcu);
        return NULL;
    }
    eh_t* h = (eh_t*)calloc(1, sizeof *h);
    if (!h) {
        snprintf(err, (size_t)err_len, "out of memory");
        return NULL;
    }
    avr_t* avr = avr_make_mcu_by_name(fw.mmcu);
    if (!avr) {
        free(h);
        snprintf(err, (size_t)err_len, "simavr has no core %s", fw.mmcu);
        return NULL;
    }
    h->avr = avr;
    avr_init(avr);
    avr->log = LOG_ERROR;
    avr_load_firmware(avr, &fw);
    avr_extint_set_strict_lvl_trig(avr, 0, 0);
    avr_extint_set_strict_lvl_trig(avr, 1, 0);
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    h->uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            tx_hook, h);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 5), tick_hook, h);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), 0), sync_hook, h);
    const uint8_t a_bits[2] = {2, 3}, b_bits[2] = {4, 7};
    for (int i = 0; i < 2; ++i) {
        wheel_t* w = &h->w[i];
        w->a_bit = a_bits[i];
        w->b_bit = b_bits[i];
        w->a_irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), w->a_bit);
        w->b_irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), w->b_bit);
        w->next = UINT64_MAX;
    }
    // Encoder inputs idle at state 0 (A = B = 0), driven from outside from the start.
    avr_ioport_external_t ext;
    memset(&ext, 0, sizeof ext);
    ext.name = 'D';
    ext.mask = (1u << 2) | (1u << 3) | (1u << 4) | (1u << 7);
    ext.value = 0;
    avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('D'), &ext);
    h->out_key = 0xFFFFFFFFu;
    return h;
}

void eh_close(eh_t* h) {
    if (!h) return;
    avr_terminate(h->avr);
    free(h->avr);
    free(h);
}

uint64_t eh_cycle(const eh_t* h) { return h->avr->cycle; }

uint32_t eh_frequency(const eh_t* h) { return h->avr->frequency; }

void eh_encoder_target(eh_t* h, int wheel, int32_t target, uint64_t until) {
    wheel_t* w = &h->w[wheel & 1];
    while (w->next != UINT64_MAX && w->count != w->target) wheel_edge(h, w);  // late: catch up
    w->target = target;
    w->t0 = h->avr->cycle;
    const int64_t diff = (int64_t)target - w->count;
    w->n = (uint32_t)(diff < 0 ? -diff : diff);
    w->done = 0;
    const double span = until > w->t0 ? (double)(until - w->t0) : 1.0;
    w->per_edge = w->n ? span / w->n : 0.0;
    w->next = w->n ? w->t0 + (uint64_t)llround(w->per_edge * 0.5) : UINT64_MAX;
}

int eh_uart_push(eh_t* h, const uint8_t* data, int n) {
    int k = 0;
    for (; k < n; ++k) {
        const uint32_t nh = (h->rx_head + 1) % RXQ_SIZE;
        if (nh == h->rx_tail) break;
        h->rxq[h->rx_head] = data[k];
        h->rx_head = nh;
    }
    return k;
}

int eh_uart_pull(eh_t* h, uint8_t* buf, int cap) {
    const int n = (int)h->tx_n < cap ? (int)h->tx_n : cap;
    memcpy(buf, h->txq, (size_t)n);
    memmove(h->txq, h->txq + n, h->tx_n - (uint32_t)n);
    h->tx_n -= (uint32_t)n;
    return n;
}

int eh_run_until(eh_t* h, uint64_t until) {
    avr_t* avr = h->avr;
    while (avr->cycle < until) {
        const uint64_t now = avr->cycle;
        for (int i = 0; i < 2; ++i) {
            while (h->w[i].next <= now) wheel_edge(h, &h->w[i]);
        }
        if (h->rx_head != h->rx_tail && now >= h->rx_next) rx_inject(h);
        const uint32_t pc_before = avr->pc;
        const int state = avr_run(avr);
        duty_update(h);
        if (h->measure) measure_step(h, pc_before);
        if (state == cpu_Done || state == cpu_Crashed) return -1;
    }
    return 0;
}

void eh_take_duty(eh_t* h, double* out) {
    duty_update(h);
    const double span = (double)(h->avr->cycle - h->duty_from);
    for (int i = 0; i < 2; ++i) {
        out[i] = span > 0 ? h->duty_acc[i] / span : h->duty_now[i];
        h->duty_acc[i] = 0.0;
    }
    h->duty_from = h->avr->cycle;
}

void eh_outputs(const eh_t* h, uint8_t* out) {
    const uint8_t* d = h->avr->data;
    out[0] = d[R_PORTB];
    out[1] = d[R_PORTD];
    out[2] = d[R_TCCR0A];
    out[3] = d[R_OCR0A];
    out[4] = d[R_OCR0B];
}

void eh_set_measure(eh_t* h, int on) {
    h->measure = on;
    memset(&h->st, 0, sizeof h->st);
    memset(h->pend, 0, sizeof h->pend);
    h->in_isr = 0;
}

void eh_get_stats(const eh_t* h, eh_stats_t* out) { *out = h->st; }

int eh_sync_level(const eh_t* h) { return h->sync_level; }

// The EEPROM's first n bytes, set (before the AVR runs: the sketch reads its settings in setup())
// or read back; 0 on success. simavr 1.6's EEPROM ioctls return -1 on success too (and -2 for a
// bad argument), so only -2 is a failure here.
int eh_eeprom_set(eh_t* h, const uint8_t* data, int n) {
    avr_eeprom_desc_t d = {(uint8_t*)data, 0, (uint32_t)n};
    return avr_ioctl(h->avr, AVR_IOCTL_EEPROM_SET, &d) == -2 ? -2 : 0;
}

int eh_eeprom_get(eh_t* h, uint8_t* out, int n) {
    avr_eeprom_desc_t d = {out, 0, (uint32_t)n};
    return avr_ioctl(h->avr, AVR_IOCTL_EEPROM_GET, &d) == -2 ? -2 : 0;
}

int eh_sync_pull(eh_t* h, uint64_t* cycles, uint8_t* levels, int cap) {
    const int n = (int)h->sync_n < cap ? (int)h->sync_n : cap;
    memcpy(cycles, h->sync_cycle, (size_t)n * sizeof *cycles);
    memcpy(levels, h->sync_value, (size_t)n);
    memmove(h->sync_cycle, h->sync_cycle + n, (h->sync_n - (uint32_t)n) * sizeof *cycles);
    memmove(h->sync_value, h->sync_value + n, h->sync_n - (uint32_t)n);
    h->sync_n -= (uint32_t)n;
    return n;
}

int eh_stats_size(void) { return (int)sizeof(eh_stats_t); }
