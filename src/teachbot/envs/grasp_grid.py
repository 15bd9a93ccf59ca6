"""``grasp-grid``: the grid simulation of an end-to-end grasper (Robotic Grasper using Raspberry Pi §VI, Fig. 3).

A camera on a 3-motor arm sees an N x N grayscale image (N = 10 or 20) with one object in it;
the agent must bring the object to the centre of the image, zoom in on it and close the gripper.

State: the object's cell in the camera image at zoom 0, ``(row, col)`` with row 0 at the top and
col 0 at the left, and a zoom level ``z`` in ``{0, ..., zoom_levels - 1}``.

Actions (``Discrete(8)``, the outputs of Robotic Grasper using Raspberry Pi §V-A / Fig. 2; validated by
:func:`teachbot.safety.validate_action`):

====  ======================  ===================================================================
 0    motor 1 (hip) CW        the object's image moves one column right: ``col += 1``
 1    motor 1 (hip) CCW       one column left: ``col -= 1``
 2    motor 2 (shoulder) CW   one row down: ``row += 1``
 3    motor 2 (shoulder) CCW  one row up: ``row -= 1``
 4    motor 3 (elbow) CW      zoom in: ``z += 1`` (the arm extends towards the object)
 5    motor 3 (elbow) CCW     zoom out: ``z -= 1``
 6    gripper                 close the gripper: a grasp succeeds iff the object is on a centre
                              cell and ``z == zoom_levels - 1`` (zoomed in)
 7    "I don't know"          the env executes one of actions 0-6 drawn uniformly from its own
                              ``np_random`` (``info["executed_action"]`` names it). The IDK agent
                              resolves IDK itself (it must know the revealed action), so it never
                              sends 7; the env accepts it so that every Discrete(8) action is valid.
====  ======================  ===================================================================

The centre cells are those nearest the image's geometric centre ``((N-1)/2, (N-1)/2)``: the 2 x 2
cells ``{N/2 - 1, N/2}^2`` for even N (the centre of a 10 x 10 image is a pixel corner), the one
cell ``((N-1)/2, (N-1)/2)`` for odd N.

Each motor command is one fixed step (Robotic Grasper using Raspberry Pi: "a fixed step size of 1 degree"), here one cell or
one zoom level. A command that would move past a limit is a no-op (the joint is at its stop): the
object's cell stays in ``[0, N-1]`` (standard) or in ``[-margin, N-1+margin]`` (the
**undecidable** variant, ``undecidable=True``, margin 5 as in Fig. 3e), and ``z`` in its range.

Image (the observation, a flat ``Box(0, 1, (N*N,), float32)`` in row-major order, i.e. the 8-bit
grayscale frame / 255 that the paper's network takes as its N^2 inputs): black (0) everywhere except
the object, drawn white (1) as a square of side ``2 z + 1`` centred on its cell: zooming in makes the
object look bigger, without moving it. Pixels outside the grid are not drawn, so in the undecidable
variant an object more than ``z`` cells outside the grid leaves the image completely black: every
such state looks the same, and no action can be decided from it (Robotic Grasper using Raspberry Pi §V-B2, "a state which has
no information").

Reward: -1 per step, +1 for the step with a successful grasp (Robotic Grasper using Raspberry Pi §V-A), which terminates the
episode (``info["is_success"] = 1``). A failed grasp costs its -1 and the episode goes on. The episode
is truncated after ``max_steps`` steps (default ``10 N``; the paper gives no number).

Start: "every epoch was initialized with the object at a random position within a random edge of
the grid" (§VI): one of the 4 edges uniformly, then a uniform cell along it, ``z = 0``. Reset with
``options={"start": (row, col)}`` (or ``(row, col, z)``) to give both methods of a pair the same
starts; :func:`edge_starts` draws such a list.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from teachbot.registry import register
from teachbot.robots.pi_arm.grid_world import (  # noqa: F401  (re-exported)
    ACTION_NAMES,
    GRIP,
    IDK,
    MOVES,
    N_ACTIONS,
    centre_cells,
    render_image,
)
from teachbot.safety import validate_action


def edge_start(grid: int, rng: np.random.Generator) -> tuple[int, int]:
    """A random cell on a random edge of an ``grid`` x ``grid`` image (Robotic Grasper using Raspberry Pi §VI)."""
    edge = int(rng.integers(4))
    k = int(rng.integers(grid))
    return [(0, k), (grid - 1, k), (k, 0), (k, grid - 1)][edge]


def edge_starts(grid: int, n: int, seed: int) -> list[tuple[int, int]]:
    """``n`` edge starts from ``seed``: the shared initial positions of a pair of methods."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 3003]))
    return [edge_start(grid, rng) for _ in range(n)]


