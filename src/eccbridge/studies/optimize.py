"""The gait search: which wheel profile is fastest, cheapest or straightest on a surface.

A **family** is a profile with free parameters (:data:`FAMILIES`): duty pulses locked to the
longitudinal wheel's angle (``pulse``), the phase-locked speed modulation (``phase``: mean,
amplitude, phase), and both wheels together, each a duty modulated with its angle, for moving
sideways (``sideways``) or turning on the spot (``spin``). Each trial runs its profile from rest
on the planar model as the device would (:mod:`eccbridge.studies.profile_model`) for ``revs``
revolutions of its first wheel (one-wheel gaits after a spin-up of ``warmup_revs`` at full duty;
both-wheel gaits for ``revs / 2`` seconds) and is measured over the steady window one revolution
into the gait (after ``warmup_revs / 2`` seconds for both wheels):

* the family's **motion**: along the case's axis (pulse, phase), across it (sideways), or the
  heading (spin); **speed** is that motion per second (m/s, or rad/s for spin);
* **energy per unit** of that motion: the motors' electrical input (J/m, J/rad);
* **off-axis ratio**: the motion the family does not want (lateral drift and turning for a
  straight gait, the centre's drift for a spin, with 0.1 m per radian) per unit of the wanted one.

Objectives: ``speed`` (maximised), ``efficiency`` (energy per unit, minimised) and
``straightness`` (off-axis ratio, minimised); the last two count only trials faster than
``min_speed``, so that standing still is not the cheapest gait. A trial the model cannot finish
(a lifted foot), a wheel that stalls (it only rocks) and a gait slower than ``min_speed`` are
told to the sampler as bad trials (speed 0, or a large penalty), so it learns to avoid them.

The search is Optuna's TPE sampler (seeded: the same command finds the same gait) in ask-and-tell
batches: each batch of trials runs on an executor (local processes or Dask) and is told back as
each trial finishes. Why Optuna rather than a hand-rolled search: the families mix periodic
angles, bounded levels and a sense of rotation, the objective is noisy in the parameters (a
slide starts or it does not), and a trial costs a fraction of a second; TPE learns where good
trials cluster and needs a few dozen trials where a grid needs thousands, and Optuna gives
ask-and-tell (so our executors keep the workers busy), seeding, and the trial records for the
Pareto front, all tested elsewhere.
"""

from __future__ import annotations

import csv
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from eccbridge.errors import UsageError
from eccbridge.plotting.svg import Series, line_plot, write_svg
from eccbridge.profiles import Profile, Segment, profile_from_mapping
from eccbridge.studies.executors import Executor, RetryHook
from eccbridge.studies.profile_model import ProfileRun, run_profile_on_model
from sim_backend.model.planar_params import PlanarParams

OBJECTIVES = ("speed", "efficiency", "straightness")
PENALTY = 1e6
"""What a minimising search is told for a trial that does not count (stalled, too slow)."""
LEVER_M = 0.1
"""Metres per radian when turning and moving are compared (about the case's half length)."""
OPTUNA_EXTRA_MESSAGE = "the gait search needs Optuna, the 'optimize' extra: pip install " \
    "'eccbridge[optimize]'"  # fmt: skip


@dataclass(frozen=True, slots=True)
class Bound:
    """One free parameter of a family: its range (a sense of rotation is a choice of -1, 1)."""

    low: float
    high: float
    choices: tuple[float, ...] = ()


@dataclass(frozen=True, slots=True)
class Family:
    """A profile with free parameters; ``build(values, revs)`` makes the profile."""

    name: str
    description: str
    motion: str  # "axial", "lateral" or "turn"
    bounds: Mapping[str, Bound]
    build: Callable[[Mapping[str, float], float], Profile]
    baseline: Mapping[str, float] = field(default_factory=dict)
    """A trial the search starts from (forth's open-loop duty where the family holds it)."""


REVS_PER_S = 2.0
"""About how fast a wheel turns at full duty: both-wheel trials last ``revs / REVS_PER_S``
seconds, since either wheel may stall and never count its revolutions."""
MAX_TIME_FACTOR = 2.5
"""A one-wheel trial that needs more than this times ``revs / REVS_PER_S`` (a wheel turning at
less than 40 % of full speed) ends there, as a bad trial: such gaits hardly move the case."""


