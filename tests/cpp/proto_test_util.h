// Helpers shared by the host tests of the C++ codec: field lists per message (an independent
// restatement of the spec's field order), typed re-encoding of a decoded frame, hex.
#ifndef ECCBRIDGE_PROTO_TEST_UTIL_H
#define ECCBRIDGE_PROTO_TEST_UTIL_H

#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "protocol.h"

#define FIELDS_HELLO(F) F(protocol_version) F(schema_hash)
#define FIELDS_SET_DUTY(F) F(mask) F(duty0) F(duty1)
#define FIELDS_SET_SPEED(F) F(mask) F(speed0_rad_s) F(speed1_rad_s)
#define FIELDS_SET_PID(F) F(mask) F(kp) F(ki) F(kd) F(kff)
#define FIELDS_SET_TELEMETRY(F) F(rate_hz) F(ground_truth)
#define FIELDS_RESET_ENCODERS(F) F(mask)
#define FIELDS_SET_WATCHDOG(F) F(timeout_ms)
#define FIELDS_PROFILE_BEGIN(F) F(wheel) F(kind) F(n_points) F(options) F(duration_s)
#define FIELDS_PROFILE_DATA(F)                                                                   \
    F(wheel) F(first_index) F(count) F(reserved) F(points[0].x) F(points[0].y) F(points[1].x)    \
    F(points[1].y) F(points[2].x) F(points[2].y) F(points[3].x) F(points[3].y) F(points[4].x)    \
    F(points[4].y) F(points[5].x) F(points[5].y)
#define FIELDS_PROFILE_START(F) F(mask)
#define FIELDS_SET_SYNC(F) F(enable) F(seed)
#define FIELDS_SETTINGS_RECORD(F)                                                                \
    F(counts_per_rev) F(enc0_reverse) F(enc1_reverse) F(motor0_reverse) F(motor1_reverse)        \
    F(watchdog_ms) F(telemetry_hz) F(kp0) F(ki0) F(kd0) F(kff0) F(kp1) F(ki1) F(kd1) F(kff1)     \
    F(name[0]) F(name[1]) F(name[2]) F(name[3]) F(name[4]) F(name[5]) F(name[6]) F(name[7])      \
    F(name[8]) F(name[9]) F(name[10]) F(name[11])
#define FIELDS_SET_SETTINGS(F) FIELDS_SETTINGS_RECORD(F)
#define FIELDS_SETTINGS(F) F(cmd_seq) FIELDS_SETTINGS_RECORD(F)
#define FIELDS_HELLO_REPLY(F)                                                                    \
    F(hello_seq) F(protocol_version) F(schema_hash) F(fw_major) F(fw_minor) F(fw_patch) F(board) \
    F(n_wheels) F(max_profile_points) F(counts_per_rev) F(control_rate_hz) F(max_telemetry_hz)   \
    F(watchdog_ms) F(baud) F(capabilities) F(settings)
#define FIELDS_ACK(F) F(cmd_seq) F(cmd_type) F(reserved) F(value)
#define FIELDS_NACK(F) F(cmd_seq) F(cmd_type) F(error) F(detail)
#define FIELDS_TELEMETRY(F)                                                                      \
    F(t_us) F(tel_seq) F(enc0) F(enc1) F(w0_rad_s) F(w1_rad_s) F(sp0_rad_s) F(sp1_rad_s)         \
    F(duty0_q15) F(duty1_q15) F(flags) F(mode0) F(mode1) F(loop_max_us) F(overruns)              \
    F(rx_errors) F(rx_overflows)
#define FIELDS_EVENT(F) F(t_us) F(event) F(wheel) F(detail)
#define FIELDS_GROUND_TRUTH(F)                                                                   \
    F(t_us) F(x_m) F(y_m) F(theta_rad) F(vx_m_s) F(vy_m_s) F(wz_rad_s) F(normal_n)               \
    F(friction_x_n) F(friction_y_n) F(phi0_rad) F(phi1_rad) F(contact) F(sync_led) F(reserved2)

