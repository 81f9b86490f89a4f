"""Options and output shared by ``eccbridge fit`` and ``eccbridge compare``.

Both read a run (and optionally a track), take the model's parameters as ``simulate`` does
(``--params FILE.toml``, then ``--param NAME=VALUE``, then ``--mu``, which also takes a surface
of the library: ``$ECCBRIDGE_SURFACES`` or ``~/.config/eccbridge/surfaces.toml``), print a table
or ``--json`` on standard output, and can write a report directory and a Rerun recording of the
run and the model overlaid.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from eccbridge.cli.rerunopts import close_recording, open_recording
from eccbridge.cli.values import FRICTION, PARAM, overrides_of

if TYPE_CHECKING:
    from eccbridge.studies.identify.report import Findings

F = TypeVar("F", bound=Callable[..., Any])


def run_options(func: F) -> F:
    """The run, its track, the encoder's resolution and the model's parameters."""
    options = [
        click.argument(
            "run_csv", metavar="RUN.csv", type=click.Path(dir_okay=False, path_type=Path)
        ),
        click.option(
            "--track",
            "track_csv",
            type=click.Path(dir_okay=False, path_type=Path),
            default=None,
            metavar="TRACK.csv",
            help="The body's pose from a tracker, on device time (t_s, x_m[, y_m, "
            "theta_rad]); replaces the run's own x_m.",
        ),
        click.option(
            "--counts-per-rev",
            type=click.IntRange(1, 1_000_000),
            default=1920,
            show_default=True,
            help="Encoder counts per wheel revolution of the rig.",
        ),
        click.option(
            "--params",
            "params_file",
            type=click.Path(dir_okay=False, path_type=Path),
            default=None,
            metavar="FILE.toml",
            help="The model's parameters (NAME = number lines), before --param.",
        ),
        click.option(
            "--param",
            "overrides",
            type=PARAM,
            multiple=True,
            metavar="NAME=VALUE",
            help="Set one model parameter (repeatable).",
        ),
        click.option(
            "--mu",
            type=FRICTION,
            default=None,
            metavar="X|SURFACE",
            help="Friction coefficient, a number or a surface of the library "
            "(glass, plywood, ...; see docs/identification.md).",
        ),
    ]
    for opt in reversed(options):
        func = opt(func)
    return func


def output_options(func: F) -> F:
    """``--report DIR``, ``--json``, ``--no-progress`` (``--save``/``--viewer`` come separately)."""
    options = [
        click.option(
            "--report",
            "report_dir",
            type=click.Path(file_okay=False, path_type=Path),
            default=None,
            metavar="DIR",
            help="Write report.md and its SVG pictures to DIR.",
        ),
        click.option(
            "--json", "as_json", is_flag=True, help="Print the results as JSON instead of a table."
        ),
        click.option("--no-progress", is_flag=True, help="No progress lines on standard error."),
    ]
    for opt in reversed(options):
        func = opt(func)
    return func


def model_overrides(overrides: tuple[tuple[str, float], ...], mu: float | None) -> Any:
    """``--param`` (in order) then ``--mu`` as one set of overrides (numbers already)."""
    return overrides_of(overrides, mu)


def progress_printer(no_progress: bool) -> Callable[[str], None] | None:
    """Progress lines on standard error when it is a terminal (and not switched off)."""
    if no_progress or not sys.stderr.isatty():
        return None

    def say(message: str) -> None:
        click.echo(f"  {message}", err=True)

    return say


def show(findings: Findings, as_json: bool, lines: list[str], extra: dict[str, Any]) -> None:
    """The results on standard output: the table's lines, or one JSON document."""
    from eccbridge.studies.identify.report import to_json

    if as_json:
        click.echo(json.dumps(to_json(findings, extra), indent=2))
    else:
        for line in lines:
            click.echo(line)


def save_outputs(
    findings: Findings,
    report_dir: Path | None,
    save_path: Path | None,
    viewer: bool,
    params_text: str | None = None,
) -> None:
    """The report directory and the Rerun recording, when asked for."""
    from eccbridge.studies.identify.report import write_report

    if report_dir is not None:
        path = write_report(report_dir, findings, params_text)
        click.echo(f"report: {path}", err=True)
    if save_path is not None or viewer:
        from eccbridge.studies.identify.recording import log_overlay

        columns = open_recording(save_path, viewer, {"command": findings.title, **findings.meta})
        try:
            if columns is not None:
                log_overlay(columns, findings.overlay)
        finally:
            close_recording(columns)
        if save_path is not None:
            click.echo(f"recording: {save_path} (open it with: rerun {save_path})", err=True)
