// Host test of the C++ codec (built with g++ by tests/test_protocol_cpp.py).
//   test_vectors constants           print the codec's constants for the Python side to compare
//   test_vectors vectors FILE        check every golden vector (line format written by pytest)
//   test_vectors stream FILE         decode a hex byte stream, print frames and drop counters
// Vector lines: "V <name> <type> <seq> <flags> <frame_hex> <n> <v1> ... <vn>", fields in payload
// order, integers in decimal, floats as "f" + the 8 hex digits of their binary32 bits.
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "proto_test_util.h"
#include "protocol.h"

namespace {

struct Val {
    bool is_float;
    long long i;
    uint32_t bits;
};

template <class T>
bool set_field(T& dst, const Val& v) {
    if (v.is_float) return false;
    dst = (T)v.i;
    return (long long)dst == v.i;
}
bool set_field(float& dst, const Val& v) {
    if (!v.is_float) return false;
    memcpy(&dst, &v.bits, 4);
    return true;
}
template <class T>
bool same_field(const T& x, const Val& v) {
    return !v.is_float && (long long)x == v.i;
}
bool same_field(const float& x, const Val& v) {
    uint32_t b;
    memcpy(&b, &x, 4);
    return v.is_float && b == v.bits;
}

const int MAX_VALS = 32;

// Returns NULL on success, else a reason.
const char* check_vector(uint8_t type, uint16_t seq, uint8_t flags, const uint8_t* frame,
                         size_t frame_len, const Val* vals, int nv) {
    uint8_t out[PROTO_MAX_FRAME + 8];
    size_t n = 0;
    int k = 0;
    bool set_ok = true;
    bool same_ok = true;
    ProtoFrame f;
    memset(&f, 0, sizeof f);

    // Decode the expected frame byte by byte: exactly one frame, at its delimiter.
    ProtoDecoder dec;
    for (size_t i = 0; i < frame_len; ++i) {
        bool got = dec.push(frame[i], &f);
        if (got != (i + 1 == frame_len)) return "decoder did not return the frame at its delimiter";
    }
    if (dec.ok != 1 || dec.errors() != 0) return "decoder counters";
    if (f.type != type || f.seq != seq || f.flags != flags) return "decoded header";
    if ((int)f.len != proto_payload_size(type)) return "decoded payload length";

#define SET(name)                                                      \
    set_ok = set_ok && k < nv && set_field(m.name, vals[k]);           \
    ++k;
#define CMP(name)                                                      \
    same_ok = same_ok && k < nv && same_field(d.name, vals[k]);        \
    ++k;
    switch (type) {
#define CASE(T, S, N, FL)                                              \
    case T: {                                                          \
        S m;                                                           \
        memset(&m, 0, sizeof m);                                       \
        FL(SET)                                                        \
        if (!set_ok || k != nv) return "fields do not fit the struct"; \
        n = encode_##N(m, seq, flags, out, sizeof out);                \
        if (encode_##N(m, seq, flags, out, frame_len - 1) != 0)        \
            return "encoder ignored a too small buffer";               \
        S d;                                                           \
        memset(&d, 0x5A, sizeof d);                                    \
        if (!decode_##N(f, &d)) return "typed decoder refused";        \
        k = 0;                                                         \
        FL(CMP)                                                        \
        if (!same_ok) return "decoded fields differ";                  \
        break;                                                         \
    }
        PROTO_MESSAGES(CASE)
#undef CASE
        default:
            if (nv != 0) return "values for a type without payload";
            n = encode_empty_typed(type, seq, flags, out, sizeof out);
            if (n != encode_empty(type, seq, flags, out, sizeof out)) return "encode_empty";
            break;
    }
#undef SET
#undef CMP
    if (n != frame_len || memcmp(out, frame, n) != 0) return "typed encoder output differs";

    n = proto_encode_frame(f.type, f.seq, f.flags, f.payload, f.len, out, sizeof out);
    if (n != frame_len || memcmp(out, frame, n) != 0) return "generic encoder output differs";
    n = reencode_typed(f, out, sizeof out);
    if (n != frame_len || memcmp(out, frame, n) != 0) return "typed re-encoding differs";
    if (proto_is_estop_frame(frame, frame_len - 1) != (type == MSG_ESTOP)) {
        return "proto_is_estop_frame";
    }
    return NULL;
}

int run_vectors(const char* path) {
    FILE* fp = fopen(path, "r");
    if (!fp) {
        perror(path);
        return 2;
    }
    static char line[8192];
    int passed = 0;
    int failed = 0;
    while (fgets(line, sizeof line, fp)) {
        char* save = NULL;
        char* tok = strtok_r(line, " \n", &save);
        if (!tok || strcmp(tok, "V") != 0) continue;
        char* name = strtok_r(NULL, " \n", &save);
        long type = strtol(strtok_r(NULL, " \n", &save), NULL, 10);
        long seq = strtol(strtok_r(NULL, " \n", &save), NULL, 10);
        long flags = strtol(strtok_r(NULL, " \n", &save), NULL, 10);
        char* hex = strtok_r(NULL, " \n", &save);
        int nv = (int)strtol(strtok_r(NULL, " \n", &save), NULL, 10);
        Val vals[MAX_VALS];
        uint8_t frame[PROTO_MAX_FRAME];
        long frame_len = parse_hex(hex, strlen(hex), frame, sizeof frame);
        const char* why = NULL;
        if (frame_len <= 0 || nv > MAX_VALS) why = "bad vector line";
        for (int i = 0; !why && i < nv; ++i) {
            char* v = strtok_r(NULL, " \n", &save);
            if (!v) {
                why = "missing value";
            } else if (v[0] == 'f') {
                vals[i].is_float = true;
                vals[i].bits = (uint32_t)strtoul(v + 1, NULL, 16);
            } else {
                vals[i].is_float = false;
                vals[i].i = strtoll(v, NULL, 10);
            }
        }
        if (!why) {
            why = check_vector((uint8_t)type, (uint16_t)seq, (uint8_t)flags, frame,
                               (size_t)frame_len, vals, nv);
        }
        if (why) {
            printf("FAIL %s: %s\n", name, why);
            ++failed;
        } else {
            printf("PASS %s\n", name);
            ++passed;
        }
    }
    fclose(fp);
    printf("SUMMARY %d %d\n", passed, failed);
    return failed == 0 && passed > 0 ? 0 : 1;
}

int run_stream(const char* path) {
    FILE* fp = fopen(path, "r");
    if (!fp) {
        perror(path);
        return 2;
    }
    static char text[1 << 22];
    static uint8_t data[1 << 21];
    size_t len = fread(text, 1, sizeof text - 1, fp);
    fclose(fp);
    while (len > 0 && (text[len - 1] == '\n' || text[len - 1] == ' ')) --len;
    long n = parse_hex(text, len, data, sizeof data);
    if (n < 0) {
        printf("bad stream file\n");
        return 2;
    }
    ProtoDecoder dec;
    ProtoFrame f;
    uint8_t again[PROTO_MAX_FRAME];
    size_t start = 0;  // index of the first byte of the current frame candidate
    long reencode_mismatch = 0;
    long estop_mismatch = 0;
    for (long i = 0; i < n; ++i) {
        bool got = dec.push(data[i], &f);
        if (data[i] == 0) {
            // Whatever came since the previous delimiter: the ISR check must agree.
            size_t seg = (size_t)i - start;
            bool estop = got && f.type == MSG_ESTOP;
            if (seg <= PROTO_MAX_ENCODED && proto_is_estop_frame(data + start, seg) != estop) {
                ++estop_mismatch;
            }
            start = (size_t)i + 1;
        }
        if (got) {
            printf("F %u %u %u ", f.type, f.seq, f.flags);
            print_hex(stdout, f.payload, f.len);
            printf("\n");
            size_t m = reencode_typed(f, again, sizeof again);
            ProtoDecoder d2;
            ProtoFrame g;
            bool one = false;
            for (size_t j = 0; j < m; ++j) one = d2.push(again[j], &g);
            if (!one || g.len != f.len || memcmp(g.payload, f.payload, f.len) != 0) {
                ++reencode_mismatch;
            }
        }
    }
    printf("C %lu %lu %lu %lu %lu\n", (unsigned long)dec.ok, (unsigned long)dec.crc,
           (unsigned long)dec.cobs, (unsigned long)dec.length, (unsigned long)dec.unknown_type);
    printf("M %ld %ld\n", reencode_mismatch, estop_mismatch);
    return 0;
}

int run_constants() {
    const uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
    printf("PROTOCOL_VERSION %u\n", (unsigned)PROTOCOL_VERSION);
    printf("SCHEMA_HASH %08lx\n", (unsigned long)SCHEMA_HASH);
    printf("CRC_CHECK %04x\n", (unsigned)crc16_ccitt(check, sizeof check));
    printf("MAX_FRAME %u %u %u %u\n", (unsigned)PROTO_MAX_FRAME, (unsigned)PROTO_MAX_ENCODED,
           (unsigned)PROTO_MAX_RAW, (unsigned)PROTO_MAX_PAYLOAD);
    for (int t = 0; t < 256; ++t) {
        int size = proto_payload_size((uint8_t)t);
        if (size >= 0) printf("PL %d %d\n", t, size);
    }
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc >= 2 && strcmp(argv[1], "constants") == 0) return run_constants();
    if (argc >= 3 && strcmp(argv[1], "vectors") == 0) return run_vectors(argv[2]);
    if (argc >= 3 && strcmp(argv[1], "stream") == 0) return run_stream(argv[2]);
    fprintf(stderr, "usage: %s constants | vectors FILE | stream FILE\n", argv[0]);
    return 2;
}