def _seg(kind: str, drive: str, revs: float, **params: float) -> tuple[Segment, ...]:
    return (Segment(kind, drive, params, None, revs),)


def _timed(kind: str, drive: str, revs: float, **params: float) -> tuple[Segment, ...]:
    return (Segment(kind, drive, params, revs / REVS_PER_S, None),)


def _pulse(v: Mapping[str, float], revs: float) -> Profile:
    s = v["sense"]
    return Profile({0: _seg("pulse", "duty", revs, base=s * v["base"], peak=s * v["peak"],
                            start_deg=v["start_deg"], width_deg=v["width_deg"])})  # fmt: skip


def _phase(v: Mapping[str, float], revs: float) -> Profile:
    s = v["sense"]
    seg = _seg("phase", "speed", revs, mean=s * v["mean"], amplitude=v["amplitude"],
               phase_deg=v["phase_deg"], points=24)  # fmt: skip
    return Profile({0: seg})


def _both(v: Mapping[str, float], revs: float) -> Profile:
    """Each wheel ``sense*mean + amp*(1 - mean)*cos(phi - phase)``: ``amp`` is the fraction of
    the room to full duty, so no trial asks for more than the motor has."""
    wheels = {}
    for w in (0, 1):
        mean = v[f"mean{w}"]
        wheels[w] = _timed("phase", "duty", revs, mean=v[f"sense{w}"] * mean,
                           amplitude=v[f"amp{w}"] * (1.0 - mean), phase_deg=v[f"phase{w}"],
                           points=24)  # fmt: skip
    return Profile(wheels)


_SENSE = Bound(-1.0, 1.0, (-1.0, 1.0))
_BOTH_BOUNDS = {
    "sense0": _SENSE, "mean0": Bound(0.3, 1.0), "amp0": Bound(0.0, 1.0),
    "phase0": Bound(0.0, 360.0), "sense1": _SENSE, "mean1": Bound(0.3, 1.0),
    "amp1": Bound(0.0, 1.0), "phase1": Bound(0.0, 360.0),
}  # fmt: skip

FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family(
            "pulse",
            "longitudinal wheel, duty pulses locked to its angle: peak from start_deg for "
            "width_deg, base elsewhere (a base against the sense brakes)",
            "axial",
            {
                "sense": _SENSE,
                "base": Bound(-1.0, 1.0),
                "peak": Bound(0.0, 1.0),
                "start_deg": Bound(0.0, 360.0),
                "width_deg": Bound(20.0, 340.0),
            },
            _pulse,
            {"sense": -1.0, "base": 1.0, "peak": 1.0, "start_deg": 0.0, "width_deg": 180.0},
        ),
        Family(
            "phase",
            "longitudinal wheel, speed mean + amplitude*cos(phi - phase_deg) in closed loop",
            "axial",
            {
                "sense": _SENSE,
                "mean": Bound(6.0, 20.0),
                "amplitude": Bound(0.0, 18.0),
                "phase_deg": Bound(0.0, 360.0),
            },
            _phase,
        ),
        Family(
            "sideways",
            "both wheels, each a duty modulated with its angle; motion across the case",
            "lateral",
            _BOTH_BOUNDS,
            _both,
        ),
        Family(
            "spin",
            "both wheels, each a duty modulated with its angle; turning on the spot",
            "turn",
            _BOTH_BOUNDS,
            _both,
            {
                "sense0": -1.0,
                "mean0": 0.3,
                "amp0": 0.0,
                "phase0": 0.0,
                "sense1": 1.0,
                "mean1": 0.9,
                "amp1": 0.0,
                "phase1": 0.0,
            },
        ),
    )
}


