// eccbridge wire protocol v1: message structs, frame codec and stream decoder (docs/protocol.md).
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

// ---------------------------------------------------------------------------------------------
// Constants

static const uint16_t PROTOCOL_VERSION = 1;
static const uint32_t SCHEMA_HASH = 0xF61D0E11UL;  // docs/protocol.md section 7

static const uint8_t PROTO_HEADER_SIZE = 4;   // type, flags, seq (u16)
static const uint8_t PROTO_CRC_SIZE = 2;
static const uint8_t PROTO_MIN_RAW = 6;       // header + crc, empty payload
static const uint8_t PROTO_MAX_PAYLOAD = 56;
static const uint8_t PROTO_MAX_RAW = 62;      // header + payload + crc, before COBS
static const uint8_t PROTO_MAX_ENCODED = 63;  // COBS(raw), without the delimiter
static const uint8_t PROTO_MAX_FRAME = 64;    // on the wire, delimiter included
static const uint8_t MAX_FRAME = PROTO_MAX_FRAME;

// Bytes on the wire of a frame with a payload of `payload` bytes (COBS + delimiter add 2).
inline size_t proto_wire_size(size_t payload) { return payload + PROTO_MIN_RAW + 2; }

// Message types (header byte 0).
enum ProtoType {
    // host to device
    MSG_HELLO = 0x01,
    MSG_HEARTBEAT = 0x02,
    MSG_SET_DUTY = 0x03,
    MSG_SET_SPEED = 0x04,
    MSG_STOP = 0x05,
    MSG_ESTOP = 0x06,
    MSG_CLEAR_ESTOP = 0x07,
    MSG_SET_PID = 0x08,
    MSG_SET_TELEMETRY = 0x09,
    MSG_RESET_ENCODERS = 0x0A,
    MSG_SET_WATCHDOG = 0x0B,
    MSG_PROFILE_BEGIN = 0x0C,
    MSG_PROFILE_DATA = 0x0D,
    MSG_PROFILE_START = 0x0E,
    // device to host
    MSG_HELLO_REPLY = 0x40,
    MSG_ACK = 0x41,
    MSG_NACK = 0x42,
    MSG_TELEMETRY = 0x43,
    MSG_EVENT = 0x44,
    // simulated devices only
    MSG_GROUND_TRUTH = 0x70
};

// Payload sizes in bytes, per type.
static const uint8_t PL_HELLO = 6;
static const uint8_t PL_HEARTBEAT = 0;
static const uint8_t PL_SET_DUTY = 9;
static const uint8_t PL_SET_SPEED = 9;
static const uint8_t PL_STOP = 0;
static const uint8_t PL_ESTOP = 0;
static const uint8_t PL_CLEAR_ESTOP = 0;
static const uint8_t PL_SET_PID = 17;
static const uint8_t PL_SET_TELEMETRY = 3;
static const uint8_t PL_RESET_ENCODERS = 1;
static const uint8_t PL_SET_WATCHDOG = 2;
static const uint8_t PL_PROFILE_BEGIN = 8;
static const uint8_t PL_PROFILE_DATA = 52;
static const uint8_t PL_PROFILE_START = 1;
static const uint8_t PL_HELLO_REPLY = 30;
static const uint8_t PL_ACK = 8;
static const uint8_t PL_NACK = 8;
static const uint8_t PL_TELEMETRY = 48;
static const uint8_t PL_EVENT = 8;
static const uint8_t PL_GROUND_TRUTH = 52;

// Header flags bits.
static const uint8_t HF_RETRANSMIT = 0x01;

// NACK.error codes (section 5).
enum ProtoError {
    E_UNKNOWN_TYPE = 1,
    E_BAD_LENGTH = 2,
    E_BAD_WHEEL = 3,
    E_OUT_OF_RANGE = 4,
    E_ESTOP_ACTIVE = 5,
    E_PROFILE_TOO_LONG = 6,
    E_PROFILE_INCOMPLETE = 7,
    E_PROFILE_ORDER = 8,
    E_BAD_KIND = 9,
    E_NOT_SUPPORTED = 10
};

// TELEMETRY.flags bits.
static const uint16_t TF_HOST_TIMEOUT = 1u << 0;
static const uint16_t TF_ESTOP = 1u << 1;
static const uint16_t TF_PROFILE_RUNNING = 1u << 2;
static const uint16_t TF_CONTROL_OVERRUN = 1u << 3;
static const uint16_t TF_RX_ERROR = 1u << 4;
static const uint16_t TF_MCU_WATCHDOG_RESET = 1u << 5;
static const uint16_t TF_SATURATED0 = 1u << 6;
static const uint16_t TF_SATURATED1 = 1u << 7;

// TELEMETRY.mode0 / mode1.
enum ProtoMode { MODE_IDLE = 0, MODE_DUTY = 1, MODE_SPEED = 2, MODE_PROFILE = 3 };

