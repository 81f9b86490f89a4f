"""The bring-up check: is this rig wired and behaving the way the firmware expects?

Each wheel is driven briefly both ways at a low duty. At that duty an eccentric does not go over
the top: it swings out to where gravity balances the motor (about 20 degrees at duty 0.3 on the
paper's rig) and back, which moves its encoder by a hundred counts or so, enough to tell

* whether the counts move, and with the sign of the duty (positive duty must make phi rise);
* whether the *other* wheel's counts move instead (motors or encoders crossed);
* whether the counts only flicker by one (one encoder channel dead);
* whether nothing moves at all (a stalled motor, an open lead, a dead encoder).

On a simulated rig, which also sends the true wheel angles (``GROUND_TRUTH``), the check tells
apart what the counts alone cannot (a reversed motor from a reversed encoder, crossed motors from
crossed encoders). Then the telemetry rate is measured and the host watchdog is shown to stop a
turning wheel. Every item ends as ``pass``, ``fail`` or ``warn`` with what to do about it; the
polarity fixes it finds can be written to the board's settings (``eccbridge check --fix``).

A fix is the polarity setting (``enc0_reverse`` ... ``motor1_reverse``, docs/protocol.md 3.2)
flipped from what the board has in force now, so a second ``--fix`` on a fixed rig finds nothing
and a rig whose settings were wrong (not its wires) is put right the same way. Crossed motors or
encoders and dead channels have no setting: only rewiring fixes them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from eccbridge import protocol as p
from eccbridge.rig.client import Rig
from eccbridge.rig.samples import Sample

MIN_COUNTS = 24
"""Counts a driven wheel must move by to count as moving (about 4.5 degrees at 1920/rev)."""
OTHER_SHARE = 0.25
"""The undriven wheel may swing along (the body shakes), by at most this share of the driven."""
RATE_TOLERANCE = 0.15
"""Measured telemetry rate within this share of the granted one."""
POLARITY_SETTINGS = ("enc0_reverse", "enc1_reverse", "motor0_reverse", "motor1_reverse")
"""The board settings ``--fix`` may write."""


@dataclass(frozen=True)
class Item:
    """One line of the check: its verdict, what was seen, and what to do."""

    name: str
    status: str  # "pass", "fail" or "warn"
    detail: str
    advice: str = ""

    def line(self) -> str:
        """``PASS  name: detail; advice``."""
        tail = f"; {self.advice}" if self.advice else ""
        return f"{self.status.upper():4}  {self.name}: {self.detail}{tail}"


@dataclass
class CheckResult:
    """All items, and the settings that would fix what was found (``--fix``)."""

    items: list[Item] = field(default_factory=list)
    fixes: dict[str, int] = field(default_factory=dict)
    """Setting name -> value that fixes a polarity fault (``{"enc0_reverse": 1}``)."""
    polarity: dict[str, int] = field(default_factory=dict)
    """The polarity settings in force during the check (empty without the SETTINGS capability)."""

    def flip(self, name: str) -> str:
        """Record the fix of polarity setting ``name`` (flipped from the one in force); the
        ``name = value`` text the advice quotes."""
        self.fixes[name] = 1 - self.polarity.get(name, 0)
        return f"{name} = {self.fixes[name]}"

    @property
    def passed(self) -> bool:
        """No item failed (warnings allowed)."""
        return all(i.status != "fail" for i in self.items)

    def add(self, name: str, status: str, detail: str, advice: str = "") -> None:
        self.items.append(Item(name, status, detail, advice))


@dataclass(frozen=True)
class Drive:
    """What one drive of one wheel did: counts of both channels and (simulated) true angles."""

    counts: tuple[list[int], list[int]]
    phi: tuple[list[float], list[float]] | None

    def moved(self, channel: int) -> int:
        """Net count change of a channel over the drive."""
        c = self.counts[channel]
        return c[-1] - c[0] if c else 0

    def span(self, channel: int) -> int:
        """Largest excursion of a channel's counts from where the drive started."""
        c = self.counts[channel]
        return max((abs(x - c[0]) for x in c), default=0)

    def distinct(self, channel: int) -> int:
        """How many different counts a channel showed."""
        return len(set(self.counts[channel]))

    def true_moved(self, wheel: int) -> float | None:
        """Net true angle change of a wheel (rad), when the device reports ground truth."""
        if self.phi is None or not self.phi[wheel]:
            return None
        return self.phi[wheel][-1] - self.phi[wheel][0]


