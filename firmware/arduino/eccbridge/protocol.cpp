// eccbridge wire protocol v1: the codec declared in protocol.h (docs/protocol.md is normative).
#include "protocol.h"

#include <string.h>

#ifdef __AVR__
#include <avr/pgmspace.h>
#define PROTO_ROM PROGMEM
#define PROTO_ROM_BYTE(p) pgm_read_byte(p)
#else
#define PROTO_ROM
#define PROTO_ROM_BYTE(p) (*(p))
#endif

// f32 fields need a 32-bit float (a C++98-compatible static assertion: the build may not be C++11).
typedef char proto_float_is_32_bits[sizeof(float) == 4 ? 1 : -1];

void proto_put_f32(uint8_t* p, float v) {
    uint32_t u;
    memcpy(&u, &v, 4);
    proto_put_u32(p, u);
}

float proto_get_f32(const uint8_t* p) {
    uint32_t u = proto_get_u32(p);
    float v;
    memcpy(&v, &u, 4);
    return v;
}

// ---------------------------------------------------------------------------------------------
// CRC

namespace {

// One byte of the MSB-first 0x1021 shift register, in its byte-wise form
//   x = (crc >> 8) ^ byte;  x ^= x >> 4;  crc = (crc << 8) ^ (x << 12) ^ (x << 5) ^ x
// (x folds the top byte into the polynomial's taps x^12, x^5 and x^0 at once), written on the two
// bytes of the register: avr-gcc -Os compiles a 16-bit `x << 5` to a five-step loop, but these
// 8-bit shifts to swap/lsr/andi. 27 AVR cycles per byte in crc16_ccitt's loop (the 16-bit form
// took 52), no table.
inline void crc_step(uint8_t* hi, uint8_t* lo, uint8_t byte) __attribute__((always_inline));
inline void crc_step(uint8_t* hi, uint8_t* lo, uint8_t byte) {
    uint8_t x = (uint8_t)(*hi ^ byte);
    x = (uint8_t)(x ^ (uint8_t)(x >> 4));
    *hi = (uint8_t)(*lo ^ (uint8_t)(x << 4) ^ (uint8_t)(x >> 3));  // high bytes of x<<12, x<<5
    *lo = (uint8_t)((uint8_t)(x << 5) ^ x);                         // low bytes of x<<5, x
}

}  // namespace

uint16_t crc16_ccitt_update(uint16_t crc, uint8_t byte) {
    uint8_t hi = (uint8_t)(crc >> 8);
    uint8_t lo = (uint8_t)crc;
    crc_step(&hi, &lo, byte);
    return (uint16_t)(((uint16_t)hi << 8) | lo);
}

uint16_t crc16_ccitt(const uint8_t* data, size_t n) {
    uint8_t hi = 0xFF;
    uint8_t lo = 0xFF;
    for (const uint8_t* end = data + n; data != end; ++data) {
        crc_step(&hi, &lo, *data);
    }
    return (uint16_t)(((uint16_t)hi << 8) | lo);
}

// ---------------------------------------------------------------------------------------------
// COBS

size_t proto_cobs_encode(const uint8_t* in, size_t n, uint8_t* out, size_t cap) {
    if (n > 253 || cap < n + 1) {
        return 0;
    }
    size_t code_pos = 0;
    size_t w = 1;
    for (size_t i = 0; i < n; ++i, ++w) {
        if (in[i] == 0) {
            out[code_pos] = (uint8_t)(w - code_pos);
            code_pos = w;
        } else {
            out[w] = in[i];
        }
    }
    out[code_pos] = (uint8_t)(w - code_pos);
    return w;
}

bool proto_cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t cap, size_t* out_len) {
    size_t r = 0;
    size_t w = 0;
    while (r < n) {
        uint8_t code = in[r];
        if (code == 0 || (size_t)code > n - r) {
            return false;
        }
        ++r;
        for (uint8_t k = 1; k < code; ++k) {
            uint8_t b = in[r++];
            if (b == 0 || w >= cap) {
                return false;
            }
            out[w++] = b;
        }
        if (code != 0xFF && r < n) {
            if (w >= cap) {
                return false;
            }
            out[w++] = 0;
        }
    }
    *out_len = w;
    return true;
}