@dataclass(frozen=True, slots=True)
class GaitTrial:
    """One trial, picklable for the workers."""

    number: int
    family: str
    values: tuple[tuple[str, float], ...]
    params: PlanarParams
    revs: float
    warmup_revs: float

    def profile(self) -> Profile:
        """The trial's profile: for one-wheel families a spin-up at full duty in the gait's
        sense for ``warmup_revs`` (a gait that never lifts the wheel from rest can still run
        once it turns), then the gait for the remaining revolutions."""
        values = dict(self.values)
        fam = FAMILIES[self.family]
        if self.timed or self.warmup_revs <= 0:
            return fam.build(values, self.revs)
        gait = fam.build(values, self.revs - self.warmup_revs)
        spin_up = Segment("constant", "duty", {"value": values["sense"]}, None, self.warmup_revs)
        return Profile({0: (spin_up, *gait.wheels[0])})

    @property
    def window_revs(self) -> float:
        """Where the measured window starts: one revolution into the gait."""
        return self.warmup_revs + 1.0 if not self.timed else self.warmup_revs

    @property
    def timed(self) -> bool:
        """Whether the trial's segments last a time (both wheels) rather than revolutions."""
        return FAMILIES[self.family].motion != "axial"

    @property
    def warmup_s(self) -> float | None:
        """The window's start in seconds for timed trials."""
        return self.warmup_revs / REVS_PER_S if self.timed else None


@dataclass(frozen=True, slots=True)
class GaitResult:
    """A trial's measurements (module notes); ``status`` ``ok`` or why the run stopped."""

    trial: GaitTrial
    speed: float
    energy_per_unit: float
    off_axis: float
    motion: float
    window_s: float
    status: str

    def objective(self, objective: str) -> float:
        """The value Optuna sees for ``objective``."""
        return {"speed": self.speed, "efficiency": self.energy_per_unit,
                "straightness": self.off_axis}[objective]  # fmt: skip


def measure(run: ProfileRun, motion: str) -> tuple[float, float, float]:
    """``(motion, off-axis, energy)`` of a run's window for a family's kind of motion."""
    dx, dy, dth = run.window_dx_m, run.window_dy_m, run.window_dtheta_rad
    if motion == "axial":
        return abs(dx), math.hypot(dy, LEVER_M * dth), run.window_energy_j
    if motion == "lateral":
        return abs(dy), math.hypot(dx, LEVER_M * dth), run.window_energy_j
    return abs(dth), math.hypot(dx, dy) / LEVER_M, run.window_energy_j


def evaluate(trial: GaitTrial) -> GaitResult:
    """Run one trial on the model (a plain function: it runs in worker processes)."""
    fam = FAMILIES[trial.family]
    try:
        profile = trial.profile()
        run = run_profile_on_model(
            trial.params, profile, warmup_revs=trial.window_revs, warmup_s=trial.warmup_s,
            stall_s=None if trial.timed else 3.0, max_s=MAX_TIME_FACTOR * trial.revs / REVS_PER_S,
        )  # fmt: skip
    except UsageError as exc:  # a corner of the family the device would refuse
        return GaitResult(trial, 0.0, math.inf, math.inf, 0.0, 0.0, f"invalid: {exc}")
    motion, off, energy = measure(run, fam.motion)
    speed = motion / run.window_s if run.window_s > 0 else 0.0
    per_unit = energy / motion if motion > 0 else math.inf
    ratio = off / motion if motion > 0 else math.inf
    return GaitResult(trial, speed, per_unit, ratio, motion, run.window_s, run.status)


# ------------------------------------------------------------------------------ the search


def _optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise UsageError(OPTUNA_EXTRA_MESSAGE) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@dataclass
class SearchResult:
    """All trials (in the order they were asked), the best one, and the settings."""

    family: str
    objective: str
    params: PlanarParams
    results: list[GaitResult]
    best: GaitResult | None
    min_speed: float
    failed: int = 0


def feasible(r: GaitResult, objective: str, min_speed: float) -> bool:
    """Whether a trial counts for the objective (finished, and fast enough when saving)."""
    if r.status != "ok" or not math.isfinite(r.objective(objective)):
        return False
    return objective == "speed" or r.speed >= min_speed


