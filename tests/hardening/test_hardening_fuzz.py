"""Issue 16, property-based fuzzing (hypothesis) in CI: the safety layer, config override parsing,
CLI parsing, and the arm server over its OpenAPI schema on loopback (benchmarks/fuzz_arm_server.py,
whose long run is recorded in benchmarks/results/fuzz_arm_server.json). Derandomized: CI is
reproducible; the long run draws fresh cases from its seed."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from teachbot.config import ConfigError, coerce, override, split_overrides
from teachbot.safety import (
    EmergencyStop,
    InvalidActionError,
    SafetyError,
    SafetyLayer,
    SafetyLimits,
    interpolate,
    validate_action,
)

CI = settings(derandomize=True, deadline=None, database=None, suppress_health_check=list(HealthCheck))
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
FINITE = st.floats(-1e6, 1e6)
LOW, HIGH, DELTA = np.array([-np.pi, -1.5, -1.5, -1.7]), np.array([np.pi, 1.5, 1.4, 1.97]), np.full(4, 0.05)


def layer() -> SafetyLayer:
    return SafetyLayer(SafetyLimits(LOW, HIGH, DELTA, np.full(4, 4.2)))


# -- the safety layer --------------------------------------------------------------------------
@CI
@given(st.lists(ANY_FLOAT, min_size=4, max_size=4), st.lists(FINITE, min_size=4, max_size=4))
def test_filter_output_is_always_safe(target, current):
    s, t, c = layer(), np.array(target), np.array(current)
    if not np.isfinite(t).all():
        with pytest.raises(InvalidActionError):
            s.filter(t, c)
        return
    out = s.filter(t, c)
    assert np.isfinite(out).all() and np.all(out >= LOW) and np.all(out <= HIGH)
    inside = np.all(c >= LOW) & np.all(c <= HIGH)
    if inside:  # from inside the limits: at most max_delta per command
        assert np.all(np.abs(out - c) <= DELTA + 1e-12)
    else:  # from outside: never further from the box than the present position
        dist = lambda q: np.abs(q - np.clip(q, LOW, HIGH))  # noqa: E731
        assert np.all(dist(out) <= dist(c) + 1e-12)


@CI
@given(st.lists(FINITE, min_size=4, max_size=4), st.lists(ANY_FLOAT, min_size=4, max_size=4))
def test_non_finite_state_or_estop_never_moves(target, current):
    s = layer()
    if not np.isfinite(current).all():
        with pytest.raises(SafetyError):
            s.filter(np.array(target), np.array(current))
    s.estop()
    with pytest.raises(EmergencyStop):
        s.filter(np.zeros(4), np.zeros(4))
    with pytest.raises(EmergencyStop):
        s.check_path(np.zeros((1, 4)), np.zeros(4))


@st.composite
def in_box(draw):
    return np.array([draw(st.floats(float(a), float(b))) for a, b in zip(LOW, HIGH)])


@CI
@given(in_box(), in_box(), st.floats(1e-3, 1.0))
def test_interpolated_paths_between_in_limit_points_pass_the_path_check(a, b, step):
    s = SafetyLayer(SafetyLimits(LOW, HIGH, np.full(4, step)))
    path = interpolate(a, b, step)
    np.testing.assert_array_equal(path[-1], b)
    assert len(path) <= math.ceil(np.max(np.abs(b - a)) / step) + 1
    s.check_path(path, a)  # every waypoint inside, no step over max_delta


@CI
@given(in_box(), st.integers(0, 3), st.floats(0.01, 5.0), st.booleans())
def test_path_check_finds_a_waypoint_outside(a, j, over, high_side):
    s = SafetyLayer(SafetyLimits(LOW, HIGH, np.full(4, 100.0)))
    bad = a.copy()
    bad[j] = (HIGH[j] + over) if high_side else (LOW[j] - over)
    path = np.stack([a, bad, a])
    with pytest.raises(SafetyError, match="waypoint 1"):
        s.check_path(path, a)
    assert s.within_limits(s.filter(bad, a))  # the end-point filter alone clamps it


@CI
@given(st.one_of(st.lists(ANY_FLOAT, max_size=6), ANY_FLOAT, st.text(max_size=5), st.none()))
def test_validate_action_refuses_or_returns_a_valid_action(a):
    box = spaces.Box(-1.0, 1.0, (4,), np.float32)
    try:
        out = validate_action(a, box)
    except InvalidActionError:
        return
    assert box.contains(out)


# -- configs and the CLI -----------------------------------------------------------------------
def test_trainer_overrides_never_raise_anything_but_config_error():
    from teachbot.train import TrainConfig

    keys = st.sampled_from(
        ["steps", "batch_size", "seed", "her_strategy", "save_buffer", "eval_every", "bogus"]
    )
    text = st.one_of(
        st.text(max_size=12),
        st.sampled_from(["1e12", "-1", "0", "nan", "inf", "1.5", "true", "none", "future", "2**10", ""]),
    )

    @CI
    @given(st.dictionaries(keys, text, max_size=3))
    def prop(ov):
        try:
            cfg = override(TrainConfig(), ov)
        except ConfigError as e:
            assert str(e)  # names the field
            return
        assert cfg.steps > 0 and cfg.batch_size > 0 and cfg.eval_every >= 0

    prop()


@CI
@given(st.text(max_size=20), st.sampled_from([int, float, bool, str, tuple[float, ...], int | None]))
def test_coerce_gives_the_type_or_a_config_error(text, tp):
    try:
        v = coerce("k", text, tp)
    except ConfigError:
        return
    if tp in (int, float, bool, str):
        assert isinstance(v, tp)


@CI
@given(st.lists(st.text(max_size=12), max_size=4))
def test_split_overrides_parses_or_names_the_bad_pair(pairs):
    try:
        out = split_overrides(pairs)
    except ConfigError as e:
        assert "--set" in str(e)
        return
    assert len(out) <= len(pairs)


def test_cli_any_set_into_a_user_folder_exits_2_and_changes_nothing(tmp_path, capsys):
    from teachbot.cli import main

    user = tmp_path / "user"
    user.mkdir()
    (user / "notes.txt").write_text("mine\n")
    token = st.sampled_from(["steps", "batch_size", "agent.lr", "env.goal_mode", "bogus", "seed"])
    value = st.one_of(st.text(max_size=8), st.sampled_from(["1e12", "-5", "nan", "0"]))

    @settings(CI, max_examples=15)
    @given(st.lists(st.tuples(token, value), max_size=3))
    def prop(sets):
        argv = ["train", "--env", "point-reach", "--agent", "random", "--out", str(user)]
        for k, v in sets:
            argv += ["--set", f"{k}={v}"]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "Traceback" not in err[0]
        assert sorted(p.name for p in user.iterdir()) == ["notes.txt"]

    prop()


@CI
@given(
    st.lists(
        st.sampled_from(
            ["train", "eval", "--steps", "-3", "--seed", "x", "--force", "--out", "--set", "a=b", "--"]
        ),
        max_size=6,
    )
)
def test_cli_parsing_never_raises_anything_but_usage_exit(argv):
    from teachbot.cli import build_parser

    try:
        build_parser().parse_args(argv)
    except SystemExit as e:
        assert e.code in (0, 2)


# -- the arm server over its OpenAPI schema, on loopback ------------------------------------------
def _fuzz_module():
    path = Path(__file__).parents[2] / "benchmarks" / "fuzz_arm_server.py"
    spec = importlib.util.spec_from_file_location("fuzz_arm_server", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["fuzz_arm_server"] = mod  # dataclasses resolve their module while it executes
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


@pytest.mark.parametrize("backend,sequences", [("point", 40), ("arm", 12)])
def test_server_fuzz_no_5xx_no_limit_violation_stop_always_answers(backend, sequences):
    fz = _fuzz_module()
    res: dict = {}
    fz.run(backend, sequences, 12, 16, res)
    r = res[backend]
    assert r["n_failures"] == 0, r["failures"]
    assert r["tick_violations"] == 0  # no commanded waypoint outside the joint limits, at any tick
    if backend == "point":  # a first-order plant: it never passes a commanded position
        assert r["state_excursions"] == 0 and r["server_stats"]["max_excursion"] == 0.0
    else:  # MuJoCo arm: moves into the table are refused (TableWorkspace); what is left is sag and
        # overshoot into the model's 0.05 rad stop margin (max 0.056 rad over 50,222 fuzzed requests;
        # before the table check, contact pushed joints up to 0.112 rad past a limit)
        assert r["state_excursions"] == 0 and r["server_stats"]["max_excursion"] < 0.06
    assert r["sequences"] == sequences and r["requests"] >= sequences
    assert r["server_stats"]["moves"] > 0 and r["server_stats"]["refused"] > 0  # both paths reached
    # memory bounded: after the warm-up (renderers, pools) growth stays small (a renderer per
    # fuzzed camera size grew it by > 100 MB in 100 requests before the fix)
    assert r["rss_growth_after_warmup_mb"] < 60, r


def test_server_memory_alone_stays_flat_smoke(tmp_path):
    """benchmarks/mem_arm_server.py --smoke: the server by itself (no hypothesis in the process),
    300 random requests after a warm-up of 100; its long run is benchmarks/results/mem_arm_server.json."""
    path = Path(__file__).parents[2] / "benchmarks" / "mem_arm_server.py"
    spec = importlib.util.spec_from_file_location("mem_arm_server", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    out = tmp_path / "mem.json"
    assert mod.main(["--smoke", "--out", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["server_5xx"] == 0 and sum(r["by_status"].values()) == 400
    assert r["rss_growth_after_warmup_mb"] < 20, r["samples"]  # measured: +0.3 MB
