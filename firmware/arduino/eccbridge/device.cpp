// Device state, the control tick and telemetry (see device.h). Plain C++.
#include "device.h"

#include <string.h>

#include "commands.h"

void device_init(Device* d, uint32_t now_us, const int32_t raw[ECCB_N_WHEELS],
                 uint16_t reset_cause, const uint8_t* eeprom) {
    memset((void*)d, 0, sizeof *d);  // counters, flags, memory: all start at 0 / false
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        d->enc_offset[i] = raw[i];  // counts start at 0 at boot
    }
    d->motion.init(raw);
    d->settings_status = settings_load(eeprom, SETTINGS_SIZES, SETTINGS_VERSION, &d->settings);
    d->settings_out.init();
    device_apply_settings(d);
    uint16_t granted;
    d->tel_n = commands_telemetry_divider(d->settings.telemetry_hz, ECCB_CONTROL_RATE_HZ,
                                          ECCB_MAX_TELEMETRY_HZ, &granted);
    d->tel_countdown = 1;
    d->sched.init(now_us);
    d->sync.init();
    d->reset_cause = reset_cause;
    d->mcu_wdt_reset = (reset_cause & 0x08u) != 0;
}

void device_apply_settings(Device* d) {
    const SettingsRecord& r = d->settings;
    Motion& mo = d->motion;
    mo.set_counts_per_rev(r.counts_per_rev);
    PidGains g[ECCB_N_WHEELS];  // kp, ki, kd, kff per wheel: the record's order (settings.cpp)
    memcpy(g, &r.kp0, sizeof g);
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        mo.set_gains(i, g[i]);
        d->tel_w_diff[i] = 0;  // the memo's speeds were for the old scale; 0 counts is 0 rad/s
        d->tel_w[i] = 0.0f;
    }
    d->host_wd.set_timeout(r.watchdog_ms);
}

bool device_settings_write(Device* d, uint32_t now_us, uint8_t* addr, uint8_t* value) {
    if (d->settings_out.next(d->settings, addr, value)) {
        return true;
    }
    d->out.events.push(now_us, EV_SETTINGS_SAVED, 0, 0);
    return false;
}

void device_boot_event(Device* d, uint32_t now_us) {
    d->out.events.push(now_us, EV_BOOT, 0, d->reset_cause);
}

void device_service_estop(Device* d, uint32_t now_us) {
    if (d->estop.take_new()) {
        d->out.events.push(now_us, EV_ESTOP, 0, 0);
        d->motion.idle_all(&d->out.events, now_us);
    }
}

