// Device state, the control tick and telemetry (see device.h). Plain C++.
#include "device.h"

#include <string.h>

void device_init(Device* d, uint32_t now_us,
                 const int32_t raw[ECCB_N_WHEELS], uint16_t reset_cause) {
    memset((void*)d, 0, sizeof *d);  // counters, flags, memory: all start at 0 / false
    for (uint8_t i = 0; i < ECCB_N_WHEELS; ++i) {
        d->enc_offset[i] = raw[i];  // counts start at 0 at boot
    }
    d->motion.init(raw);
    d->host_wd.set_timeout(ECCB_WATCHDOG_MS);
    d->sched.init(now_us);
    d->sync.init();
    d->reset_cause = reset_cause;
    d->mcu_wdt_reset = (reset_cause & 0x08u) != 0;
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
        d->tel_w[i] = est.w();
    }
    return d->tel_w[i];
}

// Out of line (as Motion::tick): smaller, and no slower, than inlined into loop().
__attribute__((noinline)) void send_telemetry(Device* d, uint32_t t_us, const LinkStats& link) {
    const Motion& mo = d->motion;
    MsgTelemetry m;
    m.t_us = t_us;
    m.tel_seq = d->tel_seq++;
    m.enc0 = d->count[0];
    m.enc1 = d->count[1];
    m.w0_rad_s = tel_speed(d, 0, mo.w[0].est);
    m.w1_rad_s = tel_speed(d, 1, mo.w[1].est);
    m.sp0_rad_s = mo.w[0].speed_setpoint();
    m.sp1_rad_s = mo.w[1].speed_setpoint();
    m.duty0_q15 = tel_duty(d, 0, mo.w[0].duty_out);
    m.duty1_q15 = tel_duty(d, 1, mo.w[1].duty_out);
    const uint16_t rx_total = (uint16_t)(link.rx_errors + link.rx_overflows);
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
    m.flags = flags;
    m.mode0 = mo.w[0].mode;
    m.mode1 = mo.w[1].mode;
    m.loop_max_us = d->sched.loop_max;
    m.overruns = d->sched.overruns;
    m.rx_errors = link.rx_errors;
    m.rx_overflows = link.rx_overflows;
    d->out.telemetry(m);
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