@dataclass(frozen=True)
class CheckSettings:
    """How hard and how long the check drives the wheels."""

    duty: float = 0.3
    drive_s: float = 0.3
    settle_s: float = 0.4
    telemetry_hz: int = 100
    rate_window_s: float = 0.3


def run_check(
    rig: Rig, settings: CheckSettings | None = None, progress: Callable[[str], None] | None = None
) -> CheckResult:
    """Every item of the check on ``rig`` (opened, handshake done); the wheels end stopped."""
    s = settings or CheckSettings()
    say = progress or (lambda _msg: None)
    result = CheckResult()
    info = rig.info
    assert info is not None
    result.add(
        "handshake",
        "pass",
        f"{info.board_name} firmware {info.firmware}, protocol {info.reply.protocol_version} "
        f"(schema 0x{info.reply.schema_hash:08X}), {info.counts_per_rev} counts/rev",
    )
    if info.has(p.Capability.SETTINGS):
        record = rig.get_settings()
        result.polarity = {name: int(getattr(record, name)) for name in POLARITY_SETTINGS}
    truth = info.has(p.Capability.GROUND_TRUTH)
    granted = rig.set_telemetry(s.telemetry_hz, ground_truth=truth)
    try:
        for wheel in (0, 1):
            say(f"driving wheel {wheel} at duty +-{s.duty:g}")
            plus = _drive(rig, wheel, +s.duty, s)
            minus = _drive(rig, wheel, -s.duty, s)
            _judge_wheel(result, wheel, plus, minus)
        say("measuring the telemetry rate")
        _check_rate(rig, result, granted, s)
        say("checking the host watchdog")
        _check_watchdog(rig, result, s)
    finally:
        rig.stop()
    return result


def _drive(rig: Rig, wheel: int, duty: float, s: CheckSettings) -> Drive:
    """Drive one wheel at ``duty`` for ``drive_s`` (the other held at 0), recording both."""
    counts: tuple[list[int], list[int]] = ([], [])
    phi: tuple[list[float], list[float]] = ([], [])

    def record(sample: Sample) -> None:
        counts[0].append(sample.telemetry.enc0)
        counts[1].append(sample.telemetry.enc1)
        if sample.truth is not None:
            phi[0].append(sample.truth.phi0_rad)
            phi[1].append(sample.truth.phi1_rad)

    rig.stop()
    rig.sleep(s.settle_s)
    rig.add_listener(record)
    try:
        rig.sleep(0.05)  # a sample or more at rest: where the drive starts from
        rig.set_duty(d0=duty if wheel == 0 else 0.0, d1=duty if wheel == 1 else 0.0)
        rig.sleep(s.drive_s)
        rig.set_duty(d0=0.0, d1=0.0)
    finally:
        rig.remove_listener(record)
    return Drive(counts, phi if phi[0] else None)


