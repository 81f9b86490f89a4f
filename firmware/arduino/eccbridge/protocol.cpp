// eccbridge wire protocol v1: the codec declared in protocol.h (docs/protocol.md is normative).
#include "protocol.h"

#include <string.h>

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

uint16_t crc16_ccitt(const uint8_t* data, size_t n) { return crc16_ccitt_continue(0xFFFF, data, n); }

uint16_t crc16_ccitt_continue(uint16_t crc, const uint8_t* data, size_t n) {
    uint8_t hi = (uint8_t)(crc >> 8);
    uint8_t lo = (uint8_t)crc;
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
// Encoding (the per-type encoders are generated: protocol_messages.cpp)

// Writes header, payload and CRC at out + 1 and COBS-encodes them in place (the code bytes take
// the place of the zeros, shifted by one), then appends the delimiter. One pass: the CRC is taken
// while the COBS codes are placed (the CRC's own two bytes then join the COBS pass), which saves a
// second walk over the frame (~300 AVR cycles per telemetry frame). 8-bit indices: a frame is at
// most PROTO_MAX_FRAME (64) bytes.
size_t proto_finish_frame(uint8_t type, uint16_t seq, uint8_t flags, size_t len, uint8_t* out) {
    uint8_t* raw = out + 1;
    raw[0] = type;
    raw[1] = flags;
    proto_put_u16(raw + 2, seq);
    const uint8_t body = (uint8_t)(PROTO_HEADER_SIZE + len);
    const uint8_t raw_len = (uint8_t)(body + PROTO_CRC_SIZE);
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

uint8_t* proto_payload_area(size_t len, uint8_t* out, size_t cap) {
    if (len > PROTO_MAX_PAYLOAD || out == 0 || cap < proto_wire_size(len)) {
        return 0;
    }
    return out + 1 + PROTO_HEADER_SIZE;
}

size_t proto_encode_frame(uint8_t type, uint16_t seq, uint8_t flags, const uint8_t* payload,
                          size_t len, uint8_t* out, size_t cap) {
    uint8_t* p = proto_payload_area(len, out, cap);
    if (p == 0) {
        return 0;
    }
    if (len > 0) {
        memmove(p, payload, len);
    }
    return proto_finish_frame(type, seq, flags, len, out);
}

size_t encode_empty(uint8_t type, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap) {
    if (proto_payload_area(0, out, cap) == 0) {
        return 0;
    }
    return proto_finish_frame(type, seq, flags, 0, out);
}

// ---------------------------------------------------------------------------------------------
// Decoding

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

const uint8_t* proto_payload_of(const ProtoFrame& f, uint8_t type, uint8_t size) {
    return (f.type == type && f.len == size) ? f.payload : 0;
}
