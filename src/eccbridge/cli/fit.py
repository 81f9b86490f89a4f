"""``eccbridge fit``: the rig's parameters from a recorded run, each with its 95 % interval.

The line model (default) fits mu, M0 and k of a run of the longitudinal wheel; the planar model
(``--model planar``) fits mu and chosen turning parameters of a run of the transversal wheel
(docs/identification.md). Standard output gets the table (or ``--json``); progress goes to
standard error on a terminal. Bad input (a missing column, no motion, a run that cannot
identify what was asked) is one line and exit code 2; a model that does not explain the run is
reported after the table, no parameter file is written, and the exit code is 10.
"""

from __future__ import annotations

import datetime
from pathlib import Path

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.identifyopts import (
    model_overrides,
    output_options,
    progress_printer,
    run_options,
    save_outputs,
    show,
)
from eccbridge.cli.rerunopts import rerun_options
from eccbridge.errors import UsageError

ALIASES = {"M0": "M0_n_m", "k": "k_n_m_s"}
"""Short names ``--fit`` accepts for the motor's parameters."""


def _names(text: str | None, model: str) -> tuple[str, ...]:
    from eccbridge.studies.identify.linefit import LINE_FITTABLE
    from eccbridge.studies.identify.planarfit import PLANAR_DEFAULT

    if text is None:
        return LINE_FITTABLE if model == "line" else PLANAR_DEFAULT
    names = tuple(ALIASES.get(n.strip(), n.strip()) for n in text.split(",") if n.strip())
    if not names:
        raise UsageError("--fit needs at least one parameter name")
    if len(set(names)) != len(names):
        raise UsageError(f"--fit names a parameter twice: {text}")
    return names


@click.command(
    cls=OneLineCommand,
    help="Fit the model's parameters to RUN.csv (eccbridge run's CSV with the body's pose, or "
    "with --track): value and 95 % interval of each, checks that the model explains the run.",
)
@run_options
@click.option(
    "--fit",
    "fit_names",
    default=None,
    metavar="NAMES",
    help="Comma-separated parameters to fit [line: mu,M0,k; planar: mu,M0,k,Ic_kg_m2].",
)
@click.option(
    "--model",
    type=click.Choice(["line", "planar"]),
    default="line",
    show_default=True,
    help="line: the paper's 1-D model (wheel 0); planar: both wheels, the whole pose.",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    metavar="FILE.toml",
    help="Write the fitted parameters as a params file for simulate, sim and sweep (--params).",
)
@click.option(
    "--surface",
    "surface_name",
    default=None,
    metavar="NAME",
    help="Record the fitted mu in the surface library under NAME (then --mu NAME works).",
)
@output_options
@rerun_options
@one_line_errors
def command(
    run_csv: Path,
    track_csv: Path | None,
    counts_per_rev: int,
    params_file: Path | None,
    overrides: tuple[tuple[str, float], ...],
    mu: float | None,
    fit_names: str | None,
    model: str,
    out_path: Path | None,
    surface_name: str | None,
    report_dir: Path | None,
    as_json: bool,
    no_progress: bool,
    save_path: Path | None,
    viewer: bool,
) -> None:
    """Read, fit, show, then write what was asked (or say why not)."""
    from eccbridge.studies.identify import fit_run
    from eccbridge.studies.identify.errors import ModelMismatchError
    from eccbridge.studies.identify.report import table
    from eccbridge.studies.identify.rundata import load_run

    names = _names(fit_names, model)
    if surface_name is not None and "mu" not in names:
        raise UsageError("--surface records the fitted mu: add mu to --fit")
    run = load_run(run_csv, track=track_csv, counts_per_rev=counts_per_rev)
    items = model_overrides(overrides, mu)
    outcome = fit_run(run, model, names, params_file, items, progress=progress_printer(no_progress))
    findings = outcome.findings
    findings.meta.update({"run": str(run_csv), "model": model, "fitted": ", ".join(names)})
    lines = [
        f"fit of {run_csv} ({model} model, {run.duration_s:.2f} s, "
        f"{outcome.simulations} simulations)",
        "",
        table(findings.rows),
        "",
    ]
    for name, value, limit, ok, _text in findings.checks:
        lines.append(f"check: {name} = {value:.3g} (limit {limit:.3g}): {'ok' if ok else 'FAILED'}")
    lines += [f"note: {n}" for n in findings.notes]
    params_text = outcome.params_text(str(run_csv))
    show(findings, as_json, lines, {"model": model, "params_toml": params_text})
    save_outputs(findings, report_dir, save_path, viewer, params_text)
    if findings.problems:
        more = len(findings.problems) - 1
        raise ModelMismatchError(
            f"the {model} model does not explain {run_csv}: {findings.problems[0]}"
            + (f" (and {more} more; see the checks)" if more else "")
        )
    missing = [r for r in findings.rows if r.status.startswith("not identified")]
    if missing:
        r = missing[0]
        why = r.status.removeprefix("not identified: ")
        raise UsageError(
            f"{r.name} is not identified by {run_csv} ({why}); a longer run, or one of the "
            "identification profiles (examples/profiles/ident-*.toml) gives it"
        )
    if out_path is not None:
        try:
            out_path.write_text(params_text, encoding="utf-8")
        except OSError as exc:
            raise UsageError(f"cannot write {out_path}: {exc.strerror}") from None
        click.echo(
            f"parameters: {out_path} (use: eccbridge simulate --params {out_path})", err=True
        )
    if surface_name is not None:
        from eccbridge.surfaces import Surface, add_surface

        est = next(r for r in findings.rows if r.name == "mu")
        day = datetime.date.today().isoformat()
        where = add_surface(
            Surface(
                surface_name, est.value, f"eccbridge fit of {run_csv}, {day}", est.low, est.high
            )
        )
        click.echo(f"surface: {surface_name} (mu {est.value:.4g}) in {where}", err=True)
