"""The grid world seen by the grasper's camera (Robotic Grasper using Raspberry Pi): the 8 actions and the rendered N x N frame.

The Pi arm's simulated camera (:class:`~teachbot.robots.camera.RenderCamera` in the grasper loop) and
the ``grasp-grid`` task both draw frames with :func:`render_image`; see :mod:`teachbot.envs.grasp_grid`
for the task (actions, centre cells, reward).
"""

from __future__ import annotations

import numpy as np

N_ACTIONS = 8
IDK = 7
GRIP = 6
#: (d_row, d_col, d_zoom) of actions 0-5 (motor 1 CW/CCW, motor 2 CW/CCW, motor 3 CW/CCW)
MOVES = np.array([[0, 1, 0], [0, -1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]], np.int64)
ACTION_NAMES = (
    "motor1_cw",
    "motor1_ccw",
    "motor2_cw",
    "motor2_ccw",
    "motor3_cw",
    "motor3_ccw",
    "gripper",
    "idk",
)


def centre_cells(grid: int) -> frozenset[tuple[int, int]]:
    """The cells nearest the geometric centre: 2 x 2 for an even grid, 1 for an odd one."""
    mid = (grid - 1) / 2
    rows = sorted({int(np.floor(mid)), int(np.ceil(mid))})
    return frozenset((r, c) for r in rows for c in rows)


def render_image(grid: int, row: int, col: int, zoom: int) -> np.ndarray:
    """The (grid, grid) float32 image: a white square of half-width ``zoom`` at (row, col), clipped."""
    img = np.zeros((grid, grid), np.float32)
    r0, r1 = max(row - zoom, 0), min(row + zoom + 1, grid)
    c0, c1 = max(col - zoom, 0), min(col + zoom + 1, grid)
    if r0 < r1 and c0 < c1:
        img[r0:r1, c0:c1] = 1.0
    return img
