"""Grids of planar-model experiments over any parameter (the paper's Fig. 3 and 4 and more).

A case either drives one wheel (``long``: the longitudinal one, ``trans``: the transversal one)
at a signed duty (the sense of rotation) from rest until that wheel has turned ``revs``
revolutions (the paper: 11 at about 125 rpm), or runs a wheel-speed profile on the model as the
device would (:mod:`eccbridge.studies.profile_model`, ``sweep --profile``). The grid is the
product of ``--param NAME=v1,v2,...`` lists over any :class:`PlanarParams` name, the run's
``duty``, ``wheel`` and ``revs``, and with a profile its segments' parameters (``w0.mean``,
``w1.2.peak``: wheel, 1-based segment when not the first, parameter). It records the displacement
along the case's initial axis, across it, the heading change, the mean wheel speed, and for
profiles the electrical energy, the speed and the energy per metre over the steady window.
A case the model cannot finish (lift-off, a pivoting foot) is recorded with its reason, and a
case whose run raises is retried once and then recorded as failed: nothing is dropped. Cases run
on an :mod:`~eccbridge.studies.executors` executor (local processes, or Dask) and stream back as
they finish; the table is written in the grid's order, the same for any executor.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from eccbridge.errors import UsageError
from eccbridge.plotting.svg import Series, line_plot, write_svg
from eccbridge.profiles import Profile, Segment
from eccbridge.studies.executors import Executor, LocalExecutor, Outcome, RetryHook
from eccbridge.studies.executors import default_workers as default_workers
from eccbridge.studies.profile_model import run_profile_on_model
from sim_backend.model.errors import ModelError
from sim_backend.model.planar import PlanarRig
from sim_backend.model.planar_params import PLANAR_SPEC, PlanarParams

WHEELS = ("long", "trans")
TAU = 2.0 * math.pi
RPM = 60.0 / TAU
MAX_RUN_S = 60.0
"""Simulated seconds a case may take to turn its revolutions (a still wheel never does)."""
MAX_REVS = 1000.0
"""More revolutions than any case turns within :data:`MAX_RUN_S` (about 125 rpm)."""


RUN_NAMES = ("duty", "wheel", "revs")
"""Grid names that set the one-wheel run rather than the model."""
PROFILE_NAME = re.compile(r"^w([01])(?:\.([1-9][0-9]*))?\.([a-z_]+)$")
"""A profile parameter: ``w0.mean`` (first segment) or ``w1.2.peak`` (second segment)."""


@dataclass(frozen=True, slots=True)
class SweepCase:
    """One experiment of the grid (picklable: it travels to worker processes)."""

    mu: float
    duty: float
    wheel: str
    revs: float = 11.0
    max_steps: int = 200_000
    params: tuple[tuple[str, float], ...] = ()
    """Other :class:`PlanarParams` values than mu."""
    profile: Profile | None = None
    """Run this profile instead of one wheel at ``duty``."""
    varied: tuple[tuple[str, str], ...] = ()
    """The grid's parameters and this case's values, as the table shows them."""

    def planar_params(self) -> PlanarParams:
        """The model's parameters of this case."""
        return PlanarParams(mu=self.mu).with_values(**dict(self.params))


@dataclass(frozen=True, slots=True)
class SweepResult:
    """Outcome of one case; ``status`` is ``ok`` or the model's (or the run's) one-line reason."""

    case: SweepCase
    displacement_m: float
    lateral_m: float
    rotation_rad: float
    mean_rpm: float
    duration_s: float
    status: str
    energy_j: float | None = None
    speed_m_s: float | None = None
    energy_per_m: float | None = None
    """Profiles only: the whole run's electrical energy; over the steady window the speed and
    the energy per metre (``eccbridge.studies.profile_model``)."""