def search(
    family: str,
    objective: str,
    params: PlanarParams,
    executor: Executor,
    *,
    budget: int = 60,
    revs: float = 8.0,
    warmup_revs: float = 2.0,
    min_speed: float = 0.005,
    seed: int = 0,
    on_result: Callable[[GaitResult], None] | None = None,
    on_retry: RetryHook | None = None,
) -> SearchResult:
    """Search ``family`` for the best ``objective`` on the model ``params`` (module notes)."""
    if family not in FAMILIES:
        raise UsageError(f"unknown family {family!r} (known: {', '.join(FAMILIES)})")
    if objective not in OBJECTIVES:
        raise UsageError(f"unknown objective {objective!r} (known: {', '.join(OBJECTIVES)})")
    if budget < 1:
        raise UsageError(f"--budget must be >= 1, got {budget}")
    if not (math.isfinite(revs) and revs >= warmup_revs + 3 and warmup_revs >= 0):
        raise UsageError("--revs must be at least 3 more than the warm-up revolutions")
    optuna = _optuna()
    fam = FAMILIES[family]
    direction = "maximize" if objective == "speed" else "minimize"
    sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=10)
    study = optuna.create_study(direction=direction, sampler=sampler)
    if fam.baseline:
        study.enqueue_trial(dict(fam.baseline))
    results: list[GaitResult] = []
    failed = 0
    batch_size = max(2, 2 * executor.workers)
    while len(results) < budget:
        batch = []
        for _ in range(min(batch_size, budget - len(results))):
            t = study.ask()
            values = {}
            for name, b in fam.bounds.items():
                values[name] = (
                    float(t.suggest_categorical(name, list(b.choices)))
                    if b.choices
                    else t.suggest_float(name, b.low, b.high)
                )
            trial = GaitTrial(t.number, family, tuple(values.items()), params, revs, warmup_revs)
            batch.append((t, trial))
        for outcome in executor.run(evaluate, [tr for _, tr in batch], on_retry):
            t, trial = batch[outcome.index]
            res = outcome.value
            if res is None:
                res = GaitResult(trial, 0.0, math.inf, math.inf, 0.0, 0.0,
                                 f"failed: {outcome.error}")  # fmt: skip
            results.append(res)
            if feasible(res, objective, min_speed):
                study.tell(t, res.objective(objective))
            else:  # a stalled or too slow gait is a bad trial, not a missing one
                failed += 1
                study.tell(t, 0.0 if objective == "speed" else PENALTY)
            if on_result is not None:
                on_result(res)
    results.sort(key=lambda r: r.trial.number)
    ok = [r for r in results if feasible(r, objective, min_speed)]
    best = None
    if ok:
        pick = max if objective == "speed" else min
        best = pick(ok, key=lambda r: r.objective(objective))
    return SearchResult(family, objective, params, results, best, min_speed, failed)


# ------------------------------------------------------------------------------ outputs

TRIAL_COLUMNS = ("trial", "speed", "energy_per_unit", "off_axis", "motion", "window_s", "status")


@dataclass(frozen=True, slots=True)
class Units:
    """How a family's speed and energy are shown: mm/s and J/m, or deg/s and J/deg (spin)."""

    speed: str
    energy: str
    speed_scale: float
    energy_scale: float

    def show_speed(self, v: float) -> float:
        """SI speed in the displayed unit."""
        return v * self.speed_scale

    def show_energy(self, e: float) -> float:
        """SI energy per unit in the displayed unit."""
        return e * self.energy_scale


def units(family: str) -> Units:
    """The display units of a family's speed and energy (see :class:`Units`)."""
    if FAMILIES[family].motion == "turn":
        return Units("deg/s", "J/deg", math.degrees(1.0), math.radians(1.0))
    return Units("mm/s", "J/m", 1000.0, 1.0)


def trial_row(r: GaitResult) -> list[str]:
    """One row of ``trials.csv``: the trial's number, parameters and measurements (SI)."""
    return [str(r.trial.number)] + [f"{v:.6g}" for _, v in r.trial.values] + [
        f"{r.speed:.6g}", f"{r.energy_per_unit:.6g}", f"{r.off_axis:.6g}", f"{r.motion:.6g}",
        f"{r.window_s:.4f}", r.status,
    ]  # fmt: skip


class StreamedTrials:
    """``trials.csv`` written as trials finish (flushed each row): a search that dies keeps them."""

    def __init__(self, path: Path, family: str) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._fh: IO[str] = path.open("w", newline="")
        self._wr = csv.writer(self._fh, lineterminator="\n")
        names = list(FAMILIES[family].bounds)
        self._wr.writerow(["trial", *names, *TRIAL_COLUMNS[1:]])
        self._fh.flush()

    def add(self, r: GaitResult) -> None:
        """One finished trial."""
        self._wr.writerow(trial_row(r))
        self._fh.flush()

    def close(self) -> None:
        """Close the file."""
        self._fh.close()


