"""``eccbridge compare``: the model with given parameters against a recorded run.

The line model is driven by the run's own duty from its first row (``--drive duty``, the test
of a twin) or by its measured wheel angle (``--drive angle``, the case's response alone), and
compared with the run: RMS and final displacement difference, the step per wheel revolution,
with the same pictures and recording as ``eccbridge fit`` (docs/identification.md).
"""

from __future__ import annotations

from pathlib import Path

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.identifyopts import (
    model_overrides,
    output_options,
    run_options,
    save_outputs,
    show,
)
from eccbridge.cli.rerunopts import rerun_options


@click.command(
    cls=OneLineCommand,
    help="Compare the line model (Table 3, --params, --param, --mu) with RUN.csv: RMS and "
    "final displacement difference, step per revolution, pictures (--report), recording (--save).",
)
@run_options
@click.option(
    "--drive",
    type=click.Choice(["duty", "angle"]),
    default="duty",
    show_default=True,
    help="duty: the model runs on the run's duty from rest; angle: the prescribed-motion model "
    "follows the measured wheel angle (the motor left out).",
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
    drive: str,
    report_dir: Path | None,
    as_json: bool,
    no_progress: bool,
    save_path: Path | None,
    viewer: bool,
) -> None:
    """Read, drive the model, print the numbers, write what was asked."""
    from eccbridge.studies.identify import line_params
    from eccbridge.studies.identify.compare import compare_run
    from eccbridge.studies.identify.report import Findings, agreement_lines
    from eccbridge.studies.identify.rundata import load_run

    del no_progress  # a comparison is one simulation: nothing to report on the way
    run = load_run(run_csv, track=track_csv, counts_per_rev=counts_per_rev)
    params = line_params(params_file, model_overrides(overrides, mu))
    result = compare_run(run, params, drive)
    shown = ", ".join(f"{k} = {v:g}" for k, v in params.as_dict().items())
    meta = {"run": str(run_csv), "drive": drive, "parameters": shown}
    findings = Findings(f"eccbridge compare (line model, drive {drive})", result.overlay, meta=meta)
    if result.failed:
        findings.notes.append(f"the model stopped: {result.failed}")
    lines = [f"compare {run_csv} with the line model driven by the {drive} ({shown})", ""]
    lines += agreement_lines(findings.agreement) + [f"note: {n}" for n in findings.notes]
    show(findings, as_json, lines, {"drive": drive, "parameters_used": params.as_dict()})
    save_outputs(findings, report_dir, save_path, viewer)
