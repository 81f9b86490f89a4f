// Host stand-ins and helpers (see support.h).
#include "support.h"

#include <string.h>

#include "check.h"

std::vector<uint8_t> g_tx;
uint16_t g_tx_room = 1000;

const uint8_t* blank_eeprom() {
    static uint8_t image[SETTINGS_IMAGE_SIZE];
    memset(image, 0xFF, sizeof image);
    return image;
}

const CountScale& default_scale() {
    static CountScale s;
    s.set(ECCB_ENCODER_CPR);
    return s;
}

uint16_t serial_tx_space() { return g_tx_room; }
void serial_write(const uint8_t* data, uint8_t n) { g_tx.insert(g_tx.end(), data, data + n); }

std::vector<ProtoFrame> take_frames() {
    std::vector<ProtoFrame> out;
    ProtoDecoder dec;
    for (uint8_t b : g_tx) {
        ProtoFrame f;
        if (dec.push(b, &f)) {
            out.push_back(f);
        }
    }
    g_tx.clear();
    return out;
}

void init_motion(Motion* mo, const int32_t raw[2]) {
    mo->init(raw);
    SettingsRecord r;
    settings_defaults(&r);
    mo->set_counts_per_rev(r.counts_per_rev);
    PidGains g;
    memcpy(&g, &r.kp0, sizeof g);
    mo->set_gains(0, g);
    mo->set_gains(1, g);
}

Bench::Bench() : Bench(blank_eeprom()) {}

Bench::Bench(const uint8_t* eeprom) {
    g_tx.clear();
    g_tx_room = 1000;
    device_init(&d, now, raw, 0, eeprom);
}

void Bench::frame(const uint8_t* bytes, size_t n) {
    ProtoDecoder dec;
    ProtoFrame f;
    for (size_t i = 0; i < n; ++i) {
        if (dec.push(bytes[i], &f)) {
            commands_handle(&d, f, now, raw);
            d.out.flush_events();
        }
    }
}

void Bench::tick() {
    now += 1000;
    if (d.sched.poll(now)) {
        device_tick(&d, now, raw, link);
        d.sched.finish(50);
        d.out.flush_events();
    }
}

const ProtoFrame* find(const std::vector<ProtoFrame>& v, uint8_t type) {
    for (const ProtoFrame& f : v) {
        if (f.type == type) {
            return &f;
        }
    }
    // Not there: a failed check, and a frame no decoder accepts (so the caller's decode_*
    // check fails too instead of crashing).
    static ProtoFrame none;
    none.type = 0xFF;
    none.len = 0;
    FAIL_AT("no frame of type 0x%02x among %u", type, (unsigned)v.size());
    return &none;
}

int count(const std::vector<ProtoFrame>& v, uint8_t type) {
    int n = 0;
    for (const ProtoFrame& f : v) {
        n += f.type == type;
    }
    return n;
}