// ---------------------------------------------------------------------------------------------
// Encoding

namespace {

// Writes header, payload and CRC at out + 1 and COBS-encodes them in place (the code bytes take
// the place of the zeros, shifted by one), then appends the delimiter. One pass: the CRC is taken
// while the COBS codes are placed (the CRC's own two bytes then join the COBS pass), which saves a
// second walk over the frame (~300 AVR cycles per telemetry frame). 8-bit indices: a frame is at
// most PROTO_MAX_FRAME (64) bytes.
size_t finish_frame(uint8_t type, uint16_t seq, uint8_t flags, size_t len, uint8_t* out,
                    size_t cap) {
    uint8_t* raw = out + 1;
    raw[0] = type;
    raw[1] = flags;
    proto_put_u16(raw + 2, seq);
    const uint8_t body = (uint8_t)(PROTO_HEADER_SIZE + len);
    const uint8_t raw_len = (uint8_t)(body + PROTO_CRC_SIZE);
    (void)cap;
    uint8_t hi = 0xFF;
    uint8_t lo = 0xFF;
    uint8_t code_pos = 0;
    uint8_t i = 1;
#if defined(__AVR__)
    // The loop below in assembly (~26 cycles per byte instead of ~35: pointer walk, count down,
    // crc_step's formula with one temporary). X walks the bytes, Z is out + code_pos.
    uint8_t* x = out + 1;
    uint8_t* code = out;
    uint8_t n = body;  // >= PROTO_HEADER_SIZE: never 0
    uint8_t b;
    uint8_t tmp;
    asm volatile(
        "1:\n\t"
        "ld %[b], X+\n\t"
        "eor %[hi], %[b]\n\t"     // x = hi ^ byte
        "mov %[t], %[hi]\n\t"
        "swap %[t]\n\t"
        "andi %[t], 0x0F\n\t"
        "eor %[hi], %[t]\n\t"     // x ^= x >> 4
        "mov %[t], %[hi]\n\t"
        "swap %[t]\n\t"
        "andi %[t], 0xF0\n\t"     // x << 4
        "eor %[lo], %[t]\n\t"     // lo ^ (x << 4)
        "add %[t], %[t]\n\t"      // (x << 5) & 0xFF
        "eor %[t], %[hi]\n\t"     // new lo = (x << 5) ^ x
        "lsr %[hi]\n\t"
        "lsr %[hi]\n\t"
        "lsr %[hi]\n\t"
        "eor %[hi], %[lo]\n\t"    // new hi = lo ^ (x << 4) ^ (x >> 3)
        "mov %[lo], %[t]\n\t"
        "tst %[b]\n\t"
        "brne 2f\n\t"
        "mov %[t], r26\n\t"       // a zero at X - 1: its code byte at Z gets (X - 1) - Z
        "sub %[t], r30\n\t"
        "dec %[t]\n\t"
        "st Z, %[t]\n\t"
        "movw r30, r26\n\t"
        "sbiw r30, 1\n\t"
        "2:\n\t"
        "dec %[n]\n\t"
        "brne 1b\n\t"
        : [x] "+x"(x), [code] "+z"(code), [n] "+r"(n), [hi] "+r"(hi), [lo] "+r"(lo),
          [b] "=&r"(b), [t] "=&d"(tmp)
        :
        : "memory");
    code_pos = (uint8_t)(code - out);
    i = (uint8_t)(body + 1);
#else
    for (; i <= body; ++i) {
        const uint8_t b = out[i];
        crc_step(&hi, &lo, b);
        if (b == 0) {
            out[code_pos] = (uint8_t)(i - code_pos);
            code_pos = i;
        }
    }
#endif
    out[i] = lo;  // CRC, little-endian (proto_put_u16)
    out[i + 1] = hi;
    for (; i <= raw_len; ++i) {
        if (out[i] == 0) {
            out[code_pos] = (uint8_t)(i - code_pos);
            code_pos = i;
        }
    }
    out[code_pos] = (uint8_t)(raw_len + 1 - code_pos);
    out[raw_len + 1] = 0;
    return (size_t)raw_len + 2;
}

// The payload area of a frame being built in `out`, or null if a payload of `len` does not fit.
uint8_t* payload_area(size_t len, uint8_t* out, size_t cap) {
    if (len > PROTO_MAX_PAYLOAD || out == 0 || cap < proto_wire_size(len)) {
        return 0;
    }
    return out + 1 + PROTO_HEADER_SIZE;
}

}  // namespace

