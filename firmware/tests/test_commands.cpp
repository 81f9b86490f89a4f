// Commands through the real codec: handshake, the sequence rule, validation and error codes,
// telemetry rate and content, encoders, profiles over the wire.
#include <math.h>

#include "check.h"
#include "support.h"

namespace {

struct Answer {
    bool nack;
    uint16_t seq;
    uint8_t type;
    uint8_t error;
    int32_t value;  // ACK.value or NACK.detail
};

// The single ACK/NACK among the frames sent since the last call.
Answer answer() {
    Answer a = {false, 0, 0, 0, 0};
    int n = 0;
    for (const ProtoFrame& f : take_frames()) {
        MsgAck k;
        MsgNack x;
        if (decode_ack(f, &k)) {
            a = {false, k.cmd_seq, k.cmd_type, 0, k.value};
            ++n;
        } else if (decode_nack(f, &x)) {
            a = {true, x.cmd_seq, x.cmd_type, x.error, x.detail};
            ++n;
        }
    }
    if (n != 1) {
        FAIL_AT("expected one answer, got %d", n);
    }
    return a;
}

uint8_t g_buf[PROTO_MAX_FRAME];

#define SEND(b, encoder, msg, seq) (b).frame(g_buf, encoder((msg), (seq), 0, g_buf, sizeof g_buf))

void check_nack(const Answer& a, uint8_t error, int32_t detail) {
    CHECK(a.nack);
    CHECK_EQ(a.error, error);
    CHECK_EQ(a.value, detail);
}

}  // namespace

TEST(hello_reply_describes_the_firmware) {
    Bench b;
    MsgHello h = {PROTOCOL_VERSION, SCHEMA_HASH};
    SEND(b, encode_hello, h, 4321);
    const std::vector<ProtoFrame> f = take_frames();
    CHECK_EQ(f.size(), 1u);
    MsgHelloReply r;
    CHECK(decode_hello_reply(f[0], &r));
    CHECK_EQ(r.hello_seq, 4321);
    CHECK_EQ(r.protocol_version, PROTOCOL_VERSION);
    CHECK_EQ(r.schema_hash, SCHEMA_HASH);
    CHECK_EQ(r.fw_major, 0);
    CHECK_EQ(r.fw_minor, 1);
    CHECK_EQ(r.fw_patch, 0);
    CHECK_EQ(r.board, ECCB_BOARD_ID);
    CHECK_EQ(r.n_wheels, 2);
    CHECK_EQ(r.max_profile_points, ECCB_MAX_PROFILE_POINTS);
    CHECK_EQ(r.counts_per_rev, ECCB_ENCODER_CPR);
    CHECK_EQ(r.control_rate_hz, 1000);
    CHECK_EQ(r.max_telemetry_hz, ECCB_BAUD == 115200UL ? 164 : ECCB_MAX_TELEMETRY_HZ);
    CHECK_EQ(r.watchdog_ms, 500);
    CHECK_EQ(r.baud, ECCB_BAUD);
    CHECK_EQ(r.capabilities, 0xF7u);  // all but ground truth: loop, profiles, wdt, estop, sync, settings
    CHECK_EQ(r.settings, SETTINGS_BLANK);  // the bench boots from an erased EEPROM
    // A different protocol version is still answered (the host decides).
    MsgHello old = {0, 0};
    SEND(b, encode_hello, old, 1);
    CHECK_EQ(count(take_frames(), MSG_HELLO_REPLY), 1);
}

TEST(device_seq_counts_every_frame) {
    Bench b;
    uint8_t buf[PROTO_MAX_FRAME];
    for (int i = 0; i < 5; ++i) {
        b.frame(buf, encode_heartbeat((uint16_t)(10 + i), 0, buf, sizeof buf));
    }
    const std::vector<ProtoFrame> f = take_frames();
    CHECK_EQ(f.size(), 5u);
    for (size_t i = 0; i < f.size(); ++i) {
        CHECK_EQ(f[i].seq, i);
    }
}