def _judge_wheel(result: CheckResult, wheel: int, plus: Drive, minus: Drive) -> None:
    """The verdicts on one wheel from its two drives."""
    other = 1 - wheel
    name = f"wheel {wheel}"
    own_p, own_m = plus.moved(wheel), minus.moved(wheel)
    oth_p, oth_m = plus.moved(other), minus.moved(other)
    own_span = max(plus.span(wheel), minus.span(wheel))
    oth_span = max(plus.span(other), minus.span(other))
    seen = (
        f"counts {own_p:+d} at +duty, {own_m:+d} at -duty (wheel {other}: {oth_p:+d}, {oth_m:+d})"
    )
    true_own = plus.true_moved(wheel)
    true_other = plus.true_moved(other)

    if own_span < MIN_COUNTS:
        if oth_p * oth_m < 0 and min(abs(oth_p), abs(oth_m)) >= MIN_COUNTS:
            _crossed(result, wheel, seen, true_own, true_other)
        elif max(plus.distinct(wheel), minus.distinct(wheel)) >= 2 and own_span <= 1:
            result.add(
                f"{name} encoder",
                "fail",
                f"{seen}: the count only flickers by one",
                f"one channel of encoder {wheel} is dead: check A and B of encoder {wheel} "
                "(docs/hardware.md) and their solder joints",
            )
        elif true_own is not None and abs(true_own) > 0.02:
            result.add(
                f"{name} encoder",
                "fail",
                f"{seen}; the wheel turned but no counts came",
                f"encoder {wheel} is dead or unplugged: check its supply (5 V, GND) and A/B",
            )
        else:
            unsure = (
                "" if true_own is not None else "; a dead encoder looks the same: watch the wheel"
            )
            result.add(
                f"{name} motor",
                "fail",
                f"{seen}: the wheel does not move",
                f"motor {wheel} is stalled or gets no current: check its two leads at the driver "
                f"(A01/A02 or B01/B02), the motor supply and STBY, and that the wheel turns freely"
                f"{unsure}",
            )
        return
    if own_p > 0 > own_m and true_own is not None and true_own < 0:
        both = f"{result.flip(f'motor{wheel}_reverse')}, {result.flip(f'enc{wheel}_reverse')}"
        result.add(
            f"{name} direction",
            "fail",
            f"{seen}: the counts follow the duty, but wheel {wheel} turns backwards (phi falls "
            f"at +duty): motor {wheel} and encoder {wheel} are both reversed",
            f"swap motor {wheel}'s leads and encoder {wheel}'s A and B, or --fix ({both})",
        )
    elif own_p > 0 > own_m:
        result.add(f"{name} direction", "pass", seen)
    elif own_p < 0 < own_m:
        _reversed(result, wheel, seen, true_own)
    else:
        result.add(
            f"{name} direction",
            "fail",
            f"{seen}: no consistent sign",
            "the counts do not follow the duty: check the encoder's wiring and noise on its lines",
        )
    if oth_span > max(MIN_COUNTS, OTHER_SHARE * own_span):
        result.add(
            f"{name} isolation",
            "warn",
            f"wheel {other} moved by {oth_span} counts while only wheel {wheel} was driven",
            "a loose mount or crossed encoder wires between the two wheels",
        )
    else:
        result.add(f"{name} isolation", "pass", f"wheel {other} stayed within {oth_span} counts")


def _reversed(result: CheckResult, wheel: int, seen: str, true_own: float | None) -> None:
    """Counts fall at positive duty: a reversed encoder, or a reversed motor."""
    name = f"wheel {wheel} direction"
    if true_own is not None and true_own < 0:
        fix = result.flip(f"motor{wheel}_reverse")
        result.add(
            name,
            "fail",
            f"{seen}: motor {wheel} turns backwards (phi falls at +duty)",
            f"swap motor {wheel}'s leads, or --fix ({fix})",
        )
        return
    advice = f"swap its A and B, or --fix ({result.flip(f'enc{wheel}_reverse')})"
    if true_own is None:
        motor = f"motor{wheel}_reverse = {1 - result.polarity.get(f'motor{wheel}_reverse', 0)}"
        advice += (
            f"; if instead the wheel itself turns with phi falling at +duty (docs/hardware.md), "
            f"swap motor {wheel}'s leads (or {motor} and leave the encoder)"
        )
    result.add(name, "fail", f"{seen}: encoder {wheel} counts backwards", advice)