size_t proto_encode_frame(uint8_t type, uint16_t seq, uint8_t flags, const uint8_t* payload,
                          size_t len, uint8_t* out, size_t cap) {
    uint8_t* p = payload_area(len, out, cap);
    if (p == 0) {
        return 0;
    }
    if (len > 0) {
        memmove(p, payload, len);
    }
    return finish_frame(type, seq, flags, len, out, cap);
}

size_t encode_empty(uint8_t type, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    if (payload_area(0, out, cap) == 0) {
        return 0;
    }
    return finish_frame(type, seq, flags, 0, out, cap);
}

size_t encode_heartbeat(uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    return encode_empty(MSG_HEARTBEAT, seq, flags, out, cap);
}
size_t encode_stop(uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    return encode_empty(MSG_STOP, seq, flags, out, cap);
}
size_t encode_estop(uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    return encode_empty(MSG_ESTOP, seq, flags, out, cap);
}
size_t encode_clear_estop(uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    return encode_empty(MSG_CLEAR_ESTOP, seq, flags, out, cap);
}

#define PROTO_BEGIN(SIZE)                             \
    uint8_t* p = payload_area((SIZE), out, cap); \
    if (p == 0) {                                     \
        return 0;                                     \
    }
#define PROTO_END(TYPE, SIZE) return finish_frame((TYPE), seq, flags, (SIZE), out, cap)

size_t encode_hello(const MsgHello& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    PROTO_BEGIN(PL_HELLO);
    proto_put_u16(p + 0, m.protocol_version);
    proto_put_u32(p + 2, m.schema_hash);
    PROTO_END(MSG_HELLO, PL_HELLO);
}

size_t encode_set_duty(const MsgSetDuty& m, uint16_t seq, uint8_t flags, uint8_t* out,
                       size_t cap) {
    PROTO_BEGIN(PL_SET_DUTY);
    proto_put_u8(p + 0, m.mask);
    proto_put_f32(p + 1, m.duty0);
    proto_put_f32(p + 5, m.duty1);
    PROTO_END(MSG_SET_DUTY, PL_SET_DUTY);
}

size_t encode_set_speed(const MsgSetSpeed& m, uint16_t seq, uint8_t flags, uint8_t* out,
                        size_t cap) {
    PROTO_BEGIN(PL_SET_SPEED);
    proto_put_u8(p + 0, m.mask);
    proto_put_f32(p + 1, m.speed0_rad_s);
    proto_put_f32(p + 5, m.speed1_rad_s);
    PROTO_END(MSG_SET_SPEED, PL_SET_SPEED);
}

size_t encode_set_pid(const MsgSetPid& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    PROTO_BEGIN(PL_SET_PID);
    proto_put_u8(p + 0, m.mask);
    proto_put_f32(p + 1, m.kp);
    proto_put_f32(p + 5, m.ki);
    proto_put_f32(p + 9, m.kd);
    proto_put_f32(p + 13, m.kff);
    PROTO_END(MSG_SET_PID, PL_SET_PID);
}

size_t encode_set_telemetry(const MsgSetTelemetry& m, uint16_t seq, uint8_t flags, uint8_t* out,
                            size_t cap) {
    PROTO_BEGIN(PL_SET_TELEMETRY);
    proto_put_u16(p + 0, m.rate_hz);
    proto_put_u8(p + 2, m.ground_truth);
    PROTO_END(MSG_SET_TELEMETRY, PL_SET_TELEMETRY);
}

size_t encode_reset_encoders(const MsgResetEncoders& m, uint16_t seq, uint8_t flags, uint8_t* out,
                             size_t cap) {
    PROTO_BEGIN(PL_RESET_ENCODERS);
    proto_put_u8(p + 0, m.mask);
    PROTO_END(MSG_RESET_ENCODERS, PL_RESET_ENCODERS);
}

size_t encode_set_watchdog(const MsgSetWatchdog& m, uint16_t seq, uint8_t flags, uint8_t* out,
                           size_t cap) {
    PROTO_BEGIN(PL_SET_WATCHDOG);
    proto_put_u16(p + 0, m.timeout_ms);
    PROTO_END(MSG_SET_WATCHDOG, PL_SET_WATCHDOG);
}

