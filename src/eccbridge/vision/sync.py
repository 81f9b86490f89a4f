"""Video time to device time: the sync LED's pattern, or the wheels' motion without one.

The camera's clock runs on its own: ``t_cam = offset + (1 + drift) * t_dev`` (a webcam's
crystal is typically tens of ppm off, and a video starts whenever the recording started). The
fit finds ``offset`` and ``drift``:

**From the sync LED** (:func:`fit_led`). The device switches an LED in the camera's view at
times it reports (:class:`LedPattern`). Each frame's LED brightness, scaled between its dark and
lit levels, says whether the LED was lit for more or less than half the exposure; with the
exposure centred on the frame's time that means exactly whether a switch came before or after the
frame's time. So each switch seen between two frames ``k`` and ``k'`` bounds its camera time to
``(t_k, t_k']``, however long the exposure. The fit

1. matches the switches seen to the pattern's (the pattern's intervals are irregular, so one
   shift fits and no other does; this finds the 3.7 s offset without a guess),
2. fits a line through the switches (least squares on the middles of their intervals: the
   residual reported), and
3. refines it to the centre of the set of lines that respect every interval (a convex polygon in
   ``(offset, rate)``; it shrinks as 1/N with N switches, where the least-squares error shrinks
   as 1/sqrt(N)). The polygon's half-widths are the fit's uncertainty.

**From the wheels** (:func:`fit_wheel`), without an LED: the optical angle of an eccentric's disc
marker against the encoder's angle of the same wheel; each frame where the wheel turns gives
the device time at which the encoder read the angle the camera saw, and a line through those
pairs gives offset and drift. **From the motion onset** (:func:`fit_onset`), with neither: the
first frame where the body has moved against the first telemetry sample where a wheel turned;
offset only, good to a frame or two plus the time the body takes to start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from eccbridge.vision.errors import TrackingError

FloatArray = npt.NDArray[np.float64]
DRIFT_LIMIT = 2e-3
"""The largest clock drift searched for (2000 ppm; crystals are within 100)."""
PARTIAL = (0.1, 0.9)
"""A frame whose LED brightness lies this far between dark and lit was exposed while it
switched (sensor noise is a few hundredths of the range)."""
MIN_PARTIAL = 6
"""Partly lit frames needed to time the switches by them (and fit the exposure)."""


@dataclass(frozen=True, slots=True)
class LedPattern:
    """When the device switched its sync LED: switching times (device seconds) and the state
    before the first. ``eccbridge track`` reads it from the run's sync file.

    ``levels`` (one per switch, the state after it) are the device's own when given: a switch
    whose report was lost then leaves the others' directions right. Without them the LED
    alternates from ``initially_on``."""

    toggles_s: tuple[float, ...]
    initially_on: bool = False
    levels: tuple[bool, ...] = ()

    def __post_init__(self) -> None:
        if self.levels and len(self.levels) != len(self.toggles_s):
            raise ValueError("one level per switch")

    def lit_after(self, i: int) -> bool:
        """Whether switch ``i`` turns the LED on."""
        if self.levels:
            return self.levels[i]
        return self.initially_on ^ (i % 2 == 0)


@dataclass(frozen=True, slots=True)
class ClockFit:
    """``t_cam = offset_s + rate * t_dev`` and how well it is known."""

    offset_s: float
    rate: float
    method: str
    points: int
    residual_s: float = math.nan
    """RMS of the fit's residuals (interval middles for the LED; pairs for the wheel)."""
    offset_err_s: float = math.nan
    rate_err: float = math.nan

    @property
    def drift_ppm(self) -> float:
        """How much faster the camera's clock runs, in parts per million."""
        return (self.rate - 1.0) * 1e6

    def to_device(self, t_cam_s: float | FloatArray) -> float | FloatArray:
        """Device time of camera time(s)."""
        return (t_cam_s - self.offset_s) / self.rate

    def summary(self) -> str:
        """One line for people."""
        extra = ""
        if math.isfinite(self.offset_err_s):
            extra = f" (+-{self.offset_err_s * 1e3:.2f} ms, +-{self.rate_err * 1e6:.0f} ppm)"
        res = f", residual {self.residual_s * 1e3:.2f} ms" if math.isfinite(self.residual_s) else ""
        return (
            f"sync ({self.method}, {self.points} points): camera clock "
            f"{self.offset_s:+.4f} s off, drift {self.drift_ppm:+.0f} ppm{extra}{res}"
        )


