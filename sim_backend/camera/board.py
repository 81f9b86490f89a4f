"""A ChArUco calibration board filmed by the simulated camera: held at angles, then laid flat.

Intrinsics and lens distortion can only be measured from views of a known pattern at several
angles and distances; :func:`board_views` renders such a clip (the board held in front of the
camera at random tilts) ending with the board lying flat on the floor with its top-left corner
at ``origin_m``, which gives the floor's plane. The board's frame is OpenCV's: x along its
columns, y down its rows (as printed), z into it.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from .optics import CameraSpec, FloatArray, axis_rotation
from .render import Renderer
from .scene import Scene

U8Array = npt.NDArray[np.uint8]


@dataclass(frozen=True, slots=True)
class BoardSpec:
    """Squares across and down, square and marker sides (metres), dictionary."""

    columns: int = 7
    rows: int = 5
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = "DICT_5X5_100"


def _board_image(board: BoardSpec, px_per_m: float) -> tuple[U8Array, float]:
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
    cb = cv2.aruco.CharucoBoard((board.columns, board.rows), board.square_m, board.marker_m, d)
    scale = max(2.0 * px_per_m, 40.0 / board.square_m)  # texels per metre
    size = (
        round(board.columns * board.square_m * scale),
        round(board.rows * board.square_m * scale),
    )
    image = cb.generateImage(size, marginSize=0, borderBits=1)
    image = cv2.GaussianBlur(image, (0, 0), 0.5 * scale / px_per_m)
    return np.asarray(image, dtype=np.uint8), board.columns * board.square_m / size[0]


def _view(
    renderer: Renderer,
    texture: U8Array,
    texel_m: float,
    rot: FloatArray,
    centre: FloatArray,
    rng: np.random.Generator,
) -> U8Array:
    """The floor with the board at pose ``(rot, centre)`` (board frame to world), through the
    camera's lens and sensor."""
    spec = renderer.spec
    h_img, w_img = texture.shape
    # texels -> board metres (pixel centres), board metres -> world -> camera -> pixels
    tex_to_board = np.array([[texel_m, 0, 0.5 * texel_m], [0, texel_m, 0.5 * texel_m], [0, 0, 1]])
    half = np.array([w_img * texel_m / 2, h_img * texel_m / 2, 0.0])
    t_world = centre - rot @ half
    r_wc, t_wc = spec.rotation(), spec.translation()
    m = spec.camera_matrix @ np.column_stack(
        ((r_wc @ rot)[:, 0], (r_wc @ rot)[:, 1], r_wc @ t_world + t_wc)
    )
    frame = renderer.floor.copy()
    cv2.warpPerspective(
        texture,
        m @ tex_to_board,
        spec.size,
        dst=frame,
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_TRANSPARENT,
    )
    return renderer.finish(frame, rng)


def board_views(
    spec: CameraSpec,
    board: BoardSpec | None = None,
    *,
    views: int = 15,
    origin_m: tuple[float, float] = (-0.14, 0.10),
    seed: int = 0,
) -> list[U8Array]:
    """``views`` frames of the board held at random angles, then one of it lying flat."""
    board = board or BoardSpec()
    renderer = Renderer(spec, Scene())
    texture, texel_m = _board_image(board, renderer.px_per_m_floor)
    rnd = random.Random(seed)
    rng = np.random.default_rng(seed)
    flat = np.column_stack(((1.0, 0, 0), (0, -1.0, 0), (0, 0, -1.0)))  # printed side up
    w_m, h_m = board.columns * board.square_m, board.rows * board.square_m
    frames = []
    for _ in range(views):
        axis = rnd.uniform(0, 2 * math.pi)
        tilt = axis_rotation(
            np.array([math.cos(axis), math.sin(axis), 0.0]), math.radians(rnd.uniform(15, 40))
        )
        spin = axis_rotation(np.array([0.0, 0.0, 1.0]), math.radians(rnd.uniform(-30, 30)))
        centre = np.array(
            [
                spec.centre_x_m + rnd.uniform(-0.06, 0.06),
                spec.centre_y_m + rnd.uniform(-0.04, 0.04),
                rnd.uniform(0.02, 0.2),
            ]
        )
        frames.append(_view(renderer, texture, texel_m, tilt @ spin @ flat, centre, rng))
    corner = np.array([origin_m[0], origin_m[1], 0.0])
    centre = corner + flat @ np.array([w_m / 2, h_m / 2, 0.0])
    frames.append(_view(renderer, texture, texel_m, flat, centre, rng))
    return frames
