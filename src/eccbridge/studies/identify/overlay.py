"""Measured and modelled run side by side: the numbers and pictures fit and compare share.

An :class:`Overlay` holds the run's measured wheel angle and position and the model's at the
same times; from it come the per-revolution steps (the paper's measure of a run, Fig. 3: the
displacement per revolution of the wheel), the wheel speed over one revolution, and the summary
numbers of ``eccbridge compare`` (RMS and final position difference).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .rundata import FloatArray, RunData

TAU = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class Overlay:
    """A run and the model at its rows (angle, speed) and pose times (position)."""

    run: RunData
    model_phi_rad: FloatArray
    model_omega_rad_s: FloatArray
    model_x_m: FloatArray
    label: str
    """What the model is (``line model, fitted``, ``line model driven by the duty``...)."""

    @property
    def t_pose_s(self) -> FloatArray:
        """Times of the measured positions."""
        pose = self.run.pose
        return pose.t_s if pose is not None else np.zeros(0)

    @property
    def x_meas_m(self) -> FloatArray:
        """Measured positions."""
        pose = self.run.pose
        return pose.x_m if pose is not None else np.zeros(0)

    def measured_omega_rad_s(self, window_s: float = 0.01) -> FloatArray:
        """The wheel speed from the encoder: central differences over about ``window_s``."""
        t = self.run.t_s
        phi = self.run.angle_rad()
        dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
        k = max(1, round(0.5 * window_s / dt))
        out = np.full(t.size, np.nan)
        if t.size > 2 * k:
            out[k:-k] = (phi[2 * k :] - phi[: -2 * k]) / (t[2 * k :] - t[: -2 * k])
        return out


@dataclass(frozen=True, slots=True)
class Revolution:
    """One revolution of wheel 0: its times and the body's step, measured and modelled."""

    index: int
    t0_s: float
    t1_s: float
    step_meas_m: float
    step_model_m: float


def revolutions(ov: Overlay) -> list[Revolution]:
    """The run cut at every full turn of wheel 0 (angle turned either way, from the first row)."""
    t = ov.run.t_s
    turns = np.concatenate(([0.0], np.cumsum(np.abs(np.diff(ov.run.angle_rad()))))) / TAU
    if ov.run.pose is None or t.size < 2:
        return []
    marks = [0]
    for n in range(1, int(np.max(turns)) + 1):
        i = int(np.argmax(turns >= n))
        if turns[i] >= n and i > marks[-1]:
            marks.append(i)
    tp, xm, xo = ov.t_pose_s, ov.x_meas_m, ov.model_x_m
    out = []
    for k, (a, b) in enumerate(itertools.pairwise(marks)):
        ta, tb = float(t[a]), float(t[b])
        meas = _at(tp, xm, tb) - _at(tp, xm, ta)
        model = _at(tp, xo, tb) - _at(tp, xo, ta)
        out.append(Revolution(k + 1, ta, tb, meas, model))
    return out


def _at(t: FloatArray, y: FloatArray, tq: float, half_s: float = 0.01) -> float:
    """Mean of the finite y within ``half_s`` of tq (noise averaged), else the nearest."""
    m = (np.abs(t - tq) <= half_s) & np.isfinite(y)
    if np.any(m):
        return float(np.mean(y[m]))
    ok = np.isfinite(y)
    if not np.any(ok):
        return math.nan
    i = int(np.argmin(np.abs(np.where(ok, t, np.inf) - tq)))
    return float(y[i])


def typical_revolution(ov: Overlay) -> tuple[float, float] | None:
    """A revolution in the middle of the longest run of whole turns at one duty."""
    revs = revolutions(ov)
    if not revs:
        return None
    sched_duty = ov.run.duty0
    t = ov.run.t_s
    best: list[Revolution] = []
    cur: list[Revolution] = []
    last_d = None
    for r in revs:
        m = (t >= r.t0_s) & (t <= r.t1_s)
        ds = np.unique(sched_duty[m])
        d = float(ds[0]) if ds.size == 1 else None
        if d is not None and d == last_d:
            cur.append(r)
        else:
            cur = [r] if d is not None else []
        last_d = d
        if len(cur) > len(best):
            best = list(cur)
    pick = best[len(best) // 2] if best else revs[len(revs) // 2]
    return pick.t0_s, pick.t1_s


@dataclass(frozen=True, slots=True)
class Agreement:
    """How far the model is from the run: the numbers ``eccbridge compare`` prints."""

    rms_x_m: float
    final_x_meas_m: float
    final_x_model_m: float
    step_meas_m: float
    step_model_m: float
    rms_phi_rad: float
    revolutions: int

    @property
    def final_difference_m(self) -> float:
        """Model minus measured displacement at the end."""
        return self.final_x_model_m - self.final_x_meas_m


def agreement(ov: Overlay) -> Agreement:
    """RMS and final position difference, mean step per revolution, RMS angle difference."""
    xm, xo = ov.x_meas_m, ov.model_x_m
    ok = np.isfinite(xo) & np.isfinite(xm)
    rms_x = float(np.sqrt(np.mean((xo[ok] - xm[ok]) ** 2))) if np.any(ok) else math.nan
    tp = ov.t_pose_s
    if np.any(ok):
        t0, t1 = float(tp[ok][0]), float(tp[ok][-1])
        fin_meas = _at(tp, xm, t1) - _at(tp, xm, t0)
        fin_model = _at(tp, xo, t1) - _at(tp, xo, t0)
    else:
        fin_meas = fin_model = math.nan
    revs = revolutions(ov)
    step_meas = float(np.mean([r.step_meas_m for r in revs])) if revs else math.nan
    step_model = float(np.mean([r.step_model_m for r in revs])) if revs else math.nan
    phi = ov.run.angle_rad()
    okp = np.isfinite(ov.model_phi_rad)
    d = ov.model_phi_rad[okp] - phi[okp]
    rms_phi = float(np.sqrt(np.mean(d * d))) if d.size else math.nan
    return Agreement(rms_x, fin_meas, fin_model, step_meas, step_model, rms_phi, len(revs))
