// The settings record (docs/protocol.md 3.2): defaults from a blank EEPROM, GET/SET/RESET over
// the codec, the checks with their field index, the background write and what a reboot finds
// (stored, corrupt, an unknown version, an older version migrated), and the settings in force.
#include <math.h>
#include <string.h>

#include <vector>

#include "check.h"
#include "support.h"

namespace {

uint8_t g_buf[PROTO_MAX_FRAME];

// The EEPROM's first bytes as the board would hold them (erased: 0xFF).
struct Eeprom {
    uint8_t bytes[SETTINGS_IMAGE_SIZE];
    int writes = 0;

    Eeprom() { memset(bytes, 0xFF, sizeof bytes); }
    // The sketch's storage_service() with an always-ready EEPROM, until the record is stored.
    void drain(Bench& b) {
        uint8_t addr;
        uint8_t value;
        int guard = 0;
        while (b.d.settings_out.busy() && ++guard < 1000) {
            if (device_settings_write(&b.d, b.now, &addr, &value)) {
                CHECK(addr < SETTINGS_IMAGE_SIZE);
                if (bytes[addr] != value) {  // eeprom_update_byte
                    bytes[addr] = value;
                    ++writes;
                }
            }
        }
        b.d.out.flush_events();
    }
};

SettingsRecord record_of(const MsgSettings& m) {
    SettingsRecord r;  // field by field: the decoded message against the wire-layout record
    r.counts_per_rev = m.counts_per_rev;
    r.enc0_reverse = m.enc0_reverse;
    r.enc1_reverse = m.enc1_reverse;
    r.motor0_reverse = m.motor0_reverse;
    r.motor1_reverse = m.motor1_reverse;
    r.watchdog_ms = m.watchdog_ms;
    r.telemetry_hz = m.telemetry_hz;
    r.kp0 = m.kp0;
    r.ki0 = m.ki0;
    r.kd0 = m.kd0;
    r.kff0 = m.kff0;
    r.kp1 = m.kp1;
    r.ki1 = m.ki1;
    r.kd1 = m.kd1;
    r.kff1 = m.kff1;
    memcpy(r.name, m.name, sizeof r.name);
    return r;
}

MsgSettings get(Bench& b, uint16_t seq) {
    b.frame(g_buf, encode_get_settings(seq, 0, g_buf, sizeof g_buf));
    const std::vector<ProtoFrame> f = take_frames();
    MsgSettings m;
    memset(&m, 0, sizeof m);
    CHECK_EQ(f.size(), 1u);
    CHECK(!f.empty() && decode_settings(f[0], &m));
    CHECK_EQ(m.cmd_seq, seq);
    return m;
}

// SET_SETTINGS with record r; the single answer (true = ACK) and its value / detail.
bool put(Bench& b, const SettingsRecord& r, uint16_t seq, int32_t* value) {
    b.frame(g_buf, proto_encode_frame(MSG_SET_SETTINGS, seq, 0, (const uint8_t*)&r, sizeof r,
                                      g_buf, sizeof g_buf));
    bool acked = false;
    int answers = 0;
    for (const ProtoFrame& f : take_frames()) {
        MsgAck a;
        MsgNack n;
        if (decode_ack(f, &a)) {
            acked = true;
            *value = a.value;
            ++answers;
        } else if (decode_nack(f, &n)) {
            CHECK_EQ(n.error, E_OUT_OF_RANGE);
            *value = n.detail;
            ++answers;
        }
    }
    CHECK_EQ(answers, 1);
    return acked;
}

SettingsRecord custom() {
    SettingsRecord r;
    settings_defaults(&r);
    r.counts_per_rev = 1200;
    r.enc1_reverse = 1;
    r.motor0_reverse = 1;
    r.watchdog_ms = 750;
    r.telemetry_hz = 100;
    r.kp0 = 0.25f;
    r.ki1 = 2.5f;
    r.kff1 = 0.04f;
    memcpy(r.name, "rig-7", 5);
    return r;
}

bool same(const SettingsRecord& a, const SettingsRecord& b) { return memcmp(&a, &b, sizeof a) == 0; }

uint8_t hello_settings(Bench& b) {
    MsgHello h = {PROTOCOL_VERSION, SCHEMA_HASH};
    b.frame(g_buf, encode_hello(h, 77, 0, g_buf, sizeof g_buf));
    MsgHelloReply r;
    const std::vector<ProtoFrame> f = take_frames();
    CHECK(!f.empty() && decode_hello_reply(f[0], &r));
    return r.settings;
}

}  // namespace

