// Received frames: dedup, validation, dispatch, answers (see commands.h). Plain C++.
#include "commands.h"

#include <string.h>

namespace {

// Outcome of one command: ACK(value) or NACK(error, detail).
struct Result {
    bool nack;
    uint8_t error;
    int32_t value;
};

Result ok(int32_t value) {
    Result r;
    r.nack = false;
    r.error = 0;
    r.value = value;
    return r;
}

Result fail(uint8_t error, int32_t detail) {
    Result r;
    r.nack = true;
    r.error = error;
    r.value = detail;
    return r;
}

bool mask_ok(uint8_t mask) { return mask != 0 && (mask & (uint8_t)~MASK_BOTH) == 0; }
bool selected(uint8_t mask, uint8_t i) { return (mask >> i) & 1u; }

bool in_range(float v, float limit) { return eccb_finite(v) && v <= limit && v >= -limit; }

// SET_DUTY and SET_SPEED share their payload layout (u8 mask, then one f32 per wheel; checked
// below against the generated offsets): one handler reads both, saving the AVR's flash a second
// copy of the same code. The decoder has checked the length.
static_assert(PL_SET_DUTY == PL_SET_SPEED && OFF_SET_DUTY_MASK == OFF_SET_SPEED_MASK &&
                  OFF_SET_DUTY_DUTY0 == OFF_SET_SPEED_SPEED0_RAD_S &&
                  OFF_SET_DUTY_DUTY1 == OFF_SET_SPEED_SPEED1_RAD_S,
              "SET_DUTY and SET_SPEED must share their layout");
Result set_duty_or_speed(Device* d, const ProtoFrame& f, uint32_t now, bool speed) {
    MsgSetDuty m;  // for SET_SPEED: duty0/1 hold speed0/1_rad_s
    m.mask = f.payload[OFF_SET_DUTY_MASK];
    m.duty0 = proto_get_f32(f.payload + OFF_SET_DUTY_DUTY0);
    m.duty1 = proto_get_f32(f.payload + OFF_SET_DUTY_DUTY1);
    if (!mask_ok(m.mask)) {
        return fail(E_BAD_WHEEL, 0);
    }
    if (d->estop.is_latched()) {
        return fail(E_ESTOP_ACTIVE, 0);
    }
    const float v[2] = {m.duty0, m.duty1};
    const float limit = speed ? ECCB_MAX_SPEED_RAD_S : 1.0f;
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        if (selected(m.mask, i) && !in_range(v[i], limit)) {
            return fail(E_OUT_OF_RANGE, 1 + i);
        }
    }
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        if (selected(m.mask, i)) {
            if (speed) {
                d->motion.set_speed(i, v[i], &d->out.events, now);
            } else {
                d->motion.set_duty(i, v[i], &d->out.events, now);
            }
        }
    }
    return ok(0);
}

// SET_PID's gains are four consecutive f32 (fields 1-4) in PidGains' order, checked in a loop and
// copied as they are rather than through decode_set_pid, which would spell out each field.
static_assert(OFF_SET_PID_KI == OFF_SET_PID_KP + 4 && OFF_SET_PID_KD == OFF_SET_PID_KP + 8 &&
                  OFF_SET_PID_KFF == OFF_SET_PID_KP + 12 && PL_SET_PID == OFF_SET_PID_KP + 16,
              "SET_PID: the gains must be four consecutive f32");
static_assert(sizeof(PidGains) == 16, "PidGains: four floats, the wire's order");
Result set_pid(Device* d, const ProtoFrame& f) {
    const uint8_t mask = f.payload[OFF_SET_PID_MASK];
    if (!mask_ok(mask)) {
        return fail(E_BAD_WHEEL, 0);
    }
    const int8_t bad = eccb_gains_check(f.payload + OFF_SET_PID_KP, 4);
    if (bad >= 0) {
        return fail(E_OUT_OF_RANGE, 1 + bad);
    }
    PidGains gains;  // kp, ki, kd, kff: the payload's order (checked above)
    memcpy(&gains, f.payload + OFF_SET_PID_KP, sizeof gains);
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        if (selected(mask, i)) {
            d->motion.set_gains(i, gains);
        }
    }
    return ok(0);
}

Result set_telemetry(Device* d, const ProtoFrame& f) {
    MsgSetTelemetry m;
    if (!decode_set_telemetry(f, &m)) {
        return fail(E_BAD_LENGTH, 0);  // not reached: the decoder checked the length
    }
    if (m.ground_truth > 1) {
        return fail(E_OUT_OF_RANGE, 1);
    }
    uint16_t granted;
    d->tel_n = commands_telemetry_divider(m.rate_hz, ECCB_CONTROL_RATE_HZ,
                                          ECCB_TELEMETRY_CAP(m.ground_truth), &granted);
    d->tel_countdown = 1;  // the first frame at the next tick
    return ok(granted);
}

