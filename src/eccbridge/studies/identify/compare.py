"""The model against a run, with the parameters given (``eccbridge compare``).

Two ways to drive the model with the run:

* ``duty`` (the default): the line model from the run's first row, at rest, on the run's own
  duty schedule, predicting both the wheel and the body for the whole run. This is the test of
  a twin: does the virtual rig, with these parameters, do what the real one did?
* ``angle``: the prescribed-motion model (:class:`sim_backend.model.prescribed.PrescribedRig`)
  driven by the wheel angle the encoder measured, which leaves the motor out: only the case's
  response (mu and the masses) is compared. The angle is a smooth interpolant of the encoder's
  count centres (:class:`EncoderMotion`); its second derivative drives the case, so the
  quantisation's noise shows in the result, and the interpolant cannot follow the wheel's
  acceleration jumps when a slide stops (docs/identification.md gives the size of both).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from eccbridge.errors import UsageError
from sim_backend.model.line import RigState
from sim_backend.model.params import Params
from sim_backend.model.prescribed import PrescribedRig

from .overlay import Overlay
from .rundata import FloatArray, RunData, require_wheel0_motion
from .schedule import DutySchedule
from .shooting import LineShooting, segments_from

DRIVES = ("duty", "angle")
SMOOTH_S = 0.03
"""Half-width of the local quintic fits of the encoder angle (angle drive)."""


class EncoderMotion:
    """phi(t) and its derivatives from encoder readings: local quintic fits joined C2.

    At every row a quintic is fitted by least squares to the count centres within
    :data:`SMOOTH_S`; its value, slope and curvature there are the row's (phi, omega,
    phiddot), and between rows the quintic Hermite through those gives phi(t) with a
    continuous second derivative and a jerk (its third derivative), as
    :class:`~sim_backend.model.prescribed.PrescribedRig` needs.
    """

    def __init__(self, t: FloatArray, phi: FloatArray, half_s: float = SMOOTH_S) -> None:
        n = t.size
        if n < 8:
            raise UsageError("the angle drive needs at least 8 encoder readings")
        dt = float(np.median(np.diff(t)))
        w = max(3, round(half_s / dt))
        vals = np.empty((n, 3))
        for i in range(n):
            lo, hi = max(0, i - w), min(n, i + w + 1)
            tt = t[lo:hi] - t[i]
            deg = min(5, hi - lo - 1)
            c = np.polynomial.polynomial.polyfit(tt, phi[lo:hi], deg)
            c = np.concatenate((c, np.zeros(6 - c.size)))
            vals[i] = (c[0], c[1], 2.0 * c[2])
        self.t = t.tolist()
        self._coef: list[tuple[float, float, float, float, float, float, float]] = []
        for i in range(n - 1):
            h = float(t[i + 1] - t[i])
            p0, v0, a0 = (float(x) for x in vals[i])
            p1, v1, a1 = (float(x) for x in vals[i + 1])
            dp = p1 - p0
            v0h, v1h, a0h, a1h = v0 * h, v1 * h, a0 * h * h, a1 * h * h
            c3 = 10 * dp - 6 * v0h - 4 * v1h - 1.5 * a0h + 0.5 * a1h
            c4 = -15 * dp + 8 * v0h + 7 * v1h + 1.5 * a0h - a1h
            c5 = 6 * dp - 3 * v0h - 3 * v1h - 0.5 * a0h + 0.5 * a1h
            self._coef.append((h, p0, v0h, 0.5 * a0h, c3, c4, c5))

    def __call__(self, t_s: float) -> tuple[float, float, float, float]:
        i = bisect.bisect_right(self.t, t_s) - 1
        i = min(max(i, 0), len(self._coef) - 1)
        h, c0, c1, c2, c3, c4, c5 = self._coef[i]
        s = (t_s - self.t[i]) / h
        p = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
        d = c1 + s * (2 * c2 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))
        a = 2 * c2 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5))
        j = 6 * c3 + s * (24 * c4 + s * 60 * c5)
        return p, d / h, a / (h * h), j / (h * h * h)


@dataclass(frozen=True, slots=True)
class Comparison:
    """The overlay of a run and the model, and how the model was driven."""

    overlay: Overlay
    drive: str
    params: Params
    failed: str | None


def compare_run(run: RunData, params: Params, drive: str = "duty") -> Comparison:
    """Drive the line model with ``run`` (see the module docstring) and overlay the two."""
    if drive not in DRIVES:
        raise UsageError(f"unknown drive {drive!r} (known: {', '.join(DRIVES)})")
    if run.pose is None:
        raise UsageError(
            f"comparing needs the body's position: {run.path} has no x_m column; give "
            "--track TRACK.csv"
        )
    require_wheel0_motion(run)
    pose = run.pose
    t = run.t_s
    x0 = float(np.mean(pose.x_m[: max(1, min(10, pose.x_m.size))]))
    if drive == "duty":
        sched = DutySchedule.from_rows(t, run.duty0)
        sh = LineShooting(t, pose.t_s, sched, segments_from(t, pose.t_s, [0]))
        phi0 = float(run.angle_rad()[0])
        pr = sh.simulate(params, [np.array([phi0, 0.0])])
        failed = pr.failed[0] if pr.failed else None
        ov = Overlay(
            run, pr.phi_rad, pr.omega_rad_s, pr.x_pose_m + x0, "line model, driven by the duty"
        )
        return Comparison(ov, drive, params, failed)
    motion = EncoderMotion(t, run.angle_rad())
    rig = PrescribedRig(params, motion, RigState(float(t[0]), x0))
    dt = float(np.median(np.diff(t)))
    failed = None
    try:
        tr = rig.run(float(t[-1] - t[0]), 1.0 / dt)
        tm, xm = np.array(tr.t_s), np.array(tr.x_m)
    except Exception as exc:  # the model's domain (lift-off) ends the comparison there
        failed = str(exc)
        tm, xm = np.array([t[0]]), np.array([x0])
    phi = np.array([motion(float(ti))[0] for ti in t])
    om = np.array([motion(float(ti))[1] for ti in t])
    x_pose = np.interp(pose.t_s, tm, xm, right=math.nan)
    ov = Overlay(run, phi, om, x_pose, "prescribed motion, driven by the encoder")
    return Comparison(ov, drive, params, failed)