class GraspGridEnv(gym.Env):
    """The grid grasper (Robotic Grasper using Raspberry Pi §VI; see the module docstring for the exact dynamics)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        grid: int = 10,
        max_steps: int | None = None,
        zoom_levels: int = 2,
        undecidable: bool = False,
        margin: int = 5,
        render_mode: str | None = None,
        render_scale: int = 8,
    ):
        if grid < 3:
            raise ValueError(f"grid={grid}: must be >= 3")
        if zoom_levels < 1:
            raise ValueError(f"zoom_levels={zoom_levels}: must be >= 1")
        if margin < 0:
            raise ValueError(f"margin={margin}: must be >= 0")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r}: only 'rgb_array' is supported")
        self.grid, self.zoom_levels = int(grid), int(zoom_levels)
        self.max_steps = int(max_steps) if max_steps is not None else 10 * self.grid
        if self.max_steps <= 0:
            raise ValueError(f"max_steps={max_steps}: must be > 0")
        self.undecidable = bool(undecidable)
        self.margin = int(margin) if undecidable else 0
        self.render_mode, self.render_scale = render_mode, int(render_scale)
        self.centre = centre_cells(self.grid)
        self.lo, self.hi = -self.margin, self.grid - 1 + self.margin
        self.observation_space = spaces.Box(0.0, 1.0, (self.grid * self.grid,), np.float32)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.row = self.col = self.zoom = 0
        self._t = 0
        self._started = False

    # -- gymnasium API -------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if options and options.get("start") is not None:
            start = tuple(int(v) for v in options["start"])
            if len(start) not in (2, 3):
                raise ValueError(f"start={options['start']!r}: expected (row, col) or (row, col, zoom)")
            r, c = start[0], start[1]
            z = start[2] if len(start) == 3 else 0
            if not (self.lo <= r <= self.hi and self.lo <= c <= self.hi and 0 <= z < self.zoom_levels):
                raise ValueError(
                    f"start={start}: outside rows/cols [{self.lo}, {self.hi}], "
                    f"zoom [0, {self.zoom_levels - 1}]"
                )
        else:
            r, c = edge_start(self.grid, self.np_random)
            z = 0
        self.row, self.col, self.zoom = r, c, z
        self._t = 0
        self._started = True
        return self._obs(), self._info(executed=-1)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("step() before reset()")
        a = int(validate_action(action, self.action_space))
        if a == IDK:
            a = int(self.np_random.integers(IDK))  # "I don't know": a random action among the others
        success = False
        if a == GRIP:
            success = (self.row, self.col) in self.centre and self.zoom == self.zoom_levels - 1
        else:
            dr, dc, dz = MOVES[a]
            self.row = int(np.clip(self.row + dr, self.lo, self.hi))
            self.col = int(np.clip(self.col + dc, self.lo, self.hi))
            self.zoom = int(np.clip(self.zoom + dz, 0, self.zoom_levels - 1))
        self._t += 1
        reward = 1.0 if success else -1.0
        truncated = self._t >= self.max_steps and not success
        if success:
            self._started = False  # a finished episode must be reset
        return self._obs(), reward, success, truncated, self._info(executed=a, success=success)

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The camera frame as (N*s, N*s, 3) uint8 RGB (s = render_scale): what a webcam would see."""
        img = (self.image() * 255).astype(np.uint8)
        big = np.kron(img, np.ones((self.render_scale, self.render_scale), np.uint8))
        return np.repeat(big[:, :, None], 3, axis=2)

    # -- helpers -------------------------------------------------------------------------------
    def image(self) -> np.ndarray:
        return render_image(self.grid, self.row, self.col, self.zoom)

    def visible(self) -> bool:
        return bool(self.image().any())

    def optimal_steps(self) -> int:
        """Fewest steps to a successful grasp from the present state (moves + zooms + 1 grasp)."""
        dist = min(abs(self.row - r) + abs(self.col - c) for r, c in self.centre)
        return dist + (self.zoom_levels - 1 - self.zoom) + 1

    def _obs(self) -> np.ndarray:
        return self.image().reshape(-1)

    def _info(self, executed: int, success: bool = False) -> dict[str, Any]:
        return {
            "is_success": float(success),
            "executed_action": executed,
            "visible": self.visible(),
            "object": (self.row, self.col, self.zoom),
        }


@register(
    "env",
    "grasp-grid",
    description="the Pi grasper's grid world: centre, zoom in, grasp; N x N image, 8 actions",
)
def make_grasp_grid(
    grid: int = 10,
    max_steps: int | None = None,
    zoom_levels: int = 2,
    undecidable: bool = False,
    margin: int = 5,
    render_mode: str | None = None,
) -> GraspGridEnv:
    return GraspGridEnv(grid, max_steps, zoom_levels, undecidable, margin, render_mode)


@register(
    "env",
    "grasp-grid-undecidable",
    description="grasp-grid where the object may leave the image by 5 cells (Sreedhar Fig. 3e)",
)
def make_grasp_grid_undecidable(
    grid: int = 10,
    max_steps: int | None = None,
    zoom_levels: int = 2,
    margin: int = 5,
    render_mode: str | None = None,
) -> GraspGridEnv:
    return GraspGridEnv(grid, max_steps, zoom_levels, True, margin, render_mode)
