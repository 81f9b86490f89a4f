"""Where the case is still, seen in a noisy position: the first guess of the stick phases.

The position noise is measured from the data itself, by the second differences: a smooth motion
sampled every few milliseconds has second differences of micrometres, white noise of standard
deviation s has ``sqrt(6)*s``; the median of their absolute values (robust against the few large
ones at the starts and ends of slides) gives a first s, and their mean square over the still
intervals found with it the final one. A row is "still" when the straight line fitted
to the positions in a short window around it has a slope within three of its standard errors of
zero, and if no step shows within a window of it (the mean of the window after a row differing
from the mean of the window before it by more than four of its standard errors). Still runs are
shrunk by a margin on both ends, because a slide starts from v = 0 and looks still for its
first milliseconds, and ends as slowly (a larger margin there). The fit replaces these guesses
by the model's own stick phases once it has a model (:mod:`.linefit`).
"""

from __future__ import annotations

import math

import numpy as np

from .rundata import FloatArray

WINDOW_S = 0.06
MARGIN_S = 0.03
START_MARGIN_S = 0.06
"""Kept off the start of a rest: a slide's slow end hides longer in the noise than its start."""
MIN_STILL_S = 0.05
MIN_JITTER_M = 1e-6
"""Floor of the frame-to-frame noise, for telling rests (ground truth is exact to rounding)."""
MIN_POSE_SIGMA_M = 25e-6
"""Floor of the position's noise level in the fit: no tracker's position is better than this.

A camera's error is mostly not frame-to-frame jitter but slowly varying with where the body is
in the picture (calibration, the markers' edges): measured on the simulated camera (640x480,
1.4 px/mm), 22 um RMS against the truth while frames of the rig at rest agree within 1 um. The
jitter alone would make a camera's exact run look unexplained (residuals 12 times it).
"""


def position_noise_m(x: FloatArray) -> float:
    """Standard deviation of the white noise on a sampled smooth position (second differences)."""
    if x.size < 5:
        return math.nan
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return mad / 0.6744897501960817 / math.sqrt(6.0)


def still_noise_m(
    t: FloatArray, x: FloatArray, intervals: list[tuple[float, float]], fallback: float
) -> float:
    """The noise measured where the body is still (no motion in the second differences).

    At a low sampling rate the second differences of a moving body are no longer small
    against the noise (3 m/s^2 at 100 Hz gives 0.3 mm), so the still intervals give the
    cleaner estimate; ``fallback`` if they hold fewer than 50 samples.
    """
    parts = []
    for a, b in intervals:
        m = (t >= a) & (t <= b)
        if np.count_nonzero(m) >= 5:
            xs = x[m]
            parts.append(xs[2:] - 2.0 * xs[1:-1] + xs[:-2])
    d2 = np.concatenate(parts) if parts else np.zeros(0)
    if d2.size < 50:
        return fallback
    return float(np.sqrt(np.mean(d2 * d2) / 6.0))


def still_runs(
    t: FloatArray,
    x: FloatArray,
    sigma_m: float,
    *,
    window_s: float = WINDOW_S,
    margin_s: float = MARGIN_S,
    start_margin_s: float = START_MARGIN_S,
    min_still_s: float = MIN_STILL_S,
) -> list[tuple[float, float]]:
    """Time intervals ``(t_from, t_to)`` in which the position stays still within its noise."""
    n = t.size
    if n < 3:
        return []
    half = max(2, round(0.5 * window_s / max(float(np.median(np.diff(t))), 1e-9)))
    # local slope by least squares over [i-half, i+half] via running sums
    c = np.concatenate(([0.0], np.cumsum(t)))
    cx = np.concatenate(([0.0], np.cumsum(x)))
    ctt = np.concatenate(([0.0], np.cumsum(t * t)))
    ctx = np.concatenate(([0.0], np.cumsum(t * x)))
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    m = (hi - lo).astype(np.float64)
    st, sx = c[hi] - c[lo], cx[hi] - cx[lo]
    stt, stx = ctt[hi] - ctt[lo], ctx[hi] - ctx[lo]
    var_t = stt - st * st / m
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = (stx - st * sx / m) / var_t
        se = sigma_m / np.sqrt(var_t)
    still = np.abs(slope) <= 3.0 * np.maximum(se, 1e-12)
    # a small slide (a millimetre or two) moves the mean of the window after a row away
    # from the mean of the window before it, by more than the noise of the two means
    w = max(2, half)
    idx = np.arange(n)
    left = (cx[idx] - cx[np.clip(idx - w, 0, n)]) / np.maximum(idx - np.clip(idx - w, 0, n), 1)
    right = (cx[np.clip(idx + w, 0, n)] - cx[idx]) / np.maximum(np.clip(idx + w, 0, n) - idx, 1)
    step = np.abs(right - left)
    moved = step > 4.0 * sigma_m * math.sqrt(2.0 / w)
    moved[:w] = False
    moved[n - w :] = False
    # a row is still only if no step starts within a window of it
    near = np.convolve(moved.astype(np.float64), np.ones(2 * w + 1), mode="same") > 0.0
    still &= ~near
    runs: list[tuple[float, float]] = []
    i = 0
    while i < n:
        if not still[i]:
            i += 1
            continue
        j = i
        while j < n and still[j]:
            j += 1
        a, b = float(t[i]) + start_margin_s, float(t[j - 1]) - margin_s
        if i == 0:
            a = float(t[0])  # the run starts at rest: no slide to keep away from
        if b - a >= min_still_s:
            runs.append((a, b))
        i = j
    return runs