class SyncError(TrackingError):
    """No usable sync signal: no LED blinking where the calibration says, or no match."""


# ---------------------------------------------------------------------- LED


@dataclass(frozen=True, slots=True)
class _Edge:
    lo_s: float
    hi_s: float
    rising: bool
    partial_t_s: float = math.nan
    """The time of a frame exposed while the LED switched (NaN if none was)."""
    partial_new: float = math.nan
    """That frame's share of the new state (0..1)."""

    @property
    def mid_s(self) -> float:
        return 0.5 * (self.lo_s + self.hi_s)


def led_edges(t_s: FloatArray, level: FloatArray) -> list[_Edge]:
    """The LED's switches between frames: camera-time intervals and their direction.

    ``level`` is each frame's LED brightness (NaN for a frame without a reading: dropped,
    duplicate); it is scaled between the dark and lit levels and read at half.
    """
    t = np.asarray(t_s, dtype=np.float64)
    lv = np.asarray(level, dtype=np.float64)
    ok = np.isfinite(lv) & np.isfinite(t)
    if ok.sum() < 4:
        raise SyncError("sync: too few frames with an LED reading")
    lo, hi = np.percentile(lv[ok], [5, 95])
    if hi - lo < 10.0:
        raise SyncError(
            f"sync: the LED region does not blink (its brightness spans {hi - lo:.1f} grey "
            "levels); check the calibration's [led] place, or track without --sync"
        )
    frac = np.clip((lv[ok] - lo) / (hi - lo), 0.0, 1.0)
    on = frac > 0.5
    ts = t[ok]
    edges = []
    for i in np.flatnonzero(on[1:] != on[:-1]):
        rising = bool(on[i + 1])
        new = frac[i : i + 2] if rising else 1.0 - frac[i : i + 2]
        # the frame most in between (if either is) was exposed while the LED switched
        k = int(np.argmin(np.abs(new - 0.5)))
        pt, pn = math.nan, math.nan
        if PARTIAL[0] < new[k] < PARTIAL[1]:
            pt, pn = float(ts[i + k]), float(new[k])
        edges.append(_Edge(float(ts[i]), float(ts[i + 1]), rising, pt, pn))
    return edges


def _match(edges: list[_Edge], pattern: LedPattern, period_s: float) -> list[tuple[_Edge, float]]:
    """Pair the switches seen with the pattern's (see the module notes, step 1)."""
    toggles = np.asarray(pattern.toggles_s, dtype=np.float64)
    rising = np.array([pattern.lit_after(i) for i in range(len(toggles))], dtype=bool)
    if len(toggles) < 3 or len(edges) < 3:
        raise SyncError(
            f"sync: {len(edges)} LED switches seen, {len(toggles)} in the pattern; "
            "need at least 3 of each"
        )
    mids = np.array([e.mid_s for e in edges])
    pol = np.array([e.rising for e in edges])
    anchor = len(edges) // 2
    tol = period_s + 0.002 + DRIFT_LIMIT * np.abs(mids - mids[anchor])
    by_pol = {p: np.flatnonzero(rising == p) for p in (True, False)}
    best: tuple[int, float] = (-1, 0.0)
    second = -1
    for i in by_pol[bool(pol[anchor])]:
        shift = mids[anchor] - toggles[i]
        score = 0
        for p in (True, False):
            sel = pol == p
            cand = toggles[by_pol[p]]
            if not len(cand):
                continue
            x = mids[sel] - shift
            j = np.clip(np.searchsorted(cand, x), 1, len(cand) - 1)
            near = np.minimum(np.abs(cand[j] - x), np.abs(cand[j - 1] - x))
            score += int((near <= tol[sel]).sum())
        if score > best[0]:
            if abs(shift - best[1]) > period_s:
                second = best[0]
            best = (score, shift)
        elif score > second and abs(shift - best[1]) > period_s:
            second = score
    score, shift = best
    if score < max(3, 0.6 * len(edges)) or second >= 0.8 * score:
        raise SyncError(
            f"sync: the LED switches seen do not match the device's pattern (best fit "
            f"{score} of {len(edges)} switches, next {second}); is it the right run?"
        )
    pairs = []
    for e, m, t in zip(edges, mids, tol, strict=True):
        cand = toggles[by_pol[e.rising]]
        j = int(np.argmin(np.abs(cand - (m - shift))))
        if abs(cand[j] - (m - shift)) <= t:
            pairs.append((e, float(cand[j])))
    return pairs