// EVENT.event codes.
enum ProtoEvent {
    EV_BOOT = 1,
    EV_HOST_TIMEOUT = 2,
    EV_ESTOP = 3,
    EV_ESTOP_CLEARED = 4,
    EV_PROFILE_DONE = 5,
    EV_PROFILE_ABORTED = 6
};

// HELLO_REPLY.board ids.
enum ProtoBoard { BOARD_UNO = 1, BOARD_MEGA2560 = 2, BOARD_VIRTUAL = 3 };

// HELLO_REPLY.capabilities bits.
static const uint32_t CAP_CLOSED_LOOP_SPEED = 1UL << 0;
static const uint32_t CAP_TIME_PROFILES = 1UL << 1;
static const uint32_t CAP_ANGLE_PROFILES = 1UL << 2;
static const uint32_t CAP_GROUND_TRUTH = 1UL << 3;
static const uint32_t CAP_HW_WATCHDOG = 1UL << 4;
static const uint32_t CAP_RT_ESTOP = 1UL << 5;

// Wheel mask bits (mask fields).
static const uint8_t WHEEL_MASK_0 = 0x01;
static const uint8_t WHEEL_MASK_1 = 0x02;

// PROFILE_BEGIN.kind and .options (section 4.1).
enum ProtoProfileKind { PK_DUTY_TIME = 0, PK_SPEED_TIME = 1, PK_SPEED_ANGLE = 2, PK_DUTY_ANGLE = 3 };
static const uint8_t PO_REPEAT = 0x01;
static const uint8_t PO_HOLD = 0x02;
static const uint8_t PROFILE_DATA_POINTS = 6;  // point slots per PROFILE_DATA chunk

// ---------------------------------------------------------------------------------------------
// Messages: one struct per type with a payload, field names as in the spec. HEARTBEAT, STOP,
// ESTOP and CLEAR_ESTOP carry no payload (use encode_empty / the decoder's type alone).

struct MsgHello {
    uint16_t protocol_version;
    uint32_t schema_hash;
};

struct MsgSetDuty {
    uint8_t mask;
    float duty0;
    float duty1;
};

struct MsgSetSpeed {
    uint8_t mask;
    float speed0_rad_s;
    float speed1_rad_s;
};

struct MsgSetPid {
    uint8_t mask;
    float kp;
    float ki;
    float kd;
    float kff;
};

struct MsgSetTelemetry {
    uint16_t rate_hz;
    uint8_t ground_truth;
};

struct MsgResetEncoders {
    uint8_t mask;
};

struct MsgSetWatchdog {
    uint16_t timeout_ms;
};

struct MsgProfileBegin {
    uint8_t wheel;
    uint8_t kind;
    uint8_t n_points;
    uint8_t options;
    float duration_s;
};

struct ProtoPoint {
    float x;
    float y;
};

struct MsgProfileData {
    uint8_t wheel;
    uint8_t first_index;
    uint8_t count;
    uint8_t reserved;
    ProtoPoint points[PROFILE_DATA_POINTS];
};

struct MsgProfileStart {
    uint8_t mask;
};

struct MsgHelloReply {
    uint16_t hello_seq;
    uint16_t protocol_version;
    uint32_t schema_hash;
    uint8_t fw_major;
    uint8_t fw_minor;
    uint8_t fw_patch;
    uint8_t board;
    uint8_t n_wheels;
    uint8_t max_profile_points;
    uint16_t counts_per_rev;
    uint16_t control_rate_hz;
    uint16_t max_telemetry_hz;
    uint16_t watchdog_ms;
    uint32_t baud;
    uint32_t capabilities;
};

struct MsgAck {
    uint16_t cmd_seq;
    uint8_t cmd_type;
    uint8_t reserved;
    int32_t value;
};

struct MsgNack {
    uint16_t cmd_seq;
    uint8_t cmd_type;
    uint8_t error;
    int32_t detail;
};

struct MsgTelemetry {
    uint32_t t_us;
    uint32_t tel_seq;
    int32_t enc0;
    int32_t enc1;
    float w0_rad_s;
    float w1_rad_s;
    float sp0_rad_s;
    float sp1_rad_s;
    int16_t duty0_q15;
    int16_t duty1_q15;
    uint16_t flags;
    uint8_t mode0;
    uint8_t mode1;
    uint16_t loop_max_us;
    uint16_t overruns;
    uint16_t rx_errors;
    uint16_t rx_overflows;
};

struct MsgEvent {
    uint32_t t_us;
    uint8_t event;
    uint8_t wheel;
    uint16_t detail;
};

struct MsgGroundTruth {
    uint32_t t_us;
    float x_m;
    float y_m;
    float theta_rad;
    float vx_m_s;
    float vy_m_s;
    float wz_rad_s;
    float normal_n;
    float friction_x_n;
    float friction_y_n;
    float phi0_rad;
    float phi1_rad;
    uint8_t contact;
    uint8_t reserved;
    uint16_t reserved2;
};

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