def grid(
    mus: Iterable[float], duties: Iterable[float], wheels: Iterable[str], revs: float = 11.0
) -> list[SweepCase]:
    """The cases of the full product, wheel-major, then duty, then mu."""
    mus_l, duties_l, wheels_l = list(mus), list(duties), list(wheels)
    if not (mus_l and duties_l and wheels_l):
        raise UsageError("the grid needs at least one mu, one duty and one wheel")
    for w in wheels_l:
        if w not in WHEELS:
            raise UsageError(f"unknown wheel {w!r} (known: {', '.join(WHEELS)})")
    for mu in mus_l:
        if not (math.isfinite(mu) and mu >= 0.0):
            raise UsageError(f"friction coefficient must be finite and >= 0, got {mu}")
    for d in duties_l:
        if not (math.isfinite(d) and 0.0 < abs(d) <= 1.0):
            raise UsageError(f"duty must be in [-1, 1] and not 0, got {d}")
    if not (math.isfinite(revs) and 0.0 < revs <= MAX_REVS):
        raise UsageError(f"revs must be in (0, {MAX_REVS:g}], got {revs}")
    return [
        SweepCase(mu, d, w, revs, varied=(("wheel", w), ("duty", f"{d:g}"), ("mu", f"{mu:g}")))
        for w in wheels_l
        for d in duties_l
        for mu in mus_l
    ]


def run_case(case: SweepCase) -> SweepResult:
    """Run one case from rest: its profile, or the driven wheel for ``case.revs`` revolutions."""
    if case.profile is not None:
        return _run_profile_case(case)
    rig = PlanarRig(case.planar_params(), max_steps=case.max_steps)
    d1, d2 = (case.duty, 0.0) if case.wheel == "long" else (0.0, case.duty)
    target = case.revs * TAU
    status = "ok"
    st = rig.state
    try:
        while True:
            phi = st.phi1_rad if case.wheel == "long" else st.phi2_rad
            if abs(phi) >= target or st.t_s > MAX_RUN_S:
                break
            st = rig.advance(0.005, d1, d2)
    except ModelError as exc:
        status = str(exc)
        st = rig.state
    if status == "ok" and st.t_s > MAX_RUN_S:
        status = f"not {case.revs:g} revolutions within {MAX_RUN_S:g} s"
    phi = abs(st.phi1_rad if case.wheel == "long" else st.phi2_rad)
    return SweepResult(
        case,
        st.x_m,  # the case starts with heading 0: x is along its axis, y across
        st.y_m,
        st.theta_rad,
        phi / st.t_s * RPM if st.t_s > 0 else 0.0,
        st.t_s,
        status,
    )


def _run_profile_case(case: SweepCase) -> SweepResult:
    assert case.profile is not None
    run = run_profile_on_model(case.planar_params(), case.profile, max_steps=case.max_steps)
    ref = 0 if case.profile.wheels.get(0) else 1
    revs = run.revolutions[ref]
    return SweepResult(
        case, run.dx_m, run.dy_m, run.dtheta_rad,
        revs * TAU / run.duration_s * RPM if run.duration_s > 0 else 0.0,
        run.duration_s, run.status, run.energy_j, run.speed_m_s, run.energy_per_m,
    )  # fmt: skip


def failed_result(case: SweepCase, error: str) -> SweepResult:
    """The row of a case whose run raised twice (kept, never dropped)."""
    nan = math.nan
    return SweepResult(case, nan, nan, nan, nan, nan, f"failed: {error}")


def run_sweep(
    cases: Sequence[SweepCase],
    executor: Executor,
    on_result: Callable[[int, SweepResult], None] | None = None,
    on_retry: RetryHook | None = None,
) -> list[SweepResult]:
    """Run the cases on ``executor``; ``on_result(index, result)`` as each finishes (any order).

    Returns the results in the cases' order. If the executor breaks down, its
    :class:`~eccbridge.studies.executors.ExecutorError` propagates after ``on_result`` has seen
    every result so far (the caller keeps them).
    """
    out: list[SweepResult | None] = [None] * len(cases)
    outcome: Outcome[SweepCase, SweepResult]
    for outcome in executor.run(run_case, cases, on_retry):
        res = outcome.value if outcome.value is not None else None
        if res is None:
            res = failed_result(outcome.item, outcome.error or "no result")
        out[outcome.index] = res
        if on_result is not None:
            on_result(outcome.index, res)
    return [r for r in out if r is not None]