def pareto_front(results: Sequence[GaitResult]) -> list[GaitResult]:
    """Finished trials no other beats in both speed (higher) and energy per unit (lower)."""
    ok = [r for r in results if r.status == "ok" and r.motion > 0 and math.isfinite(
        r.energy_per_unit)]  # fmt: skip
    front = [
        r for r in ok
        if not any(o.speed >= r.speed and o.energy_per_unit <= r.energy_per_unit
                   and (o.speed > r.speed or o.energy_per_unit < r.energy_per_unit) for o in ok)
    ]  # fmt: skip
    return sorted(front, key=lambda r: r.speed)


def pareto_picture(result: SearchResult, baseline: GaitResult | None = None) -> str:
    """Speed against energy per unit: every finished trial, the front, the best, a baseline."""
    u = units(result.family)
    ok = [r for r in result.results if r.status == "ok" and math.isfinite(r.energy_per_unit)]

    def scatter(rs: Sequence[GaitResult]) -> tuple[list[float], list[float]]:
        xs: list[float] = []
        ys: list[float] = []
        for r in rs:  # a NaN between points: markers, no line
            xs += [u.show_speed(r.speed), math.nan]
            ys += [u.show_energy(r.energy_per_unit), math.nan]
        return xs, ys

    front = pareto_front(result.results)
    series = [
        Series("trials", *scatter(ok), color="#9aa7b8", markers=True),
        Series("Pareto front", [u.show_speed(r.speed) for r in front],
               [u.show_energy(r.energy_per_unit) for r in front], color="#1f77b4",
               markers=True),
    ]  # fmt: skip
    if result.best is not None:
        series.append(Series("best", *scatter([result.best]), color="#d62728", markers=True))
    if baseline is not None:
        series.append(
            Series("open loop duty -1", *scatter([baseline]), color="#2ca02c", markers=True)
        )
    return line_plot(
        series,
        title=f"{result.family}, mu {result.params.mu:g}: speed against energy "
        f"({len(ok)} of {len(result.results)} trials finished)",
        xlabel=f"speed ({u.speed})",
        ylabel=f"electrical energy ({u.energy})",
    )


def profile_toml(result: GaitResult, objective: str) -> str:
    """The trial's profile as a TOML file for ``eccbridge run`` (checked by reading it back)."""
    u = units(result.trial.family)
    prof = result.trial.profile()
    name = f"{result.trial.family}-{objective}-mu{result.trial.params.mu:g}"
    lines = [
        f"# Found by eccbridge optimize (family {result.trial.family}, objective {objective}, "
        f"trial {result.trial.number}) on the planar model, mu {result.trial.params.mu:g}.",
        f"# Predicted over revolutions {result.trial.window_revs:g}..{result.trial.revs:g}: "
        f"speed {u.show_speed(result.speed):.2f} {u.speed}, energy "
        f"{u.show_energy(result.energy_per_unit):.2f} {u.energy}, off-axis ratio "
        f"{result.off_axis:.4f}.",
        f'name = "{name}"',
        f'description = "{FAMILIES[result.trial.family].description}"',
        "",
    ]
    for wheel, segs in sorted(prof.wheels.items()):
        for seg in segs:
            lines.append(f"[[w{wheel}]]")
            lines.append(f'kind = "{seg.kind}"')
            lines.append(f'drive = "{seg.drive}"')
            for key, value in seg.params.items():
                lines.append(f"{key} = {value!r}")
            if seg.revolutions is not None:
                lines.append(f"revolutions = {seg.revolutions!r}")
            else:
                lines.append(f"duration_s = {seg.duration_s!r}")
            lines.append("")
    text = "\n".join(lines)
    back = profile_from_mapping(tomllib.loads(text), name)
    same = {w: segs for w, segs in back.wheels.items() if segs} == dict(prof.wheels)
    assert same, "the TOML must read back as the trial's profile"
    return text


def baseline_forth(params: PlanarParams, revs: float, warmup_revs: float) -> GaitResult:
    """Forth's open-loop duty -1 on the longitudinal wheel, measured as the trials are."""
    values = {"sense": -1.0, "base": 1.0, "peak": 1.0, "start_deg": 0.0, "width_deg": 180.0}
    trial = GaitTrial(-1, "pulse", tuple(values.items()), params, revs, warmup_revs)
    return evaluate(trial)


