// The codec's AVR-tuned parts against plain references: the byte-wise CRC (every register value
// and byte), the payload-size tables (every type), and the one-pass ESTOP check of the receive
// interrupt (against COBS decoding plus CRC, on every valid ESTOP frame and many near misses).
#include <string.h>

#include "check.h"
#include "protocol.h"

namespace {

// CRC-16/CCITT-FALSE as the spec states it: MSB first, polynomial 0x1021, one bit at a time.
uint16_t ref_crc_update(uint16_t crc, uint8_t byte) {
    crc = (uint16_t)(crc ^ (uint16_t)(byte << 8));
    for (int b = 0; b < 8; ++b) {
        crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

uint16_t ref_crc(const uint8_t* p, size_t n) {
    uint16_t crc = 0xFFFF;
    for (size_t i = 0; i < n; ++i) {
        crc = ref_crc_update(crc, p[i]);
    }
    return crc;
}

// docs/protocol.md section 4, type by type.
int ref_payload_size(int type) {
    switch (type) {
        case 0x01: return 6;
        case 0x02: case 0x05: case 0x06: case 0x07: case 0x10: case 0x12: return 0;
        case 0x03: case 0x04: return 9;
        case 0x08: return 17;
        case 0x09: return 3;
        case 0x0A: case 0x0E: return 1;
        case 0x0F: return 3;
        case 0x11: return 54;
        case 0x0B: return 2;
        case 0x0C: return 8;
        case 0x0D: return 52;
        case 0x40: return 31;
        case 0x45: return 56;
        case 0x41: case 0x42: case 0x44: return 8;
        case 0x43: return 48;
        case 0x70: return 52;
        default: return -1;
    }
}

// The ESTOP check as first written: the generic COBS decoder, then type and CRC.
bool ref_is_estop(const uint8_t* cobs, size_t n) {
    if (n != 7) {
        return false;
    }
    uint8_t raw[6];
    size_t len = 0;
    if (!proto_cobs_decode(cobs, n, raw, sizeof raw, &len) || len != 6) {
        return false;
    }
    return raw[0] == MSG_ESTOP && ref_crc(raw, 4) == (uint16_t)(raw[4] | (raw[5] << 8));
}

struct Lcg {
    uint32_t s;
    uint8_t next() {
        s = s * 1664525u + 1013904223u;
        return (uint8_t)(s >> 24);
    }
};

}  // namespace

TEST(codec_crc_update_matches_bitwise_for_every_register_and_byte) {
    long bad = 0;
    for (uint32_t crc = 0; crc <= 0xFFFFu; ++crc) {
        for (uint32_t b = 0; b <= 0xFFu; ++b) {
            const uint16_t c = (uint16_t)crc;
            if (crc16_ccitt_update(c, (uint8_t)b) != ref_crc_update(c, (uint8_t)b)) {
                ++bad;
            }
        }
    }
    CHECK_EQ(bad, 0);
}

TEST(codec_crc_check_value_and_buffers) {
    const uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
    CHECK_EQ(crc16_ccitt(check, sizeof check), 0x29B1);
    CHECK_EQ(crc16_ccitt(check, 0), 0xFFFF);
    Lcg rng = {7};
    uint8_t buf[PROTO_MAX_RAW];
    for (int k = 0; k < 2000; ++k) {
        const size_t n = (size_t)(rng.next() % (PROTO_MAX_RAW + 1));
        for (size_t i = 0; i < n; ++i) {
            buf[i] = rng.next();
        }
        CHECK_EQ(crc16_ccitt(buf, n), ref_crc(buf, n));
    }
}

TEST(codec_payload_size_of_every_type) {
    for (int t = 0; t < 256; ++t) {
        if (proto_payload_size((uint8_t)t) != ref_payload_size(t)) {
            FAIL_AT("type 0x%02x: %d, expected %d", t, proto_payload_size((uint8_t)t),
                    ref_payload_size(t));
        }
    }
}

TEST(codec_estop_check_on_every_valid_estop_frame) {
    // Every seq with a few flag values, the single-bit flips of a stride of them, and every
    // other frame type of the same size (no payload).
    long accepted = 0;
    long mismatch = 0;
    const uint8_t flag_values[] = {0x00, 0x01, 0x80, 0xFF};
    for (uint32_t seq = 0; seq <= 0xFFFFu; ++seq) {
        for (size_t k = 0; k < sizeof flag_values; ++k) {
            uint8_t f[8];
            const size_t n = encode_estop((uint16_t)seq, flag_values[k], f, sizeof f);
            if (n != 8 || !proto_is_estop_frame(f, 7)) {
                ++mismatch;
            }
            accepted += proto_is_estop_frame(f, 7) ? 1 : 0;
            if (seq % 61 == 0) {
                for (int bit = 0; bit < 56; ++bit) {
                    uint8_t g[8];
                    memcpy(g, f, sizeof g);
                    g[bit / 8] = (uint8_t)(g[bit / 8] ^ (1u << (bit % 8)));
                    if (proto_is_estop_frame(g, 7) != ref_is_estop(g, 7)) {
                        ++mismatch;
                    }
                }
            }
        }
        for (uint8_t type = 0; type < 0x80; type = (uint8_t)(type + 0x0B)) {
            uint8_t f[8];
            encode_empty(type, (uint16_t)seq, 0, f, sizeof f);
            if (proto_is_estop_frame(f, 7) != (type == MSG_ESTOP)) {
                ++mismatch;
            }
        }
    }
    CHECK_EQ(mismatch, 0);
    CHECK_EQ(accepted, 4L * 65536L);
}

TEST(codec_estop_check_matches_cobs_decoding_on_near_misses) {
    // Random 7-byte blocks over small code values (so that COBS chains of every shape occur,
    // with zeros and codes running past the end), plus other lengths.
    Lcg rng = {12345};
    long mismatch = 0;
    long ref_true = 0;
    for (long k = 0; k < 2000000; ++k) {
        uint8_t c[9];
        for (int i = 0; i < 9; ++i) {
            const uint8_t r = rng.next();
            c[i] = (r & 0x80) ? (uint8_t)(r & 0x07) : rng.next();
        }
        if ((k & 3) == 0) {
            // A valid ESTOP frame with one random byte replaced: mostly one bad CRC or code.
            uint8_t f[8];
            encode_estop((uint16_t)(k * 7919), (uint8_t)k, f, sizeof f);
            memcpy(c, f, 7);
            c[rng.next() % 7] = rng.next();
        }
        const size_t n = (k % 17 == 0) ? (size_t)(rng.next() % 10) : 7;
        const bool want = ref_is_estop(c, n);
        ref_true += want ? 1 : 0;
        if (proto_is_estop_frame(c, n) != want) {
            ++mismatch;
        }
    }
    CHECK_EQ(mismatch, 0);
    CHECK(ref_true > 1000);  // some replaced bytes kept the frame valid (same value or flags)
}