def run_grid(
    cases: Sequence[SweepCase],
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[SweepResult]:
    """Run the cases on ``workers`` local processes (all cores by default; 1: in this process).

    ``progress(done, total)`` is called after each case as it finishes.
    """
    done = [0]

    def count(_i: int, _r: SweepResult) -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0], len(cases))

    with LocalExecutor(workers) as ex:
        return run_sweep(cases, ex, count)


# ------------------------------------------------------------------------------ grids


def _values(name: str, texts: Sequence[str]) -> list[str]:
    if not texts:
        raise UsageError(f"--param {name}: no values")
    if name == "wheel":
        for w in texts:
            if w not in WHEELS:
                raise UsageError(f"unknown wheel {w!r} (known: {', '.join(WHEELS)})")
        return list(texts)
    if name == "mu":  # a surface of the library by name, as wherever --mu is taken
        from eccbridge.surfaces import lookup_mu

        texts = [t if _is_number(t) else f"{lookup_mu(t)!r}" for t in texts]
    for t in texts:
        try:
            v = float(t)
        except ValueError:
            raise UsageError(f"--param {name}: {t!r} is not a number") from None
        if not math.isfinite(v):
            raise UsageError(f"--param {name}: {t!r} is not a finite number")
    return list(texts)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_param(item: str) -> tuple[str, list[str]]:
    """``NAME=v1,v2,...`` (one ``--param``) into the name and its value texts."""
    name, sep, rest = item.partition("=")
    name = name.strip()
    if not sep or not name:
        raise UsageError(f"--param: expected NAME=v1,v2,..., got {item!r}")
    return name, _values(name, [v.strip() for v in rest.split(",") if v.strip()])


def _with_profile_value(profile: Profile, name: str, value: float) -> Profile:
    m = PROFILE_NAME.match(name)
    assert m is not None
    wheel, seg_no, key = int(m.group(1)), int(m.group(2) or 1), m.group(3)
    segs = list(profile.wheels.get(wheel, ()))
    if not 1 <= seg_no <= len(segs):
        raise UsageError(f"--param {name}: the profile's w{wheel} has {len(segs)} segment(s)")
    seg = segs[seg_no - 1]
    if key == "revolutions" or key == "duration_s":
        if getattr(seg, key) is None:
            raise UsageError(f"--param {name}: that segment is not counted in {key}")
        revs, dur = (value, None) if key == "revolutions" else (None, value)
        new = Segment(seg.kind, seg.drive, seg.params, dur, revs)
    elif key in seg.params:
        new = Segment(seg.kind, seg.drive, {**seg.params, key: value}, seg.duration_s,
                      seg.revolutions)  # fmt: skip
    else:
        known = ", ".join([*seg.params, "revolutions" if seg.revolutions else "duration_s"])
        raise UsageError(f"--param {name}: a {seg.kind} segment has no {key} (known: {known})")
    segs[seg_no - 1] = new
    return dataclasses.replace(profile, wheels={**profile.wheels, wheel: tuple(segs)})