def _crossed(
    result: CheckResult, wheel: int, seen: str, true_own: float | None, true_other: float | None
) -> None:
    """Driving one channel moves the other channel's counts."""
    other = 1 - wheel
    swap_motors = "swap the two motors' leads at the driver (A01/A02 with B01/B02)"
    swap_encoders = "swap the two encoders' A/B pairs at the board (docs/hardware.md)"
    if true_other is not None and abs(true_other) > 0.02:
        cause, advice = (
            f"motors are swapped: driver channel {wheel} turns motor {other}",
            swap_motors,
        )
    elif true_own is not None and abs(true_own) > 0.02:
        cause = f"encoders are swapped: encoder {wheel} is wired to wheel {other}'s inputs"
        advice = swap_encoders
    else:
        cause = "motors or encoders are swapped (the counts alone cannot tell which)"
        advice = (
            f"watch which wheel turns: if wheel {other} does, {swap_motors}; else {swap_encoders}"
        )
    result.add(f"wheel {wheel} wiring", "fail", f"{seen}: {cause}", advice)


def _check_rate(rig: Rig, result: CheckResult, granted: int, s: CheckSettings) -> None:
    """The telemetry rate actually received against the one granted."""
    times: list[float] = []
    rig.add_listener(lambda sample: times.append(sample.t_s))
    rig.sleep(s.rate_window_s)
    if len(times) < 3:
        result.add(
            "telemetry",
            "fail",
            f"{len(times)} frames in {s.rate_window_s:g} s",
            "the device does not stream: check the baud rate and the cable",
        )
        return
    rate = (len(times) - 1) / (times[-1] - times[0])
    ok = abs(rate - granted) <= RATE_TOLERANCE * granted
    result.add(
        "telemetry",
        "pass" if ok else "warn",
        f"{rate:.0f} Hz received, {granted} Hz granted",
        "" if ok else "frames are being lost: a slow host, a bad cable, or too high a baud rate",
    )


def _check_watchdog(rig: Rig, result: CheckResult, s: CheckSettings) -> None:
    """A wheel under duty, heartbeats stopped: the device must stop it and say HOST_TIMEOUT."""
    info = rig.info
    assert info is not None
    watchdog_s = info.reply.watchdog_ms / 1000.0
    flags: list[tuple[float, int, int]] = []
    rig.add_listener(
        lambda smp: flags.append((smp.t_s, smp.telemetry.flags, smp.telemetry.duty0_q15))
    )
    rig.set_duty(d0=s.duty, d1=0.0)
    rig.sleep(0.05)
    start = flags[-1][0] if flags else 0.0
    with rig.heartbeats_paused():
        rig.sleep(watchdog_s * 1.6 + 0.1)
    stopped = [
        t for t, f, duty in flags if t > start and f & p.TelemetryFlag.HOST_TIMEOUT and duty == 0
    ]
    if not stopped:
        result.add(
            "watchdog",
            "fail",
            f"the wheel kept its duty {watchdog_s * 1.6:.2f} s after the host went silent",
            "the host watchdog does not act: check the firmware build (config.h)",
        )
    else:
        after = stopped[0] - start
        ok = after <= watchdog_s * 1.5 + 0.05
        result.add(
            "watchdog",
            "pass" if ok else "warn",
            f"wheel stopped {after * 1000:.0f} ms after the last heartbeat "
            f"(watchdog {info.reply.watchdog_ms} ms)",
        )
    rig.stop()


def expected_swing_counts(duty: float, m1_a_g_n_m: float, m0_n_m: float, cpr: int) -> float:
    """Counts of the static swing at ``duty`` (sin phi = duty M0 / (m1 a g)), for docs and tests."""
    ratio = min(1.0, duty * m0_n_m / m1_a_g_n_m)
    return math.asin(ratio) / (2 * math.pi) * cpr


def apply_fixes(rig: Rig, fixes: dict[str, int]) -> p.SetSettings:
    """Write the polarity settings the check found to the board (in force at once and kept in
    its EEPROM); the record now in force. Other settings stay as they are."""
    unknown = set(fixes) - set(POLARITY_SETTINGS)
    if unknown:
        raise ValueError(f"not a polarity setting: {', '.join(sorted(unknown))}")
    return rig.update_settings(fixes)