size_t encode_profile_begin(const MsgProfileBegin& m, uint16_t seq, uint8_t flags, uint8_t* out,
                            size_t cap) {
    PROTO_BEGIN(PL_PROFILE_BEGIN);
    proto_put_u8(p + 0, m.wheel);
    proto_put_u8(p + 1, m.kind);
    proto_put_u8(p + 2, m.n_points);
    proto_put_u8(p + 3, m.options);
    proto_put_f32(p + 4, m.duration_s);
    PROTO_END(MSG_PROFILE_BEGIN, PL_PROFILE_BEGIN);
}

size_t encode_profile_data(const MsgProfileData& m, uint16_t seq, uint8_t flags, uint8_t* out,
                           size_t cap) {
    PROTO_BEGIN(PL_PROFILE_DATA);
    proto_put_u8(p + 0, m.wheel);
    proto_put_u8(p + 1, m.first_index);
    proto_put_u8(p + 2, m.count);
    proto_put_u8(p + 3, m.reserved);
    for (uint8_t i = 0; i < PROFILE_DATA_POINTS; ++i) {
        proto_put_f32(p + 4 + 8 * i, m.points[i].x);
        proto_put_f32(p + 8 + 8 * i, m.points[i].y);
    }
    PROTO_END(MSG_PROFILE_DATA, PL_PROFILE_DATA);
}

size_t encode_profile_start(const MsgProfileStart& m, uint16_t seq, uint8_t flags, uint8_t* out,
                            size_t cap) {
    PROTO_BEGIN(PL_PROFILE_START);
    proto_put_u8(p + 0, m.mask);
    PROTO_END(MSG_PROFILE_START, PL_PROFILE_START);
}

size_t encode_hello_reply(const MsgHelloReply& m, uint16_t seq, uint8_t flags, uint8_t* out,
                          size_t cap) {
    PROTO_BEGIN(PL_HELLO_REPLY);
    proto_put_u16(p + 0, m.hello_seq);
    proto_put_u16(p + 2, m.protocol_version);
    proto_put_u32(p + 4, m.schema_hash);
    proto_put_u8(p + 8, m.fw_major);
    proto_put_u8(p + 9, m.fw_minor);
    proto_put_u8(p + 10, m.fw_patch);
    proto_put_u8(p + 11, m.board);
    proto_put_u8(p + 12, m.n_wheels);
    proto_put_u8(p + 13, m.max_profile_points);
    proto_put_u16(p + 14, m.counts_per_rev);
    proto_put_u16(p + 16, m.control_rate_hz);
    proto_put_u16(p + 18, m.max_telemetry_hz);
    proto_put_u16(p + 20, m.watchdog_ms);
    proto_put_u32(p + 22, m.baud);
    proto_put_u32(p + 26, m.capabilities);
    PROTO_END(MSG_HELLO_REPLY, PL_HELLO_REPLY);
}

size_t encode_ack(const MsgAck& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    PROTO_BEGIN(PL_ACK);
    proto_put_u16(p + 0, m.cmd_seq);
    proto_put_u8(p + 2, m.cmd_type);
    proto_put_u8(p + 3, m.reserved);
    proto_put_i32(p + 4, m.value);
    PROTO_END(MSG_ACK, PL_ACK);
}

size_t encode_nack(const MsgNack& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    PROTO_BEGIN(PL_NACK);
    proto_put_u16(p + 0, m.cmd_seq);
    proto_put_u8(p + 2, m.cmd_type);
    proto_put_u8(p + 3, m.error);
    proto_put_i32(p + 4, m.detail);
    PROTO_END(MSG_NACK, PL_NACK);
}

