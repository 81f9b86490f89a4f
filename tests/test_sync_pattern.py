"""The sync output's pattern is one a 60 fps camera can put on device time (spec §3.1).

A camera with its own clock (3.7 s off device time, drifting 200 ppm: the figures of issue 17)
films a minute of the pattern: each frame integrates the LED over its exposure, with pixel noise.
A deliberately plain tracker reads the frames, matches the video's edges to the reported ones by
their intervals and fits camera time = (1 + drift) * device time + offset by least squares. The
pattern must give the offset within 1 ms and the drift within 50 ppm reading each frame only as
on or off, and far better with its partial brightness. This checks the design and the spec's
numbers (over 30 runs of other seeds, offset and drift rms: 0.41 ms and 12 ppm on or off at a
2 ms exposure, 0.50 ms and 14 ppm at 8.3 ms, whose worst runs reach 1.0 ms; 23 us and 0.7 ppm
with partial brightness at 8.3 ms, 30 us and 0.9 ppm at 16.7 ms); the vision work's tracker is
tested on rendered video elsewhere.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from eccbridge.protocol.sync import edge_level, sync_intervals

FPS = 60.0
OFFSET_S = 3.7
DRIFT = 200e-6
RUN_S = 60.0


def device_edges(seed: int, run_s: float) -> np.ndarray:
    """Edge times in device seconds, from 0.5 s on (edge 0 switches the LED on)."""
    times = [0.5]
    for ticks in sync_intervals(seed):
        times.append(times[-1] + ticks / 1000.0)
        if times[-1] > run_s:
            return np.array(times)
    raise AssertionError("unreachable")


def lit_fraction(edges: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Fraction of each window [start, end) (device s) during which the LED is on."""
    # The LED's on-time up to t, from the edges (on after even ones): a piecewise-linear integral.
    on_until = np.concatenate(
        ([0.0], np.cumsum(np.diff(edges) * ((np.arange(len(edges) - 1) % 2) == 0)))
    )

    def integral(t: np.ndarray) -> np.ndarray:
        k = np.searchsorted(edges, t, side="right") - 1
        base = np.where(k >= 0, on_until[np.clip(k, 0, None)], 0.0)
        lit = (k >= 0) & (k % 2 == 0)
        return base + np.where(lit, t - edges[np.clip(k, 0, None)], 0.0)

    return (integral(end) - integral(start)) / (end - start)


def film(edges: np.ndarray, exposure_s: float, noise: float, seed: int) -> np.ndarray:
    """Brightness of every frame of the run: camera frame k starts at camera time k / FPS."""
    frames = np.arange(int((RUN_S * (1 + DRIFT) + OFFSET_S) * FPS))
    cam = frames / FPS
    to_device = lambda c: (c - OFFSET_S) / (1 + DRIFT)  # noqa: E731
    start, end = to_device(cam), to_device(cam + exposure_s)
    keep = (start > 0.0) & (end < RUN_S)
    b = lit_fraction(edges, start[keep], end[keep])
    b += np.random.default_rng(seed).normal(0.0, noise, b.shape)
    return np.stack([cam[keep], b], axis=1)


def video_edges(video: np.ndarray, exposure_s: float, partial: bool) -> np.ndarray:
    """Camera times of the LED's edges seen in the video."""
    cam, b = video[:, 0], video[:, 1]
    on = b > 0.5
    out = []
    for k in np.flatnonzero(on[1:] != on[:-1]) + 1:
        rising = bool(on[k])
        # Read as on or off, the edge lies between the middles of frames k - 1's and k's
        # exposures: take the midpoint. With ``partial``, only the edges that fell inside an
        # exposure, placed by how much of it was lit.
        t = 0.5 * (cam[k - 1] + cam[k]) + 0.5 * exposure_s
        if partial:
            lit = [(j, float(b[j])) for j in (k - 1, k) if 0.1 < b[j] < 0.9]
            if not lit:
                out.append(np.nan)
                continue
            j, frac = lit[0]
            t = cam[j] + (1.0 - frac if rising else frac) * exposure_s
        out.append(t)
    return np.array(out)


def fit(device: np.ndarray, video: np.ndarray) -> tuple[float, float, float]:
    """(offset s, drift, rms residual s): align by the intervals, then least squares.

    ``video`` may hold NaN for edges seen but not placed: they still count in the alignment.
    """
    dv, dd = np.diff(video), np.diff(device)
    n = min(len(dv), 60)
    shifts = range(0, len(dd) - n)
    best = min(shifts, key=lambda j: float(np.nansum(np.abs(dd[j : j + n] - dv[:n]))))
    m = min(len(video), len(device) - best)
    t, c = device[best : best + m], video[:m]
    placed = ~np.isnan(c)
    t, c = t[placed], c[placed]
    a, b = np.polyfit(t, c, 1)
    residual = c - (a * t + b)
    return float(b), float(a - 1.0), float(np.sqrt(np.mean(residual**2)))


@pytest.mark.parametrize(
    ("exposure_s", "partial", "offset_tol_s", "drift_tol"),
    [
        (1 / 500, False, 1e-3, 50e-6),  # a short exposure: on or off only
        (1 / 120, False, 1e-3, 50e-6),
        (1 / 120, True, 0.2e-3, 5e-6),  # partial brightness places an edge in its frame
        (1 / 60, True, 0.2e-3, 5e-6),
    ],
)
def test_camera_clock_recovered_from_a_minute_of_the_pattern(
    exposure_s: float, partial: bool, offset_tol_s: float, drift_tol: float
) -> None:
    edges = device_edges(0x2024, RUN_S)
    video = film(edges, exposure_s, noise=0.02, seed=1)
    seen = video_edges(video, exposure_s, partial)
    offset, drift, rms = fit(edges, seen)
    print(
        f"exposure {exposure_s * 1000:.1f} ms partial={partial}: {len(seen)} edges"
        f" ({np.count_nonzero(~np.isnan(seen))} placed),"
        f" offset error {(offset - OFFSET_S) * 1e6:+.0f} us, drift error"
        f" {(drift - DRIFT) * 1e6:+.1f} ppm, residual {rms * 1e3:.2f} ms rms"
    )
    assert len(seen) >= 450 and np.count_nonzero(~np.isnan(seen)) >= 150
    assert abs(offset - OFFSET_S) < offset_tol_s
    assert abs(drift - DRIFT) < drift_tol


def test_pattern_levels_and_lengths() -> None:
    """Every on and off period lasts at least three frames at 60 fps, and at most 177 ms."""
    periods = list(itertools.islice(sync_intervals(0xACE1), 65535))
    assert min(periods) == 50 and max(periods) == 177
    assert min(periods) / 1000 >= 3 / FPS
    assert 100 < float(np.mean(periods)) < 127  # about 8.8 edges per second
    assert edge_level(0) and not edge_level(1) and edge_level(65534)


def test_a_periodic_pattern_would_not_align() -> None:
    """Why pseudo-random: a square wave's intervals all match, so the alignment is ambiguous."""
    square = np.arange(0.5, RUN_S, 0.1)
    cost = [
        float(np.abs(np.diff(square)[j : j + 60] - np.diff(square)[:60]).sum()) for j in range(50)
    ]
    assert sum(c < 1e-9 for c in cost) == 50  # every shift fits: the offset is unknown
    edges = device_edges(0x2024, RUN_S)
    dd = np.diff(edges)
    cost = [float(np.abs(dd[j : j + 60] - dd[:60]).sum()) for j in range(200)]
    assert sorted(cost)[1] > 1.0  # one shift fits, the next best is off by over a second
