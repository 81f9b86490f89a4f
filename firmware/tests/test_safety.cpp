// Host watchdog timing, the emergency-stop latch, boot state and the hardware-watchdog flag.
#include "check.h"
#include "support.h"

namespace {

uint16_t g_seq = 100;

void heartbeat(Bench& b) {
    uint8_t buf[PROTO_MAX_FRAME];
    b.frame(buf, encode_heartbeat(g_seq++, 0, buf, sizeof buf));
}

void set_duty(Bench& b, uint8_t mask, float d0, float d1) {
    MsgSetDuty m = {mask, d0, d1};
    uint8_t buf[PROTO_MAX_FRAME];
    b.frame(buf, encode_set_duty(m, g_seq++, 0, buf, sizeof buf));
}

void empty(Bench& b, uint8_t type) {
    uint8_t buf[PROTO_MAX_FRAME];
    b.frame(buf, encode_empty(type, g_seq++, 0, buf, sizeof buf));
}

// Runs ticks until HOST_TIMEOUT trips; returns the time of the tripping tick (us), or 0.
uint32_t ticks_until_trip(Bench& b, int max_ticks) {
    for (int i = 0; i < max_ticks; ++i) {
        const bool before = b.d.host_wd.tripped;
        b.tick();
        if (!before && b.d.host_wd.tripped) {
            return b.now;
        }
    }
    return 0;
}

}  // namespace

TEST(boot_state_motors_off_watchdog_unarmed) {
    Bench b;
    b.ticks(2000);  // 2 s with no host at all
    CHECK_EQ(b.d.motion.w[0].mode, MODE_IDLE);
    CHECK_EQ(b.d.motion.w[0].duty_out, 0.0f);
    CHECK_EQ(b.d.motion.w[1].duty_out, 0.0f);
    CHECK(!b.d.host_wd.tripped);  // armed only by the first valid frame
    CHECK_EQ(count(take_frames(), MSG_EVENT), 0);
}

TEST(host_watchdog_trips_at_timeout_not_before) {
    // The frame arrives at an odd time between ticks; the trip must come at the first tick at
    // or after frame + 500 ms: never before, at most one tick (1 ms) after.
    Bench b;
    b.ticks(10);
    b.now += 437;
    const uint32_t t_frame = b.now;
    set_duty(b, 3, 0.4f, -0.4f);
    take_frames();
    const uint32_t t_trip = ticks_until_trip(b, 2000);
    NOTE("frame at %u us, trip at %u us", t_frame, t_trip);
    CHECK(t_trip >= t_frame + 500000u);
    CHECK(t_trip < t_frame + 500000u + ECCB_CONTROL_PERIOD_US);
    // Motors off, profile-free idle, one EVENT(HOST_TIMEOUT).
    CHECK_EQ(b.d.motion.w[0].mode, MODE_IDLE);
    CHECK_EQ(b.d.motion.w[0].duty_out, 0.0f);
    const std::vector<ProtoFrame> f = take_frames();
    CHECK_EQ(count(f, MSG_EVENT), 1);
    MsgEvent ev;
    CHECK(decode_event(*find(f, MSG_EVENT), &ev));
    CHECK_EQ(ev.event, EV_HOST_TIMEOUT);
    CHECK_EQ(ev.t_us, t_trip);
    // Trips once per silence; the flag stays until the next valid frame; motors stay off.
    b.ticks(1000);
    CHECK_EQ(count(take_frames(), MSG_EVENT), 0);
    CHECK(b.d.host_wd.tripped);
    heartbeat(b);
    CHECK(!b.d.host_wd.tripped);
    CHECK_EQ(b.d.motion.w[0].mode, MODE_IDLE);
}

TEST(host_watchdog_kept_alive_by_heartbeats) {
    Bench b;
    heartbeat(b);
    for (int i = 0; i < 40; ++i) {  // every 125 ms = timeout / 4, for 5 s
        b.ticks(125);
        heartbeat(b);
    }
    CHECK(!b.d.host_wd.tripped);
}