TEST(settings_blank_eeprom_gives_the_defaults) {
    Bench b;
    CHECK_EQ(b.d.settings_status, SETTINGS_BLANK);
    CHECK_EQ(hello_settings(b), SETTINGS_BLANK);
    const MsgSettings m = get(b, 5);
    CHECK_EQ(m.counts_per_rev, ECCB_ENCODER_CPR);
    CHECK_EQ(m.watchdog_ms, ECCB_WATCHDOG_MS);
    CHECK_EQ(m.telemetry_hz, 0);
    CHECK_EQ(m.kp0, ECCB_PID_KP);
    CHECK_EQ(m.kff1, ECCB_PID_KFF);
    CHECK_EQ(m.name[0], 0);
    CHECK_EQ(settings_check(b.d.settings), -1);
}

TEST(settings_set_get_store_and_reboot) {
    Bench b;
    Eeprom e;
    int32_t value = -1;
    const SettingsRecord r = custom();
    CHECK(put(b, r, 10, &value));
    CHECK_EQ(value, 0);
    CHECK(same(record_of(get(b, 11)), r));
    // In force at once: counts per revolution, gains, watchdog, the handshake.
    CHECK_EQ(b.d.motion.scale.cpr, 1200);
    CHECK_NEAR(b.d.motion.scale.speed_scale, 2.0 * M_PI * 1000.0 / (1200.0 * ECCB_SPEED_WINDOW), 1e-6);
    CHECK_EQ(b.d.motion.w[0].pid.kp, 0.25f);
    CHECK_EQ(b.d.host_wd.timeout_ms(), 750);
    CHECK_EQ(hello_settings(b), SETTINGS_STORED);
    CHECK_EQ(b.d.tel_n, 0);  // the telemetry rate is the boot rate only
    // The background write, then EVENT(SETTINGS_SAVED) once.
    CHECK(b.d.settings_out.busy());
    e.drain(b);
    CHECK(!b.d.settings_out.busy());
    CHECK_EQ(count(take_frames(), MSG_EVENT), 1);
    CHECK_EQ(e.bytes[0], SETTINGS_VERSION);
    NOTE("%d EEPROM bytes written of %u", e.writes, (unsigned)SETTINGS_IMAGE_SIZE);
    // A reboot finds the record; the boot telemetry rate runs without SET_TELEMETRY.
    Bench again(e.bytes);
    CHECK_EQ(again.d.settings_status, SETTINGS_STORED);
    CHECK(same(again.d.settings, r));
    CHECK_EQ(again.d.motion.scale.cpr, 1200);
    again.ticks(100);
    const int tel = count(take_frames(), MSG_TELEMETRY);
    CHECK(tel >= 9 && tel <= 11);
    // Writing the same record again writes no byte (update semantics) but still reports.
    Eeprom same_again = e;
    same_again.writes = 0;
    CHECK(put(again, r, 12, &value));
    same_again.drain(again);
    CHECK_EQ(same_again.writes, 0);
    CHECK_EQ(count(take_frames(), MSG_EVENT), 1);
}