namespace {

int16_t duty_q15(float duty) {
    const float v = duty * 32767.0f;
    return (int16_t)(v >= 0.0f ? v + 0.5f : v - 0.5f);
}

int16_t tel_duty(Device* d, uint8_t i, float duty) {
    const uint32_t b = eccb_bits(duty);
    if (b != d->tel_duty_bits[i]) {
        d->tel_duty_bits[i] = b;
        d->tel_duty_q15[i] = duty_q15(duty);
    }
    return d->tel_duty_q15[i];
}

float tel_speed(Device* d, uint8_t i, const SpeedEstimator& est) {
    if (est.diff != d->tel_w_diff[i]) {
        d->tel_w_diff[i] = est.diff;
        d->tel_w[i] = est.w(d->motion.scale.speed_scale);
    }
    return d->tel_w[i];
}

// Out of line (as Motion::tick): smaller, and no slower, than inlined into loop(). The payload is
// written straight into the frame at the generated offsets (no MsgTelemetry and encoder between:
// ~250 B of flash and ~500 cycles per frame less); the codec's tests check the same layout.
__attribute__((noinline)) void send_telemetry(Device* d, uint32_t t_us, const LinkStats& link) {
    const Motion& mo = d->motion;
    const uint32_t seq = d->tel_seq++;
    const uint16_t rx_total = (uint16_t)(link.rx_errors + link.rx_overflows);
    if (d->out.telemetry_fits()) {
        uint8_t buf[PROTO_MAX_FRAME];
        uint8_t* p = proto_payload_area(PL_TELEMETRY, buf, sizeof buf);
        proto_put_u32(p + OFF_TELEMETRY_T_US, t_us);
        proto_put_u32(p + OFF_TELEMETRY_TEL_SEQ, seq);
        proto_put_i32(p + OFF_TELEMETRY_ENC0, d->count[0]);
        proto_put_i32(p + OFF_TELEMETRY_ENC1, d->count[1]);
        proto_put_f32(p + OFF_TELEMETRY_W0_RAD_S, tel_speed(d, 0, mo.w[0].est));
        proto_put_f32(p + OFF_TELEMETRY_W1_RAD_S, tel_speed(d, 1, mo.w[1].est));
        proto_put_f32(p + OFF_TELEMETRY_SP0_RAD_S, mo.w[0].speed_setpoint());
        proto_put_f32(p + OFF_TELEMETRY_SP1_RAD_S, mo.w[1].speed_setpoint());
        proto_put_i16(p + OFF_TELEMETRY_DUTY0_Q15, tel_duty(d, 0, mo.w[0].duty_out));
        proto_put_i16(p + OFF_TELEMETRY_DUTY1_Q15, tel_duty(d, 1, mo.w[1].duty_out));
        uint16_t flags = 0;
        if (d->host_wd.tripped) {
            flags |= TF_HOST_TIMEOUT;
        }
        if (d->estop.is_latched()) {
            flags |= TF_ESTOP;
        }
        if (mo.profile_running()) {
            flags |= TF_PROFILE_RUNNING;
        }
        if (d->sched.overran) {
            flags |= TF_CONTROL_OVERRUN;
        }
        if (rx_total != d->rx_seen) {
            flags |= TF_RX_ERROR;
        }
        if (d->mcu_wdt_reset) {
            flags |= TF_MCU_WATCHDOG_RESET;
        }
        if (mo.w[0].saturated()) {
            flags |= TF_SATURATED0;
        }
        if (mo.w[1].saturated()) {
            flags |= TF_SATURATED1;
        }
        if (d->sync.pin) {
            flags |= TF_SYNC_LED;
        }
        proto_put_u16(p + OFF_TELEMETRY_FLAGS, flags);
        proto_put_u8(p + OFF_TELEMETRY_MODE0, mo.w[0].mode);
        proto_put_u8(p + OFF_TELEMETRY_MODE1, mo.w[1].mode);
        proto_put_u16(p + OFF_TELEMETRY_LOOP_MAX_US, d->sched.loop_max);
        proto_put_u16(p + OFF_TELEMETRY_OVERRUNS, d->sched.overruns);
        proto_put_u16(p + OFF_TELEMETRY_RX_ERRORS, link.rx_errors);
        proto_put_u16(p + OFF_TELEMETRY_RX_OVERFLOWS, link.rx_overflows);
        d->out.finish(MSG_TELEMETRY, PL_TELEMETRY, buf);
    }
    // The "since the previous telemetry frame" diagnostics restart at every telemetry tick, sent
    // or dropped (a dropped frame shows as a tel_seq gap).
    d->sched.clear_max();
    d->rx_seen = rx_total;
}

}  // namespace

void device_tick(Device* d, uint32_t t_us, const int32_t raw[ECCB_N_WHEELS],
                 const LinkStats& link) {
    d->sync.tick(t_us, &d->out.events);  // first: the edge the sketch's pin write just made
    device_service_estop(d, t_us);
    if (d->host_wd.check(t_us)) {
        d->out.events.push(t_us, EV_HOST_TIMEOUT, 0, 0);
        d->motion.idle_all(&d->out.events, t_us);
    }
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        d->count[i] = (int32_t)((uint32_t)raw[i] - (uint32_t)d->enc_offset[i]);
    }
    d->motion.tick(raw, d->count, &d->out.events, t_us);
    if (d->tel_n != 0 && --d->tel_countdown == 0) {
        d->tel_countdown = d->tel_n;
        send_telemetry(d, t_us, link);
    }
}
