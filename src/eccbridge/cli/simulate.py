"""``eccbridge simulate``: integrate the paper's single-eccentric model offline.

Defaults are the paper's Table 3 with the case at rest; the trajectory goes to a CSV file (or
standard output) and a short summary to standard error. Parameters come from Table 3, then
``--params FILE.toml``, then each ``--param NAME=VALUE`` in order, then ``--mu``. Bad input of any
kind ends in one line ``eccbridge: error: ...`` and exit code 2; a run that leaves the model's
domain (lift-off, singular equations) ends in one line and the model-error exit code.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path
from typing import Any, TextIO

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.recordopts import (
    RecordingRequest,
    close_recording,
    open_recording,
    recording_options,
)
from eccbridge.cli.values import FINITE, FRICTION, PARAM, POSITIVE, overrides_of
from eccbridge.errors import UsageError

CSV_COLUMNS = (
    "t_s",
    "x_m",
    "v_m_s",
    "phi_rad",
    "omega_rad_s",
    "N_n",
    "F_n",
    "M_n_m",
    "mode",
)


@click.command(cls=OneLineCommand)
@click.option(
    "--duration",
    "duration_s",
    type=POSITIVE,
    default=10.0,
    show_default=True,
    metavar="S",
    help="Simulated time in seconds.",
)
@click.option(
    "--mu", type=FRICTION, default=None, metavar="X|SURFACE",
    help="Friction coefficient, or a surface of the library (glass, ...) [Table 3: 0.3].",
)  # fmt: skip
@click.option(
    "--duty",
    type=FINITE,
    default=1.0,
    show_default=True,
    help="Motor duty in [-1, 1]; the torque is duty*M0 - k*omega.",
)
@click.option(
    "--param",
    "params",
    type=PARAM,
    multiple=True,
    metavar="NAME=VALUE",
    help="Override one parameter (repeatable), e.g. --param m_kg=1.5.",
)
@click.option(
    "--params",
    "params_file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    metavar="FILE.toml",
    help="TOML file of NAME = number lines, applied before --param.",
)
@click.option(
    "--rate",
    "rate_hz",
    type=POSITIVE,
    default=100.0,
    show_default=True,
    metavar="HZ",
    help="Output samples per second.",
)
@click.option(
    "--csv",
    "csv_path",
    type=str,
    default=None,
    metavar="FILE",
    help="Write the trajectory as CSV to FILE ('-' for standard output).",
)
@recording_options
@one_line_errors
def command(
    duration_s: float,
    mu: float | None,
    duty: float,
    params: tuple[tuple[str, float], ...],
    params_file: Path | None,
    rate_hz: float,
    csv_path: str | None,
    recording: RecordingRequest,
) -> None:
    """Integrate the paper's single-eccentric model (Table 3, from rest) and write x(t).

    Parameter names: m_kg, m1_kg, a_m, mu, g_m_s2, M0_n_m, k_n_m_s. The CSV has a header row and
    the columns t_s, x_m, v_m_s, phi_rad, omega_rad_s, N_n, F_n, M_n_m, mode (stick or slip).
    """
    from sim_backend.model.motor import check_duty
    from sim_backend.model.params import Params

    check_duty(duty)
    model_params = Params.from_sources(params_file, overrides_of(params, mu))
    if duration_s * rate_hz > 50_000_000:
        raise UsageError("--duration times --rate asks for more than 50 million samples")

    from sim_backend.model.line import simulate

    meta = {"command": "simulate", "profile": f"duty {duty:g} for {duration_s:g} s",
            "parameters": ", ".join(f"{k} = {v!r}" for k, v in model_params.as_dict().items()),
            "rate": f"{rate_hz:g} Hz"}  # fmt: skip
    recorders = open_recording(recording, meta)
    try:
        traj = simulate(model_params, duration_s, duty=duty, rate_hz=rate_hz)
        if recorders is not None:
            recorders.log_model(_columns(traj))
    finally:
        close_recording(recorders)

    if csv_path is not None:
        if csv_path == "-":
            _write_csv(sys.stdout, traj)
        else:
            try:
                with open(csv_path, "w", newline="", encoding="utf-8") as fh:
                    _write_csv(fh, traj)
            except OSError as exc:
                raise UsageError(f"cannot write {csv_path}: {exc.strerror}") from exc

    fin = traj.final
    revs = (fin.phi_rad - traj.initial.phi_rad) / (2.0 * math.pi)
    counts: dict[str, int] = {}
    for tr in traj.transitions:
        counts[tr.kind.value] = counts.get(tr.kind.value, 0) + 1
    events = ", ".join(f"{n} {k}" for k, n in sorted(counts.items())) or "none"
    click.echo(
        f"simulated {duration_s:g} s (mu = {model_params.mu:g}, duty = {duty:g}): "
        f"x = {fin.x_m * 1e3:.3f} mm, mean v = {fin.x_m / duration_s * 1e3:.3f} mm/s, "
        f"{revs:.2f} wheel revolutions (mean {revs / duration_s * 60:.1f} rpm), "
        f"stick {traj.stick_share * 100:.1f} % of the time; transitions: {events}",
        err=True,
    )


def _columns(traj: Any) -> dict[str, Any]:
    """The trajectory as arrays named like the CSV's columns (for the Rerun recording)."""
    import numpy as np

    cols: dict[str, Any] = {name: np.asarray(getattr(traj, name)) for name in CSV_COLUMNS[:-1]}
    cols["mode"] = np.array([m.value for m in traj.mode])
    return cols


def _write_csv(fh: TextIO, traj: Any) -> None:
    writer = csv.writer(fh, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for row in zip(
        traj.t_s,
        traj.x_m,
        traj.v_m_s,
        traj.phi_rad,
        traj.omega_rad_s,
        traj.N_n,
        traj.F_n,
        traj.M_n_m,
        traj.mode,
        strict=True,
    ):
        writer.writerow([*(repr(v) for v in row[:-1]), row[-1].value])
