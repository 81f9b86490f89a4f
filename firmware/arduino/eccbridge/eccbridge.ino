// eccbridge firmware: the Arduino end of the two-eccentric vibration rig.
//
// Spec: docs/protocol.md (the wire protocol); pins, build and options: docs/firmware.md.
// This file holds setup() and loop() only; every concern has its own file (as in Grbl):
//   config.h     compile-time options          cpu_map.h   pins and registers per board
//   serial       UART rings, real-time ESTOP   encoders    quadrature interrupts
//   motors       H-bridge outputs              board       reset cause, AVR watchdog, LEDs
//   sync         the camera's sync LED pattern (plain C++, host-tested)
//   settings     the settings record: defaults, checks, migration, writer (plain C++, host-tested);
//                storage: its EEPROM (reading at boot, writing in the background)
//   control      speed estimate, PID, tick scheduler (plain C++, host-tested)
//   profile      profile tables and executor   (plain C++, host-tested)
//   safety.h     host watchdog, e-stop latch   (plain C++, host-tested)
//   motion       wheel modes and the control tick; device: state, tick, telemetry
//   commands     received frames: dedup, validation, dispatch; report: outgoing frames
//   protocol     the frame codec (shared with the host's tests); protocol_defs.h, protocol_messages
//                and config_defaults.h are generated from the protocol's table (docs/firmware.md)
// No heap, no Arduino String, no Serial: fixed buffers only.
#include "board.h"
#include "commands.h"
#include "config.h"
#include "device.h"
#include "encoders.h"
#include "motors.h"
#include "protocol.h"
#include "serial.h"
#include "storage.h"

static Device g_dev;
static ProtoDecoder g_dec;

void setup() {
    const uint16_t cause = board_reset_cause();
    motors_init();  // outputs off before anything else
    board_led_init();
    board_sync_init();
    encoders_init();
    int32_t raw[ECCB_N_WHEELS];
    encoders_read(raw, &g_dev.settings.enc0_reverse);  // all zero before the settings: no matter
    uint8_t eeprom[SETTINGS_IMAGE_SIZE];
    storage_read(eeprom);
    device_init(&g_dev, micros(), raw, cause, eeprom);
    serial_init(ECCB_BAUD, &g_dev.estop);
    board_wdt_start();
    device_boot_event(&g_dev, micros());
}

void loop() {
    board_wdt_kick();

    // Control tick, when due (micros() scheduler: Timer0 keeps micros() and the PWM on 5/6).
    const uint32_t now = micros();
    if (g_dev.sched.poll(now)) {
        board_sync(g_dev.sync.out);  // first, so that the edge is at `now` (device_tick reports it)
#if ECCB_TICK_PIN
        board_led(true);
#endif
        int32_t raw[ECCB_N_WHEELS];
        encoders_read(raw, &g_dev.settings.enc0_reverse);
        LinkStats link = {0, 0};  // read by telemetry ticks only
        if (device_telemetry_due(&g_dev)) {
            link.rx_errors = (uint16_t)g_dec.errors();
            link.rx_overflows = serial_rx_overflows();
        }
        device_tick(&g_dev, now, raw, link);
        motors_apply(g_dev.motion.w[0].duty_out, g_dev.motion.w[1].duty_out, g_dev.estop,
                     &g_dev.settings.motor0_reverse);
        g_dev.sched.finish(micros() - now);
#if ECCB_TICK_PIN
        board_led(false);
#endif
    }

    // Received bytes, at most one frame per pass so that the next tick is not delayed.
    for (uint8_t budget = PROTO_MAX_FRAME; budget != 0; --budget) {
        const int16_t c = serial_read();
        if (c < 0) {
            break;
        }
        const uint32_t unknown_before = g_dec.unknown_type;
        ProtoFrame frame;  // on the stack: only live while one frame is handled
        if (g_dec.push((uint8_t)c, &frame)) {
            int32_t raw[ECCB_N_WHEELS];
            encoders_read(raw, &g_dev.settings.enc0_reverse);
            commands_handle(&g_dev, frame, micros(), raw);
            break;
        }
        if (g_dec.unknown_type != unknown_before) {
            // CRC-correct but of a type this protocol does not define: still a sign of life
            // for the host watchdog (docs/protocol.md 3: "any type, CRC correct").
            g_dev.host_wd.feed(micros());
        }
    }

    // An ESTOP latched by the receive interrupt while its frame's last bytes still wait in the ring
    // is reported at the next pass, after the parser has answered the frame: its ACK first, then
    // EVENT(ESTOP) and the rest (otherwise the order depends on where in the pass the delimiter
    // arrived). The motors are cut in the interrupt, and every tick services the latch too.
    if (!serial_rx_pending()) {
        device_service_estop(&g_dev, micros());
    }
    storage_service(&g_dev);
    g_dev.out.flush_events();

#if !ECCB_TICK_PIN
    static bool g_led;
    const bool fault = g_dev.estop.is_latched() || g_dev.host_wd.tripped;
    if (fault != g_led) {
        board_led(fault);
        g_led = fault;
    }
#endif
}
