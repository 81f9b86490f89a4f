// The virtual device's firmware run natively: the sketch's own logic, its loop() and its board.
//
// sim_backend/device/native_device.py builds this file with g++ together with the sketch's
// plain-C++ files (control, profile, motion, report, device, commands, sync, settings and the
// codec: those that firmware/tests and tests/cpp_sim/device_replay.cpp compile) into a shared
// library and drives it
// through ctypes. What the sketch's hardware files do on the board is done here as the Python
// port's board does it (sim_backend/device/core.py, the reference, which this file mirrors call
// for call): the UART's receive interrupt with its ESTOP shadow, the 64-byte receive ring of a
// stalled main loop, the transmit ring whose free space decides whether telemetry goes out, the
// encoders (counts of the true wheel angles, folded with the settings' polarity), the motors
// (8-bit PWM, reversed as the settings say, off while latched), the sync LED, the EEPROM (the
// Python Eeprom's bytes, written a byte per 4 ticks as there), and the simulator's GROUND_TRUTH
// frame after each telemetry frame.
//
// Ticks run in batches (vb_run): with the planar model's engine in C bound to the board
// (vb_bind_engine), a batch runs firmware and physics without returning to Python, until a host
// byte is due (the caller's n), the caller wants to see output, or the model stops. The line to the
// host is followed as its Python model (transports/link.py, Wire) would: a frame written at link
// time t queues behind the bytes before it, and what is still queued is the ring's fill.
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "commands.h"
#include "device.h"
#include "native_hooks.h"
#include "protocol.h"
#include "report.h"
#include "settings.h"

extern "C" {

typedef int (*EngineAdvance)(void* run, double dt);
typedef int (*EngineForces)(void* run, double* out);

// Shared with Python (native_device.py: VbIo, field for field). Inputs are set before a call,
// outputs read after it.
struct VbIo {
    // -- inputs
    double phi[2];          // wheel angles of a body Python advances (unbound engine)
    double truth[11];       // ground truth of such a body for the next tick (truth_wanted)
    int32_t truth_contact;
    int32_t backlog;        // vb_feed / fixed mode: bytes still queued in the transmit ring
    int32_t line_mode;      // vb_run: 0 the backlog above (one tick), 1 from tx_free_s
    int32_t stop_on_output; // vb_run: stop after the first tick that sent something
    double tx_free_s;       // link time at which the transmitter has sent what it was given
    double byte_s;          // link time per byte on the line
    double tick_s;          // link time per tick
    int64_t link_tick;      // the link's tick number of the next tick (advanced by vb_run)
    int64_t budget;         // the engine's step budget per tick
    // -- outputs
    double motor_duty[2];   // what the H-bridges apply
    uint64_t ticks;         // control ticks since boot
    uint64_t rx_overflows;  // bytes lost to a full receive ring
    uint64_t frames_received;
    uint8_t* out;           // bytes sent and not yet taken (Python sets out_len to 0 after)
    uint32_t out_len;
    uint32_t n_pieces;      // vb_run: output per tick, [piece_tick[i], up to piece_end[i]]
    int64_t* piece_tick;
    uint32_t* piece_end;
    int32_t engine_error;   // the bound engine's error code once it stopped (0 while it runs)
    int32_t truth_wanted;   // the next tick sends telemetry and ground truth
    int32_t truth_error;    // the bound engine could not give the forces for ground truth
    int32_t alert;          // set with either of the two above, a sync edge or an EEPROM write
                            // (Python clears it)
    int32_t estop_latched;
    int32_t sync_led;       // the sync LED's level since the start of the last tick
    uint32_t n_edges;       // its edges since Python last took them: edge_tick[i], edge_level[i]
    int64_t* edge_tick;     // the tick (since boot) at whose start the edge was
    uint8_t* edge_level;    // the level after it
    int32_t eeprom_written; // bytes of the EEPROM changed since Python last looked
    int32_t eeprom_busy;    // ticks the write in progress keeps the EEPROM busy
};

}  // extern "C"