def sweep_cases(
    params: Sequence[tuple[str, Sequence[str]]],
    profile: Profile | None = None,
    revs: float = 11.0,
    max_steps: int = 200_000,
    base: PlanarParams | None = None,
) -> list[SweepCase]:
    """The product of the ``(name, values)`` lists (the first varies slowest); see the notes.

    ``base`` is the model's parameters before the grid's values (``sweep --params FILE``: a
    fitted twin of a physical rig); the grid's names override it."""
    names = [n for n, _ in params]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f"--param {dup[0]} given twice")
    for name in names:
        if name in PLANAR_SPEC or (name in RUN_NAMES and profile is None):
            continue
        if profile is not None and PROFILE_NAME.match(name):
            continue
        if name in RUN_NAMES:
            raise UsageError(f"--param {name}: with --profile the profile drives the wheels")
        raise UsageError(
            f"--param {name}: not a parameter (planar model names such as mu or m1_kg, duty, "
            f"wheel, revs, or with --profile w0.<segment parameter>)"
        )
    if not (math.isfinite(revs) and 0.0 < revs <= MAX_REVS):
        raise UsageError(f"revs must be in (0, {MAX_REVS:g}], got {revs}")
    defaults = PlanarParams().as_dict()
    base_values = {k: v for k, v in (base or PlanarParams()).as_dict().items() if v != defaults[k]}
    cases = []
    for combo in itertools.product(*[vals for _, vals in params]):
        values = dict(zip(names, combo, strict=True))
        model = dict(base_values)
        prof = profile
        for name, text in values.items():
            if name in PLANAR_SPEC:
                model[name] = float(text)
            elif prof is not None and PROFILE_NAME.match(name):
                prof = _with_profile_value(prof, name, float(text))
        duty = float(values.get("duty", 1.0))
        if profile is None and not (0.0 < abs(duty) <= 1.0):
            raise UsageError(f"duty must be in [-1, 1] and not 0, got {duty:g}")
        run_revs = float(values.get("revs", revs))
        if not (math.isfinite(run_revs) and 0.0 < run_revs <= MAX_REVS):
            raise UsageError(f"revs must be in (0, {MAX_REVS:g}], got {run_revs:g}")
        mu = model.pop("mu", PlanarParams().mu)
        PlanarParams(mu=mu).with_values(**model)  # every value checked before anything runs
        cases.append(
            SweepCase(
                mu,
                duty,
                str(values.get("wheel", "long")),
                run_revs,
                max_steps,
                tuple(sorted(model.items())),
                prof,
                tuple(values.items()),
            )
        )
    return cases


LEGACY_NAMES = ("wheel", "duty", "mu")
RESULT_COLUMNS = (
    "displacement_mm",
    "lateral_mm",
    "rotation_deg",
    "mean_rpm",
    "duration_s",
    "status",
)
PROFILE_COLUMNS = ("energy_j", "speed_mm_s", "energy_j_per_m")
COLUMNS = LEGACY_NAMES + RESULT_COLUMNS
"""The columns of a one-wheel grid over mu, duty and wheel (``eccbridge sweep``'s default)."""


def _names(results: Sequence[SweepResult]) -> list[str]:
    """The parameter columns: wheel, duty and mu of one-wheel runs (or mu alone with a
    profile), then the grid's other parameters in their order."""
    first = results[0].case if results else None
    profile = first is not None and first.profile is not None
    base = ["mu"] if profile else list(LEGACY_NAMES)
    varied = [n for n, _ in first.varied] if first is not None else []
    return base + [n for n in varied if n not in base]


def columns(results: Sequence[SweepResult]) -> list[str]:
    """The table's columns for these results."""
    profile = bool(results) and results[0].case.profile is not None
    return _names(results) + list(RESULT_COLUMNS) + (list(PROFILE_COLUMNS) if profile else [])


def row(result: SweepResult, names: Sequence[str]) -> list[str]:
    """One table row (strings, fixed formats: deterministic output)."""
    r, c = result, result.case
    given = dict(c.varied)
    own = {"wheel": c.wheel, "duty": f"{c.duty:g}", "mu": f"{c.mu:g}", "revs": f"{c.revs:g}"}
    out = [own[n] if n in own else given.get(n, "") for n in names]
    out += [
        f"{r.displacement_m * 1e3:.3f}",
        f"{r.lateral_m * 1e3:.3f}",
        f"{math.degrees(r.rotation_rad):.3f}",
        f"{r.mean_rpm:.1f}",
        f"{r.duration_s:.3f}",
        r.status,
    ]
    if c.profile is not None:
        nan = math.nan
        e, v, epm = r.energy_j, r.speed_m_s, r.energy_per_m
        out += [f"{nan if e is None else e:.3f}", f"{nan if v is None else v * 1e3:.3f}",
                f"{nan if epm is None else epm:.2f}"]  # fmt: skip
    return out