TEST(retransmission_is_answered_identically_and_not_applied) {
    Bench b;
    MsgProfileBegin pb = {0, PK_DUTY_TIME, 12, 0, 0.0f};
    SEND(b, encode_profile_begin, pb, 1);
    CHECK_EQ(answer().value, ECCB_MAX_PROFILE_POINTS);
    MsgProfileData pd;
    pd.wheel = 0;
    pd.first_index = 0;
    pd.count = 6;
    pd.reserved = 0;
    for (int i = 0; i < 6; ++i) {
        pd.points[i].x = 0.1f * i;
        pd.points[i].y = 0.0f;
    }
    SEND(b, encode_profile_data, pd, 2);
    Answer a = answer();
    CHECK(!a.nack);
    CHECK_EQ(a.value, 6);
    // The same seq and type again (the host missed the ACK): same answer, no second chunk.
    b.frame(g_buf, encode_profile_data(pd, 2, HF_RETRANSMIT, g_buf, sizeof g_buf));
    a = answer();
    CHECK(!a.nack);
    CHECK_EQ(a.seq, 2);
    CHECK_EQ(a.value, 6);
    CHECK_EQ(b.d.motion.w[0].table.received, 6);
    // A new seq with the old chunk is a new command: out of order.
    SEND(b, encode_profile_data, pd, 3);
    check_nack(answer(), E_PROFILE_ORDER, 0);
    // A NACK is remembered too.
    SEND(b, encode_profile_data, pd, 3);
    check_nack(answer(), E_PROFILE_ORDER, 0);
    // Same seq, other type: not a retransmission.
    b.frame(g_buf, encode_heartbeat(3, 0, g_buf, sizeof g_buf));
    a = answer();
    CHECK(!a.nack);
    CHECK_EQ(a.type, MSG_HEARTBEAT);
    // HELLO clears the memory: seq 3 HEARTBEAT is applied (answered) afresh.
    MsgHello h = {PROTOCOL_VERSION, SCHEMA_HASH};
    SEND(b, encode_hello, h, 3);
    take_frames();
    CHECK(!b.d.last.valid);
}

TEST(set_duty_and_speed_validation) {
    Bench b;
    MsgSetDuty d = {0, 0.5f, 0.5f};
    SEND(b, encode_set_duty, d, 1);
    check_nack(answer(), E_BAD_WHEEL, 0);
    d.mask = 4;
    SEND(b, encode_set_duty, d, 2);
    check_nack(answer(), E_BAD_WHEEL, 0);
    d = {3, 0.5f, 1.01f};
    SEND(b, encode_set_duty, d, 3);
    check_nack(answer(), E_OUT_OF_RANGE, 2);
    d = {1, NAN, 5.0f};  // wheel 1's value is ignored when it is not selected
    SEND(b, encode_set_duty, d, 4);
    check_nack(answer(), E_OUT_OF_RANGE, 1);
    d = {1, -1.0f, NAN};
    SEND(b, encode_set_duty, d, 5);
    CHECK(!answer().nack);
    b.tick();
    CHECK_EQ(b.d.motion.w[0].duty_out, -1.0f);
    CHECK_EQ(b.d.motion.w[1].mode, MODE_IDLE);
    MsgSetSpeed s = {2, 0.0f, ECCB_MAX_SPEED_RAD_S + 0.5f};
    SEND(b, encode_set_speed, s, 6);
    check_nack(answer(), E_OUT_OF_RANGE, 2);
    s = {2, 0.0f, -ECCB_MAX_SPEED_RAD_S};
    SEND(b, encode_set_speed, s, 7);
    CHECK(!answer().nack);
    CHECK_EQ(b.d.motion.w[1].mode, MODE_SPEED);
    MsgSetPid p = {3, 0.1f, -1.0f, 0.0f, 0.0f};
    SEND(b, encode_set_pid, p, 8);
    check_nack(answer(), E_OUT_OF_RANGE, 2);
    p = {3, 0.1f, 1.0f, 0.0f, INFINITY};
    SEND(b, encode_set_pid, p, 9);
    check_nack(answer(), E_OUT_OF_RANGE, 4);
    p = {1, 0.2f, 2.0f, 0.0f, 0.05f};
    SEND(b, encode_set_pid, p, 10);
    CHECK(!answer().nack);
    CHECK_NEAR(b.d.motion.w[0].pid.kp, 0.2f, 1e-7);
    CHECK_NEAR(b.d.motion.w[1].pid.kp, ECCB_PID_KP, 1e-7);
}

