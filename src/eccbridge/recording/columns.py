"""The columns of a recorded run: names, types and units, in one table for every recorder.

The CSV writer, the arrays of :class:`~eccbridge.recording.telemetry.TelemetryTable`, the Rerun
logger and the MCAP channels' JSON schemas all name, type and document a run's quantities from
:data:`TELEMETRY`, :data:`POSE` and :data:`TRUTH_EXTRA` (docs/recording.md prints the table), so
a column means the same thing in each. :func:`samples_to_columns` turns rig samples into those
columns, one numpy array per name, in one pass (the cheap way at a thousand samples a second).
The tables themselves need no numpy (types are numpy's names), so ``run --csv`` does not load
it: importing numpy takes a second or more of a loaded machine's start-up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from eccbridge.rig.samples import Sample

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    Columns = dict[str, npt.NDArray[np.generic]]
    """Named columns of equal length."""
else:
    Columns = dict

Kind = Literal["float64", "int64", "str"]
"""A column's numpy type, by name (``np.dtype(kind)``)."""


@dataclass(frozen=True, slots=True)
class Column:
    """One recorded quantity: its name (unit suffix included), numpy type, unit and meaning."""

    name: str
    dtype: Kind
    unit: str
    meaning: str


TELEMETRY = (
    Column("t_s", "float64", "s", "device time since the first telemetry frame (unwrapped)"),
    Column("seq", "int64", "", "telemetry sequence number (gaps: lost frames)"),
    Column("enc0", "int64", "counts", "wheel 0 encoder (counts_per_rev a revolution)"),
    Column("enc1", "int64", "counts", "wheel 1 encoder"),
    Column("w0_rad_s", "float64", "rad/s", "wheel 0 measured speed"),
    Column("w1_rad_s", "float64", "rad/s", "wheel 1 measured speed"),
    Column("sp0_rad_s", "float64", "rad/s", "wheel 0 speed setpoint"),
    Column("sp1_rad_s", "float64", "rad/s", "wheel 1 speed setpoint"),
    Column("duty0", "float64", "1", "wheel 0 applied duty, -1 to 1"),
    Column("duty1", "float64", "1", "wheel 1 applied duty, -1 to 1"),
    Column("flags", "int64", "bits", "TELEMETRY.flags (docs/protocol.md)"),
    Column("mode0", "int64", "", "wheel 0 mode: 0 idle, 1 duty, 2 speed, 3 profile"),
    Column("mode1", "int64", "", "wheel 1 mode"),
)
"""Every telemetry sample: the CSV's first columns, in its order."""

POSE = (
    Column("x_m", "float64", "m", "case centre x on the plane (ground truth)"),
    Column("y_m", "float64", "m", "case centre y on the plane (ground truth)"),
    Column("theta_rad", "float64", "rad", "case heading, counter-clockwise (ground truth)"),
)
"""The ground truth's pose: in the CSV when the device has ground truth (NaN where lost)."""

TRUTH_EXTRA = (
    Column("phi0_rad", "float64", "rad", "wheel 0 true angle from the downward vertical"),
    Column("phi1_rad", "float64", "rad", "wheel 1 true angle"),
    Column("normal_n", "float64", "N", "normal force of the plane on the feet"),
    Column("friction_x_n", "float64", "N", "friction force, x"),
    Column("friction_y_n", "float64", "N", "friction force, y"),
    Column("contact", "float64", "", "contact mode: 0 stick, 1 slip, 2 pivot"),
)
"""Ground-truth fields a live sample carries beyond the pose (not in the CSV)."""

MODEL = (
    Column("t_s", "float64", "s", "simulated time"),
    Column("x_m", "float64", "m", "case position"),
    Column("v_m_s", "float64", "m/s", "case velocity"),
    Column("phi_rad", "float64", "rad", "eccentric angle from the downward vertical"),
    Column("omega_rad_s", "float64", "rad/s", "eccentric angular speed"),
    Column("N_n", "float64", "N", "normal force"),
    Column("F_n", "float64", "N", "friction force"),
    Column("M_n_m", "float64", "N m", "motor torque"),
    Column("mode", "str", "", "stick or slip"),
)
"""``eccbridge simulate``'s trajectory (the line model): its CSV's columns."""