def write_outputs(
    result: SearchResult, baseline: GaitResult | None, out_dir: Path
) -> dict[str, Path]:
    """``best.toml`` (if a trial counted), ``trials.csv`` in trial order, ``trials.md`` (the
    ten best first) and ``pareto.svg``; returns what was written, by kind."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    if result.best is not None:
        files["best"] = out_dir / "best.toml"
        files["best"].write_text(profile_toml(result.best, result.objective))
    files["trials"] = out_dir / "trials.csv"
    names = list(FAMILIES[result.family].bounds)
    with files["trials"].open("w", newline="") as fh:
        wr = csv.writer(fh, lineterminator="\n")
        wr.writerow(["trial", *names, *TRIAL_COLUMNS[1:]])
        wr.writerows(trial_row(r) for r in result.results)
    files["table"] = out_dir / "trials.md"
    files["table"].write_text(trials_markdown(result, baseline))
    files["pareto"] = out_dir / "pareto.svg"
    write_svg(files["pareto"], pareto_picture(result, baseline))
    return files


def ranked(result: SearchResult) -> list[GaitResult]:
    """The trials that count, best first."""
    ok = [r for r in result.results if feasible(r, result.objective, result.min_speed)]
    return sorted(ok, key=lambda r: r.objective(result.objective),
                  reverse=result.objective == "speed")  # fmt: skip


def trials_markdown(result: SearchResult, baseline: GaitResult | None, top: int = 10) -> str:
    """The best trials as a Markdown table (the baseline first when given)."""
    u = units(result.family)
    names = list(FAMILIES[result.family].bounds)
    head = ["trial", *names, f"speed ({u.speed})", f"energy ({u.energy})", "off-axis"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    rows = ([baseline] if baseline is not None else []) + ranked(result)[:top]
    for r in rows:
        label = "forth (duty -1)" if r.trial.number < 0 else str(r.trial.number)
        vals = dict(r.trial.values)
        cells = [label] + [f"{vals[n]:.3g}" if n in vals else "-" for n in names]
        cells += [f"{u.show_speed(r.speed):.2f}", f"{u.show_energy(r.energy_per_unit):.2f}",
                  f"{r.off_axis:.3f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summary_lines(
    result: SearchResult, baseline: GaitResult | None, files: Mapping[str, Path]
) -> list[str]:
    """The command's summary, one fact per line."""
    u = units(result.family)
    out = [
        f"search: {result.family}, objective {result.objective}, mu {result.params.mu:g}, "
        f"{len(result.results)} trials ({result.failed} did not count)",
    ]
    b = result.best
    if b is None:
        out.append("best: none (no trial finished fast enough)")
    else:
        vals = ", ".join(f"{k} {v:.4g}" for k, v in b.trial.values)
        out.append(f"best: trial {b.trial.number} ({vals})")
        out.append(
            f"predicted: speed {u.show_speed(b.speed):.2f} {u.speed}, energy "
            f"{u.show_energy(b.energy_per_unit):.2f} {u.energy}, off-axis {b.off_axis:.3f}"
        )
    if baseline is not None:
        bu = units("pulse")
        out.append(
            f"forth (open-loop duty -1): speed {bu.show_speed(baseline.speed):.2f} {bu.speed}, "
            f"energy {bu.show_energy(baseline.energy_per_unit):.2f} {bu.energy}"
        )
    out += [f"{kind}: {path}" for kind, path in files.items()]
    return out