TEST(unknown_command_type_is_refused) {
    Bench b;
    MsgAck k = {1, 2, 0, 3};  // a device-to-host type sent to the device
    SEND(b, encode_ack, k, 11);
    check_nack(answer(), E_UNKNOWN_TYPE, 0);
}

TEST(telemetry_rate_rule) {
    uint16_t g;
    CHECK_EQ(commands_telemetry_divider(0, 1000, 164, &g), 0);
    CHECK_EQ(g, 0);
    CHECK_EQ(commands_telemetry_divider(100, 1000, 164, &g), 10);
    CHECK_EQ(g, 100);
    CHECK_EQ(commands_telemetry_divider(400, 1000, 164, &g), 7);  // round(2.5) = 3, cap -> 7
    CHECK_EQ(g, 142);
    CHECK_EQ(commands_telemetry_divider(1, 1000, 164, &g), 1000);
    CHECK_EQ(g, 1);
    CHECK_EQ(commands_telemetry_divider(3, 1000, 164, &g), 333);
    CHECK_EQ(g, 3);
    CHECK_EQ(commands_telemetry_divider(300, 1000, 1000, &g), 3);
    CHECK_EQ(g, 333);
    CHECK_EQ(commands_telemetry_divider(400, 1000, 1000, &g), 3);  // 2.5 rounds half up
    CHECK_EQ(g, 333);
    CHECK_EQ(commands_telemetry_divider(65535, 1000, 1000, &g), 1);
    CHECK_EQ(g, 1000);
}

TEST(telemetry_stream_and_content) {
    Bench b;
    MsgSetTelemetry t = {100, 0};
    SEND(b, encode_set_telemetry, t, 1);
    CHECK_EQ(answer().value, 100);
    t.ground_truth = 2;
    SEND(b, encode_set_telemetry, t, 2);
    check_nack(answer(), E_OUT_OF_RANGE, 1);
    MsgSetDuty d = {3, 0.25f, -0.5f};
    SEND(b, encode_set_duty, d, 3);
    answer();
    // 4 counts per tick on wheel 0, -2 on wheel 1, for 1 s.
    for (int i = 0; i < 1000; ++i) {
        b.raw[0] += 4;
        b.raw[1] -= 2;
        b.tick();
        if (i % 100 == 50) {
            b.frame(g_buf, encode_heartbeat((uint16_t)(100 + i), 0, g_buf, sizeof g_buf));
        }
    }
    const uint32_t t_last = b.now;
    b.ticks(10);  // wheels stopped: the last frame shows the final counts
    std::vector<MsgTelemetry> tel;
    for (const ProtoFrame& f : take_frames()) {
        MsgTelemetry m;
        if (decode_telemetry(f, &m)) {
            tel.push_back(m);
        }
    }
    CHECK_EQ(tel.size(), 101u);  // 100 Hz for 1.01 s, the first at the first tick
    MsgTelemetry m = tel[0];
    for (size_t i = 0; i < tel.size(); ++i) {
        CHECK_EQ(tel[i].tel_seq, i);
        if (i > 0) {
            CHECK_EQ(tel[i].t_us - tel[i - 1].t_us, 10000u);
        }
        if (tel[i].t_us <= t_last) {
            m = tel[i];  // the last frame while the wheels turned
        }
    }
    CHECK_EQ(tel.back().enc0, b.raw[0]);
    CHECK_EQ(tel.back().enc1, b.raw[1]);
    CHECK_NEAR(m.w0_rad_s, 4000.0 * 2.0 * M_PI / ECCB_ENCODER_CPR, 1e-3);
    CHECK_NEAR(m.w1_rad_s, -2000.0 * 2.0 * M_PI / ECCB_ENCODER_CPR, 1e-3);
    CHECK_EQ(m.sp0_rad_s, 0.0f);  // open loop
    CHECK_EQ(m.duty0_q15, 8192);   // round(0.25 * 32767)
    CHECK_EQ(m.duty1_q15, -16384);  // round(-0.5 * 32767) = -16383.5 -> away from zero
    CHECK_EQ(m.mode0, MODE_DUTY);
    CHECK_EQ(m.flags, 0);
    CHECK_EQ(m.overruns, 0);
    CHECK(m.loop_max_us > 0);
    // RESET_ENCODERS while the wheel turns: the count restarts from 0, the speed estimate
    // does not see a jump.
    for (int i = 0; i < 20; ++i) {
        b.raw[0] += 4;
        b.tick();
    }
    take_frames();
    MsgResetEncoders r = {1};
    SEND(b, encode_reset_encoders, r, 9);
    CHECK(!answer().nack);
    for (int i = 0; i < 10; ++i) {
        b.raw[0] += 4;
        b.tick();
        CHECK_NEAR(b.d.motion.w[0].est.w(default_scale().speed_scale), 4000.0 * 2.0 * M_PI / ECCB_ENCODER_CPR, 1e-3);
    }
    CHECK_EQ(b.d.count[0], 40);
    CHECK_EQ(b.d.count[1], b.raw[1]);
    CHECK_EQ(b.d.motion.w[0].angle.pos, 40);
    // Rate 0 stops it.
    t = {0, 0};
    SEND(b, encode_set_telemetry, t, 10);
    CHECK_EQ(answer().value, 0);
    b.ticks(100);
    CHECK_EQ(count(take_frames(), MSG_TELEMETRY), 0);
}