Result reset_encoders(Device* d, const ProtoFrame& f, const int32_t raw[ECCB_N_WHEELS]) {
    MsgResetEncoders m;
    if (!decode_reset_encoders(f, &m)) {
        return fail(E_BAD_LENGTH, 0);  // not reached: the decoder checked the length
    }
    if (!mask_ok(m.mask)) {
        return fail(E_BAD_WHEEL, 0);
    }
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        if (selected(m.mask, i)) {
            d->enc_offset[i] = raw[i];  // count = raw - offset is 0 from now on
            d->motion.encoder_zeroed(i);
        }
    }
    return ok(0);
}

Result set_watchdog(Device* d, const ProtoFrame& f) {
    MsgSetWatchdog m;
    if (!decode_set_watchdog(f, &m)) {
        return fail(E_BAD_LENGTH, 0);  // not reached: the decoder checked the length
    }
    if (m.timeout_ms < WATCHDOG_MIN_MS || m.timeout_ms > WATCHDOG_MAX_MS) {
        return fail(E_OUT_OF_RANGE, 0);
    }
    d->host_wd.set_timeout(m.timeout_ms);
    return ok(0);
}

Result profile_begin_cmd(Device* d, const ProtoFrame& f, uint32_t now) {
    MsgProfileBegin m;
    if (!decode_profile_begin(f, &m)) {
        return fail(E_BAD_LENGTH, 0);  // not reached: the decoder checked the length
    }
    if (m.wheel >= ECCB_N_WHEELS) {
        return fail(E_BAD_WHEEL, 0);
    }
    int32_t detail;
    const uint8_t e = profile_check_begin(m.kind, m.n_points, m.options, m.duration_s, &detail);
    if (e != 0) {
        return fail(e, detail);
    }
    d->motion.begin_profile(m.wheel, m.kind, m.n_points, m.options, m.duration_s,
                            &d->out.events, now);
    return ok(ECCB_MAX_PROFILE_POINTS);
}

Result profile_data_cmd(Device* d, const ProtoFrame& f) {
    MsgProfileData m;
    if (!decode_profile_data(f, &m)) {
        return fail(E_BAD_LENGTH, 0);  // not reached: the decoder checked the length
    }
    if (m.wheel >= ECCB_N_WHEELS) {
        return fail(E_BAD_WHEEL, 0);
    }
    ProfileTable* t = &d->motion.w[m.wheel].table;
    int32_t detail;
    const uint8_t e = profile_add(t, m.first_index, m.count, m.points, &detail);
    if (e != 0) {
        return fail(e, detail);
    }
    return ok(t->received);
}

Result profile_start_cmd(Device* d, const ProtoFrame& f, uint32_t now) {
    MsgProfileStart m;
    if (!decode_profile_start(f, &m)) {
        return fail(E_BAD_LENGTH, 0);  // not reached: the decoder checked the length
    }
    if (!mask_ok(m.mask)) {
        return fail(E_BAD_WHEEL, 0);
    }
    if (d->estop.is_latched()) {
        return fail(E_ESTOP_ACTIVE, 0);
    }
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        const ProfileTable& t = d->motion.w[i].table;
        if (selected(m.mask, i) && !t.complete()) {
            return fail(E_PROFILE_INCOMPLETE, t.received);
        }
    }
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        if (selected(m.mask, i)) {
            d->motion.start_profile(i, &d->out.events, now);
        }
    }
    return ok(0);
}

Result set_sync(Device* d, const ProtoFrame& f) {
    const uint8_t enable = f.payload[OFF_SET_SYNC_ENABLE];  // the decoder checked the length
    if (enable > 1) {
        return fail(E_OUT_OF_RANGE, 0);
    }
    if (enable) {
        d->sync.enable(proto_get_u16(f.payload + OFF_SET_SYNC_SEED));
    } else {
        d->sync.disable();
    }
    return ok(0);
}

// SET_SETTINGS and RESET_SETTINGS: a record checked field by field; in force at once with both
// wheels stopped, then written to EEPROM in the background (docs/protocol.md 3.2).
Result put_settings(Device* d, const SettingsRecord& r, uint32_t now) {
    const int8_t bad = settings_check(r);
    if (bad >= 0) {
        return fail(E_OUT_OF_RANGE, bad);
    }
    d->motion.idle_all(&d->out.events, now);
    d->settings = r;
    device_apply_settings(d);
    d->settings_status = SETTINGS_STORED;
    d->settings_out.start(r);
    return ok(0);
}