CAMERA = (
    Column("t_s", "float64", "s", "device time of the frame (video time without a clock fit)"),
    Column("frame", "int64", "", "frame index in the video"),
    Column("x_m", "float64", "m", "case centre x on the plane, as the camera saw it"),
    Column("y_m", "float64", "m", "case centre y on the plane, as the camera saw it"),
    Column("theta_rad", "float64", "rad", "case heading, counter-clockwise, as seen"),
    Column("phi0_rad", "float64", "rad", "wheel 0 optical angle from the downward vertical"),
    Column("phi1_rad", "float64", "rad", "wheel 1 optical angle"),
    Column("reproj_px", "float64", "px", "marker corners' reprojection error, median"),
)
"""``eccbridge track``'s poses (NaN in a frame where the case was not found)."""

BASE_COLUMNS = tuple(c.name for c in TELEMETRY)
TRUTH_COLUMNS = tuple(c.name for c in POSE)
BY_NAME = {c.name: c for c in (*TELEMETRY, *POSE, *TRUTH_EXTRA)}
WALL = "wall_s"
"""The optional column of host wall-clock times (Unix seconds) at which samples arrived."""

_TELEMETRY_INTS = ("enc0", "enc1", "flags", "mode0", "mode1")
_TELEMETRY_FLOATS = ("w0_rad_s", "w1_rad_s", "sp0_rad_s", "sp1_rad_s")
_Q15 = 32767.0


def samples_to_columns(samples: Sequence[Sample], wall_s: Sequence[float] | None = None) -> Columns:
    """The samples as columns: :data:`TELEMETRY`, then :data:`POSE` and :data:`TRUTH_EXTRA` when
    any sample has ground truth (NaN in the rows without), then ``wall_s`` if given."""
    import numpy as np

    n = len(samples)
    tel = [s.telemetry for s in samples]
    cols: Columns = {
        "t_s": np.fromiter((s.t_s for s in samples), np.float64, n),
        "seq": np.fromiter((s.seq for s in samples), np.int64, n),
    }
    ints = np.array([(t.enc0, t.enc1, t.flags, t.mode0, t.mode1) for t in tel], dtype=np.int64)
    floats = np.array(
        [(t.w0_rad_s, t.w1_rad_s, t.sp0_rad_s, t.sp1_rad_s, t.duty0_q15, t.duty1_q15) for t in tel],
        dtype=np.float64,
    ).reshape(-1, 6)
    ints = ints.reshape(-1, len(_TELEMETRY_INTS))
    for i, name in enumerate(_TELEMETRY_FLOATS):
        cols[name] = floats[:, i]
    cols["duty0"] = floats[:, 4] / _Q15
    cols["duty1"] = floats[:, 5] / _Q15
    for i, name in enumerate(_TELEMETRY_INTS):
        cols[name] = ints[:, i]
    cols = {c.name: cols[c.name] for c in TELEMETRY}  # the table's order
    if any(s.truth is not None for s in samples):
        names = (*TRUTH_COLUMNS, *(c.name for c in TRUTH_EXTRA))
        nan = (math.nan,) * len(names)
        truth = np.array(
            [
                nan
                if (g := s.truth) is None
                else (
                    g.x_m,
                    g.y_m,
                    g.theta_rad,
                    g.phi0_rad,
                    g.phi1_rad,
                    g.normal_n,
                    g.friction_x_n,
                    g.friction_y_n,
                    g.contact,
                )
                for s in samples
            ],
            dtype=np.float64,
        ).reshape(-1, len(names))
        for i, name in enumerate(names):
            cols[name] = truth[:, i]
    if wall_s is not None:
        cols[WALL] = np.asarray(wall_s, dtype=np.float64)
    return cols
