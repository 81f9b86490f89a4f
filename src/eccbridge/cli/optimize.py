"""``eccbridge optimize``: search a family of wheel profiles for the best gait on a surface.

The search (:mod:`eccbridge.studies.optimize`) runs Optuna trials on the planar model, on local
processes or a Dask cluster; trials stream into ``trials.csv`` as they finish. At the end:
``best.toml`` (ready for ``eccbridge run``), ``trials.csv``/``trials.md`` and ``pareto.svg``
(speed against energy, the Pareto front), and with ``--validate PORT`` the best profile run on a
rig and its measured speed set against the prediction.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.output import Report, json_option
from eccbridge.cli.rerunopts import warn
from eccbridge.cli.studyopts import executor_options
from eccbridge.cli.values import FiniteFloat
from eccbridge.errors import UsageError

if TYPE_CHECKING:
    from click._termui_impl import ProgressBar

    from eccbridge.studies.optimize import GaitResult

FAMILY_NAMES = ("pulse", "phase", "sideways", "spin")
OBJECTIVE_NAMES = ("speed", "efficiency", "straightness")


def surface_mu(name: str) -> float:
    """The friction coefficient of a surface of Table 2 (any case, dashes or spaces)."""
    from eccbridge.studies.sweep import TABLE2

    key = name.strip().lower().replace("-", " ").replace("_", " ")
    for surface, mu in TABLE2:
        if surface.lower() == key:
            return mu
    known = ", ".join(s.lower().replace(" ", "-") for s, _ in TABLE2)
    raise UsageError(f"--surface: unknown surface {name!r} (Table 2: {known})")


@click.command(cls=OneLineCommand, help="Search a family of wheel profiles for the fastest, "
               "cheapest or straightest gait on a surface (planar model, Optuna); writes "
               "best.toml, trials.csv, trials.md and pareto.svg.")  # fmt: skip
@click.option("--mu", type=FiniteFloat(), default=None, help="Friction coefficient of the surface.")
@click.option("--surface", default=None,
              help="A surface of Table 2 instead of --mu (laminated-chipboard-1, plastic, "
              "plywood, laminated-chipboard-2, glass).")  # fmt: skip
@click.option("--objective", type=click.Choice(OBJECTIVE_NAMES), default="speed",
              show_default=True, help="What the best gait is best at.")  # fmt: skip
@click.option("--family", type=click.Choice(FAMILY_NAMES), default="pulse", show_default=True,
              help="pulse: duty pulses locked to the longitudinal wheel's angle; phase: its "
              "speed modulated with its angle; sideways, spin: both wheels.")  # fmt: skip
@click.option("--budget", type=int, default=60, show_default=True, help="Number of trials.")
@click.option("--revs", type=FiniteFloat(), default=8.0, show_default=True,
              help="Revolutions per trial (both wheels: revs/2 seconds).")  # fmt: skip
@click.option(
    "--warmup",
    "warmup_revs",
    type=FiniteFloat(),
    default=2.0,
    show_default=True,
    help="Spin-up revolutions at full duty before the gait (one-wheel families).",
)
@click.option("--min-speed", "min_speed", type=FiniteFloat(), default=5.0, show_default=True,
              help="Efficiency and straightness count only gaits faster than this (mm/s, or "
              "deg/s for spin).")  # fmt: skip
@click.option(
    "--param",
    "model_params",
    multiple=True,
    metavar="NAME=VALUE",
    help="A planar-model parameter (repeatable).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="The sampler's seed.")
@executor_options
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=Path("optimize-out"),
              show_default=True, help="Directory for the outputs.")  # fmt: skip
@click.option("--validate", "validate_port", default=None, metavar="PORT",
              help="Run the best profile on this rig (e.g. sim://?lockstep=1&mu=0.31) and "
              "compare its measured speed with the prediction.")  # fmt: skip
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@json_option
@one_line_errors
def command(
    mu: float | None,
    surface: str | None,
    objective: str,
    family: str,
    budget: int,
    revs: float,
    warmup_revs: float,
    min_speed: float,
    model_params: tuple[str, ...],
    seed: int,
    workers: int | None,
    scheduler: str | None,
    out_dir: Path,
    validate_port: str | None,
    no_progress: bool,
) -> None:
    """Search, write the outputs, summarise; validate on a rig if asked."""
    from eccbridge.studies import optimize as opt
    from eccbridge.studies.executors import ExecutorError, make_executor
    from sim_backend.model.planar_params import PlanarParams

    if (mu is None) == (surface is None):
        raise UsageError("give the surface as --mu X or --surface NAME (one of them)")
    mu_value = surface_mu(surface) if surface is not None else mu
    assert mu_value is not None
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    if not (math.isfinite(min_speed) and min_speed >= 0):
        raise UsageError(f"--min-speed must be >= 0, got {min_speed:g}")
    params = PlanarParams(mu=mu_value).with_overrides(model_params)
    u = opt.units(family)
    min_speed_si = min_speed / u.speed_scale
    opt._optuna()  # a missing extra is one line before anything starts
    streamed = opt.StreamedTrials(out_dir / "trials.csv", family)
    bar: ProgressBar[int]
    try:
        with (
            make_executor(scheduler, workers) as executor,
            click.progressbar(
                length=budget,
                label=f"{family}/{objective} on {executor.description}",
                file=sys.stderr,
                show_eta=True,
                hidden=no_progress or not sys.stderr.isatty(),
            ) as bar,
        ):

            def on_result(r: opt.GaitResult) -> None:
                streamed.add(r)
                bar.update(1)

            def on_retry(index: int, error: str) -> None:
                warn(f"a trial failed ({error}); retrying once")

            result = opt.search(
                family, objective, params, executor, budget=budget, revs=revs,
                warmup_revs=warmup_revs, min_speed=min_speed_si, seed=seed,
                on_result=on_result, on_retry=on_retry,
            )  # fmt: skip
    except ExecutorError as exc:
        raise ExecutorError(f"{exc}; trials so far in {streamed.path}") from None
    finally:
        streamed.close()
    baseline = opt.baseline_forth(params, revs, warmup_revs)
    files = opt.write_outputs(result, baseline, out_dir)
    report = Report("optimize")
    report.add("family", family)
    report.add("objective", objective)
    report.add("trials", len(result.results))
    report.add("failed", result.failed)
    report.add("best", _gait(result.best))
    report.add("baseline_forth", _gait(baseline))
    report.add("files", files)
    report.add_lines("summary", opt.summary_lines(result, baseline, files))
    if validate_port is not None:
        if result.best is None:
            raise UsageError("--validate: no trial finished, nothing to validate")
        from eccbridge.cli.rigopts import open_rig

        with open_rig(validate_port, 115200, 5.0, None) as rig:
            measured = opt.measure_on_rig(rig, result.best)
        predicted = result.best.speed
        ratio = measured / predicted if predicted > 0 else math.nan
        report.add(
            "validated",
            {"port": validate_port, "measured_speed": measured, "predicted_speed": predicted},
            f"validated on {validate_port}: {u.show_speed(measured):.2f} {u.speed} measured, "
            f"{u.show_speed(predicted):.2f} {u.speed} predicted ({(ratio - 1) * 100:+.1f} %)",
        )
    report.emit()


def _gait(r: GaitResult | None) -> dict[str, Any] | None:
    """A trial for ``--json``: its parameters and measurements (SI units, module notes)."""
    if r is None:
        return None
    return {"values": dict(r.trial.values), "speed": r.speed, "energy_per_unit": r.energy_per_unit,
            "off_axis": r.off_axis, "status": r.status}  # fmt: skip
