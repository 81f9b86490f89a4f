// The whole device apart from its hardware: motion, safety, telemetry, answers. Plain C++.
//
// The sketch (eccbridge.ino) owns one Device, reads the encoders, feeds received frames to
// commands_handle() (commands.h), runs device_tick() at the control rate and writes the duties
// it leaves in motion.w[i].duty_out to the H-bridge. The host's tests drive the same code with a
// motor model and a capture port, so what they check is what the board does.
#ifndef ECCB_DEVICE_H
#define ECCB_DEVICE_H

#include <stdint.h>

#include "config.h"
#include "control.h"
#include "motion.h"
#include "report.h"
#include "safety.h"
#include "settings.h"
#include "sync.h"

// Receive-side counters owned by the UART driver and the frame decoder (cumulative, wrapping).
struct LinkStats {
    uint16_t rx_errors;     // frames dropped as bad (CRC, COBS, length, unknown type)
    uint16_t rx_overflows;  // bytes lost to a full receive buffer or a UART overrun
};

// The last answered command and its answer, for the no-double-application rule (section 2).
struct AnswerMemory {
    bool valid;
    bool nack;
    uint8_t type;
    uint8_t error;   // NACK.error
    uint16_t seq;
    int32_t value;   // ACK.value or NACK.detail
};

struct Device {
    Motion motion;
    HostWatchdog host_wd;
    EstopLatch estop;
    TickScheduler sched;
    Reporter out;
    SyncOutput sync;
    SettingsRecord settings;       // the record in force (docs/protocol.md 3.2)
    SettingsWriter settings_out;   // its background write to EEPROM
    uint8_t settings_status;       // HELLO_REPLY.settings
    AnswerMemory last;
    int32_t enc_offset[ECCB_N_WHEELS];  // raw count at the last RESET_ENCODERS
    int32_t count[ECCB_N_WHEELS];       // host counts (raw - offset) at the last tick
    uint32_t tel_seq;                   // TELEMETRY.tel_seq of the next telemetry tick
    uint16_t tel_n;                     // telemetry every tel_n ticks; 0 = off
    uint16_t tel_countdown;             // ticks until the next telemetry frame
    uint16_t rx_seen;                   // rx_errors + rx_overflows at the last telemetry frame
    uint16_t reset_cause;               // EVENT(BOOT).detail (MCUSR bits on the AVR)
    bool mcu_wdt_reset;                 // TELEMETRY flag MCU_WATCHDOG_RESET (until HELLO)
    // Telemetry's float conversions, memoised per wheel: TELEMETRY.duty_q15 for the duty whose
    // IEEE 754 bits are tel_duty_bits, TELEMETRY.w_rad_s for the window difference tel_w_diff.
    // A duty or a speed that did not change since the last frame (idle, open loop, saturated,
    // steady speed) costs a compare instead of ~400 cycles of soft-float. Exact: the same
    // function of the same input. All zero at boot is consistent (duty 0.0 -> 0, diff 0 -> 0.0).
    uint32_t tel_duty_bits[ECCB_N_WHEELS];
    int16_t tel_duty_q15[ECCB_N_WHEELS];
    int16_t tel_w_diff[ECCB_N_WHEELS];
    float tel_w[ECCB_N_WHEELS];
};

// reset_cause: MCUSR-style bits (bit 3 WDRF = hardware watchdog reset); eeprom: the
// SETTINGS_IMAGE_SIZE bytes at EEPROM address 0 (the settings, settings.h).
void device_init(Device* d, uint32_t now_us, const int32_t raw[ECCB_N_WHEELS],
                 uint16_t reset_cause, const uint8_t* eeprom);
// Puts d->settings in force: counts per revolution, gains, host watchdog (not the telemetry rate,
// which is the boot rate). The polarities are read by the sketch's drivers every tick.
void device_apply_settings(Device* d);
// With the EEPROM ready at now_us and a write pending (d->settings_out.busy()): the next byte to
// write (true), or false when the record is stored (EVENT(SETTINGS_SAVED) queued).
bool device_settings_write(Device* d, uint32_t now_us, uint8_t* addr, uint8_t* value);
// Queues EVENT(BOOT) (the sketch calls it once, when ready).
void device_boot_event(Device* d, uint32_t now_us);
// Bookkeeping after the ESTOP latch was set (by the receive interrupt or the parser): EVENT(ESTOP)
// first, then every wheel idle (profiles aborted, PID reset). Cheap when there is nothing new;
// called from every main-loop pass and every tick.
void device_service_estop(Device* d, uint32_t now_us);
// Whether the next device_tick() is a telemetry tick (sends or drops a frame): the only ticks
// that read their LinkStats, so the sketch gathers them only then.
inline bool device_telemetry_due(const Device* d) { return d->tel_n != 0 && d->tel_countdown == 1; }
// One control tick starting at t_us with the raw encoder counts read at its start (the sketch has
// written sync.out to the sync output's pin just before).
void device_tick(Device* d, uint32_t t_us, const int32_t raw[ECCB_N_WHEELS],
                 const LinkStats& link);

#endif  // ECCB_DEVICE_H