TEST(telemetry_flags_and_diagnostics) {
    Bench b;
    MsgSetTelemetry t = {1000, 0};
    SEND(b, encode_set_telemetry, t, 1);
    CHECK_EQ(answer().value, ECCB_MAX_TELEMETRY_HZ == 164 ? 142 : ECCB_MAX_TELEMETRY_HZ);
    b.link.rx_errors = 3;
    b.d.sched.finish(5000);  // an overrun
    b.d.estop.trigger_isr();
    b.ticks(7);
    std::vector<ProtoFrame> f = take_frames();
    MsgTelemetry m;
    CHECK(decode_telemetry(*find(f, MSG_TELEMETRY), &m));
    CHECK(m.flags & TF_ESTOP);
    CHECK(m.flags & TF_RX_ERROR);
    CHECK(m.flags & TF_CONTROL_OVERRUN);
    CHECK_EQ(m.rx_errors, 3);
    CHECK_EQ(m.overruns, 1);
    CHECK_EQ(m.loop_max_us, 5000);
    b.ticks(7);
    f = take_frames();
    CHECK(decode_telemetry(*find(f, MSG_TELEMETRY), &m));
    CHECK(!(m.flags & TF_RX_ERROR));  // "since the previous telemetry frame"
    CHECK(!(m.flags & TF_CONTROL_OVERRUN));
    CHECK_EQ(m.overruns, 1);  // cumulative
    CHECK_EQ(m.loop_max_us, 50);
}

TEST(telemetry_dropped_when_the_line_is_full_counts_in_tel_seq) {
    Bench b;
    MsgSetTelemetry t = {100, 0};
    SEND(b, encode_set_telemetry, t, 1);
    answer();
    b.ticks(10);
    g_tx_room = 60;  // room for a telemetry frame but not for it and an answer
    b.ticks(10);
    g_tx_room = 1000;
    b.ticks(10);
    std::vector<uint32_t> seqs;
    for (const ProtoFrame& f : take_frames()) {
        MsgTelemetry m;
        if (decode_telemetry(f, &m)) {
            seqs.push_back(m.tel_seq);
        }
    }
    CHECK_EQ(seqs.size(), 2u);
    CHECK_EQ(seqs[0], 0);
    CHECK_EQ(seqs[1], 2);  // the gap shows the host one lost frame
}