// ---------------------------------------------------------------------------------------------
// COBS for blocks shorter than 254 bytes (every frame of this protocol).

// Encodes `n` bytes (n <= 253) to `out` (no delimiter). Returns the encoded length (n + 1), or 0
// if it does not fit in `cap` or n > 253.
size_t proto_cobs_encode(const uint8_t* in, size_t n, uint8_t* out, size_t cap);
// Decodes `n` COBS bytes (without the delimiter) to `out`; `out` may equal `in` (in place).
// Returns false on a zero byte, a code pointing past the end, or output beyond `cap`.
bool proto_cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t cap, size_t* out_len);

// ---------------------------------------------------------------------------------------------
// Encoding. Every encoder writes one whole frame (COBS + trailing 0x00) to `out` and returns its
// length in bytes, or 0 if it does not fit in `cap` (PROTO_MAX_FRAME always suffices).

// Generic: `payload` of `len` bytes (len <= PROTO_MAX_PAYLOAD) under header (type, flags, seq).
// Does not check that `len` is the type's size (so tests can build bad frames).
size_t proto_encode_frame(uint8_t type, uint16_t seq, uint8_t flags, const uint8_t* payload,
                          size_t len, uint8_t* out, size_t cap);
// Types without payload: HEARTBEAT, STOP, ESTOP, CLEAR_ESTOP.
size_t encode_empty(uint8_t type, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_heartbeat(uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_stop(uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_estop(uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_clear_estop(uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);

size_t encode_hello(const MsgHello& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_set_duty(const MsgSetDuty& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_set_speed(const MsgSetSpeed& m, uint16_t seq, uint8_t flags, uint8_t* out,
                        size_t cap);
size_t encode_set_pid(const MsgSetPid& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_set_telemetry(const MsgSetTelemetry& m, uint16_t seq, uint8_t flags, uint8_t* out,
                            size_t cap);
size_t encode_reset_encoders(const MsgResetEncoders& m, uint16_t seq, uint8_t flags, uint8_t* out,
                             size_t cap);
size_t encode_set_watchdog(const MsgSetWatchdog& m, uint16_t seq, uint8_t flags, uint8_t* out,
                           size_t cap);
size_t encode_profile_begin(const MsgProfileBegin& m, uint16_t seq, uint8_t flags, uint8_t* out,
                            size_t cap);
size_t encode_profile_data(const MsgProfileData& m, uint16_t seq, uint8_t flags, uint8_t* out,
                           size_t cap);
size_t encode_profile_start(const MsgProfileStart& m, uint16_t seq, uint8_t flags, uint8_t* out,
                            size_t cap);
size_t encode_hello_reply(const MsgHelloReply& m, uint16_t seq, uint8_t flags, uint8_t* out,
                          size_t cap);
size_t encode_ack(const MsgAck& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_nack(const MsgNack& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_telemetry(const MsgTelemetry& m, uint16_t seq, uint8_t flags, uint8_t* out,
                        size_t cap);
size_t encode_event(const MsgEvent& m, uint16_t seq, uint8_t flags, uint8_t* out, size_t cap);
size_t encode_ground_truth(const MsgGroundTruth& m, uint16_t seq, uint8_t flags, uint8_t* out,
                           size_t cap);

// ---------------------------------------------------------------------------------------------
// Decoding

// Payload size of a known type, or -1 for a type this protocol version does not define.
int proto_payload_size(uint8_t type);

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

// Typed payload access: false if the frame is not of that type (or has the wrong length).
bool decode_hello(const ProtoFrame& f, MsgHello* m);
bool decode_set_duty(const ProtoFrame& f, MsgSetDuty* m);
bool decode_set_speed(const ProtoFrame& f, MsgSetSpeed* m);
bool decode_set_pid(const ProtoFrame& f, MsgSetPid* m);
bool decode_set_telemetry(const ProtoFrame& f, MsgSetTelemetry* m);
bool decode_reset_encoders(const ProtoFrame& f, MsgResetEncoders* m);
bool decode_set_watchdog(const ProtoFrame& f, MsgSetWatchdog* m);
bool decode_profile_begin(const ProtoFrame& f, MsgProfileBegin* m);
bool decode_profile_data(const ProtoFrame& f, MsgProfileData* m);
bool decode_profile_start(const ProtoFrame& f, MsgProfileStart* m);
bool decode_hello_reply(const ProtoFrame& f, MsgHelloReply* m);
bool decode_ack(const ProtoFrame& f, MsgAck* m);
bool decode_nack(const ProtoFrame& f, MsgNack* m);
bool decode_telemetry(const ProtoFrame& f, MsgTelemetry* m);
bool decode_event(const ProtoFrame& f, MsgEvent* m);
bool decode_ground_truth(const ProtoFrame& f, MsgGroundTruth* m);

#endif  // ECCBRIDGE_PROTOCOL_H