namespace {

const uint16_t RX_RING_BYTES = ECCB_RX_RING;
const uint32_t PIECES_CAP = 4096;
const uint32_t EDGES_CAP = 4096;
const int32_t EEPROM_WRITE_TICKS = 4;  // eeprom.py WRITE_TICKS: 3.4 ms a byte
const uint32_t OUT_SOFT_CAP = 1u << 16;  // a batch stops beyond this much output
const double TAU = 2.0 * M_PI;
const uint8_t ESTOP_COBS_BYTES = PROTO_MIN_RAW + 1;

struct Engine {
    EngineAdvance advance;
    EngineForces forces;
    char* run;
    size_t off_req_duty1, off_req_duty2, off_req_budget, off_y, off_mode;
    int32_t contact_of_mode[3];
};

struct Board {
    VbIo io;
    Device dev;
    ProtoDecoder dec;
    // identity and build
    uint32_t baud;
    uint8_t board_id;
    uint32_t capabilities;
    uint16_t max_tel_hz;
    uint16_t max_tel_hz_gt;
    uint16_t tx_ring_bytes;
    uint32_t rx_drain_ticks;
    uint16_t boot_cause;
    int32_t cpr;
    bool measure;
    // the receive interrupt's shadow: bytes since the last delimiter (counted up to 8)
    uint8_t shadow[ESTOP_COBS_BYTES];
    uint8_t shadow_len;
    uint32_t unknown_seen;
    uint8_t rx_ring[RX_RING_BYTES];
    uint16_t rx_n;
    bool ground_truth;
    int64_t wiring[ECCB_N_WHEELS];  // the encoders' counts of the true angles at the last read
    uint32_t raw[ECCB_N_WHEELS];    // the raw counts (encoders_read's), wrapping
    uint8_t* eeprom;                // the EEPROM's bytes (Python's Eeprom.data)
    uint32_t tick_t_us;  // the current tick's time, for GROUND_TRUTH
    double line_t_s;     // the link time whose backlog the ring holds (vb_run)
    uint32_t drained;    // out[0:drained] belongs to pieces already made (vb_run)
    uint32_t out_cap;
    bool bound;
    bool engine_stopped;
    Engine engine;
};

thread_local Board* g_b = nullptr;

void out_append(Board* b, const uint8_t* data, size_t n) {
    VbIo& io = b->io;
    if (io.out_len + n > b->out_cap) {
        uint32_t cap = b->out_cap;
        while (io.out_len + n > cap) {
            cap *= 2;
        }
        io.out = (uint8_t*)realloc(io.out, cap);
        b->out_cap = cap;
    }
    memcpy(io.out + io.out_len, data, n);
    io.out_len += (uint32_t)n;
}

int32_t backlog_now(const Board* b) {
    const VbIo& io = b->io;
    if (io.line_mode == 0) {
        return io.backlog;
    }
    // Wire.backlog(t): the bytes handed to the transmitter and not yet sent by t.
    if (io.tx_free_s <= b->line_t_s) {
        return 0;
    }
    return (int32_t)ceil((io.tx_free_s - b->line_t_s) / io.byte_s - 1e-9);
}

// --------------------------------------------------------------------------- the hardware

// The encoders' counts of the true wheel angles: floor(phi / 2pi * cpr) (core.py _wiring).
void wiring(const Board* b, int64_t out[ECCB_N_WHEELS]) {
    double phi[2];
    if (b->bound) {
        const double* y = (const double*)(b->engine.run + b->engine.off_y);
        phi[0] = y[6];
        phi[1] = y[8];
    } else {
        phi[0] = b->io.phi[0];
        phi[1] = b->io.phi[1];
    }
    for (int i = 0; i < 2; ++i) {
        const double c = floor(phi[i] / TAU * (double)b->cpr);
        // beyond 2^62 counts (never, in a model that runs) the wheel is taken as still
        out[i] = fabs(c) < 4.6e18 ? (int64_t)c : b->wiring[i];
    }
}

// encoders_read: the counts since the last read added to the raw counts, subtracted for a wheel
// whose settings reverse it (firmware/encoders.py Encoders.read).
void read_raw(Board* b, int32_t raw[ECCB_N_WHEELS]) {
    int64_t w[ECCB_N_WHEELS];
    wiring(b, w);
    const uint8_t* reverse = &b->dev.settings.enc0_reverse;
    for (int i = 0; i < 2; ++i) {
        const uint32_t delta = (uint32_t)(uint64_t)(w[i] - b->wiring[i]);
        b->raw[i] = reverse[i] ? b->raw[i] - delta : b->raw[i] + delta;
        b->wiring[i] = w[i];
        raw[i] = (int32_t)b->raw[i];
    }
}

// to_pwm (firmware/motors.py motor_duty): the signed fraction of full drive for duty d.
double pwm_duty(float d, uint8_t reverse) {
    const uint8_t pwm = eccb_pwm8(d);
    if (pwm == 0) {
        return 0.0;
    }
    return (eccb_lt0(d) != (reverse != 0)) ? -(double)pwm / 255.0 : (double)pwm / 255.0;
}

void motors_apply(Board* b) {
    if (b->dev.estop.is_latched()) {
        b->io.motor_duty[0] = 0.0;
        b->io.motor_duty[1] = 0.0;
        return;
    }
    const uint8_t* reverse = &b->dev.settings.motor0_reverse;
    b->io.motor_duty[0] = pwm_duty(b->dev.motion.w[0].duty_out, reverse[0]);
    b->io.motor_duty[1] = pwm_duty(b->dev.motion.w[1].duty_out, reverse[1]);
}

// The receive interrupt: an ESTOP frame cuts the motors at its delimiter, whatever the ring does.
void isr_scan(Board* b, const uint8_t* data, size_t n) {
    for (size_t i = 0; i < n; ++i) {
        const uint8_t c = data[i];
        if (c == 0) {
            if (b->shadow_len == ESTOP_COBS_BYTES &&
                proto_is_estop_frame(b->shadow, ESTOP_COBS_BYTES)) {
                b->dev.estop.trigger_isr();
                b->io.motor_duty[0] = 0.0;  // motors_kill_from_isr
                b->io.motor_duty[1] = 0.0;
            }
            b->shadow_len = 0;
        } else if (b->shadow_len <= ESTOP_COBS_BYTES) {
            if (b->shadow_len < ESTOP_COBS_BYTES) {
                b->shadow[b->shadow_len] = c;
            }
            ++b->shadow_len;
        }
    }
}

uint32_t now_us(const Board* b) { return (uint32_t)(b->io.ticks * ECCB_CONTROL_PERIOD_US); }

// The main loop's pass over received bytes: every frame in them to commands_handle.
void parse(Board* b, const uint8_t* data, size_t n) {
    ProtoFrame frames[RX_RING_BYTES / ESTOP_COBS_BYTES + 1];
    size_t n_frames = 0;
    ProtoFrame f;
    for (size_t i = 0; i < n; ++i) {
        if (b->dec.push(data[i], &f) && n_frames < sizeof frames / sizeof frames[0]) {
            frames[n_frames++] = f;
        }
    }
    const uint32_t t_us = now_us(b);
    if (b->dec.unknown_type != b->unknown_seen) {
        // CRC-correct frames of an unknown type still feed the host watchdog (the sketch)
        b->unknown_seen = b->dec.unknown_type;
        b->dev.host_wd.feed(t_us);
    }
    if (n_frames == 0) {
        return;
    }
    int32_t raw[ECCB_N_WHEELS];
    read_raw(b, raw);
    for (size_t i = 0; i < n_frames; ++i) {
        ++b->io.frames_received;
        commands_handle(&b->dev, frames[i], t_us, raw);
        device_service_estop(&b->dev, t_us);
        b->dev.out.flush_events();
    }
}

// --------------------------------------------------------------------------- ground truth

void send_ground_truth(Board* b) {
    double v[11];
    int32_t contact;
    if (b->bound) {
        const Engine& e = b->engine;
        const double* y = (const double*)(e.run + e.off_y);
        const int32_t mode = *(const int32_t*)(e.run + e.off_mode);
        double normal = NAN, fx = NAN, fy = NAN;
        if (!b->engine_stopped) {
            double out[6];
            if (e.forces(e.run, out) != 0) {
                b->io.truth_error = 1;
                b->io.alert = 1;
            } else {
                // PlanarRig.contact_forces: the four normals summed left to right, the friction
                // turned from body to world axes
                normal = out[0] + out[1] + out[2] + out[3];
                const double c = cos(y[2]);
                const double s = sin(y[2]);
                fx = c * out[4] - s * out[5];
                fy = s * out[4] + c * out[5];
            }
        }
        const double w[11] = {y[0], y[1], y[2], y[3], y[4], y[5], normal, fx, fy, y[6], y[8]};
        memcpy(v, w, sizeof v);
        contact = mode >= 0 && mode < 3 ? e.contact_of_mode[mode] : 0;
    } else {
        memcpy(v, b->io.truth, sizeof v);
        contact = b->io.truth_contact;
    }
    MsgGroundTruth m;
    m.t_us = b->tick_t_us;
    m.x_m = (float)v[0];
    m.y_m = (float)v[1];
    m.theta_rad = (float)v[2];
    m.vx_m_s = (float)v[3];
    m.vy_m_s = (float)v[4];
    m.wz_rad_s = (float)v[5];
    m.normal_n = (float)v[6];
    m.friction_x_n = (float)v[7];
    m.friction_y_n = (float)v[8];
    m.phi0_rad = (float)v[9];
    m.phi1_rad = (float)v[10];
    m.contact = (uint8_t)contact;
    m.sync_led = b->dev.sync.pin;
    m.reserved2 = 0;
    // The telemetry frame took tx_seq (the Reporter counts it when this write returns): this frame
    // is the next one, and the Reporter's count moves past it.
    uint8_t buf[PROTO_MAX_FRAME];
    const size_t n =
        encode_ground_truth(m, (uint16_t)(b->dev.out.tx_seq + 1u), 0, buf, sizeof buf);
    out_append(b, buf, n);
    ++b->dev.out.tx_seq;
}

bool is_telemetry_frame(const uint8_t* data, uint8_t n) {
    // COBS keeps the type (raw byte 0) at byte 1 unless it is 0, which TELEMETRY's is not
    return n == proto_wire_size(PL_TELEMETRY) && data[0] != 1 && data[1] == MSG_TELEMETRY;
}

// --------------------------------------------------------------------------- one control tick

int64_t monotonic_ns() {
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

// The sketch's first act in a tick: the sync output's level to its pin (core.py _write_sync_led).
void write_sync_led(Board* b) {
    VbIo& io = b->io;
    const int32_t level = b->dev.sync.out != 0 ? 1 : 0;
    if (level != io.sync_led) {
        io.sync_led = level;
        if (io.n_edges < EDGES_CAP) {
            io.edge_tick[io.n_edges] = (int64_t)io.ticks;
            io.edge_level[io.n_edges] = (uint8_t)level;
            ++io.n_edges;
            io.alert = 1;
        }
    }
}

// storage_service, then the EEPROM's tick (firmware/storage.py, eeprom.py Eeprom.tick).
void storage_service(Board* b, uint32_t t_us) {
    VbIo& io = b->io;
    if (b->dev.settings_out.busy() && io.eeprom_busy == 0) {
        uint8_t addr;
        uint8_t value;
        if (device_settings_write(&b->dev, t_us, &addr, &value) && b->eeprom[addr] != value) {
            b->eeprom[addr] = value;  // eeprom_update_byte: only a changed byte is written
            io.eeprom_busy = EEPROM_WRITE_TICKS;
            ++io.eeprom_written;
            io.alert = 1;
        }
    }
    if (io.eeprom_busy != 0) {
        --io.eeprom_busy;
    }
}

// One tick of loop() (core.py VirtualDevice.step), the physics of a bound engine after it.
void tick(Board* b) {
    VbIo& io = b->io;
    Device* d = &b->dev;
    const int64_t t0 = b->measure ? monotonic_ns() : 0;
    const uint32_t t_us = now_us(b);
    b->tick_t_us = t_us;
    LinkStats link;
    link.rx_errors = (uint16_t)b->dec.errors();
    link.rx_overflows = (uint16_t)io.rx_overflows;
    int32_t raw[ECCB_N_WHEELS];
    read_raw(b, raw);
    write_sync_led(b);
    device_tick(d, t_us, raw, link);
    motors_apply(b);
    if (b->measure) {
        d->sched.finish((uint32_t)((monotonic_ns() - t0) / 1000));
    }
    if (b->rx_drain_ticks != 0 && io.ticks % b->rx_drain_ticks == 0 && b->rx_n != 0) {
        uint8_t data[RX_RING_BYTES];  // a stalled main loop finally reads its receive ring
        const uint16_t n = b->rx_n;
        memcpy(data, b->rx_ring, n);
        b->rx_n = 0;
        parse(b, data, n);
    }
    device_service_estop(d, t_us);
    storage_service(b, t_us);
    if (d->out.events.count != 0) {
        d->out.flush_events();
    }
    if (b->bound && !b->engine_stopped) {
        // PlanarBody.advance: the applied duties held over the tick, the step budget; the
        // engine's requests are put back so that its own caller finds them as it left them
        Engine& e = b->engine;
        double* d1 = (double*)(e.run + e.off_req_duty1);
        double* d2 = (double*)(e.run + e.off_req_duty2);
        int64_t* budget = (int64_t*)(e.run + e.off_req_budget);
        const double k1 = *d1, k2 = *d2;
        const int64_t kb = *budget;
        *d1 = io.motor_duty[0];
        *d2 = io.motor_duty[1];
        *budget = io.budget;
        const int code = e.advance(e.run, 1.0 / ECCB_CONTROL_RATE_HZ);
        *d1 = k1;
        *d2 = k2;
        *budget = kb;
        if (code != 0) {
            b->engine_stopped = true;
            io.engine_error = code;
            io.alert = 1;
        }
    }
    ++io.ticks;
}

void publish(Board* b) {
    b->io.estop_latched = b->dev.estop.is_latched() ? 1 : 0;
    b->io.truth_wanted =
        b->ground_truth && !b->bound && device_telemetry_due(&b->dev) ? 1 : 0;
}

}  // namespace

// --------------------------------------------------------------------------- the sketch's hooks

uint16_t serial_tx_space() {
    Board* b = g_b;
    const int32_t free = (int32_t)b->tx_ring_bytes - backlog_now(b) -
                         (int32_t)(b->io.out_len - b->drained);
    return free < 0 ? 0 : (uint16_t)free;  // below 0 (answers never wait) no frame fits either
}

void serial_write(const uint8_t* data, uint8_t n) {
    Board* b = g_b;
    out_append(b, data, n);
    if (b->ground_truth && is_telemetry_frame(data, n)) {
        send_ground_truth(b);
    }
}

uint32_t eccb_host_baud() { return g_b->baud; }
uint8_t eccb_host_board() { return g_b->board_id; }
uint32_t eccb_host_capabilities() { return g_b->capabilities; }

uint16_t eccb_host_telemetry_cap(uint8_t ground_truth) {
    g_b->ground_truth = ground_truth == 1;
    return g_b->ground_truth ? g_b->max_tel_hz_gt : g_b->max_tel_hz;
}

// --------------------------------------------------------------------------- the API

extern "C" {

// The board's build (native_device.py: VbConfig).
struct VbConfig {
    uint32_t baud;
    uint32_t capabilities;
    uint32_t rx_drain_ticks;
    int32_t cpr;
    uint16_t board;
    uint16_t max_tel_hz_gt;
    uint16_t tx_ring_bytes;
    uint16_t boot_cause;
    int32_t measure;
};

size_t vb_io_size() { return sizeof(VbIo); }

void* vb_new(const VbConfig* cfg) {
    Board* b = (Board*)calloc(1, sizeof(Board));
    b->baud = cfg->baud;
    b->board_id = (uint8_t)cfg->board;
    b->capabilities = cfg->capabilities;
    g_b = b;
    b->max_tel_hz = ECCB_MAX_TELEMETRY_HZ;  // of ECCB_BAUD, which is eccb_host_baud()
    b->max_tel_hz_gt = cfg->max_tel_hz_gt;
    b->tx_ring_bytes = cfg->tx_ring_bytes;
    b->rx_drain_ticks = cfg->rx_drain_ticks;
    b->boot_cause = cfg->boot_cause;
    b->cpr = cfg->cpr;
    b->measure = cfg->measure != 0;
    b->out_cap = 4096;
    b->io.out = (uint8_t*)malloc(b->out_cap);
    b->io.piece_tick = (int64_t*)malloc(PIECES_CAP * sizeof(int64_t));
    b->io.piece_end = (uint32_t*)malloc(PIECES_CAP * sizeof(uint32_t));
    b->io.edge_tick = (int64_t*)malloc(EDGES_CAP * sizeof(int64_t));
    b->io.edge_level = (uint8_t*)malloc(EDGES_CAP);
    b->io.tick_s = 1.0 / ECCB_CONTROL_RATE_HZ;
    b->io.tx_free_s = -INFINITY;
    b->io.byte_s = 10.0 / cfg->baud;
    b->io.budget = -1;
    return b;
}

void vb_free(void* p) {
    Board* b = (Board*)p;
    if (b != nullptr) {
        free(b->io.out);
        free(b->io.piece_tick);
        free(b->io.piece_end);
        free(b->io.edge_tick);
        free(b->io.edge_level);
        free(b);
    }
}

VbIo* vb_io(void* p) { return &((Board*)p)->io; }

// The planar engine's run (planar_native.c's PlanarRun, located by its fields' offsets) advances
// with the board: the physics of every tick in C.
void vb_bind_engine(void* p, EngineAdvance advance, EngineForces forces, void* run,
                    const size_t* offsets, const int32_t* contact_of_mode) {
    Board* b = (Board*)p;
    Engine& e = b->engine;
    e.advance = advance;
    e.forces = forces;
    e.run = (char*)run;
    e.off_req_duty1 = offsets[0];
    e.off_req_duty2 = offsets[1];
    e.off_req_budget = offsets[2];
    e.off_y = offsets[3];
    e.off_mode = offsets[4];
    memcpy(e.contact_of_mode, contact_of_mode, sizeof e.contact_of_mode);
    b->bound = true;
}

// setup(): encoders read (no polarity yet), the EEPROM's settings read, device_init, EVENT(BOOT)
// queued and sent. `eeprom` is the EEPROM's bytes, kept by Python (written in place).
void vb_boot(void* p, uint8_t* eeprom) {
    Board* b = (Board*)p;
    g_b = b;
    b->eeprom = eeprom;
    int64_t w[ECCB_N_WHEELS];
    wiring(b, w);
    for (int i = 0; i < 2; ++i) {  // encoders_init: the raw counts start where the wiring's are
        b->wiring[i] = w[i];
        b->raw[i] = (uint32_t)(uint64_t)w[i];
    }
    int32_t raw[ECCB_N_WHEELS];
    read_raw(b, raw);
    device_init(&b->dev, 0, raw, b->boot_cause, eeprom);
    b->dec.reset();
    device_boot_event(&b->dev, 0);
    b->dev.out.flush_events();
    publish(b);
}

// Bytes arriving at the UART now, between two ticks (core.py VirtualDevice.feed).
void vb_feed(void* p, const uint8_t* data, size_t n) {
    Board* b = (Board*)p;
    g_b = b;
    b->drained = 0;
    const int32_t mode = b->io.line_mode;
    b->io.line_mode = 0;  // the caller's backlog, constant over the call
    if (b->rx_drain_ticks == 0) {
        // The main loop keeps up with the line: the interrupt's shadow and the parser alternate
        // frame by frame.
        size_t start = 0;
        while (start < n) {
            const uint8_t* z = (const uint8_t*)memchr(data + start, 0, n - start);
            const size_t end = z == nullptr ? n : (size_t)(z - data) + 1;
            isr_scan(b, data + start, end - start);
            parse(b, data + start, end - start);
            start = end;
        }
    } else {
        isr_scan(b, data, n);
        const size_t room = RX_RING_BYTES - b->rx_n;
        if (n > room) {
            b->io.rx_overflows += n - room;
            n = room;
        }
        memcpy(b->rx_ring + b->rx_n, data, n);
        b->rx_n = (uint16_t)(b->rx_n + n);
    }
    b->io.line_mode = mode;
    publish(b);
}

// Up to n ticks, the first at the link's tick io.link_tick. Output goes to io.out, in pieces of
// one tick each (the tick's link number, the end of its bytes); with io.line_mode 1 the line to
// the host is followed, on the assumption that the caller puts every byte on it (no drops). Stops
// early after a tick that sent something when io.stop_on_output is set, and after a tick whose
// physics stopped (io.engine_error). Returns the ticks run.
int vb_run(void* p, int n) {
    Board* b = (Board*)p;
    g_b = b;
    VbIo& io = b->io;
    b->drained = 0;
    if (io.n_pieces != 0) {
        b->drained = io.piece_end[io.n_pieces - 1];
    }
    if (io.n_pieces >= PIECES_CAP) {
        return 0;  // the caller takes the pieces first
    }
    int ran = 0;
    while (ran < n) {
        b->line_t_s = (double)io.link_tick * io.tick_s;
        const int32_t was_error = io.engine_error;
        tick(b);
        ++ran;
        const int64_t this_tick = io.link_tick++;
        const uint32_t len = io.out_len - b->drained;
        if (len != 0) {
            io.piece_tick[io.n_pieces] = this_tick;
            io.piece_end[io.n_pieces] = io.out_len;
            ++io.n_pieces;
            b->drained = io.out_len;
            // Wire.send(data, t): queued behind what the transmitter still has
            const double t = b->line_t_s;
            const double start = t <= io.tx_free_s ? io.tx_free_s : t;
            io.tx_free_s = start + (double)len * io.byte_s;
            if (io.stop_on_output || io.n_pieces >= PIECES_CAP) {
                break;
            }
        }
        if (io.engine_error != was_error || io.truth_error || io.out_len > OUT_SOFT_CAP ||
            io.n_edges >= EDGES_CAP) {
            break;
        }
    }
    publish(b);
    return ran;
}

// A real-time transport skipped device time: an overrun, as a tick a period late on the board.
void vb_fell_behind(void* p) {
    Board* b = (Board*)p;
    b->dev.sched.overruns = (uint16_t)(b->dev.sched.overruns + 1u);
    b->dev.sched.overran = true;
}

// Ticks from the next one until one that sends something, as far as the board knows: its next
// telemetry frame, an event waiting for room, its host watchdog's trip; -1 when none is planned.
int vb_ticks_to_output(void* p) {
    const Board* b = (const Board*)p;
    const Device& d = b->dev;
    if (d.out.events.count != 0) {
        return 0;
    }
    int64_t k = d.tel_n != 0 ? (int64_t)d.tel_countdown - 1 : -1;
    const HostWatchdog& wd = d.host_wd;
    if (wd.armed && !wd.tripped) {
        const uint32_t elapsed = now_us(b) - wd.last_us;
        const int64_t w = elapsed >= wd.timeout_us
                              ? 0
                              : ((int64_t)(wd.timeout_us - elapsed) + ECCB_CONTROL_PERIOD_US - 1) /
                                    (int64_t)ECCB_CONTROL_PERIOD_US;
        k = k < 0 || w < k ? w : k;
    }
    return (int)k;
}

// What tests look at: a wheel's mode, the last duty the firmware computed.
int vb_wheel_mode(void* p, int i) { return ((Board*)p)->dev.motion.w[i].mode; }
float vb_duty_out(void* p, int i) { return ((Board*)p)->dev.motion.w[i].duty_out; }

}  // extern "C"