size_t encode_telemetry(const MsgTelemetry& m, uint16_t seq, uint8_t flags, uint8_t* out,
                        size_t cap) {
    PROTO_BEGIN(PL_TELEMETRY);
    proto_put_u32(p + 0, m.t_us);
    proto_put_u32(p + 4, m.tel_seq);
    proto_put_i32(p + 8, m.enc0);
    proto_put_i32(p + 12, m.enc1);
    proto_put_f32(p + 16, m.w0_rad_s);
    proto_put_f32(p + 20, m.w1_rad_s);
    proto_put_f32(p + 24, m.sp0_rad_s);
    proto_put_f32(p + 28, m.sp1_rad_s);
    proto_put_i16(p + 32, m.duty0_q15);
    proto_put_i16(p + 34, m.duty1_q15);
    proto_put_u16(p + 36, m.flags);
    proto_put_u8(p + 38, m.mode0);
    proto_put_u8(p + 39, m.mode1);
    proto_put_u16(p + 40, m.loop_max_us);
    proto_put_u16(p + 42, m.overruns);
    proto_put_u16(p + 44, m.rx_errors);
    proto_put_u16(p + 46, m.rx_overflows);
    PROTO_END(MSG_TELEMETRY, PL_TELEMETRY);
}

size_t encode_event(const MsgEvent& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    PROTO_BEGIN(PL_EVENT);
    proto_put_u32(p + 0, m.t_us);
    proto_put_u8(p + 4, m.event);
    proto_put_u8(p + 5, m.wheel);
    proto_put_u16(p + 6, m.detail);
    PROTO_END(MSG_EVENT, PL_EVENT);
}

size_t encode_ground_truth(const MsgGroundTruth& m, uint16_t seq, uint8_t flags, uint8_t* out,
                           size_t cap) {
    PROTO_BEGIN(PL_GROUND_TRUTH);
    proto_put_u32(p + 0, m.t_us);
    proto_put_f32(p + 4, m.x_m);
    proto_put_f32(p + 8, m.y_m);
    proto_put_f32(p + 12, m.theta_rad);
    proto_put_f32(p + 16, m.vx_m_s);
    proto_put_f32(p + 20, m.vy_m_s);
    proto_put_f32(p + 24, m.wz_rad_s);
    proto_put_f32(p + 28, m.normal_n);
    proto_put_f32(p + 32, m.friction_x_n);
    proto_put_f32(p + 36, m.friction_y_n);
    proto_put_f32(p + 40, m.phi0_rad);
    proto_put_f32(p + 44, m.phi1_rad);
    proto_put_u8(p + 48, m.contact);
    proto_put_u8(p + 49, m.reserved);
    proto_put_u16(p + 50, m.reserved2);
    PROTO_END(MSG_GROUND_TRUTH, PL_GROUND_TRUTH);
}

#undef PROTO_BEGIN
#undef PROTO_END

// ---------------------------------------------------------------------------------------------
// Decoding

namespace {

// Payload sizes of the host-to-device types 0x01..0x0E and of the device-to-host types
// 0x40..0x44, both ranges without gaps. Tables rather than a switch: avr-gcc turns that switch
// into a 112-entry table (0x01..0x70) in .rodata, which the AVR copies to RAM at boot. These 19
// bytes stay in flash on the AVR (PROGMEM) and are plain constants on the host.
const uint8_t PL_COMMANDS[] PROTO_ROM = {
    PL_HELLO,          PL_HEARTBEAT,    PL_SET_DUTY,      PL_SET_SPEED,    PL_STOP,
    PL_ESTOP,          PL_CLEAR_ESTOP,  PL_SET_PID,       PL_SET_TELEMETRY,
    PL_RESET_ENCODERS, PL_SET_WATCHDOG, PL_PROFILE_BEGIN, PL_PROFILE_DATA, PL_PROFILE_START};
const uint8_t PL_REPLIES[] PROTO_ROM = {PL_HELLO_REPLY, PL_ACK, PL_NACK, PL_TELEMETRY, PL_EVENT};

// The tables cover the enum's ranges exactly (C++98-compatible static assertions).
typedef char proto_commands_span[sizeof PL_COMMANDS == MSG_PROFILE_START - MSG_HELLO + 1 ? 1 : -1];
typedef char proto_replies_span[sizeof PL_REPLIES == MSG_EVENT - MSG_HELLO_REPLY + 1 ? 1 : -1];

}  // namespace

