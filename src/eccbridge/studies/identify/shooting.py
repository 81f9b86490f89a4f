"""The line model replayed on a run: shooting segments, each from a known start to the next.

A segment normally starts where the case is seen at rest (a stick phase's first row): there the
state is known up to the wheel's angle and speed, which the segment carries as its own unknowns,
and the position, which only shifts the segment (the equations do not contain x) and is solved
for in closed form by the fit. A long slide with no rest in it is cut into pieces that start
mid-slide; such a piece also carries the case's speed as an unknown. From its start
:class:`sim_backend.model.line.LineRig` runs on the run's own duty schedule, through every stick
and slide the parameters imply, up to the next segment's start. Restarting keeps an error in one
slide from spreading to the rest of the run and keeps each segment short enough for the fit to
stay in its linear regime.

Model samples are taken on a regular grid of rows from each segment's start (every row, or every
``stride``-th row of a fast telemetry stream: sampling, not stepping, is what a simulation spends
most on), so those rows are met exactly; positions at other times are interpolated by cubic
Hermite from x and v.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_backend.model.line import LineRig, Mode, RigState
from sim_backend.model.params import Params

from .rundata import FloatArray
from .schedule import DutySchedule

RTOL = 1e-8
ATOL = 1e-10


@dataclass(frozen=True, slots=True)
class Segment:
    """Rows ``[r0, r1)`` and pose samples ``[q0, q1)`` simulated from row r0's time.

    ``moving``: the segment starts mid-slide, so its start state includes the case's speed.
    """

    r0: int
    r1: int
    q0: int
    q1: int
    t0_s: float
    t1_s: float
    moving: bool = False

    @property
    def n_locals(self) -> int:
        """Unknowns of the start state: (phi, omega), plus v when moving."""
        return 3 if self.moving else 2


@dataclass(frozen=True, slots=True)
class Prediction:
    """The model at the grid rows (angle, speeds, position, stick) and at the pose times."""

    phi_rad: FloatArray
    omega_rad_s: FloatArray
    v_m_s: FloatArray
    x_rows_m: FloatArray
    stick: np.ndarray
    x_pose_m: FloatArray
    failed: tuple[str, ...]
    end_states: tuple[tuple[float, float, float] | None, ...]
    """Each segment's (phi, omega, v) at its end time (None where it failed)."""


def segments_from(
    t_rows: FloatArray,
    t_pose: FloatArray | None,
    starts: Sequence[int],
    moving: Sequence[bool] | None = None,
) -> list[Segment]:
    """Segments from each start row to the next (the last to the run's end)."""
    n = t_rows.size
    order = sorted(set(starts))
    flags = dict(zip(starts, moving if moving is not None else [False] * len(starts), strict=True))
    bounds = [*order, n]
    segs = []
    tp = t_pose if t_pose is not None else np.zeros(0)
    for r0, r1 in itertools.pairwise(bounds):
        t0 = float(t_rows[r0])
        if r1 < n:
            t1 = float(t_rows[r1])
            q1 = int(np.searchsorted(tp, t1, side="left"))
        else:
            h = float(t_rows[-1] - t_rows[-2]) if n > 1 else 1e-3
            t1 = float(t_rows[-1]) + 0.5 * h
            q1 = int(np.searchsorted(tp, t1, side="right"))
        q0 = int(np.searchsorted(tp, t0, side="left"))
        segs.append(Segment(r0, r1, q0, q1, t0, t1, flags[r0]))
    return segs