TEST(profiles_over_the_wire) {
    Bench b;
    MsgProfileBegin pb = {2, PK_DUTY_TIME, 2, 0, 0.0f};
    SEND(b, encode_profile_begin, pb, 1);
    check_nack(answer(), E_BAD_WHEEL, 0);
    pb = {0, 7, 2, 0, 0.0f};
    SEND(b, encode_profile_begin, pb, 2);
    check_nack(answer(), E_BAD_KIND, 0);
    pb = {0, PK_SPEED_ANGLE, 3, 0, 2.0f};
    SEND(b, encode_profile_begin, pb, 3);
    CHECK_EQ(answer().value, ECCB_MAX_PROFILE_POINTS);
    MsgProfileStart ps = {1};
    SEND(b, encode_profile_start, ps, 4);
    check_nack(answer(), E_PROFILE_INCOMPLETE, 0);
    MsgProfileData pd;
    pd.wheel = 0;
    pd.first_index = 0;
    pd.count = 3;
    pd.reserved = 0;
    const float xs[3] = {0.0f, 2.0f, 4.0f};
    const float ys[3] = {5.0f, 10.0f, 15.0f};
    for (int i = 0; i < 6; ++i) {
        pd.points[i].x = i < 3 ? xs[i] : 0.0f;
        pd.points[i].y = i < 3 ? ys[i] : 0.0f;
    }
    SEND(b, encode_profile_data, pd, 5);
    CHECK_EQ(answer().value, 3);
    ps.mask = 3;
    SEND(b, encode_profile_start, ps, 6);
    check_nack(answer(), E_PROFILE_INCOMPLETE, 0);  // wheel 1 has no table
    b.d.estop.trigger_isr();
    ps.mask = 1;
    SEND(b, encode_profile_start, ps, 7);
    check_nack(answer(), E_ESTOP_ACTIVE, 0);
    b.frame(g_buf, encode_clear_estop(8, 0, g_buf, sizeof g_buf));
    take_frames();
    SEND(b, encode_profile_start, ps, 9);
    CHECK(!answer().nack);
    // Phase-locked: the setpoint follows the wheel's angle. Angle 1.0 rad -> 7.5 rad/s.
    b.raw[0] = (int32_t)lround(1.0 * ECCB_ENCODER_CPR / (2.0 * M_PI));
    b.tick();
    const double a = b.d.motion.w[0].angle.rad(default_scale());
    CHECK_NEAR(b.d.motion.w[0].speed_setpoint(), 5.0 + 2.5 * a, 1e-3);
    CHECK_EQ(b.d.motion.w[0].mode, MODE_PROFILE);
    // The angle counts from the host's zero: after RESET_ENCODERS angle 0 -> 5 rad/s.
    MsgResetEncoders r = {1};
    SEND(b, encode_reset_encoders, r, 10);
    answer();
    b.tick();
    CHECK_NEAR(b.d.motion.w[0].speed_setpoint(), 5.0, 1e-4);
    // Ends after 2 s with PROFILE_DONE, then idle (no HOLD).
    for (int i = 0; i < 2100; ++i) {
        b.tick();
        if (i % 100 == 0) {
            b.frame(g_buf, encode_heartbeat((uint16_t)(1000 + i), 0, g_buf, sizeof g_buf));
        }
    }
    std::vector<ProtoFrame> f = take_frames();
    MsgEvent ev;
    CHECK(decode_event(*find(f, MSG_EVENT), &ev));
    CHECK_EQ(ev.event, EV_PROFILE_DONE);
    CHECK_EQ(ev.wheel, 0);
    CHECK_EQ(b.d.motion.w[0].mode, MODE_IDLE);
    // STOP aborts a running profile with PROFILE_ABORTED.
    SEND(b, encode_profile_start, ps, 11);
    answer();
    b.ticks(3);
    b.frame(g_buf, encode_stop(12, 0, g_buf, sizeof g_buf));
    f = take_frames();
    CHECK_EQ(count(f, MSG_ACK), 1);
    CHECK(decode_event(*find(f, MSG_EVENT), &ev));
    CHECK_EQ(ev.event, EV_PROFILE_ABORTED);
}