int proto_payload_size(uint8_t type) {
    if (type >= MSG_HELLO && type <= MSG_PROFILE_START) {
        return PROTO_ROM_BYTE(&PL_COMMANDS[type - MSG_HELLO]);
    }
    if (type >= MSG_HELLO_REPLY && type <= MSG_EVENT) {
        return PROTO_ROM_BYTE(&PL_REPLIES[type - MSG_HELLO_REPLY]);
    }
    if (type == MSG_GROUND_TRUTH) {
        return PL_GROUND_TRUTH;
    }
    return -1;
}

void ProtoDecoder::reset() {
    n = 0;
    overflow = false;
    crc = 0;
    cobs = 0;
    length = 0;
    unknown_type = 0;
    ok = 0;
}

bool ProtoDecoder::push(uint8_t byte, ProtoFrame* out) {
    if (byte != 0) {
        if (overflow) {
            return false;
        }
        if (n >= PROTO_MAX_ENCODED) {
            overflow = true;
            n = 0;
            ++length;
            return false;
        }
        buf[n++] = byte;
        return false;
    }
    // Delimiter: decide on the frame in buf, then start afresh whatever the outcome.
    uint8_t count = n;
    n = 0;
    if (overflow) {
        overflow = false;
        return false;
    }
    if (count == 0) {
        return false;
    }
    size_t raw_len = 0;
    if (!proto_cobs_decode(buf, count, buf, sizeof buf, &raw_len)) {
        ++cobs;
        return false;
    }
    if (raw_len < PROTO_MIN_RAW || raw_len > PROTO_MAX_RAW) {
        ++length;
        return false;
    }
    size_t body = raw_len - PROTO_CRC_SIZE;
    if (crc16_ccitt(buf, body) != proto_get_u16(buf + body)) {
        ++crc;
        return false;
    }
    int size = proto_payload_size(buf[0]);
    if (size < 0) {
        ++unknown_type;
        return false;
    }
    if ((size_t)size != body - PROTO_HEADER_SIZE) {
        ++length;
        return false;
    }
    out->type = buf[0];
    out->flags = buf[1];
    out->seq = proto_get_u16(buf + 2);
    out->len = (uint8_t)size;
    memcpy(out->payload, buf + PROTO_HEADER_SIZE, (size_t)size);
    ++ok;
    return true;
}

bool proto_is_estop_frame(const uint8_t* cobs_bytes, size_t n) {
    // proto_cobs_decode() and the CRC specialised to the one size of an ESTOP frame (7 COBS bytes,
    // 6 raw) and run in one pass, without calls or a buffer: in the receive interrupt a call would
    // make every received byte save all the call-clobbered registers. Same verdict as decoding the
    // 7 bytes with proto_cobs_decode() and checking type and CRC (firmware/tests/test_codec.cpp).
    if (n != PROTO_MIN_RAW + 1) {
        return false;
    }
    uint8_t hi = 0xFF;
    uint8_t lo = 0xFF;
    uint8_t code_at = 0;  // position of the next COBS code byte
    for (uint8_t i = 0; i < PROTO_MIN_RAW + 1; ++i) {
        const uint8_t b = cobs_bytes[i];
        if (b == 0) {
            return false;
        }
        uint8_t r = b;  // raw byte i - 1
        if (i == code_at) {
            if (b > (uint8_t)(PROTO_MIN_RAW + 1 - i)) {
                return false;  // the block runs past the end
            }
            code_at = (uint8_t)(i + b);
            r = 0;  // the zero that ended the previous block (i = 0: none, skipped below)
        }
        // Every block ends within the 7 bytes and the last one at the end, so the 7 bytes decode
        // to exactly 6 (a code byte is at most 7, never the 0xFF that stands for no zero).
        if (i == 0) {
            continue;
        }
        if (i == 1) {
            if (r != MSG_ESTOP) {
                return false;
            }
        } else if (i == 5) {
            if (r != lo) {
                return false;  // CRC, little-endian
            }
            continue;
        } else if (i == 6) {
            if (r != hi) {
                return false;
            }
            continue;
        }
        crc_step(&hi, &lo, r);  // raw bytes 0..3: the header
    }
    return true;
}

namespace {

// The payload of `f` if it is a frame of `type` with the right length, else null.
const uint8_t* payload_of(const ProtoFrame& f, uint8_t type, uint8_t size) {
    return (f.type == type && f.len == size) ? f.payload : 0;
}

}  // namespace

