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
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from eccbridge.errors import EccbridgeError
from eccbridge.rig.client import Rig
from eccbridge.rig.samples import Sample

DEFAULT_GAINS_TEXT = "kp=0.10 ki=1.00 kd=0 kff=0.058"
"""The firmware's compiled-in gains (config.h), used before anything else is known."""
SETTLE_BAND = 0.05
"""Settled: the revolution-averaged speed stays within this share of the target."""


class TuneError(EccbridgeError):
    """The wheel cannot be tuned as asked (it does not turn, or the test is not informative)."""

    exit_code = 7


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


DEFAULT_GAINS = Gains(0.10, 1.00, 0.0, 0.058)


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

    def text(self) -> str:
        settle = "never" if math.isinf(self.settling_s) else f"{self.settling_s:.2f} s"
        return (
            f"overshoot {self.overshoot_pct:.1f} %, settles (+-{SETTLE_BAND:.0%}) in {settle}, "
            f"final error {self.final_error_pct:+.1f} %"
        )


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


def identify(
    rig: Rig, wheel: int, duties: tuple[float, float] = (0.85, 1.0), hold_s: float = 2.0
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
    return Plant(gain, offset, tau, (w1, w2), duties)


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
    """Feed-forward ``1/K`` and a lambda-tuned PI of the lag model (``lam`` default: ``tau``,
    no less than a tenth of a revolution at the faster identified speed)."""
    period = 2 * math.pi / max(abs(s) for s in plant.speeds_rad_s)
    lam = max(lam_s if lam_s is not None else plant.tau_s, 0.1 * period)
    k = plant.gain_rad_s
    return Gains(kp=plant.tau_s / (k * lam), ki=1.0 / (k * lam), kd=0.0, kff=1.0 / k)


def step_test(
    rig: Rig, wheel: int, gains: Gains, start_rad_s: float, target_rad_s: float, hold_s: float = 2.5
) -> StepMetrics:
    """The closed-loop setpoint step ``start -> target`` with ``gains``, judged on m(t)."""
    info = rig.info
    assert info is not None
    cpr = info.counts_per_rev
    mask = 1 << wheel
    rig.set_pid(mask, gains.kp, gains.ki, gains.kd, gains.kff)
    speed = (lambda v: {"s0": v}) if wheel == 0 else (lambda v: {"s1": v})
    rig.set_duty(**_duty_kw(wheel, 0.0))
    _record(rig, wheel, hold_s, lambda: rig.set_speed(**speed(start_rad_s)))
    trace = _record(rig, wheel, hold_s, lambda: rig.set_speed(**speed(target_rad_s)))
    rig.stop()
    t0 = trace.t_s[0]
    t = [x - t0 for x in trace.t_s]
    period = 2 * math.pi / abs(target_rad_s)
    mean = revolution_average(t, trace.angle_rad(cpr), period)
    return judge(t, mean, trace.w_rad_s, start_rad_s, target_rad_s)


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
