"""Tuning a wheel's speed loop from step tests on the rig itself.

An eccentric is not a flywheel: gravity helps it down and holds it back on the way up, so its
speed swings within every revolution (the paper's point: the speed is uneven, and that is what
moves the body). No speed loop with the firmware's torque removes that swing, and a tuning that
judged the raw speed would chase it. Everything here therefore looks at the **revolution-averaged
speed** ``m(t) = (theta(t) - theta(t - T)) / T`` with ``T = 2*pi / w`` one revolution at the speed
in question: the swing averages out of it exactly, and what is left is the loop's response.

1. **Identify** (open loop, two duties): the mean speed at each gives the static gain ``K`` (rad/s
   per duty) and offset; the step between them, fitted as a first-order lag seen through the same
   revolution average, gives the time constant ``tau``.
2. **Compute** the gains: feed-forward ``kff = 1/K``, and a PI by lambda tuning (IMC) of that
   first-order model, ``kp = tau / (K * lam)``, ``ki = 1 / (K * lam)``, with ``lam`` the wanted
   closed-loop time constant (no faster than a tenth of a revolution, where the speed estimate's
   delay starts to matter).
3. **Check** both the gains in force before and the tuned ones with the same closed-loop step of
   the setpoint: overshoot and settling time (into +-5 % of the step's end value, revolution
   averaged), so the report says whether tuning helped.
4. **Keep** the tuned gains (in the board's settings, its EEPROM) only when their step is
   :func:`better` than the one of the gains in force; otherwise the old gains are put back.

The step goes from the slower identified speed to halfway to the faster one, a speed the wheel
reaches below full duty. On the paper's rig (Table 3) that is the only range there is: below
duty 0.85 an eccentric does not get over the top (gravity's torque m1 a g = 0.29 N m against a
stall torque of 0.341 N m), so there is no low constant speed to hold. Tune with the body
lifted or on the 1-D model (``sim://?model=line``): the planar body may lift off while a wheel
runs alone at full duty.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from eccbridge import protocol as p
from eccbridge.errors import EccbridgeError
from eccbridge.protocol.firmware_options import OPTIONS
from eccbridge.rig.client import Rig
from eccbridge.rig.samples import Sample

SETTLE_BAND = 0.05
"""Settled: the revolution-averaged speed stays within this share of the target."""
MAX_OVERSHOOT_PCT = 25.0
"""A step within the documented bounds overshoots by at most this much ..."""
MAX_SETTLING_S = 3.0
"""... and settles within this long (a few revolutions at the paper's speeds)."""
SPIN_UP_S = 1.0
"""Open-loop spin-up before a closed-loop step test."""
SATURATED_DUTY = 0.99
"""A duty at least this large (in magnitude) counts as saturated."""


class TuneError(EccbridgeError):
    """The wheel cannot be tuned as asked (it does not turn, or the test is not informative):
    a fault of the rig, as ``eccbridge check`` reports them."""

    exit_code = 8


@dataclass(frozen=True)
class Gains:
    """Speed-loop gains in the firmware's units (duty per rad/s, per rad, per rad/s^2)."""

    kp: float
    ki: float
    kd: float
    kff: float

    def text(self) -> str:
        """``kp=... ki=... kd=... kff=...``."""
        return f"kp={self.kp:.4g} ki={self.ki:.4g} kd={self.kd:.4g} kff={self.kff:.4g}"


def _compiled_default(name: str) -> float:
    return float(next(o.value for o in OPTIONS if o.name == name))


DEFAULT_GAINS = Gains(*(_compiled_default(f"PID_{n}") for n in ("KP", "KI", "KD", "KFF")))
"""The firmware's compiled-in gains, for a board without a settings record."""


@dataclass
class Trace:
    """One wheel's telemetry over a test: device time, raw counts, speed estimate, duty."""

    t_s: list[float] = field(default_factory=list)
    counts: list[int] = field(default_factory=list)
    w_rad_s: list[float] = field(default_factory=list)
    duty: list[float] = field(default_factory=list)

    def angle_rad(self, cpr: int) -> list[float]:
        """The wheel's angle from its counts."""
        c0 = self.counts[0] if self.counts else 0
        return [(c - c0) * 2 * math.pi / cpr for c in self.counts]


def revolution_average(
    t_s: Sequence[float], theta_rad: Sequence[float], period_s: float
) -> list[float]:
    """``m(t) = (theta(t) - theta(t - T)) / T`` (NaN for the first period), interpolating theta."""
    out: list[float] = []
    j = 0
    for i, t in enumerate(t_s):
        back = t - period_s
        if back < t_s[0]:
            out.append(math.nan)
            continue
        while t_s[j + 1] < back:
            j += 1
        f = (back - t_s[j]) / (t_s[j + 1] - t_s[j])
        theta_back = theta_rad[j] + f * (theta_rad[j + 1] - theta_rad[j])
        out.append((theta_rad[i] - theta_back) / period_s)
    return out


@dataclass(frozen=True)
class Plant:
    """The wheel as a first-order lag around its operating range: ``w = K*duty + w0``."""

    gain_rad_s: float
    offset_rad_s: float
    tau_s: float
    speeds_rad_s: tuple[float, float]
    duties: tuple[float, float]
    swing_rad_s: float = 0.0
    """Half the raw speed's peak-to-peak within a revolution at the second duty (gravity's)."""


@dataclass(frozen=True)
class StepMetrics:
    """A closed-loop setpoint step judged on the revolution-averaged speed."""

    start_rad_s: float
    target_rad_s: float
    overshoot_pct: float
    settling_s: float
    """Time after the step until it stays within :data:`SETTLE_BAND`; inf if it never does."""
    final_error_pct: float
    t_s: list[float]
    mean_rad_s: list[float]
    raw_rad_s: list[float]
    saturated_share: float = 0.0
    """Share of the step's samples with the duty at its limit."""

    @property
    def within_bounds(self) -> bool:
        """Overshoot and settling time within :data:`MAX_OVERSHOOT_PCT`, :data:`MAX_SETTLING_S`."""
        return self.overshoot_pct <= MAX_OVERSHOOT_PCT and self.settling_s <= MAX_SETTLING_S

    def text(self) -> str:
        settle = "never" if math.isinf(self.settling_s) else f"{self.settling_s:.2f} s"
        return (
            f"overshoot {self.overshoot_pct:.1f} %, settles (+-{SETTLE_BAND:.0%}) in {settle}, "
            f"final error {self.final_error_pct:+.1f} %, duty saturated "
            f"{self.saturated_share:.0%} of the time"
        )


def better(a: StepMetrics, b: StepMetrics) -> bool:
    """Whether step ``a`` is better than ``b``: within the bounds where ``b`` is not; else, both
    settled, the sooner (overshoot as a tie-break); else the smaller final error."""
    if a.within_bounds != b.within_bounds:
        return a.within_bounds
    if math.isfinite(a.settling_s) and math.isfinite(b.settling_s):
        return (a.settling_s, a.overshoot_pct) < (b.settling_s, b.overshoot_pct)
    if math.isfinite(a.settling_s) != math.isfinite(b.settling_s):
        return math.isfinite(a.settling_s)
    return abs(a.final_error_pct) < abs(b.final_error_pct)


def _record(rig: Rig, wheel: int, seconds: float, start: Callable[[], None]) -> Trace:
    trace = Trace()

    def listener(sample: Sample) -> None:
        tel = sample.telemetry
        trace.t_s.append(sample.t_s)
        trace.counts.append(tel.enc0 if wheel == 0 else tel.enc1)
        trace.w_rad_s.append(tel.w0_rad_s if wheel == 0 else tel.w1_rad_s)
        trace.duty.append(sample.duty0 if wheel == 0 else sample.duty1)

    rig.add_listener(listener)
    try:
        start()
        rig.sleep(seconds)
    finally:
        rig.remove_listener(listener)
    return trace


def _mean_speed(trace: Trace, cpr: int, since_s: float) -> float:
    """Mean speed over the trace's part after ``since_s`` (whole revolutions dominate)."""
    i = next(k for k, t in enumerate(trace.t_s) if t >= since_s)
    dt = trace.t_s[-1] - trace.t_s[i]
    return (trace.counts[-1] - trace.counts[i]) * 2 * math.pi / cpr / dt


def _duty_kw(wheel: int, value: float) -> dict[str, float]:
    return {"d0": value, "d1": 0.0} if wheel == 0 else {"d0": 0.0, "d1": value}


def _speed_kw(wheel: int, value: float) -> dict[str, float]:
    return {"s0": value} if wheel == 0 else {"s1": value}


def identify(
    rig: Rig, wheel: int, duties: tuple[float, float] = (1.0, 0.9), hold_s: float = 2.0
) -> Plant:
    """Open loop: spin up at the first duty, step to the second; the lag model of the wheel."""
    info = rig.info
    assert info is not None
    cpr = info.counts_per_rev
    rig.stop()
    first = _record(rig, wheel, hold_s, lambda: rig.set_duty(**_duty_kw(wheel, duties[0])))
    w1 = _mean_speed(first, cpr, first.t_s[-1] - hold_s / 2)
    second = _record(rig, wheel, hold_s, lambda: rig.set_duty(**_duty_kw(wheel, duties[1])))
    rig.stop()
    w2 = _mean_speed(second, cpr, second.t_s[-1] - hold_s / 2)
    if min(abs(w1), abs(w2)) < 1.0 or abs(w2 - w1) < 0.2:
        raise TuneError(
            f"wheel {wheel} does not turn over at duty {duties[0]:g}..{duties[1]:g} "
            f"(mean speeds {w1:.2f}, {w2:.2f} rad/s): check it with `eccbridge check`, "
            "or give higher --duties"
        )
    gain = (w2 - w1) / (duties[1] - duties[0])
    offset = w2 - gain * duties[1]
    tau = _fit_tau(second, cpr, w1, w2)
    tail = [
        w
        for t, w in zip(second.t_s, second.w_rad_s, strict=True)
        if t >= second.t_s[-1] - hold_s / 2
    ]
    swing = (max(tail) - min(tail)) / 2
    return Plant(gain, offset, tau, (w1, w2), duties, swing)


def _fit_tau(trace: Trace, cpr: int, w1: float, w2: float) -> float:
    """The first-order time constant that best explains the step's revolution average."""
    period = 2 * math.pi / abs(w2)
    t0 = trace.t_s[0]
    t = [x - t0 for x in trace.t_s]
    mean = revolution_average(t, trace.angle_rad(cpr), period)
    pts = [(ti, mi) for ti, mi in zip(t, mean, strict=True) if math.isfinite(mi)]

    def model(ti: float, tau: float) -> float:
        # Moving average over [ti - T, ti] of w(s) = w2 - (w2 - w1) exp(-s/tau), s >= 0.
        lo = max(0.0, ti - period)
        integral = w2 * (ti - lo) + (w2 - w1) * tau * (math.exp(-ti / tau) - math.exp(-lo / tau))
        return (w1 * max(0.0, period - ti) + integral) / period

    def cost(log_tau: float) -> float:
        tau = math.exp(log_tau)
        return sum((model(ti, tau) - mi) ** 2 for ti, mi in pts)

    lo, hi = math.log(0.005), math.log(2.0)
    golden = (math.sqrt(5) - 1) / 2
    a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
    for _ in range(40):
        if cost(a) < cost(b):
            hi, b = b, a
            a = hi - golden * (hi - lo)
        else:
            lo, a = a, b
            b = lo + golden * (hi - lo)
    return math.exp((lo + hi) / 2)


def compute_gains(plant: Plant, lam_s: float | None = None) -> Gains:
    """Feed-forward ``1/K`` and a lambda-tuned PI of the lag model.

    ``lam`` (the closed loop's time constant) defaults to ``tau`` but no less than one
    revolution at the slower identified speed: the loop answers the revolution-averaged speed,
    not the swing within a revolution. ``kp`` is capped so that gravity's swing of the raw speed
    (``kp * swing``) stays within half the duty left above the operating point: a loop that
    saturates on every revolution holds its integrator on one side of the swing only (the
    firmware's anti-windup) and settles off target. The operating point is the step test's
    target, halfway between the identified speeds.
    """
    period = 2 * math.pi / min(abs(s) for s in plant.speeds_rad_s)
    lam = max(lam_s if lam_s is not None else plant.tau_s, period)
    k = plant.gain_rad_s
    headroom = max(0.0, 1.0 - abs(sum(plant.duties)) / 2)  # at the step's target, halfway
    kp = plant.tau_s / (k * lam)
    if plant.swing_rad_s > 0:
        kp = min(kp, 0.5 * headroom / plant.swing_rad_s)
    return Gains(kp=kp, ki=1.0 / (k * lam), kd=0.0, kff=1.0 / k)


def step_test(
    rig: Rig,
    wheel: int,
    gains: Gains,
    start_rad_s: float,
    target_rad_s: float,
    hold_s: float = 4.0,
    spin_up_duty: float = 1.0,
) -> StepMetrics:
    """The closed-loop setpoint step ``start -> target`` with ``gains``, judged on m(t); the
    wheel is spun up open loop at ``spin_up_duty`` first."""
    info = rig.info
    assert info is not None
    cpr = info.counts_per_rev
    mask = 1 << wheel
    rig.set_pid(mask, gains.kp, gains.ki, gains.kd, gains.kff)
    rig.set_duty(**_duty_kw(wheel, math.copysign(spin_up_duty, start_rad_s)))
    rig.sleep(SPIN_UP_S)  # over the top first: from rest a low setpoint may never get there
    _record(rig, wheel, hold_s, lambda: rig.set_speed(**_speed_kw(wheel, start_rad_s)))
    trace = _record(rig, wheel, hold_s, lambda: rig.set_speed(**_speed_kw(wheel, target_rad_s)))
    rig.stop()
    t0 = trace.t_s[0]
    t = [x - t0 for x in trace.t_s]
    period = 2 * math.pi / abs(target_rad_s)
    mean = revolution_average(t, trace.angle_rad(cpr), period)
    metrics = judge(t, mean, trace.w_rad_s, start_rad_s, target_rad_s)
    saturated = sum(abs(d) >= SATURATED_DUTY for d in trace.duty) / max(1, len(trace.duty))
    return dataclasses.replace(metrics, saturated_share=saturated)


def judge(
    t: Sequence[float], mean: Sequence[float], raw: Sequence[float], start: float, target: float
) -> StepMetrics:
    """Overshoot, settling time and final error of a revolution-averaged step response."""
    step = target - start
    sign = 1.0 if step >= 0 else -1.0
    finite = [(ti, mi) for ti, mi in zip(t, mean, strict=True) if math.isfinite(mi)]
    if not finite:
        raise TuneError("the step test is shorter than one revolution: give a longer --hold")
    peak = max(sign * (mi - target) for _, mi in finite)
    overshoot = max(0.0, peak) / abs(step) * 100 if step else 0.0
    band = SETTLE_BAND * abs(target)
    settling = math.inf
    for ti, mi in reversed(finite):
        if abs(mi - target) > band:
            break
        settling = ti
    tail = [mi for ti, mi in finite if ti >= finite[-1][0] - 0.3]
    final = (sum(tail) / len(tail) - target) / target * 100
    return StepMetrics(start, target, overshoot, settling, final, list(t), list(mean), list(raw))


@dataclass(frozen=True)
class TuneSettings:
    """How the wheel is driven while tuning."""

    duties: tuple[float, float] = (1.0, 0.9)
    """Open-loop duties of the identification: spin up at the first, step to the second."""
    hold_s: float = 2.0
    """How long each identification duty is held."""
    step_hold_s: float = 4.0
    """How long each closed-loop step test holds its start and its target."""
    lam_s: float | None = None
    """The closed loop's wanted time constant (:func:`compute_gains`' default when None)."""


@dataclass(frozen=True)
class TuneResult:
    """What tuning one wheel found and did."""

    wheel: int
    plant: Plant
    before: Gains
    before_step: StepMetrics
    tuned: Gains
    tuned_step: StepMetrics
    saved: bool
    """Whether the tuned gains went into the board's settings (else the old ones are back)."""

    @property
    def kept(self) -> Gains:
        """The gains in force after tuning."""
        return self.tuned if self.saved else self.before


def gains_in_force(rig: Rig, wheel: int) -> Gains:
    """The wheel's gains from the board's settings, or the compiled-in ones without a record."""
    info = rig.info
    if info is None or not info.has(p.Capability.SETTINGS):
        return DEFAULT_GAINS
    record = rig.get_settings()
    return Gains(*(float(getattr(record, f"{n}{wheel}")) for n in ("kp", "ki", "kd", "kff")))


def run_tune(
    rig: Rig,
    wheel: int,
    settings: TuneSettings | None = None,
    *,
    save: bool = True,
    progress: Callable[[str], None] | None = None,
) -> TuneResult:
    """Identify, compute, check against the gains in force, keep the better; wheels end stopped."""
    s = settings or TuneSettings()
    say = progress or (lambda _msg: None)
    before = gains_in_force(rig, wheel)
    try:
        say(f"identifying wheel {wheel}: open-loop duty {s.duties[0]:g} then {s.duties[1]:g}")
        plant = identify(rig, wheel, s.duties, s.hold_s)
        tuned = compute_gains(plant, s.lam_s)
        start, fast = sorted(abs(w) for w in plant.speeds_rad_s)
        sign = 1.0 if plant.speeds_rad_s[0] > 0 else -1.0
        start, target = sign * start, sign * (start + fast) / 2
        say(f"step {start:.2f} -> {target:.2f} rad/s with the gains in force ({before.text()})")
        before_step = step_test(rig, wheel, before, start, target, s.step_hold_s, s.duties[0])
        say(f"the same step with the tuned gains ({tuned.text()})")
        tuned_step = step_test(rig, wheel, tuned, start, target, s.step_hold_s, s.duties[0])
        keep = save and better(tuned_step, before_step)
        if keep:
            say("saving the tuned gains to the board's settings")
            rig.update_settings(
                {
                    f"{n}{wheel}": v
                    for n, v in zip(("kp", "ki", "kd", "kff"), _values(tuned), strict=True)
                }
            )
        else:
            rig.set_pid(1 << wheel, *_values(before))
    finally:
        rig.stop()
    return TuneResult(wheel, plant, before, before_step, tuned, tuned_step, keep)


def _values(g: Gains) -> tuple[float, float, float, float]:
    return g.kp, g.ki, g.kd, g.kff


def response_svg(result: TuneResult) -> str:
    """Both step responses (revolution-averaged speed, the raw speed faint) as an SVG plot."""
    from eccbridge.plotting.svg import Series, line_plot

    b, t = result.before_step, result.tuned_step
    target = [b.target_rad_s] * 2
    span = [0.0, max(b.t_s[-1], t.t_s[-1])]
    series = [
        Series("gains in force, raw", b.t_s, b.raw_rad_s, color="#aec7e8", width=0.8),
        Series("tuned, raw", t.t_s, t.raw_rad_s, color="#ff9896", width=0.8),
        Series(f"gains in force: {result.before.text()}", b.t_s, b.mean_rad_s, color="#1f77b4"),
        Series(f"tuned: {result.tuned.text()}", t.t_s, t.mean_rad_s, color="#d62728"),
        Series("target", span, target, color="#2ca02c", dash="4 3"),
    ]
    return line_plot(
        series,
        title=f"wheel {result.wheel}: setpoint step {b.start_rad_s:.2f} -> "
        f"{b.target_rad_s:.2f} rad/s (revolution-averaged)",
        xlabel="time after the step (s)",
        ylabel="speed (rad/s)",
        legend="lower right",
    )
