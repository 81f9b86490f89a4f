// eccbridge wire protocol: the frame codec and the stream decoder (docs/protocol.md); the messages,
// their structs and encoders are generated from the protocol's table (protocol_defs.h).
//
// Plain C++11 for the sketch (avr-g++) and for the host's tests (g++): no heap, no exceptions, no
// STL, no Arduino headers. Multi-byte fields are read and written byte by byte, little-endian,
// so the code depends neither on the host's endianness nor on alignment.
//
// Sending:   uint8_t buf[PROTO_MAX_FRAME];
//            size_t n = encode_ack(ack, tx_seq++, 0, buf, sizeof buf);   // n includes the 0x00
// Receiving: ProtoDecoder dec; ProtoFrame f;
//            if (dec.push(byte, &f)) { switch (f.type) { case MSG_SET_DUTY: ... decode_set_duty(f, &m) } }
#ifndef ECCBRIDGE_PROTOCOL_H
#define ECCBRIDGE_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#include "protocol_defs.h"  // generated from the protocol's table: constants, enums, structs

// Bytes on the wire of a frame with a payload of `payload` bytes (COBS + delimiter add 2).
inline size_t proto_wire_size(size_t payload) { return payload + PROTO_MIN_RAW + 2; }

// Constant tables in flash on the AVR (read with PROTO_ROM_BYTE), plain constants on the host.
#ifdef __AVR__
#include <avr/pgmspace.h>
#define PROTO_ROM PROGMEM
#define PROTO_ROM_BYTE(p) pgm_read_byte(p)
#else
#define PROTO_ROM
#define PROTO_ROM_BYTE(p) (*(p))
#endif

// ---------------------------------------------------------------------------------------------
// Little-endian byte access, independent of host endianness and alignment.

inline void proto_put_u8(uint8_t* p, uint8_t v) { p[0] = v; }
inline void proto_put_u16(uint8_t* p, uint16_t v) {
    p[0] = (uint8_t)(v & 0xFF);
    p[1] = (uint8_t)(v >> 8);
}
inline void proto_put_u32(uint8_t* p, uint32_t v) {
    p[0] = (uint8_t)(v & 0xFF);
    p[1] = (uint8_t)((v >> 8) & 0xFF);
    p[2] = (uint8_t)((v >> 16) & 0xFF);
    p[3] = (uint8_t)(v >> 24);
}
inline void proto_put_i16(uint8_t* p, int16_t v) { proto_put_u16(p, (uint16_t)v); }
inline void proto_put_i32(uint8_t* p, int32_t v) { proto_put_u32(p, (uint32_t)v); }
void proto_put_f32(uint8_t* p, float v);

inline uint8_t proto_get_u8(const uint8_t* p) { return p[0]; }
inline uint16_t proto_get_u16(const uint8_t* p) {
    return (uint16_t)((uint16_t)p[0] | ((uint16_t)p[1] << 8));
}
inline uint32_t proto_get_u32(const uint8_t* p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}
// Two's complement reinterpretation without implementation-defined narrowing conversions.
inline int16_t proto_get_i16(const uint8_t* p) {
    uint16_t u = proto_get_u16(p);
    return u < 0x8000u ? (int16_t)u : (int16_t)(-(int16_t)(uint16_t)(0xFFFFu - u) - 1);
}
inline int32_t proto_get_i32(const uint8_t* p) {
    uint32_t u = proto_get_u32(p);
    return u < 0x80000000UL ? (int32_t)u : (int32_t)(-(int32_t)(0xFFFFFFFFUL - u) - 1);
}
float proto_get_f32(const uint8_t* p);

// ---------------------------------------------------------------------------------------------
// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor), byte-wise and
// table-free (eight 8-bit shifts and xors per byte, 27 AVR cycles per byte in crc16_ccitt; no
// flash or RAM table). crc16_ccitt("123456789") == 0x29B1.

uint16_t crc16_ccitt_update(uint16_t crc, uint8_t byte);
uint16_t crc16_ccitt(const uint8_t* data, size_t n);
// The CRC `crc` of earlier bytes, continued over `n` more.
uint16_t crc16_ccitt_continue(uint16_t crc, const uint8_t* data, size_t n);

// ---------------------------------------------------------------------------------------------
// COBS for blocks shorter than 254 bytes (every frame of this protocol).

