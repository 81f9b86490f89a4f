"""Sub-pixel marker corners from the marker's four edges, not from its corner points.

ArUco's own refinement (``cornerSubPix``) looks at a window around each corner; on a slightly
blurred picture a convex corner's rounding pulls it inwards (measured on the simulated camera:
0.24 px on a 40 px marker, 0.6 px on a 28 px one, whose window also catches inner bits). The
edges themselves stay where they are under a symmetric blur, so this refinement finds each side's
edge (the half-way crossing from the black border to the white quiet zone) at several points along
its middle, fits a line through them, and intersects neighbouring lines: 0.04 px RMS on the same
pictures. Vectorised over every side of every marker at once, the sampling one ``cv2.remap``.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

SAMPLES = 6
"""Points along each side (between 20 % and 80 % of its length)."""
HALF_PROFILE_PX = 3.0
STEP_PX = 0.5
MIN_CONTRAST = 20.0
"""Grey levels between black border and white quiet zone below which an edge is not trusted."""
MAX_SHIFT_PX = 2.0
"""A refined corner further than this from ArUco's is a failed fit; the marker keeps ArUco's."""
_NEXT = np.array([1, 2, 3, 0])
_PREV = np.array([3, 0, 1, 2])
_ALONG = np.linspace(0.2, 0.8, SAMPLES)
_OFFSETS = np.arange(-HALF_PROFILE_PX, HALF_PROFILE_PX + 1e-9, STEP_PX)


def _bilinear(image: npt.NDArray[np.uint8], x: FloatArray, y: FloatArray) -> FloatArray:
    """``image`` sampled at ``(x, y)`` (any shape), bilinear, edges replicated (one remap)."""
    shape = x.shape
    mx = x.reshape(1, -1).astype(np.float32)
    my = y.reshape(1, -1).astype(np.float32)
    out = cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.asarray(out, dtype=np.float64).reshape(shape)


def refine_corners(image: npt.NDArray[np.uint8], corners: FloatArray) -> FloatArray:
    """Corners ``(n, 4, 2)`` (ArUco's order) moved onto the intersections of the fitted edges.

    A marker whose edges cannot all be measured (too small, too little contrast, cut by the
    picture's border) keeps the corners it came with.
    """
    quads = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    if len(quads) == 0:
        return quads.copy()
    a = quads
    d = quads[:, _NEXT] - a  # side k runs from corner k to corner k+1
    length = np.hypot(d[..., 0], d[..., 1])
    t = d / np.maximum(length, 1e-9)[..., None]
    normal = np.stack((-t[..., 1], t[..., 0]), axis=-1)
    inward = ((quads.mean(axis=1, keepdims=True) - a) * normal).sum(axis=-1) > 0
    normal[inward] *= -1.0  # every normal points out of the marker: black to white
    base = a[:, :, None, :] + _ALONG[None, None, :, None] * d[:, :, None, :]  # (n, 4, S, 2)
    pts = base[:, :, :, None, :] + _OFFSETS[None, None, None, :, None] * normal[:, :, None, None, :]
    prof = _bilinear(image, pts[..., 0], pts[..., 1])  # (n, 4, S, P)
    inner = prof[..., :2].mean(axis=-1, keepdims=True)
    outer = prof[..., -2:].mean(axis=-1, keepdims=True)
    contrast = outer - inner
    level = (prof - inner) / np.maximum(contrast, 1e-9) - 0.5
    idx = np.argmax(level >= 0, axis=-1)
    i1 = np.clip(idx, 1, len(_OFFSETS) - 1)
    grid = np.ogrid[tuple(slice(0, n) for n in i1.shape)]
    l0, l1 = level[(*grid, i1 - 1)], level[(*grid, i1)]
    ok = (idx > 0) & (l1 >= 0) & (l0 < 0) & (contrast[..., 0] >= MIN_CONTRAST)
    pos = _OFFSETS[i1 - 1] + l0 / np.where(ok, l0 - l1, 1.0) * STEP_PX
    edge = base + pos[..., None] * normal[:, :, None, :]  # (n, 4, S, 2)
    w = ok.astype(np.float64)
    count = w.sum(axis=-1)
    mean = (edge * w[..., None]).sum(axis=2) / np.maximum(count, 1.0)[..., None]
    c = (edge - mean[:, :, None, :]) * w[..., None]
    sxx = (c[..., 0] ** 2).sum(axis=-1)
    syy = (c[..., 1] ** 2).sum(axis=-1)
    sxy = (c[..., 0] * c[..., 1]).sum(axis=-1)
    angle = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    direction = np.stack((np.cos(angle), np.sin(angle)), axis=-1)  # (n, 4, 2)
    # corner k is where side k-1 (ending at it) meets side k (starting from it)
    p1, d1 = mean[:, _PREV], direction[:, _PREV]
    p2, d2 = mean, direction
    det = d1[..., 1] * d2[..., 0] - d1[..., 0] * d2[..., 1]
    rhs = p2 - p1
    s = (rhs[..., 1] * d2[..., 0] - rhs[..., 0] * d2[..., 1]) / np.where(
        np.abs(det) > 1e-6, det, 1.0
    )
    fixed = p1 + s[..., None] * d1
    good = (
        (count >= 4).all(axis=1)
        & (length >= 8).all(axis=1)
        & (np.abs(det) > 1e-6).all(axis=1)
        & (np.abs(fixed - quads).max(axis=(1, 2)) < MAX_SHIFT_PX)
    )
    out: FloatArray = np.where(good[:, None, None], fixed, quads)
    return out