def rows(results: Sequence[SweepResult]) -> list[list[str]]:
    """Table rows in the results' order."""
    names = _names(results)
    return [row(r, names) for r in results]


class StreamedCsv:
    """``sweep.csv`` written as results arrive (completion order, flushed each row), so a run
    that dies keeps every row so far; :func:`write_outputs` rewrites it in the grid's order."""

    def __init__(self, path: Path, sample: Sequence[SweepResult]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._names = _names(sample)
        self._fh: IO[str] = path.open("w", newline="")
        self._wr = csv.writer(self._fh, lineterminator="\n")
        self._wr.writerow(columns(sample))
        self._fh.flush()

    def add(self, result: SweepResult) -> None:
        """One finished case."""
        self._wr.writerow(row(result, self._names))
        self._fh.flush()

    def close(self) -> None:
        """Close the file."""
        self._fh.close()


def write_outputs(results: Sequence[SweepResult], out_dir: Path) -> tuple[Path, Path, Path]:
    """Write ``sweep.csv``, ``sweep.md`` and ``sweep.svg`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path, svg_path = out_dir / "sweep.csv", out_dir / "sweep.md", out_dir / "sweep.svg"
    table = rows(results)
    cols = columns(results)
    with csv_path.open("w", newline="") as fh:
        wr = csv.writer(fh, lineterminator="\n")
        wr.writerow(cols)
        wr.writerows(table)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(r) + " |" for r in table]
    md_path.write_text("\n".join(lines) + "\n")
    legacy = all(n in LEGACY_NAMES for n in _names(results)) and not (
        results and results[0].case.profile is not None
    )
    write_svg(svg_path, picture(results) if legacy else grid_picture(results))
    return csv_path, md_path, svg_path


def grid_picture(results: Sequence[SweepResult]) -> str:
    """The grid's last numeric parameter on x; one series per combination of the others; the
    displacement (one-wheel runs) or the steady speed (profiles) on y."""
    if not results:
        return line_plot([], title="sweep: no results", xlabel="", ylabel="")
    varied = [n for n, _ in results[0].case.varied]
    numeric = [n for n in varied if n != "wheel"]
    x_name = numeric[-1] if numeric else "mu"
    profile = results[0].case.profile is not None

    def x_of(r: SweepResult) -> float:
        given = dict(r.case.varied)
        return float(given[x_name]) if x_name in given else r.case.mu

    groups: dict[tuple[tuple[str, str], ...], list[SweepResult]] = {}
    for r in results:
        key = tuple((n, v) for n, v in r.case.varied if n != x_name)
        groups.setdefault(key, []).append(r)
    series = []
    for key, rs in groups.items():
        rs = sorted(rs, key=x_of)
        if profile:
            ys = [
                r.speed_m_s * 1e3 if r.status == "ok" and r.speed_m_s is not None else math.nan
                for r in rs
            ]
        else:
            ys = [r.displacement_m * 1e3 if r.status == "ok" else math.nan for r in rs]
        label = ", ".join(f"{n} {v}" for n, v in key) or ("speed" if profile else "displacement")
        series.append(Series(label, [x_of(r) for r in rs], ys, markers=True))
    what = "steady speed (mm/s)" if profile else "displacement along the axis (mm)"
    return line_plot(
        series, title=f"Planar model: {what} against {x_name}", xlabel=x_name, ylabel=what
    )


def picture(results: Sequence[SweepResult]) -> str:
    """Displacement (mm, longitudinal runs) and rotation (deg, transversal runs) against mu."""
    series: list[Series] = []
    groups: dict[tuple[str, float], list[SweepResult]] = {}
    for r in results:
        groups.setdefault((r.case.wheel, r.case.duty), []).append(r)
    for (wheel, duty), rs in groups.items():
        rs = sorted(rs, key=lambda r: r.case.mu)
        xs = [r.case.mu for r in rs]
        if wheel == "long":
            ys = [abs(r.displacement_m) * 1e3 if r.status == "ok" else math.nan for r in rs]
            label = f"|displacement| mm, longitudinal, duty {duty:g}"
        else:
            ys = [abs(math.degrees(r.rotation_rad)) if r.status == "ok" else math.nan for r in rs]
            label = f"|rotation| deg, transversal, duty {duty:g}"
        series.append(Series(label, xs, ys, markers=True))
    return line_plot(
        series,
        title="Planar model: 11 revolutions from rest against the friction coefficient",
        xlabel="friction coefficient mu",
        ylabel="displacement (mm) / rotation (deg)",
    )


TABLE2 = (
    ("Laminated chipboard 1", 0.31),
    ("Plastic", 0.32),
    ("Plywood", 0.34),
    ("Laminated chipboard 2", 0.35),
    ("Glass", 0.52),
)


def _trend(values: Sequence[float]) -> str:
    if any(math.isnan(v) for v in values):
        return "not determined (runs not finished)"
    falls = all(b < a for a, b in itertools.pairwise(values))
    return "falls monotonically" if falls else "does not fall monotonically"


def paper_grid(max_steps: int = 60_000) -> list[SweepCase]:
    """The paper's experiments (Fig. 3 and 4): both wheels, both senses, Table 2's surfaces."""
    return [
        SweepCase(mu, d, w, 11.0, max_steps)
        for w in WHEELS
        for d in (1.0, -1.0)
        for _n, mu in TABLE2
    ]


def reproduction_section(results: Sequence[SweepResult], svg_name: str) -> list[str]:
    """The planar part of ``docs/paper-reproduction.md``; every claim comes from the data."""
    lines = [
        "## The planar model: Fig. 3 and 4",
        "",
        "Planar model (`sim_backend.model.planar`, see [planar-model.md](planar-model.md)) with "
        "the default `PlanarParams`, started from rest, one wheel driven at duty +1 or -1 "
        "until it has turned 11 revolutions (the paper: 11 revolutions at 125 rpm). The grid "
        "of `eccbridge sweep` with its defaults; x is along the case's initial heading.",
        "",
        "| wheel | duty | surface | mu | displacement (mm) | lateral (mm) | rotation (deg) "
        "| mean rpm | status |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    names = {mu: name for name, mu in TABLE2}
    for r in results:
        c = r.case
        lines.append(
            f"| {c.wheel} | {c.duty:g} | {names.get(c.mu, '-')} | {c.mu:g} "
            f"| {r.displacement_m * 1e3:.2f} | {r.lateral_m * 1e3:.2f} "
            f"| {math.degrees(r.rotation_rad):.2f} | {r.mean_rpm:.1f} | {r.status} |"
        )
    lines += ["", f"![displacement and rotation against mu](img/{svg_name})", ""]
    for wheel, what in (("long", "displacement"), ("trans", "rotation")):
        for duty in sorted({r.case.duty for r in results if r.case.wheel == wheel}):
            rs = sorted(
                (r for r in results if r.case.wheel == wheel and r.case.duty == duty),
                key=lambda r: r.case.mu,
            )
            vals = [
                (abs(r.displacement_m) if wheel == "long" else abs(r.rotation_rad))
                if r.status == "ok"
                else math.nan
                for r in rs
            ]
            lines.append(
                f"- {wheel}, duty {duty:g}: the {what} {_trend(vals)} as mu rises "
                f"over {', '.join(f'{r.case.mu:g}' for r in rs)}."
            )
    lines.append("")
    return lines
