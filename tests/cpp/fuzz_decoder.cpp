// Fuzzer of the C++ stream decoder against a naive reference model (docs/protocol.md section 1).
// Built by tests/test_protocol_cpp.py with -fsanitize=address,undefined. Usage:
//   fuzz_decoder [inputs=1000000] [seed=1] [max_seconds=60]
// Each input is random bytes or a valid frame, often mutated, usually followed by a delimiter;
// all inputs form one continuous stream. At every delimiter the decoder's verdict, its counters
// and proto_is_estop_frame must equal the model's, so no frame with a bad CRC is ever accepted.
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "proto_test_util.h"
#include "protocol.h"

namespace {

struct Rng {
    uint64_t s;
    uint64_t next() {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        return s * 2685821657736338717ULL;
    }
    uint32_t below(uint32_t n) { return (uint32_t)((next() >> 32) % n); }
    uint8_t byte() { return (uint8_t)(next() >> 56); }
};

// ---- reference model: bitwise CRC, textbook COBS, the spec's size table ----

uint16_t ref_crc(const uint8_t* p, size_t n) {
    uint16_t crc = 0xFFFF;
    for (size_t i = 0; i < n; ++i) {
        crc ^= (uint16_t)(p[i] << 8);
        for (int b = 0; b < 8; ++b) {
            crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

// The payload size of every type of the spec, from the Python test's independent table
// (tests/protocol_reference.py), given as "TT:SS,TT:SS,..." in hex and decimal: -1 = undefined.
int g_ref_sizes[256];
uint8_t KNOWN[256];
size_t N_KNOWN = 0;

void parse_sizes(const char* spec) {
    for (int t = 0; t < 256; ++t) g_ref_sizes[t] = -1;
    while (*spec) {
        char* end;
        const unsigned long type = strtoul(spec, &end, 16);
        const unsigned long size = strtoul(end + 1, &end, 10);
        g_ref_sizes[type & 0xFF] = (int)size;
        KNOWN[N_KNOWN++] = (uint8_t)type;
        spec = *end == ',' ? end + 1 : end;
    }
}

int ref_size(uint8_t type) { return g_ref_sizes[type]; }

enum Cause { C_OK, C_CRC, C_COBS, C_LENGTH, C_UNKNOWN, N_CAUSES };
const char* const CAUSE_NAMES[N_CAUSES] = {"ok", "crc", "cobs", "length", "unknown_type"};

// Classifies the n (<= 63) bytes between two delimiters; on C_OK fills *raw / *raw_len.
Cause ref_classify(const uint8_t* seg, size_t n, uint8_t* raw, size_t* raw_len) {
    size_t w = 0;
    size_t i = 0;
    while (i < n) {
        uint8_t code = seg[i];
        if (code == 0 || i + code > n) return C_COBS;
        for (size_t k = 1; k < code; ++k) raw[w++] = seg[i + k];
        i += code;
        if (i < n && code != 0xFF) raw[w++] = 0;
    }
    *raw_len = w;
    if (w < 6 || w > 62) return C_LENGTH;
    if (ref_crc(raw, w - 2) != (uint16_t)(raw[w - 2] | (raw[w - 1] << 8))) return C_CRC;
    int size = ref_size(raw[0]);
    if (size < 0) return C_UNKNOWN;
    if ((size_t)size != w - 6) return C_LENGTH;
    return C_OK;
}

// Frame builder independent of the codec: header, payload, CRC, textbook COBS, delimiter.
size_t ref_frame(uint8_t type, uint8_t flags, uint16_t seq, const uint8_t* payload, size_t len,
                 uint8_t* out) {
    uint8_t raw[64];
    raw[0] = type;
    raw[1] = flags;
    raw[2] = (uint8_t)(seq & 0xFF);
    raw[3] = (uint8_t)(seq >> 8);
    memcpy(raw + 4, payload, len);
    uint16_t crc = ref_crc(raw, 4 + len);
    raw[4 + len] = (uint8_t)(crc & 0xFF);
    raw[5 + len] = (uint8_t)(crc >> 8);
    size_t n = 6 + len;
    size_t code_at = 0;
    size_t w = 1;
    for (size_t i = 0; i < n; ++i) {
        if (raw[i] == 0) {
            out[code_at] = (uint8_t)(w - code_at);
            code_at = w++;
        } else {
            out[w++] = raw[i];
        }
    }
    out[code_at] = (uint8_t)(w - code_at);
    out[w++] = 0;
    return w;
}

struct Shadow {
    uint8_t seg[PROTO_MAX_ENCODED];
    size_t n;
    bool over;
    unsigned long counts[N_CAUSES];
};

unsigned long failures = 0;

void fail(const char* what, unsigned long input) {
    if (failures++ < 10) printf("FAIL input %lu: %s\n", input, what);
}


size_t make_input(Rng& rng, uint8_t* buf, size_t cap) {
    uint32_t kind = rng.below(100);
    size_t n = 0;
    if (kind < 60) {
        // A valid frame (ESTOP often, for the ISR check), then 0..4 mutations.
        uint8_t type = rng.below(8) == 0 ? (uint8_t)MSG_ESTOP : KNOWN[rng.below((uint32_t)N_KNOWN)];
        uint8_t payload[PROTO_MAX_PAYLOAD];
        size_t len = (size_t)ref_size(type);
        for (size_t i = 0; i < len; ++i) payload[i] = rng.below(4) == 0 ? 0 : rng.byte();
        n = ref_frame(type, rng.below(4) == 0 ? rng.byte() : 0, (uint16_t)rng.next(), payload,
                      len, buf) - 1;  // without its delimiter; the caller adds one
        uint32_t mutations = kind < 25 ? 0 : (kind < 45 ? 1 : 1 + rng.below(4));
        for (uint32_t m = 0; m < mutations && n > 0; ++m) {
            size_t at = rng.below((uint32_t)n);
            switch (rng.below(5)) {
                case 0:
                case 1: buf[at] ^= (uint8_t)(1u << rng.below(8)); break;
                case 2:
                    if (n < cap) {
                        memmove(buf + at + 1, buf + at, n - at);
                        buf[at] = rng.byte();
                        ++n;
                    }
                    break;
                case 3:
                    memmove(buf + at, buf + at + 1, n - at - 1);
                    --n;
                    break;
                default: buf[at] = rng.byte(); break;
            }
        }
    } else if (kind < 70) {
        // Good CRC over an unknown type or a payload of the wrong length.
        uint8_t payload[PROTO_MAX_PAYLOAD];
        size_t len = rng.below(PROTO_MAX_PAYLOAD + 1);
        for (size_t i = 0; i < len; ++i) payload[i] = rng.byte();
        uint8_t type = rng.below(2) ? rng.byte() : KNOWN[rng.below((uint32_t)N_KNOWN)];
        n = ref_frame(type, 0, (uint16_t)rng.next(), payload, len, buf) - 1;
    } else if (kind < 85) {
        n = rng.below(80);
        for (size_t i = 0; i < n; ++i) buf[i] = rng.byte();
    } else if (kind < 95) {
        // Small values: many zeros (empty frames) and short COBS codes.
        n = rng.below(40);
        for (size_t i = 0; i < n; ++i) buf[i] = (uint8_t)rng.below(5);
    } else {
        // A long run without a delimiter: the overflow path.
        n = 60 + rng.below(180);
        for (size_t i = 0; i < n; ++i) buf[i] = (uint8_t)(1 + rng.below(255));
    }
    if (rng.below(10) != 0) buf[n++] = 0;
    return n;
}

// Encoders and COBS helpers must never write beyond `cap`: give them heap blocks of exactly
// that size so that AddressSanitizer sees any overrun.
void fuzz_bounds(Rng& rng, unsigned long input) {
    size_t cap = rng.below(PROTO_MAX_FRAME + 2);
    uint8_t* out = (uint8_t*)malloc(cap ? cap : 1);
    uint8_t payload[PROTO_MAX_PAYLOAD + 8];
    size_t len = rng.below(PROTO_MAX_PAYLOAD + 8);
    for (size_t i = 0; i < len; ++i) payload[i] = rng.byte();
    size_t n = proto_encode_frame(rng.byte(), (uint16_t)rng.next(), rng.byte(), payload, len, out,
                                  cap);
    bool fits = len <= PROTO_MAX_PAYLOAD && cap >= len + 8;
    if ((n != 0) != fits || (n != 0 && n != len + 8)) fail("proto_encode_frame size", input);
    size_t got = 0;
    uint8_t in[80];
    size_t in_n = rng.below(sizeof in);
    for (size_t i = 0; i < in_n; ++i) in[i] = (uint8_t)(1 + rng.below(255));
    (void)proto_cobs_decode(in, in_n, out, cap, &got);
    (void)proto_cobs_encode(payload, len, out, cap);
    MsgTelemetry t;
    memset(&t, 0, sizeof t);
    if ((encode_telemetry(t, 1, 0, out, cap) != 0) != (cap >= proto_wire_size(PL_TELEMETRY))) {
        fail("encode_telemetry cap", input);
    }
    free(out);
}

}  // namespace

int main(int argc, char** argv) {
    unsigned long inputs = argc > 1 ? strtoul(argv[1], NULL, 10) : 1000000UL;
    Rng rng = {argc > 2 ? strtoull(argv[2], NULL, 10) * 0x9E3779B97F4A7C15ULL + 1 : 1};
    double max_seconds = argc > 3 ? atof(argv[3]) : 60.0;
    if (argc < 5) {
        fprintf(stderr, "usage: fuzz_decoder INPUTS SEED MAX_SECONDS TT:SS,... (payload sizes)\n");
        return 2;
    }
    parse_sizes(argv[4]);
    clock_t started = clock();

    ProtoDecoder dec;
    ProtoFrame f;
    Shadow sh;
    memset(&sh, 0, sizeof sh);
    static uint8_t buf[512];
    unsigned long bytes = 0;
    unsigned long estops = 0;

    for (unsigned long input = 0; input < inputs; ++input) {
        if ((input & 0xFFFF) == 0 &&
            (double)(clock() - started) / CLOCKS_PER_SEC > max_seconds) {
            printf("TIMEOUT after %lu inputs\n", input);
            return 3;
        }
        if ((input & 15) == 0) fuzz_bounds(rng, input);
        size_t n = make_input(rng, buf, sizeof buf - 1);
        bytes += n;
        for (size_t i = 0; i < n; ++i) {
            uint8_t b = buf[i];
            bool got = dec.push(b, &f);
            if (b != 0) {
                if (got) fail("frame returned on a non-delimiter byte", input);
                if (sh.over) continue;
                if (sh.n == PROTO_MAX_ENCODED) {
                    sh.over = true;
                    sh.counts[C_LENGTH]++;
                } else {
                    sh.seg[sh.n++] = b;
                }
                continue;
            }
            Cause cause = C_OK;
            bool candidate = !sh.over && sh.n > 0;
            uint8_t raw[PROTO_MAX_ENCODED];
            size_t raw_len = 0;
            if (candidate) {
                cause = ref_classify(sh.seg, sh.n, raw, &raw_len);
                if (cause != C_OK) sh.counts[cause]++;
            }
            bool expect = candidate && cause == C_OK;
            if (got != expect) {
                fail(got ? "decoder accepted a frame the model rejects"
                         : "decoder rejected a valid frame",
                     input);
            } else if (got) {
                sh.counts[C_OK]++;
                if (f.type != raw[0] || f.flags != raw[1] ||
                    f.seq != (uint16_t)(raw[2] | (raw[3] << 8)) || f.len != raw_len - 6 ||
                    memcmp(f.payload, raw + 4, f.len) != 0) {
                    fail("decoded frame differs from the model's", input);
                }
                uint8_t again[PROTO_MAX_FRAME];
                size_t m = reencode_typed(f, again, sizeof again);
                uint8_t direct[PROTO_MAX_FRAME];
                size_t d = ref_frame(f.type, f.flags, f.seq, f.payload, f.len, direct);
                if (m != d || memcmp(again, direct, d) != 0) fail("typed re-encoding", input);
                if (f.type == MSG_ESTOP) ++estops;
            }
            if (candidate && proto_is_estop_frame(sh.seg, sh.n) != (got && f.type == MSG_ESTOP)) {
                fail("proto_is_estop_frame disagrees with the decoder", input);
            }
            if (dec.ok != sh.counts[C_OK] || dec.crc != sh.counts[C_CRC] ||
                dec.cobs != sh.counts[C_COBS] || dec.length != sh.counts[C_LENGTH] ||
                dec.unknown_type != sh.counts[C_UNKNOWN]) {
                fail("drop counters differ from the model's", input);
            }
            sh.n = 0;
            sh.over = false;
        }
    }
    double seconds = (double)(clock() - started) / CLOCKS_PER_SEC;
    printf("inputs %lu bytes %lu estop %lu", inputs, bytes, estops);
    for (int c = 0; c < N_CAUSES; ++c) printf(" %s %lu", CAUSE_NAMES[c], sh.counts[c]);
    printf(" seconds %.2f failures %lu\n", seconds, failures);
    return failures == 0 ? 0 : 1;
}
