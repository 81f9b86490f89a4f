"""A grid of planar-model experiments (the paper's Fig. 3 and 4), run over all cores.

Each case starts from rest, drives one wheel (``long``: the longitudinal one, ``trans``: the
transversal one) at a signed duty (the sense of rotation), and runs until that wheel has turned
``revs`` revolutions (the paper: 11 at about 125 rpm; duty 1 gives the 1-D model's 122 rpm).
It records the displacement along the case's axis, the heading change and the mean wheel speed.
A case the model cannot finish (lift-off, a pivoting foot) is recorded with its reason, not
dropped. Cases run in a :class:`concurrent.futures.ProcessPoolExecutor`; results come back in
the grid's order, so the table is the same for any number of workers.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from eccbridge.errors import UsageError
from eccbridge.plotting.svg import Series, line_plot, write_svg
from sim_backend.model.errors import ModelError
from sim_backend.model.planar import PlanarRig
from sim_backend.model.planar_params import PlanarParams

WHEELS = ("long", "trans")
TAU = 2.0 * math.pi
RPM = 60.0 / TAU
MAX_RUN_S = 60.0
"""Simulated seconds a case may take to turn its revolutions (a still wheel never does)."""
MAX_REVS = 1000.0
"""More revolutions than any case turns within :data:`MAX_RUN_S` (about 125 rpm)."""


@dataclass(frozen=True, slots=True)
class SweepCase:
    """One experiment of the grid."""

    mu: float
    duty: float
    wheel: str
    revs: float = 11.0
    max_steps: int = 200_000


@dataclass(frozen=True, slots=True)
class SweepResult:
    """Outcome of one case; ``status`` is ``ok`` or the model's one-line reason."""

    case: SweepCase
    displacement_m: float
    lateral_m: float
    rotation_rad: float
    mean_rpm: float
    duration_s: float
    status: str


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
    return [SweepCase(mu, d, w, revs) for w in wheels_l for d in duties_l for mu in mus_l]


def run_case(case: SweepCase) -> SweepResult:
    """Run one case from rest until the driven wheel has turned ``case.revs`` revolutions."""
    rig = PlanarRig(PlanarParams(mu=case.mu), max_steps=case.max_steps)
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


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_grid(
    cases: Sequence[SweepCase],
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[SweepResult]:
    """Run the cases on ``workers`` processes (all cores by default; 1: in this process).

    ``progress(done, total)`` is called after each case, in the cases' order.
    """
    n = default_workers() if workers is None else workers
    if n < 1:
        raise UsageError(f"workers must be >= 1, got {n}")
    out: list[SweepResult] = []

    def collect(results: Iterable[SweepResult]) -> list[SweepResult]:
        for r in results:
            out.append(r)
            if progress is not None:
                progress(len(out), len(cases))
        return out

    if n == 1 or len(cases) == 1:
        return collect(run_case(c) for c in cases)
    with ProcessPoolExecutor(max_workers=min(n, len(cases))) as pool:
        return collect(pool.map(run_case, cases))


COLUMNS = (
    "wheel",
    "duty",
    "mu",
    "displacement_mm",
    "lateral_mm",
    "rotation_deg",
    "mean_rpm",
    "duration_s",
    "status",
)


def rows(results: Sequence[SweepResult]) -> list[list[str]]:
    """Table rows (strings, fixed formats: deterministic output)."""
    out = []
    for r in results:
        out.append(
            [
                r.case.wheel,
                f"{r.case.duty:g}",
                f"{r.case.mu:g}",
                f"{r.displacement_m * 1e3:.3f}",
                f"{r.lateral_m * 1e3:.3f}",
                f"{math.degrees(r.rotation_rad):.3f}",
                f"{r.mean_rpm:.1f}",
                f"{r.duration_s:.3f}",
                r.status,
            ]
        )
    return out


def write_outputs(results: Sequence[SweepResult], out_dir: Path) -> tuple[Path, Path, Path]:
    """Write ``sweep.csv``, ``sweep.md`` and ``sweep.svg`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path, svg_path = out_dir / "sweep.csv", out_dir / "sweep.md", out_dir / "sweep.svg"
    table = rows(results)
    with csv_path.open("w", newline="") as fh:
        wr = csv.writer(fh, lineterminator="\n")
        wr.writerow(COLUMNS)
        wr.writerows(table)
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(r) + " |" for r in table]
    md_path.write_text("\n".join(lines) + "\n")
    write_svg(svg_path, picture(results))
    return csv_path, md_path, svg_path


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