// Encodes `n` bytes (n <= 253) to `out` (no delimiter). Returns the encoded length (n + 1), or 0
// if it does not fit in `cap` or n > 253.
size_t proto_cobs_encode(const uint8_t* in, size_t n, uint8_t* out, size_t cap);
// Decodes `n` COBS bytes (without the delimiter) to `out`; `out` may equal `in` (in place).
// Returns false on a zero byte, a code pointing past the end, or output beyond `cap`.
bool proto_cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t cap, size_t* out_len);

// ---------------------------------------------------------------------------------------------
// Encoding. The encoder of each message type (encode_telemetry, ...) is generated into
// protocol_messages.cpp and declared in protocol_defs.h; it writes one whole frame (COBS +
// trailing 0x00) to `out` and returns its length in bytes, or 0 if it does not fit in `cap`
// (PROTO_MAX_FRAME always suffices). The pieces they share:

// Generic: `payload` of `len` bytes (len <= PROTO_MAX_PAYLOAD) under header (type, flags, seq).
// Does not check that `len` is the type's size (so tests can build bad frames).
size_t proto_encode_frame(uint8_t type, uint16_t seq, uint8_t flags, const uint8_t* payload,
                          size_t len, uint8_t* out, size_t cap);
// Types without payload: HEARTBEAT, STOP, ESTOP, CLEAR_ESTOP.
size_t encode_empty(uint8_t type, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
// Where the payload of a frame being built in `out` goes, or null if `len` bytes do not fit.
uint8_t* proto_payload_area(size_t len, uint8_t* out, size_t cap);
// Completes the frame whose payload of `len` bytes was written at proto_payload_area(): header,
// CRC, COBS and the delimiter. Returns the frame's length.
size_t proto_finish_frame(uint8_t type, uint16_t seq, uint8_t flags, size_t len, uint8_t* out);

// ---------------------------------------------------------------------------------------------
// Decoding

// One valid frame: header fields and the payload bytes (len == proto_payload_size(type)).
struct ProtoFrame {
    uint8_t type;
    uint8_t flags;
    uint16_t seq;
    uint8_t len;
    uint8_t payload[PROTO_MAX_PAYLOAD];
};

// Byte-at-a-time stream decoder with a fixed 63-byte buffer. push() returns true when `byte`
// (a delimiter) completed a valid frame, which it writes to *out. Bad frames are dropped and
// counted by cause; checks run in the order of the spec: length of the encoded frame (> 63 bytes
// without a delimiter), COBS, decoded length (< 6), CRC, type, payload length. Empty frames are
// ignored silently. Never fails on any input.
struct ProtoDecoder {
    uint8_t buf[PROTO_MAX_ENCODED];
    uint8_t n;         // bytes of the current frame in buf
    bool overflow;     // current frame exceeded PROTO_MAX_ENCODED: discard until the delimiter
    uint32_t crc;      // dropped: bad CRC
    uint32_t cobs;     // dropped: bad COBS
    uint32_t length;   // dropped: too long, too short, or payload length not the type's
    uint32_t unknown_type;  // dropped: type not defined by this protocol version
    uint32_t ok;       // valid frames returned

#if __cplusplus >= 201103L
    // constexpr: a static ProtoDecoder (the sketch's) is zero-initialised in .bss at no cost,
    // instead of by a constructor run at boot (about 120 bytes of the Uno's flash).
    constexpr ProtoDecoder()
        : buf(), n(0), overflow(false), crc(0), cobs(0), length(0), unknown_type(0), ok(0) {}
#else
    ProtoDecoder() { reset(); }
#endif
    void reset();  // clears the buffer and the counters
    bool push(uint8_t byte, ProtoFrame* out);
    uint32_t errors() const { return crc + cobs + length + unknown_type; }
};

// Whether `n` raw COBS bytes of one frame (without its delimiter) are a valid ESTOP frame (any
// seq, any flags). Pure, no state: safe to call from the UART receive interrupt.
bool proto_is_estop_frame(const uint8_t* cobs_bytes, size_t n);

// The payload of `f` if it is a frame of `type` with payload size `size`, else null (the typed
// decoders decode_telemetry, ... of protocol_messages.cpp start with it).
const uint8_t* proto_payload_of(const ProtoFrame& f, uint8_t type, uint8_t size);

#endif  // ECCBRIDGE_PROTOCOL_H