class LineShooting:
    """Simulates a run's segments for given parameters and segment start states."""

    def __init__(
        self,
        t_rows: FloatArray,
        t_pose: FloatArray | None,
        schedule: DutySchedule,
        segments: list[Segment],
        *,
        stride: int = 1,
    ) -> None:
        self.t_rows = t_rows
        self.t_pose = t_pose
        self.schedule = schedule
        self.segments = segments
        d = np.diff(t_rows)
        self.h_s = (float(np.median(d)) if d.size else 1e-3) * stride
        self.on_grid = np.zeros(t_rows.size, dtype=bool)
        """Rows met by the model's samples: only these get an angle and a stick flag."""
        for seg in segments:
            f = (t_rows[seg.r0 : seg.r1] - seg.t0_s) / self.h_s
            self.on_grid[seg.r0 : seg.r1] = np.abs(f - np.rint(f)) < 1e-3

    def simulate(
        self,
        params: Params,
        loc: Sequence[FloatArray],
        which: Sequence[int] | None = None,
        previous: Prediction | None = None,
    ) -> Prediction:
        """All segments (or only ``which``, the others copied from ``previous``)."""
        n = self.t_rows.size
        npose = 0 if self.t_pose is None else self.t_pose.size
        if previous is not None and which is not None:
            out = [
                previous.phi_rad.copy(),
                previous.omega_rad_s.copy(),
                previous.v_m_s.copy(),
                previous.x_rows_m.copy(),
            ]
            stick = previous.stick.copy()
            xp = previous.x_pose_m.copy()
            failed = list(previous.failed)
            ends = list(previous.end_states)
        else:
            out = [np.full(n, np.nan) for _ in range(4)]
            stick = np.zeros(n, dtype=bool)
            xp = np.full(npose, np.nan)
            failed = []
            ends = [None] * len(self.segments)
        for j in range(len(self.segments)) if which is None else which:
            seg = self.segments[j]
            try:
                ends[j] = self._segment(params, seg, loc[j], out, stick, xp)
            except Exception as exc:  # ModelError, or a UsageError from absurd trial values
                for arr in out:
                    arr[seg.r0 : seg.r1] = np.nan
                xp[seg.q0 : seg.q1] = np.nan
                ends[j] = None
                failed.append(f"segment at t = {seg.t0_s:.3f} s: {exc}")
        return Prediction(out[0], out[1], out[2], out[3], stick, xp, tuple(failed), tuple(ends))

    def _segment(
        self,
        params: Params,
        seg: Segment,
        start: FloatArray,
        out: list[FloatArray],
        stick: np.ndarray,
        xp: FloatArray,
    ) -> tuple[float, float, float]:
        h = self.h_s
        v0 = float(start[2]) if seg.moving else 0.0
        state = RigState(seg.t0_s, 0.0, v0, float(start[0]), float(start[1]))
        rig = LineRig(params, state, rtol=RTOL, atol=ATOL)
        cols: list[list[float]] = [[], [], [], [], []]  # t, x, v, phi, omega
        modes: list[bool] = []
        t_end = seg.t1_s if seg.t1_s > seg.t0_s else seg.t0_s + h
        for tf, tt, d in self.schedule.pieces(seg.t0_s, t_end):
            # the first grid point at or after the piece's start
            tg = seg.t0_s + math.ceil((tf - seg.t0_s) / h - 1e-6) * h
            if tg > tf + 1e-12:
                rig.advance(min(tg, tt) - tf, d)
            if tt - tg <= 1e-12:
                continue
            tr = rig.run(tt - tg, d, 1.0 / h)
            first = 1 if cols[0] and abs(tr.t_s[0] - cols[0][-1]) < 1e-9 else 0
            for col, src in zip(
                cols, (tr.t_s, tr.x_m, tr.v_m_s, tr.phi_rad, tr.omega_rad_s), strict=True
            ):
                col.extend(src[first:])
            modes.extend(m is Mode.STICK for m in tr.mode[first:])
        ta, xa, va, pa, wa = (np.array(c) for c in cols)
        rows = np.nonzero(self.on_grid[seg.r0 : seg.r1])[0] + seg.r0
        idx = np.clip(np.rint((self.t_rows[rows] - seg.t0_s) / h).astype(np.int64), 0, ta.size - 1)
        out[0][rows] = pa[idx]
        out[1][rows] = wa[idx]
        out[2][rows] = va[idx]
        out[3][rows] = xa[idx]
        stick[rows] = np.array(modes)[idx]
        if self.t_pose is not None and seg.q1 > seg.q0:
            xp[seg.q0 : seg.q1] = _hermite(ta, xa, va, self.t_pose[seg.q0 : seg.q1])
        st = rig.state
        return st.phi_rad, st.omega_rad_s, st.v_m_s


def _hermite(t: FloatArray, x: FloatArray, v: FloatArray, tq: FloatArray) -> FloatArray:
    """Cubic Hermite interpolation of x (slopes v) at the times tq."""
    if t.size < 2:
        return np.full(tq.size, x[0] if x.size else np.nan)
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    h = t[i + 1] - t[i]
    s = np.clip((tq - t[i]) / h, 0.0, 1.0)
    h00 = (1 + 2 * s) * (1 - s) ** 2
    h10 = s * (1 - s) ** 2
    h01 = s * s * (3 - 2 * s)
    h11 = s * s * (s - 1)
    out: FloatArray = h00 * x[i] + h10 * h * v[i] + h01 * x[i + 1] + h11 * h * v[i + 1]
    return out