TEST(settings_checks_name_the_field_and_change_nothing) {
    Bench b;
    SettingsRecord good;
    settings_defaults(&good);
    struct Case {
        int field;
        void (*spoil)(SettingsRecord*);
    };
    const Case cases[] = {
        {0, [](SettingsRecord* r) { r->counts_per_rev = 3; }},
        {1, [](SettingsRecord* r) { r->enc0_reverse = 2; }},
        {4, [](SettingsRecord* r) { r->motor1_reverse = 0xFF; }},
        {5, [](SettingsRecord* r) { r->watchdog_ms = 49; }},
        {5, [](SettingsRecord* r) { r->watchdog_ms = 10001; }},
        {6, [](SettingsRecord* r) { r->telemetry_hz = ECCB_CONTROL_RATE_HZ + 1; }},
        {7, [](SettingsRecord* r) { r->kp0 = -0.1f; }},
        {9, [](SettingsRecord* r) { r->kd0 = NAN; }},
        {14, [](SettingsRecord* r) { r->kff1 = INFINITY; }},
        {15, [](SettingsRecord* r) { r->name[0] = 0x1F; }},
        {15, [](SettingsRecord* r) { r->name[3] = 0x7F; }},
        {15, [](SettingsRecord* r) { memcpy(r->name, "ab\0c", 4); }},  // text after the end
    };
    uint16_t seq = 1;
    for (const Case& c : cases) {
        SettingsRecord r = good;
        c.spoil(&r);
        CHECK_EQ(settings_check(r), c.field);
        int32_t detail = -1;
        CHECK(!put(b, r, seq++, &detail));
        CHECK_EQ(detail, c.field);
        CHECK(same(b.d.settings, good));
        CHECK(!b.d.settings_out.busy());
    }
    SettingsRecord named = good;
    memcpy(named.name, "Rig 1 ~ lab!", 12);  // all 12 printable: no terminating zero needed
    CHECK_EQ(settings_check(named), -1);
}

TEST(settings_set_stops_the_wheels) {
    Bench b;
    MsgSetDuty duty = {MASK_BOTH, 0.5f, -0.5f};
    b.frame(g_buf, encode_set_duty(duty, 1, 0, g_buf, sizeof g_buf));
    b.ticks(5);
    take_frames();
    CHECK_EQ(b.d.motion.w[0].mode, MODE_DUTY);
    int32_t value;
    CHECK(put(b, custom(), 2, &value));
    b.tick();
    CHECK_EQ(b.d.motion.w[0].mode, MODE_IDLE);
    CHECK_EQ(b.d.motion.w[1].duty_out, 0.0f);
}

TEST(settings_reset_puts_the_defaults_back) {
    Bench b;
    Eeprom e;
    int32_t value;
    CHECK(put(b, custom(), 1, &value));
    e.drain(b);
    b.frame(g_buf, encode_reset_settings(2, 0, g_buf, sizeof g_buf));
    CHECK_EQ(count(take_frames(), MSG_ACK), 1);
    SettingsRecord defaults;
    settings_defaults(&defaults);
    CHECK(same(b.d.settings, defaults));
    e.drain(b);
    Bench again(e.bytes);
    CHECK_EQ(again.d.settings_status, SETTINGS_STORED);
    CHECK(same(again.d.settings, defaults));
}

TEST(settings_corrupt_or_unknown_eeprom_gives_the_defaults) {
    Bench b;
    Eeprom e;
    int32_t value;
    CHECK(put(b, custom(), 1, &value));
    e.drain(b);
    SettingsRecord defaults;
    settings_defaults(&defaults);
    for (uint8_t at = 0; at < SETTINGS_IMAGE_SIZE; ++at) {  // any byte flipped, CRC included
        Eeprom bad = e;
        bad.bytes[at] ^= 0x10;
        Bench again(bad.bytes);
        const uint8_t expected = at == 0 && (bad.bytes[0] == SETTINGS_ERASED) ? SETTINGS_BLANK
                                                                             : SETTINGS_CORRUPT;
        CHECK_EQ(again.d.settings_status, expected);
        CHECK(same(again.d.settings, defaults));
    }
    Eeprom newer = e;
    newer.bytes[0] = SETTINGS_VERSION + 1;  // a later firmware's record: not this one's to read
    Bench again(newer.bytes);
    CHECK_EQ(again.d.settings_status, SETTINGS_CORRUPT);
    CHECK_EQ(hello_settings(again), SETTINGS_CORRUPT);
}