// M(type id, struct, codec suffix, field list) for every type with a payload.
#define PROTO_MESSAGES(M)                                                           \
    M(MSG_HELLO, MsgHello, hello, FIELDS_HELLO)                                     \
    M(MSG_SET_DUTY, MsgSetDuty, set_duty, FIELDS_SET_DUTY)                          \
    M(MSG_SET_SPEED, MsgSetSpeed, set_speed, FIELDS_SET_SPEED)                      \
    M(MSG_SET_PID, MsgSetPid, set_pid, FIELDS_SET_PID)                              \
    M(MSG_SET_TELEMETRY, MsgSetTelemetry, set_telemetry, FIELDS_SET_TELEMETRY)      \
    M(MSG_RESET_ENCODERS, MsgResetEncoders, reset_encoders, FIELDS_RESET_ENCODERS)  \
    M(MSG_SET_WATCHDOG, MsgSetWatchdog, set_watchdog, FIELDS_SET_WATCHDOG)          \
    M(MSG_PROFILE_BEGIN, MsgProfileBegin, profile_begin, FIELDS_PROFILE_BEGIN)      \
    M(MSG_PROFILE_DATA, MsgProfileData, profile_data, FIELDS_PROFILE_DATA)          \
    M(MSG_PROFILE_START, MsgProfileStart, profile_start, FIELDS_PROFILE_START)      \
    M(MSG_SET_SYNC, MsgSetSync, set_sync, FIELDS_SET_SYNC)                          \
    M(MSG_SET_SETTINGS, MsgSetSettings, set_settings, FIELDS_SET_SETTINGS)          \
    M(MSG_HELLO_REPLY, MsgHelloReply, hello_reply, FIELDS_HELLO_REPLY)              \
    M(MSG_ACK, MsgAck, ack, FIELDS_ACK)                                             \
    M(MSG_NACK, MsgNack, nack, FIELDS_NACK)                                         \
    M(MSG_TELEMETRY, MsgTelemetry, telemetry, FIELDS_TELEMETRY)                     \
    M(MSG_EVENT, MsgEvent, event, FIELDS_EVENT)                                     \
    M(MSG_SETTINGS, MsgSettings, settings, FIELDS_SETTINGS)                         \
    M(MSG_GROUND_TRUTH, MsgGroundTruth, ground_truth, FIELDS_GROUND_TRUTH)

// Encodes a frame of a type without payload with its own typed encoder; 0 if not such a type.
inline size_t encode_empty_typed(uint8_t type, uint16_t seq, uint8_t flags, uint8_t* out,
                                 size_t cap) {
    switch (type) {
        case MSG_HEARTBEAT: return encode_heartbeat(seq, flags, out, cap);
        case MSG_STOP: return encode_stop(seq, flags, out, cap);
        case MSG_ESTOP: return encode_estop(seq, flags, out, cap);
        case MSG_CLEAR_ESTOP: return encode_clear_estop(seq, flags, out, cap);
        case MSG_GET_SETTINGS: return encode_get_settings(seq, flags, out, cap);
        case MSG_RESET_SETTINGS: return encode_reset_settings(seq, flags, out, cap);
        default: return 0;
    }
}

// Decodes `f` with its typed decoder and encodes the result with its typed encoder: the whole
// frame again, if both codecs agree on the layout. 0 on failure.
inline size_t reencode_typed(const ProtoFrame& f, uint8_t* out, size_t cap) {
    switch (f.type) {
#define PROTO_REENCODE(T, S, N, FL)                          \
    case T: {                                                \
        S m;                                                 \
        memset(&m, 0xA5, sizeof m);                          \
        if (!decode_##N(f, &m)) return 0;                    \
        return encode_##N(m, f.seq, f.flags, out, cap);      \
    }
        PROTO_MESSAGES(PROTO_REENCODE)
#undef PROTO_REENCODE
        default: return encode_empty_typed(f.type, f.seq, f.flags, out, cap);
    }
}

inline void print_hex(FILE* fp, const uint8_t* p, size_t n) {
    for (size_t i = 0; i < n; ++i) fprintf(fp, "%02x", p[i]);
}

inline int hex_nibble(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

// Parses hex text into out; returns the byte count or -1 on a bad digit / overflow.
inline long parse_hex(const char* s, size_t len, uint8_t* out, size_t cap) {
    if (len % 2 != 0 || len / 2 > cap) return -1;
    for (size_t i = 0; i < len; i += 2) {
        int hi = hex_nibble(s[i]);
        int lo = hex_nibble(s[i + 1]);
        if (hi < 0 || lo < 0) return -1;
        out[i / 2] = (uint8_t)(hi * 16 + lo);
    }
    return (long)(len / 2);
}

#endif  // ECCBRIDGE_PROTO_TEST_UTIL_H