#define PROTO_PAYLOAD(TYPE, SIZE)                        \
    const uint8_t* p = payload_of(f, (TYPE), (SIZE)); \
    if (p == 0 || m == 0) {                              \
        return false;                                    \
    }

bool decode_hello(const ProtoFrame& f, MsgHello* m) {
    PROTO_PAYLOAD(MSG_HELLO, PL_HELLO);
    m->protocol_version = proto_get_u16(p + 0);
    m->schema_hash = proto_get_u32(p + 2);
    return true;
}

bool decode_set_duty(const ProtoFrame& f, MsgSetDuty* m) {
    PROTO_PAYLOAD(MSG_SET_DUTY, PL_SET_DUTY);
    m->mask = proto_get_u8(p + 0);
    m->duty0 = proto_get_f32(p + 1);
    m->duty1 = proto_get_f32(p + 5);
    return true;
}

bool decode_set_speed(const ProtoFrame& f, MsgSetSpeed* m) {
    PROTO_PAYLOAD(MSG_SET_SPEED, PL_SET_SPEED);
    m->mask = proto_get_u8(p + 0);
    m->speed0_rad_s = proto_get_f32(p + 1);
    m->speed1_rad_s = proto_get_f32(p + 5);
    return true;
}

bool decode_set_pid(const ProtoFrame& f, MsgSetPid* m) {
    PROTO_PAYLOAD(MSG_SET_PID, PL_SET_PID);
    m->mask = proto_get_u8(p + 0);
    m->kp = proto_get_f32(p + 1);
    m->ki = proto_get_f32(p + 5);
    m->kd = proto_get_f32(p + 9);
    m->kff = proto_get_f32(p + 13);
    return true;
}

bool decode_set_telemetry(const ProtoFrame& f, MsgSetTelemetry* m) {
    PROTO_PAYLOAD(MSG_SET_TELEMETRY, PL_SET_TELEMETRY);
    m->rate_hz = proto_get_u16(p + 0);
    m->ground_truth = proto_get_u8(p + 2);
    return true;
}

bool decode_reset_encoders(const ProtoFrame& f, MsgResetEncoders* m) {
    PROTO_PAYLOAD(MSG_RESET_ENCODERS, PL_RESET_ENCODERS);
    m->mask = proto_get_u8(p + 0);
    return true;
}

bool decode_set_watchdog(const ProtoFrame& f, MsgSetWatchdog* m) {
    PROTO_PAYLOAD(MSG_SET_WATCHDOG, PL_SET_WATCHDOG);
    m->timeout_ms = proto_get_u16(p + 0);
    return true;
}

bool decode_profile_begin(const ProtoFrame& f, MsgProfileBegin* m) {
    PROTO_PAYLOAD(MSG_PROFILE_BEGIN, PL_PROFILE_BEGIN);
    m->wheel = proto_get_u8(p + 0);
    m->kind = proto_get_u8(p + 1);
    m->n_points = proto_get_u8(p + 2);
    m->options = proto_get_u8(p + 3);
    m->duration_s = proto_get_f32(p + 4);
    return true;
}

bool decode_profile_data(const ProtoFrame& f, MsgProfileData* m) {
    PROTO_PAYLOAD(MSG_PROFILE_DATA, PL_PROFILE_DATA);
    m->wheel = proto_get_u8(p + 0);
    m->first_index = proto_get_u8(p + 1);
    m->count = proto_get_u8(p + 2);
    m->reserved = proto_get_u8(p + 3);
    for (uint8_t i = 0; i < PROFILE_DATA_POINTS; ++i) {
        m->points[i].x = proto_get_f32(p + 4 + 8 * i);
        m->points[i].y = proto_get_f32(p + 8 + 8 * i);
    }
    return true;
}

bool decode_profile_start(const ProtoFrame& f, MsgProfileStart* m) {
    PROTO_PAYLOAD(MSG_PROFILE_START, PL_PROFILE_START);
    m->mask = proto_get_u8(p + 0);
    return true;
}