TEST(settings_an_older_version_is_migrated_field_by_field) {
    // A layout history as a later firmware would have it: version 1 without the name (its 42
    // bytes end with kff1), version 2 this one. A version-1 image keeps its fields; the name,
    // which it lacks, takes its default.
    const uint8_t sizes[2] = {OFF_SET_SETTINGS_NAME, PL_SET_SETTINGS};
    SettingsRecord r = custom();
    uint8_t image[SETTINGS_IMAGE_SIZE];
    memset(image, 0xFF, sizeof image);
    image[0] = 1;
    memcpy(image + 1, &r, sizes[0]);
    uint16_t crc = crc16_ccitt_update(0xFFFF, 1);
    crc = crc16_ccitt_continue(crc, image + 1, sizes[0]);
    proto_put_u16(image + 1 + sizes[0], crc);
    SettingsRecord loaded;
    CHECK_EQ(settings_load(image, sizes, 2, &loaded), SETTINGS_MIGRATED);
    SettingsRecord expected = r;
    memset(expected.name, 0, sizeof expected.name);
    CHECK(same(loaded, expected));
    // The same image read as the current (one-version) layout is corrupt: its CRC is elsewhere.
    CHECK_EQ(settings_load(image, SETTINGS_SIZES, SETTINGS_VERSION, &loaded), SETTINGS_CORRUPT);
    // And a damaged version-1 image is corrupt too.
    image[5] ^= 1;
    CHECK_EQ(settings_load(image, sizes, 2, &loaded), SETTINGS_CORRUPT);
}

TEST(settings_get_is_outside_the_answer_memory) {
    Bench b;
    MsgSetDuty duty = {MASK_WHEEL0, 0.5f, 0.0f};
    b.frame(g_buf, encode_set_duty(duty, 40, 0, g_buf, sizeof g_buf));
    take_frames();
    get(b, 41);
    // The retransmitted SET_DUTY is still the command answered last: answered, not applied.
    b.d.motion.set_duty(0, 0.1f, &b.d.out.events, b.now);
    b.frame(g_buf, encode_set_duty(duty, 40, HF_RETRANSMIT, g_buf, sizeof g_buf));
    CHECK_EQ(count(take_frames(), MSG_ACK), 1);
    CHECK_EQ(b.d.motion.w[0].duty_cmd, 0.1f);
}

TEST(settings_counts_per_rev_shape_speed_and_angle) {
    Bench b;
    SettingsRecord r;
    settings_defaults(&r);
    r.counts_per_rev = 400;
    int32_t value;
    CHECK(put(b, r, 1, &value));
    b.raw[0] = 0;
    b.ticks(ECCB_SPEED_WINDOW + 1);
    b.raw[0] = 100;  // a quarter turn at 400 counts per turn
    b.ticks(1);
    const double w = b.d.motion.w[0].est.w(b.d.motion.scale.speed_scale);
    CHECK_NEAR(w, 100.0 * 2.0 * M_PI / 400.0 * 1000.0 / ECCB_SPEED_WINDOW, 1e-3);
    CHECK_NEAR(b.d.motion.w[0].angle.rad(b.d.motion.scale), M_PI / 2.0, 1e-5);
    // A new counts per revolution rescales the angle of the count in hand: 100 of 1920.
    r.counts_per_rev = 1920;
    CHECK(put(b, r, 2, &value));
    CHECK_EQ(b.d.motion.w[0].angle.pos, 100);
    r.counts_per_rev = 64;  // 100 = one turn and 36
    CHECK(put(b, r, 3, &value));
    CHECK_EQ(b.d.motion.w[0].angle.pos, 36);
}
