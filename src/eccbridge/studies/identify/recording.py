"""The run and the model overlaid in one Rerun recording (``fit --save``, ``compare --save``).

The measured run is logged as ``eccbridge replay`` logs a run's CSV (same entities, drawing and
blueprint); the model goes next to it, under the same views: ``model`` series in the body's
displacement, the wheel angle and the wheel speed, on the run's device-time timeline.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from eccbridge.errors import UsageError

from .overlay import Overlay

if TYPE_CHECKING:
    from eccbridge.recording.rerun_logger import ColumnLogger


def run_columns(path: str) -> dict[str, np.ndarray]:
    """A run CSV's columns as float arrays (ints where the CSV holds counts and flags)."""
    try:
        with Path(path).open(newline="", encoding="ascii") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror}") from None
    header, body = rows[0], [r for r in rows[1:] if r]
    data = np.array([[float(v) for v in r] for r in body], dtype=np.float64)
    cols = {name: data[:, j] for j, name in enumerate(header)}
    for name in ("seq", "enc0", "enc1", "flags", "mode0", "mode1"):
        if name in cols:
            cols[name] = cols[name].astype(np.int64)
    return cols


def log_overlay(columns: ColumnLogger, ov: Overlay) -> None:
    """Log the measured run (as replay does) and the model over it."""
    import rerun as rr

    from eccbridge.recording import blueprint as bp
    from eccbridge.recording import rerun_logger as rl

    cols = run_columns(ov.run.path)
    if ov.run.pose is not None and "x_m" not in cols:
        pose = ov.run.pose
        t = cols["t_s"]
        cols["x_m"] = np.interp(t, pose.t_s, pose.x_m)
        cols["y_m"] = np.zeros_like(t) if pose.y_m is None else np.interp(t, pose.t_s, pose.y_m)
        cols["theta_rad"] = (
            np.zeros_like(t) if pose.theta_rad is None else np.interp(t, pose.t_s, pose.theta_rad)
        )
    columns.counts_per_rev = ov.run.counts_per_rev
    columns.log_run(cols)
    rec = columns.rec

    def series(entity: str, t: np.ndarray, y: np.ndarray, name: str) -> None:
        ok = np.isfinite(y)
        if not np.any(ok):
            return
        rec.log(entity, rr.SeriesLines(names=[name], colors=[[214, 39, 40]]), static=True)
        rec.send_columns(
            entity,
            indexes=[rr.TimeColumn(rl.TIMELINE, duration=t[ok])],
            columns=rr.Scalars.columns(scalars=y[ok]),
        )

    x0 = float(ov.x_meas_m[0]) if ov.x_meas_m.size else 0.0
    series(f"{bp.DISPLACEMENT}/model", ov.t_pose_s, ov.model_x_m - x0, f"x ({ov.label})")
    t = ov.run.t_s
    series(f"{bp.TRUE_ANGLE}/model", t, ov.model_phi_rad, f"phi0 ({ov.label})")
    series(f"{bp.TRUE_SPEED}/model", t, ov.model_omega_rad_s, f"w0 ({ov.label})")