def _line(x: FloatArray, y: FloatArray) -> tuple[float, float]:
    """Least squares ``y = a + b x``."""
    xm, ym = float(x.mean()), float(y.mean())
    sxx = float(((x - xm) ** 2).sum())
    b = float(((x - xm) * (y - ym)).sum()) / sxx if sxx > 0 else 1.0
    return ym - b * xm, b


def _clip(
    poly: list[tuple[float, float]], a: float, b: float, c: float
) -> list[tuple[float, float]]:
    """The part of convex polygon ``poly`` where ``a*u + b*v <= c``."""
    out: list[tuple[float, float]] = []
    n = len(poly)
    for k in range(n):
        p, q = poly[k], poly[(k + 1) % n]
        fp, fq = a * p[0] + b * p[1] - c, a * q[0] + b * q[1] - c
        if fp <= 0:
            out.append(p)
        if fp * fq < 0:
            w = fp / (fp - fq)
            out.append((p[0] + w * (q[0] - p[0]), p[1] + w * (q[1] - p[1])))
    return out


def _centroid(poly: list[tuple[float, float]]) -> tuple[float, float, float, float]:
    """Centroid and half-extents of a convex polygon (its vertices' mean if degenerate)."""
    pts = np.array(poly)
    x, y = pts[:, 0], pts[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = cross.sum() / 2
    if abs(area) < 1e-30:
        cx, cy = float(x.mean()), float(y.mean())
    else:
        cx = float(((x + np.roll(x, -1)) * cross).sum() / (6 * area))
        cy = float(((y + np.roll(y, -1)) * cross).sum() / (6 * area))
    return cx, cy, float(np.ptp(x) / 2), float(np.ptp(y) / 2)


def fit_led(t_s: FloatArray, level: FloatArray, pattern: LedPattern, fps: float) -> ClockFit:
    """Camera time to device time from each frame's LED brightness (module notes)."""
    edges = led_edges(t_s, level)
    period = 1.0 / fps
    pairs = _match(edges, pattern, period)
    dev = np.array([p[1] for p in pairs])
    mid = np.array([p[0].mid_s for p in pairs])
    keep = np.ones(len(pairs), dtype=bool)
    for _ in range(3):  # least squares on the middles, dropping switches far off the line
        a, b = _line(dev[keep], mid[keep])
        res = mid - (a + b * dev)
        half = np.array([0.5 * (p[0].hi_s - p[0].lo_s) for p in pairs])
        keep = np.abs(res) <= half + 0.002
    a, b = _line(dev[keep], mid[keep])
    residual = float(np.sqrt(np.mean((mid[keep] - (a + b * dev[keep])) ** 2)))
    # Every kept switch bounds the line: lo < offset' + rate * T <= hi, with T relative to the
    # pattern's middle so that offset and rate are well conditioned.
    t_ref = float(dev[keep].mean())
    span = 0.05
    poly = [
        (a + b * t_ref - span, b - DRIFT_LIMIT),
        (a + b * t_ref + span, b - DRIFT_LIMIT),
        (a + b * t_ref + span, b + DRIFT_LIMIT),
        (a + b * t_ref - span, b + DRIFT_LIMIT),
    ]
    order = np.flatnonzero(keep)
    for k in order:
        e, tk = pairs[k][0], dev[k] - t_ref
        clipped = _clip(_clip(poly, 1.0, tk, e.hi_s), -1.0, -tk, -e.lo_s)
        if len(clipped) >= 3:
            poly = clipped  # an interval the others contradict (a misread frame) is skipped
    u, rate, du, drate = _centroid(poly)
    offset = u - rate * t_ref
    fit = ClockFit(
        offset, rate, "led", int(keep.sum()), residual, math.hypot(du, t_ref * drate), drate
    )
    return _refine_partial(fit, [pairs[k] for k in order]) or fit


def _refine_partial(fit: ClockFit, pairs: list[tuple[_Edge, float]]) -> ClockFit | None:
    """With enough frames exposed while the LED switched, their brightness times each such
    switch within the exposure: the frame's time ``t = offset + rate * T - e * (1/2 - new)``
    for exposure ``e`` (unknown, fitted). Kept only if it respects every switch's interval."""
    part = [(e, t) for e, t in pairs if math.isfinite(e.partial_t_s)]
    if len(part) < MIN_PARTIAL:
        return None
    t_ref = float(np.mean([t for _, t in part]))
    dev = np.array([t - t_ref for _, t in part])
    cam = np.array([e.partial_t_s for e, _ in part])
    g = np.array([-(0.5 - e.partial_new) for e, _ in part])
    if np.ptp(g) < 0.2 or np.ptp(dev) < 1.0:
        return None
    a_mat = np.column_stack((np.ones(len(dev)), dev, g))
    sol, *_ = np.linalg.lstsq(a_mat, cam, rcond=None)
    u, rate, exposure = (float(v) for v in sol)
    if not 0.0 < exposure <= 1.2 * max(e.hi_s - e.lo_s for e, _ in pairs):
        return None
    res = cam - a_mat @ sol
    for e, t in pairs:
        tau = u + rate * (t - t_ref)
        if not e.lo_s - 1e-4 <= tau <= e.hi_s + 1e-4:
            return None
    sigma = float(np.sqrt((res**2).sum() / max(1, len(res) - 3)))
    cov = sigma**2 * np.linalg.inv(a_mat.T @ a_mat)
    offset = u - rate * t_ref
    err_offset = math.sqrt(cov[0, 0] + t_ref**2 * cov[1, 1] - 2 * t_ref * cov[0, 1])
    return ClockFit(
        offset,
        rate,
        "led, partly lit frames",
        len(part),
        float(np.sqrt(np.mean(res**2))),
        err_offset,
        math.sqrt(cov[1, 1]),
    )


# ---------------------------------------------------------------------- without an LED


def fit_wheel(
    frame_t: FloatArray,
    frame_phi: FloatArray,
    run_t: FloatArray,
    run_phi: FloatArray,
    *,
    min_speed_rad_s: float = 2.0,
) -> ClockFit:
    """Camera time to device time from one wheel's optical angle against its encoder's."""
    ft, fp = np.asarray(frame_t, np.float64), np.asarray(frame_phi, np.float64)
    rt, rp = np.asarray(run_t, np.float64), np.asarray(run_phi, np.float64)
    ok = np.isfinite(ft) & np.isfinite(fp)
    ft, fp = ft[ok], fp[ok]
    if len(ft) < 10 or len(rt) < 10:
        raise SyncError("sync: the wheel's marker is seen in too few frames")
    speed = np.gradient(rp, rt)
    sign = 1.0 if np.nanmedian(speed[np.abs(speed) > min_speed_rad_s]) > 0 else -1.0
    mono = np.maximum.accumulate(sign * rp)  # the encoder's angle, made monotonic
    turning = np.abs(np.interp(sign * fp, mono, speed)) > min_speed_rad_s
    inside = (sign * fp > mono[0]) & (sign * fp < mono[-1]) & turning
    if inside.sum() < 10:
        raise SyncError("sync: the wheel turns in too few frames to time them")
    dev = np.interp(sign * fp[inside], mono, rt)
    cam = ft[inside]
    keep = np.ones(len(cam), dtype=bool)
    for _ in range(3):
        a, b = _line(dev[keep], cam[keep])
        res = cam - (a + b * dev)
        keep = np.abs(res) <= max(3 * float(np.std(res[keep])), 1e-4)
    a, b = _line(dev[keep], cam[keep])
    res = cam[keep] - (a + b * dev[keep])
    return ClockFit(a, b, "wheel", int(keep.sum()), float(np.sqrt(np.mean(res**2))))


def fit_onset(
    frame_t: FloatArray,
    frame_xy: FloatArray,
    run_t: FloatArray,
    run_counts: FloatArray,
    *,
    moved_m: float = 0.001,
) -> ClockFit:
    """Offset only: the first frame where the body has moved ``moved_m`` against the first
    telemetry sample where an encoder count changed."""
    ft = np.asarray(frame_t, np.float64)
    xy = np.asarray(frame_xy, np.float64).reshape(-1, 2)
    ok = np.isfinite(xy).all(axis=1)
    if ok.sum() < 2:
        raise SyncError("sync: the body is seen in too few frames")
    start = xy[ok][0]
    moved = np.flatnonzero(ok & (np.hypot(*(xy - start).T) > moved_m))
    counts = np.asarray(run_counts, np.float64).reshape(len(run_t), -1)
    turned = np.flatnonzero((np.abs(counts - counts[0]) > 0).any(axis=1))
    if not len(moved) or not len(turned):
        raise SyncError("sync: no motion to line up (the body or the wheels never move)")
    cam_onset, dev_onset = float(ft[moved[0]]), float(np.asarray(run_t)[turned[0]])
    return ClockFit(cam_onset - dev_onset, 1.0, "onset", 1)
