// The sync output (docs/protocol.md 3.1): its pattern, the edges it reports, enabling and
// disabling, through the device's tick and the codec as the sketch runs them.
#include <vector>

#include "check.h"
#include "support.h"

namespace {

uint8_t g_buf[PROTO_MAX_FRAME];

void set_sync(Bench& b, uint8_t enable, uint16_t seed, uint16_t seq) {
    MsgSetSync m = {enable, seed};
    b.frame(g_buf, encode_set_sync(m, seq, 0, g_buf, sizeof g_buf));
}

struct Edge {
    uint32_t t_us;
    uint16_t number;
};

// The EVENT(SYNC_EDGE)s among the frames sent since the last call, and the sketch's pin (the
// level it writes at the start of each tick) checked against them tick by tick.
struct Watch {
    std::vector<Edge> edges;
    std::vector<uint8_t> pin;  // the pin's level during each tick run by run()

    void run(Bench& b, int ticks) {
        for (int i = 0; i < ticks; ++i) {
            pin.push_back(b.d.sync.out);  // board_sync(g_dev.sync.out), then device_tick
            b.tick();
            CHECK_EQ(b.d.sync.pin, pin.back());
        }
        for (const ProtoFrame& f : take_frames()) {
            MsgEvent e;
            if (decode_event(f, &e) && e.event == EV_SYNC_EDGE) {
                CHECK_EQ(e.wheel, 0);
                edges.push_back({e.t_us, e.detail});
            }
        }
    }
};

// The spec's generator, written out independently of sync.h.
uint16_t ref_next(uint16_t x) {
    x ^= (uint16_t)(x << 7);
    x ^= (uint16_t)(x >> 9);
    x ^= (uint16_t)(x << 8);
    return x;
}

}  // namespace

TEST(sync_generator_has_the_full_period) {
    uint16_t x = 1;
    uint32_t n = 0;
    do {
        x = sync_next_state(x);
        CHECK(x != 0);
        ++n;
    } while (x != 1 && n < 70000);
    CHECK_EQ(n, 65535u);
}

TEST(sync_pattern_edges_and_telemetry_flag) {
    Bench b;
    Watch w;
    w.run(b, 10);
    CHECK_EQ(w.edges.size(), 0u);  // off after boot
    MsgSetTelemetry tel = {1000, 0};
    b.frame(g_buf, encode_set_telemetry(tel, 1, 0, g_buf, sizeof g_buf));
    take_frames();
    set_sync(b, 1, 0xBEEF, 2);
    const uint32_t command_us = b.now;
    std::vector<ProtoFrame> answers = take_frames();
    CHECK_EQ(count(answers, MSG_ACK), 1);
    // Count the telemetry frames' SYNC_LED flags against the pin while the pattern runs.
    uint32_t mismatched = 0;
    uint32_t on_frames = 0;
    uint32_t frames = 0;
    for (int i = 0; i < 3000; ++i) {
        const uint8_t level = b.d.sync.out;
        b.tick();
        for (const ProtoFrame& f : take_frames()) {
            MsgTelemetry t;
            MsgEvent e;
            if (decode_telemetry(f, &t)) {
                const bool lit = (t.flags & TF_SYNC_LED) != 0;
                mismatched += lit != (level != 0);
                on_frames += lit;
                ++frames;
            } else if (decode_event(f, &e) && e.event == EV_SYNC_EDGE) {
                w.edges.push_back({e.t_us, e.detail});
            }
        }
    }
    CHECK_EQ(mismatched, 0u);
    CHECK(frames > 400 && on_frames > frames / 3 && on_frames < 2 * frames / 3);
    // The first edge (number 0, on) at the second tick after the command, then the intervals
    // drawn from the seed, every edge numbered in turn.
    CHECK(w.edges.size() >= 20);
    CHECK_EQ(w.edges[0].number, 0);
    CHECK_EQ(w.edges[0].t_us, command_us + 2000);
    uint16_t x = 0xBEEF;
    for (size_t k = 1; k < w.edges.size(); ++k) {
        x = ref_next(x);
        CHECK_EQ(w.edges[k].number, k);
        CHECK_EQ(w.edges[k].t_us - w.edges[k - 1].t_us, 1000u * (50u + (x & 127u)));
    }
    NOTE("%u edges in 3 s, first at +%u us", (unsigned)w.edges.size(),
         (unsigned)(w.edges[0].t_us - command_us));
}

TEST(sync_disable_turns_it_off_with_one_last_edge) {
    Bench b;
    Watch w;
    set_sync(b, 1, 1, 1);
    take_frames();
    w.run(b, 2);  // edge 0: on
    CHECK_EQ(w.edges.size(), 1u);
    CHECK_EQ(b.d.sync.pin, 1);
    set_sync(b, 0, 0, 2);
    take_frames();
    w.run(b, 1000);
    CHECK_EQ(w.edges.size(), 2u);  // edge 1: off, at the next tick, and nothing after
    CHECK_EQ(w.edges[1].number, 1);
    CHECK_EQ(w.edges[1].t_us, w.edges[0].t_us + 1000);
    CHECK_EQ(b.d.sync.pin, 0);
    // Enabled again with seed 0: the numbering goes on (even = on), the generator where it was.
    set_sync(b, 1, 0, 3);
    take_frames();
    w.run(b, 2);
    CHECK_EQ(w.edges.size(), 3u);
    CHECK_EQ(w.edges[2].number, 2);
    CHECK_EQ(b.d.sync.pin, 1);
    // Disabled and enabled again before a tick: the level decided but not yet written never
    // shows, and no edge is reported for it.
    set_sync(b, 0, 0, 4);
    set_sync(b, 1, 0, 5);
    take_frames();
    w.run(b, 3);
    CHECK_EQ(w.edges.size(), 5u);  // off at the next tick, on again at the one after
    CHECK_EQ(w.edges[3].number, 3);
    CHECK_EQ(w.edges[4].number, 4);
}

TEST(sync_runs_through_stop_estop_and_host_timeout) {
    Bench b;
    Watch w;
    set_sync(b, 1, 7, 1);
    b.frame(g_buf, encode_estop(2, 0, g_buf, sizeof g_buf));
    b.frame(g_buf, encode_stop(3, 0, g_buf, sizeof g_buf));
    take_frames();
    w.run(b, 1500);  // the host falls silent: the watchdog trips at 500 ms
    CHECK(b.d.host_wd.tripped);
    CHECK(w.edges.size() >= 9);
    for (size_t k = 0; k < w.edges.size(); ++k) {
        CHECK_EQ(w.edges[k].number, k);
    }
}

TEST(sync_refuses_a_bad_enable) {
    Bench b;
    set_sync(b, 2, 0, 9);
    const std::vector<ProtoFrame> frames = take_frames();
    const ProtoFrame* f = find(frames, MSG_NACK);
    MsgNack n;
    CHECK(decode_nack(*f, &n));
    CHECK_EQ(n.error, E_OUT_OF_RANGE);
    CHECK_EQ(n.detail, 0);
    CHECK_EQ(b.d.sync.countdown, 0);
}
