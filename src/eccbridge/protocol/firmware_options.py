"""The firmware's compile-time options and their defaults: one table for the sketch and its port.

Those that are also fields of the settings record (docs/protocol.md 3.2: counts per revolution,
polarities, gains, watchdog, telemetry rate) are the record's defaults: what a blank or corrupt
EEPROM gives, and what RESET_SETTINGS stores.

``config_defaults.h`` in the sketch (``#ifndef`` guarded, so ``-DECCB_NAME=value`` or a
``#define`` in ``config.h`` overrides any of them) and the Python port's
``sim_backend/device/firmware/config_defaults.py`` are both generated from :data:`OPTIONS` by
:mod:`eccbridge.protocol.codegen`, so the virtual device cannot drift from the sketch's defaults.
The host never reads these: what a device was built with it reports in ``HELLO_REPLY``. The table
lives in the bottom layer because it is the only package both the generator's users (the host's
tools, the tests) and the simulator may import.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Option:
    """One ``ECCB_<name>`` option.

    ``ctype`` says how the default is spelled in C: ``int`` (a plain literal), ``ul`` (unsigned
    long, ``UL`` suffix) or ``f32`` (a ``float`` literal, ``f`` suffix; the port holds the
    binary32 value). ``uno`` is a different default on the ATmega328P; the port, which is
    neither board, takes ``value``. ``fixed`` options cannot be overridden.
    """

    group: str
    name: str
    value: int | float
    ctype: str
    doc: str
    uno: int | float | None = None
    fixed: bool = False


OPTIONS: tuple[Option, ...] = (
    Option("Identity", "FW_MAJOR", 0, "int", "Firmware version, major (HELLO_REPLY).", fixed=True),
    Option("Identity", "FW_MINOR", 1, "int", "Firmware version, minor.", fixed=True),
    Option("Identity", "FW_PATCH", 0, "int", "Firmware version, patch.", fixed=True),
    Option(
        "Serial line",
        "BAUD",
        115200,
        "ul",
        "Line rate. 1000000 is exact at 16 MHz (U2X, UBRR 1); the host must use the same rate.",
    ),
    Option(
        "Serial line",
        "RX_RING",
        64,
        "int",
        "Receive ring, bytes: one largest frame. A power of two dividing 256.",
    ),
    Option(
        "Serial line",
        "TX_RING",
        96,
        "int",
        "Transmit ring slots (one stays empty): room for a TELEMETRY frame and a few answers.",
    ),
    Option(
        "Serial line",
        "TX_RESERVE",
        16,
        "int",
        "Room kept free in the transmit ring for an answer when telemetry is queued, bytes.",
    ),
    Option(
        "Serial line",
        "EVENT_QUEUE",
        4,
        "int",
        "EVENT frames that can wait for room in the transmit ring.",
    ),
    Option(
        "Control loop",
        "CONTROL_RATE_HZ",
        1000,
        "int",
        "Control ticks per second. Must divide 1000000 (the scheduler counts whole microseconds).",
    ),
    Option(
        "Control loop",
        "SPEED_WINDOW",
        16,
        "int",
        "Speed estimate: counts over a sliding window of this many ticks (16 ms at 1 kHz). Longer"
        " is smoother (resolution 2*pi / (cpr * window * dt)) but lags by window/2 ticks. 1..64.",
    ),
    Option(
        "Control loop",
        "MAX_SPEED_RAD_S",
        40.0,
        "f32",
        "Highest |speed| accepted by SET_SPEED and speed profiles, rad/s (docs/protocol.md 4).",
    ),
    Option(
        "Control loop",
        "PID_KP",
        0.10,
        "f32",
        "Default speed-controller gains, duty units (SET_PID changes them at run time). Tuned"
        " for the paper's motor (M = M0 - k|w|, M0 = 0.341 N m, k = 0.02 N m s, so about 17 rad/s"
        " at full duty) driving the eccentric (J = m1 a^2 = 0.0018 kg m^2, time constant J/k ="
        " 90 ms): the feed-forward is 1/17 duty per rad/s, and the PI puts the closed-loop time"
        " constant near 30-50 ms. Proportional: duty per rad/s of error.",
    ),
    Option("Control loop", "PID_KI", 1.00, "f32", "Integral: duty per rad of integrated error."),
    Option("Control loop", "PID_KD", 0.0, "f32", "Derivative: duty per rad/s^2 (measurement)."),
    Option("Control loop", "PID_KFF", 0.058, "f32", "Feed-forward: duty per rad/s of setpoint."),
    Option(
        "Encoders",
        "ENCODER_CPR",
        1920,
        "int",
        "Counts per wheel revolution after x4 quadrature decoding: 4 x encoder lines x gear ratio"
        " (default: a 16-line motor encoder behind a 30:1 gearbox). Reported in HELLO_REPLY;"
        " 4..65535.",
    ),
    Option(
        "Encoders",
        "ENC0_REVERSE",
        0,
        "int",
        "1 flips wheel 0's count direction so that positive = phi increasing (docs/protocol.md 4)"
        " without rewiring.",
    ),
    Option("Encoders", "ENC1_REVERSE", 0, "int", "The same for wheel 1."),
    Option("Encoders", "MOTOR0_REVERSE", 0, "int", "1 flips motor 0's direction."),
    Option("Encoders", "MOTOR1_REVERSE", 0, "int", "1 flips motor 1's direction."),
    Option(
        "Encoders",
        "ENCODER_PULLUPS",
        1,
        "int",
        "1 enables the AVR's internal pull-ups on the encoder inputs (open-collector encoders).",
    ),
    Option(
        "Profiles",
        "MAX_PROFILE_POINTS",
        24,
        "int",
        "Points per wheel table (HELLO_REPLY.max_profile_points), 8 bytes of RAM each per wheel"
        " (two f32, stored exactly as received). 16 on the Uno, where 24 would take 128 more of"
        " its 2048 bytes of static RAM (docs/firmware.md). The host reads the value from"
        " HELLO_REPLY and splits longer profiles itself. 2..255.",
        uno=16,
    ),
    Option(
        "Safety",
        "WATCHDOG_MS",
        500,
        "int",
        "Host watchdog at boot, ms (SET_WATCHDOG changes it, 50..10000).",
    ),
    Option(
        "Telemetry",
        "TELEMETRY_HZ",
        0,
        "int",
        "Telemetry rate at boot, Hz (0 = off until SET_TELEMETRY).",
    ),
    Option(
        "Diagnostics",
        "TICK_PIN",
        0,
        "int",
        "1: D13 shows the control tick (high while a tick runs) instead of the fault LED, for"
        " timing the loop with a scope or in simavr (duty cycle of the pin = CPU share).",
    ),
)
"""Every option, grouped as ``config_defaults.h`` lists them."""