bool decode_hello_reply(const ProtoFrame& f, MsgHelloReply* m) {
    PROTO_PAYLOAD(MSG_HELLO_REPLY, PL_HELLO_REPLY);
    m->hello_seq = proto_get_u16(p + 0);
    m->protocol_version = proto_get_u16(p + 2);
    m->schema_hash = proto_get_u32(p + 4);
    m->fw_major = proto_get_u8(p + 8);
    m->fw_minor = proto_get_u8(p + 9);
    m->fw_patch = proto_get_u8(p + 10);
    m->board = proto_get_u8(p + 11);
    m->n_wheels = proto_get_u8(p + 12);
    m->max_profile_points = proto_get_u8(p + 13);
    m->counts_per_rev = proto_get_u16(p + 14);
    m->control_rate_hz = proto_get_u16(p + 16);
    m->max_telemetry_hz = proto_get_u16(p + 18);
    m->watchdog_ms = proto_get_u16(p + 20);
    m->baud = proto_get_u32(p + 22);
    m->capabilities = proto_get_u32(p + 26);
    return true;
}

bool decode_ack(const ProtoFrame& f, MsgAck* m) {
    PROTO_PAYLOAD(MSG_ACK, PL_ACK);
    m->cmd_seq = proto_get_u16(p + 0);
    m->cmd_type = proto_get_u8(p + 2);
    m->reserved = proto_get_u8(p + 3);
    m->value = proto_get_i32(p + 4);
    return true;
}

bool decode_nack(const ProtoFrame& f, MsgNack* m) {
    PROTO_PAYLOAD(MSG_NACK, PL_NACK);
    m->cmd_seq = proto_get_u16(p + 0);
    m->cmd_type = proto_get_u8(p + 2);
    m->error = proto_get_u8(p + 3);
    m->detail = proto_get_i32(p + 4);
    return true;
}

bool decode_telemetry(const ProtoFrame& f, MsgTelemetry* m) {
    PROTO_PAYLOAD(MSG_TELEMETRY, PL_TELEMETRY);
    m->t_us = proto_get_u32(p + 0);
    m->tel_seq = proto_get_u32(p + 4);
    m->enc0 = proto_get_i32(p + 8);
    m->enc1 = proto_get_i32(p + 12);
    m->w0_rad_s = proto_get_f32(p + 16);
    m->w1_rad_s = proto_get_f32(p + 20);
    m->sp0_rad_s = proto_get_f32(p + 24);
    m->sp1_rad_s = proto_get_f32(p + 28);
    m->duty0_q15 = proto_get_i16(p + 32);
    m->duty1_q15 = proto_get_i16(p + 34);
    m->flags = proto_get_u16(p + 36);
    m->mode0 = proto_get_u8(p + 38);
    m->mode1 = proto_get_u8(p + 39);
    m->loop_max_us = proto_get_u16(p + 40);
    m->overruns = proto_get_u16(p + 42);
    m->rx_errors = proto_get_u16(p + 44);
    m->rx_overflows = proto_get_u16(p + 46);
    return true;
}

bool decode_event(const ProtoFrame& f, MsgEvent* m) {
    PROTO_PAYLOAD(MSG_EVENT, PL_EVENT);
    m->t_us = proto_get_u32(p + 0);
    m->event = proto_get_u8(p + 4);
    m->wheel = proto_get_u8(p + 5);
    m->detail = proto_get_u16(p + 6);
    return true;
}

bool decode_ground_truth(const ProtoFrame& f, MsgGroundTruth* m) {
    PROTO_PAYLOAD(MSG_GROUND_TRUTH, PL_GROUND_TRUTH);
    m->t_us = proto_get_u32(p + 0);
    m->x_m = proto_get_f32(p + 4);
    m->y_m = proto_get_f32(p + 8);
    m->theta_rad = proto_get_f32(p + 12);
    m->vx_m_s = proto_get_f32(p + 16);
    m->vy_m_s = proto_get_f32(p + 20);
    m->wz_rad_s = proto_get_f32(p + 24);
    m->normal_n = proto_get_f32(p + 28);
    m->friction_x_n = proto_get_f32(p + 32);
    m->friction_y_n = proto_get_f32(p + 36);
    m->phi0_rad = proto_get_f32(p + 40);
    m->phi1_rad = proto_get_f32(p + 44);
    m->contact = proto_get_u8(p + 48);
    m->reserved = proto_get_u8(p + 49);
    m->reserved2 = proto_get_u16(p + 50);
    return true;
}

#undef PROTO_PAYLOAD