Result execute(Device* d, const ProtoFrame& f, uint32_t now, const int32_t raw[ECCB_N_WHEELS]) {
    SettingsRecord r;
    switch (f.type) {
        case MSG_HEARTBEAT:
            return ok(0);
        case MSG_SET_DUTY:
            return set_duty_or_speed(d, f, now, false);
        case MSG_SET_SPEED:
            return set_duty_or_speed(d, f, now, true);
        case MSG_STOP:
            d->motion.idle_all(&d->out.events, now);
            return ok(0);
        case MSG_ESTOP:
            d->estop.trigger();
            device_service_estop(d, now);
            return ok(0);
        case MSG_CLEAR_ESTOP:
            if (d->estop.clear()) {
                d->out.events.push(now, EV_ESTOP_CLEARED, 0, 0);
            }
            return ok(0);
        case MSG_SET_PID:
            return set_pid(d, f);
        case MSG_SET_TELEMETRY:
            return set_telemetry(d, f);
        case MSG_RESET_ENCODERS:
            return reset_encoders(d, f, raw);
        case MSG_SET_WATCHDOG:
            return set_watchdog(d, f);
        case MSG_PROFILE_BEGIN:
            return profile_begin_cmd(d, f, now);
        case MSG_PROFILE_DATA:
            return profile_data_cmd(d, f);
        case MSG_PROFILE_START:
            return profile_start_cmd(d, f, now);
        case MSG_SET_SYNC:
            return set_sync(d, f);
        case MSG_SET_SETTINGS:
            memcpy(&r, f.payload, sizeof r);  // the decoder checked the length: PL_SET_SETTINGS
            return put_settings(d, r, now);
        case MSG_RESET_SETTINGS:
            settings_defaults(&r);
            return put_settings(d, r, now);
        default:
            // A valid frame of a type that is not a host command (e.g. a device-to-host type).
            return fail(E_UNKNOWN_TYPE, 0);
    }
}

void answer(Device* d, const AnswerMemory& a) { d->out.answer(a.nack, a.seq, a.type, a.error, a.value); }

}  // namespace

uint16_t commands_telemetry_divider(uint16_t rate_hz, uint16_t control_rate_hz, uint16_t max_hz,
                                    uint16_t* granted_hz) {
    if (rate_hz == 0 || max_hz == 0) {
        *granted_hz = 0;
        return 0;
    }
    uint32_t n = ((uint32_t)control_rate_hz + rate_hz / 2u) / rate_hz;
    if (n < 1) {
        n = 1;
    }
    const uint32_t n_min = ((uint32_t)control_rate_hz + max_hz - 1u) / max_hz;
    if (n < n_min) {
        n = n_min;
    }
    if (n > 0xFFFFu) {
        n = 0xFFFFu;
    }
    *granted_hz = (uint16_t)(control_rate_hz / n);
    return (uint16_t)n;
}

MsgHelloReply commands_hello_reply(const Device& d) {
    MsgHelloReply m;
    m.hello_seq = 0;
    m.protocol_version = PROTOCOL_VERSION;
    m.schema_hash = SCHEMA_HASH;
    m.fw_major = ECCB_FW_MAJOR;
    m.fw_minor = ECCB_FW_MINOR;
    m.fw_patch = ECCB_FW_PATCH;
    m.board = ECCB_BOARD_ID;
    m.n_wheels = ECCB_N_WHEELS;
    m.max_profile_points = ECCB_MAX_PROFILE_POINTS;
    m.counts_per_rev = d.settings.counts_per_rev;
    m.control_rate_hz = ECCB_CONTROL_RATE_HZ;
    m.max_telemetry_hz = ECCB_MAX_TELEMETRY_HZ;
    m.watchdog_ms = d.host_wd.timeout_ms();
    m.baud = ECCB_BAUD;
    m.capabilities = ECCB_CAPABILITIES;
    m.settings = d.settings_status;
    return m;
}

void commands_handle(Device* d, const ProtoFrame& f, uint32_t now_us,
                     const int32_t raw[ECCB_N_WHEELS]) {
    d->host_wd.feed(now_us);
    if (f.type == MSG_HELLO) {
        // A new session: forget the last answer and the watchdog-reset flag. Always answered.
        d->last.valid = false;
        d->mcu_wdt_reset = false;
        MsgHelloReply m = commands_hello_reply(*d);
        m.hello_seq = f.seq;
        d->out.hello_reply(m);
        return;
    }
    if (f.type == MSG_GET_SETTINGS) {
        // Read-only and answered with SETTINGS: outside the answer memory, like HELLO.
        d->out.settings(f.seq, (const uint8_t*)&d->settings);
        return;
    }
    AnswerMemory& last = d->last;
    if (last.valid && last.seq == f.seq && last.type == f.type) {
        answer(d, last);  // a retransmission of the command answered last: same answer, not applied
        return;
    }
    const Result r = execute(d, f, now_us, raw);
    last.valid = true;
    last.seq = f.seq;
    last.type = f.type;
    last.nack = r.nack;
    last.error = r.error;
    last.value = r.value;
    answer(d, last);
}