def measure_on_rig(rig: Any, best: GaitResult, pose_source: Any = None) -> float:
    """Run the trial's profile on an open rig and measure its speed over the same window as the
    prediction (SI units, the family's kind of motion); the pose comes from ``pose_source``
    (a :data:`~eccbridge.control.loop.PoseSource`, default the device's ground truth)."""
    from eccbridge import profiles as pr
    from eccbridge.control.loop import truth_pose

    source = truth_pose if pose_source is None else pose_source

    info = rig.info
    assert info is not None
    cpr = info.counts_per_rev
    trial = best.trial
    prof = trial.profile()
    ref = 0 if prof.wheels.get(0) else 1
    rows: list[tuple[float, int, float, float, float]] = []

    def keep(sample: Any) -> None:
        pose = source(sample)
        if pose is not None:
            t = sample.telemetry
            count = t.enc0 if ref == 0 else t.enc1
            rows.append((sample.t_s, count, pose.x_m, pose.y_m, pose.theta_rad))

    rig.reset_encoders()
    rig.set_telemetry(100, ground_truth=pose_source is None)
    rig.add_listener(keep)
    try:
        pr.run_profile(rig, prof)
    finally:
        rig.remove_listener(keep)
    if not rows:
        raise UsageError(f"{info.port}: no pose arrived; cannot measure the speed")
    t_first = rows[0][0]
    if trial.timed:
        assert trial.warmup_s is not None
        start = next(r for r in rows if r[0] - t_first >= trial.warmup_s)
        end_t = t_first + trial.revs / REVS_PER_S
        end = [r for r in rows if r[0] <= end_t][-1]
    else:
        start = next(r for r in rows if abs(r[1]) >= trial.window_revs * cpr)
        end = next((r for r in rows if abs(r[1]) >= trial.revs * cpr), rows[-1])
    c, s = math.cos(start[4]), math.sin(start[4])
    dx, dy = end[2] - start[2], end[3] - start[3]
    bx, by = c * dx + s * dy, -s * dx + c * dy
    dth = end[4] - start[4]
    motion = {"axial": abs(bx), "lateral": abs(by), "turn": abs(dth)}[FAMILIES[trial.family].motion]
    return motion / (end[0] - start[0])


# ------------------------------------------------------------------------------ the report


def gait_report(
    executor: Executor,
    *,
    budget: int = 30,
    revs: float = 8.0,
    warmup_revs: float = 2.0,
    families: Sequence[str] = ("pulse", "phase"),
    img_dir: Path | None = None,
) -> list[str]:
    """The table of docs/gaits.md: per surface of Table 2, the best speed and the best energy
    per metre the one-wheel families reached, against forth's open-loop duty -1."""
    from eccbridge.studies.sweep import TABLE2

    lines = [
        "| surface | mu | forth: speed (mm/s) | forth: energy (J/m) | best speed (mm/s) "
        "| found by | best energy (J/m) | at speed (mm/s) | found by |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for surface, mu in TABLE2:
        params = PlanarParams(mu=mu)
        forth = baseline_forth(params, revs, warmup_revs)
        found: dict[str, list[tuple[GaitResult, str]]] = {"speed": [], "efficiency": []}
        for objective in found:
            for family in families:
                res = search(family, objective, params, executor, budget=budget, revs=revs,
                             warmup_revs=warmup_revs)  # fmt: skip
                if res.best is not None:
                    found[objective].append((res.best, family))
                if img_dir is not None and objective == "efficiency" and family == families[0]:
                    slug = surface.lower().replace(" ", "-")
                    write_svg(img_dir / f"gaits-{slug}.svg", pareto_picture(res, forth))
        fast, fast_by = max(found["speed"], key=lambda b: b[0].speed)
        cheap, cheap_by = min(found["efficiency"], key=lambda b: b[0].energy_per_unit)
        lines.append(
            f"| {surface} | {mu:g} | {forth.speed * 1e3:.2f} | {forth.energy_per_unit:.1f} "
            f"| {fast.speed * 1e3:.2f} | {_label(fast, fast_by)} "
            f"| {cheap.energy_per_unit:.1f} | {cheap.speed * 1e3:.2f} | {_label(cheap, cheap_by)} |"
        )
    return lines


def _label(r: GaitResult, family: str) -> str:
    vals = dict(r.trial.values)
    if family == "pulse" and vals.get("base") == vals.get("peak") == 1.0:
        return "pulse (= duty -1)"
    text = ", ".join(f"{k} {v:.3g}" for k, v in r.trial.values)
    return f"{family} ({text})"


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m eccbridge.studies.optimize --report``: print the table of docs/gaits.md."""
    import argparse

    from eccbridge.studies.executors import make_executor

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--report", action="store_true", help="run the per-surface searches")
    ap.add_argument("--budget", type=int, default=30)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--img", type=Path, default=Path("docs/img"))
    args = ap.parse_args(argv)
    if not args.report:
        ap.error("nothing to do (--report)")
    with make_executor(args.scheduler, args.workers) as ex:
        for line in gait_report(ex, budget=args.budget, img_dir=args.img):
            print(line, flush=True)


if __name__ == "__main__":
    main()