TEST(host_watchdog_configurable) {
    Bench b;
    MsgSetWatchdog m = {50};
    uint8_t buf[PROTO_MAX_FRAME];
    const uint32_t t_frame = b.now;
    b.frame(buf, encode_set_watchdog(m, 7, 0, buf, sizeof buf));
    const uint32_t t_trip = ticks_until_trip(b, 200);
    CHECK(t_trip >= t_frame + 50000u && t_trip < t_frame + 51000u);
    m.timeout_ms = 49;
    b.frame(buf, encode_set_watchdog(m, 8, 0, buf, sizeof buf));
    m.timeout_ms = 10001;
    b.frame(buf, encode_set_watchdog(m, 9, 0, buf, sizeof buf));
    int nacks = 0;
    for (const ProtoFrame& f : take_frames()) {
        MsgNack n;
        if (decode_nack(f, &n)) {
            CHECK_EQ(n.error, E_OUT_OF_RANGE);
            CHECK_EQ(n.detail, 0);
            ++nacks;
        }
    }
    CHECK_EQ(nacks, 2);
    CHECK_EQ(b.d.host_wd.timeout_ms(), 50);
}

TEST(estop_latch_refuses_motion_until_cleared) {
    Bench b;
    set_duty(b, 1, 0.5f, 0.0f);
    b.ticks(5);
    CHECK_EQ(b.d.motion.w[0].duty_out, 0.5f);
    take_frames();
    // The receive interrupt's path: latch set before the parser sees the frame.
    b.d.estop.trigger_isr();
    CHECK(b.d.estop.is_latched());
    empty(b, MSG_ESTOP);
    std::vector<ProtoFrame> f = take_frames();
    CHECK_EQ(count(f, MSG_ACK), 1);
    CHECK_EQ(count(f, MSG_EVENT), 1);  // one EVENT(ESTOP), however many paths saw it
    b.tick();
    CHECK_EQ(b.d.motion.w[0].mode, MODE_IDLE);
    CHECK_EQ(b.d.motion.w[0].duty_out, 0.0f);
    set_duty(b, 1, 0.5f, 0.0f);
    f = take_frames();
    MsgNack n;
    CHECK(decode_nack(*find(f, MSG_NACK), &n));
    CHECK_EQ(n.error, E_ESTOP_ACTIVE);
    empty(b, MSG_STOP);  // always accepted
    CHECK_EQ(count(take_frames(), MSG_ACK), 1);
    b.ticks(3000);  // holds for any time (the host watchdog trips meanwhile)
    CHECK(b.d.estop.is_latched());
    take_frames();
    empty(b, MSG_CLEAR_ESTOP);
    f = take_frames();
    MsgEvent ev;
    CHECK(decode_event(*find(f, MSG_EVENT), &ev));
    CHECK_EQ(ev.event, EV_ESTOP_CLEARED);
    CHECK(!b.d.estop.is_latched());
    b.ticks(5);
    CHECK_EQ(b.d.motion.w[0].duty_out, 0.0f);  // motors stay off until commanded
    set_duty(b, 1, 0.5f, 0.0f);
    b.ticks(2);
    CHECK_EQ(b.d.motion.w[0].duty_out, 0.5f);
}

TEST(estop_isr_hit_during_clear_is_not_lost) {
    EstopLatch e;
    e.init();
    e.trigger_isr();
    CHECK(e.take_new());
    CHECK(!e.take_new());
    CHECK(e.clear());
    CHECK(!e.is_latched());
    CHECK(!e.clear());
    // An ESTOP that arrives after clear() read the counter stays latched.
    e.trigger_isr();
    CHECK(e.is_latched());
    CHECK(e.take_new());
}

TEST(hardware_watchdog_reset_flag_until_hello) {
    Bench b;
    device_init(&b.d, 0, b.raw, 0x08, blank_eeprom());  // MCUSR with WDRF
    device_boot_event(&b.d, 0);
    MsgSetTelemetry t = {100, 0};
    uint8_t buf[PROTO_MAX_FRAME];
    b.frame(buf, encode_set_telemetry(t, 1, 0, buf, sizeof buf));
    b.ticks(20);
    std::vector<ProtoFrame> f = take_frames();
    MsgEvent ev;
    CHECK(decode_event(*find(f, MSG_EVENT), &ev));
    CHECK_EQ(ev.event, EV_BOOT);
    CHECK_EQ(ev.detail, 0x08);
    MsgTelemetry tel;
    CHECK(decode_telemetry(*find(f, MSG_TELEMETRY), &tel));
    CHECK(tel.flags & TF_MCU_WATCHDOG_RESET);
    MsgHello h = {PROTOCOL_VERSION, SCHEMA_HASH};
    b.frame(buf, encode_hello(h, 2, 0, buf, sizeof buf));
    take_frames();
    b.ticks(20);
    f = take_frames();
    CHECK(decode_telemetry(*find(f, MSG_TELEMETRY), &tel));
    CHECK(!(tel.flags & TF_MCU_WATCHDOG_RESET));
}
