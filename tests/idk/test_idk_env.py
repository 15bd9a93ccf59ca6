"""grasp-grid dynamics on hand-worked cases (seed 003 §VI), and its contract."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from teachbot.envs.grasp_grid import GraspGridEnv, centre_cells, edge_start, edge_starts, render_image
from teachbot.registry import make_env
from teachbot.safety import InvalidActionError


def img(obs: np.ndarray, n: int = 10) -> np.ndarray:
    return obs.reshape(n, n)


def test_motor_directions_zoom_and_grasp_by_hand():
    env = GraspGridEnv(10)
    obs, info = env.reset(options={"start": (0, 3)})
    assert img(obs)[0, 3] == 1.0 and obs.sum() == 1.0 and info["object"] == (0, 3, 0)
    obs, r, term, trunc, info = env.step(0)  # motor 1 CW: one column right
    assert info["object"] == (0, 4, 0) and img(obs)[0, 4] == 1.0 and r == -1.0 and not term
    obs, *_, info = env.step(1)  # motor 1 CCW: back left
    assert info["object"] == (0, 3, 0)
    obs, *_, info = env.step(3)  # motor 2 CCW: up, but row 0 is the stop: a no-op
    assert info["object"] == (0, 3, 0)
    for _ in range(4):
        obs, *_, info = env.step(2)  # motor 2 CW: down
    assert info["object"] == (4, 3, 0)
    obs, r, term, *_ = env.step(6)  # grasp off-centre and zoomed out: -1, goes on
    assert r == -1.0 and not term
    obs, *_, info = env.step(4)  # motor 3 CW: zoom in -> a 3x3 square
    assert info["object"] == (4, 3, 1)
    np.testing.assert_array_equal(np.argwhere(img(obs)), [(r, c) for r in (3, 4, 5) for c in (2, 3, 4)])
    obs, *_, info = env.step(4)  # already fully zoomed in: no-op
    assert info["object"] == (4, 3, 1)
    obs, r, term, *_ = env.step(6)  # (4, 3) is not a centre cell
    assert r == -1.0 and not term
    env.step(0)  # -> (4, 4): a centre cell of a 10x10 image
    obs, r, term, trunc, info = env.step(6)
    assert r == 1.0 and term and not trunc and info["is_success"] == 1.0
    assert env.optimal_steps() == 1


def test_centre_cells_even_and_odd():
    assert centre_cells(10) == {(4, 4), (4, 5), (5, 4), (5, 5)}
    assert centre_cells(20) == {(r, c) for r in (9, 10) for c in (9, 10)}
    assert centre_cells(9) == {(4, 4)}


def test_zoomed_out_grasp_at_centre_fails_and_step_limit_truncates():
    env = GraspGridEnv(10, max_steps=3)
    env.reset(options={"start": (5, 5)})
    _, r, term, trunc, _ = env.step(6)  # centred but not zoomed in
    assert (r, term, trunc) == (-1.0, False, False)
    env.step(5)
    _, r, term, trunc, _ = env.step(5)
    assert (r, term, trunc) == (-1.0, False, True)


def test_undecidable_object_leaves_image_and_comes_back():
    env = GraspGridEnv(10, undecidable=True)
    obs, _ = env.reset(options={"start": (5, 0)})
    obs, *_, info = env.step(1)  # one column left of the image: nothing visible
    assert obs.sum() == 0 and not info["visible"] and info["object"] == (5, -1, 0)
    for _ in range(10):
        obs, *_, info = env.step(1)
    assert info["object"] == (5, -5, 0), "margin 5 is the stop"
    obs, *_, info = env.step(4)  # zoomed in, a square of half-width 1 centred at col -5 is still outside
    assert obs.sum() == 0
    for _ in range(4):
        obs, *_, info = env.step(0)
    assert info["object"] == (5, -1, 1) and img(obs)[4:7, 0].tolist() == [1.0, 1.0, 1.0] and obs.sum() == 3
    std = GraspGridEnv(10)
    std.reset(options={"start": (5, 0)})
    assert std.step(1)[4]["object"] == (5, 0, 0), "standard grid: the object never leaves the image"


def test_idk_action_executes_a_random_other_action():
    env = GraspGridEnv(10)
    env.reset(seed=0, options={"start": (5, 5)})
    executed = set()
    for _ in range(300):
        _, _, term, _, info = env.step(7)
        executed.add(info["executed_action"])
        if term:
            env.reset(options={"start": (5, 5)})
    assert executed == set(range(7))


def test_edge_starts_lie_on_edges_and_cover_all_four():
    rng = np.random.default_rng(0)
    starts = [edge_start(10, rng) for _ in range(400)]
    assert all(r in (0, 9) or c in (0, 9) for r, c in starts)
    assert {r for r, _ in starts if r not in (0, 9)} and {0, 9} <= {r for r, _ in starts}
    assert {0, 9} <= {c for _, c in starts}
    assert edge_starts(20, 5, seed=3) == edge_starts(20, 5, seed=3) != edge_starts(20, 5, seed=4)


def test_reset_validates_start_and_bad_actions_are_refused():
    env = GraspGridEnv(10)
    with pytest.raises(ValueError):
        env.reset(options={"start": (10, 0)})
    env.reset(seed=1)
    for bad in (8, -1, np.nan, 2.5, "left", None):
        with pytest.raises(InvalidActionError):
            env.step(bad)


def test_render_matches_the_observation_and_contract():
    env = make_env("grasp-grid", grid=20)
    obs, _ = env.reset(seed=2)
    frame = env.render()
    assert frame.shape == (160, 160, 3) and frame.dtype == np.uint8
    np.testing.assert_array_equal(frame[::8, ::8, 0] / 255.0, obs.reshape(20, 20))
    assert render_image(5, 9, 9, 1).sum() == 0
    check_env(env.unwrapped, skip_render_check=True)
    check_env(make_env("grasp-grid-undecidable").unwrapped, skip_render_check=True)
