"""``teachbot experiment --resume``: an interrupted run continues in its folder, keeping its finished
seeds, re-running unfinished ones (their folders moved aside, never deleted), refusing other options."""

from __future__ import annotations

import json

import pytest

from teachbot.experiments.runner import run_experiment
from teachbot.rundir import RunDirError


def _seed_values(out):
    return {
        int(p.parent.name): json.loads(p.read_text())["scalars"]
        for p in (out / "seeds").glob("*/result.json")
    }


def test_resume_keeps_finished_seeds_and_matches_a_fresh_run(tmp_path):
    fresh = tmp_path / "fresh"
    run_experiment("trivial", 4, 1, fresh, quick=True, progress=False)
    out = tmp_path / "exp"
    run_experiment("trivial", 2, 1, out, quick=True, progress=False)  # "interrupted" after seeds 0, 1
    kept = {s: (out / f"seeds/{s}/result.json").stat().st_mtime_ns for s in (0, 1)}
    # seed 2 had started and left a partial folder (no result.json); a user's note inside it
    (out / "seeds/2").mkdir(parents=True)
    (out / "seeds/2/notes.txt").write_text("mine")
    run_experiment("trivial", 4, 1, out, quick=True, progress=False, resume=True)
    # the finished seeds were not run again (their files untouched) ...
    assert {s: (out / f"seeds/{s}/result.json").stat().st_mtime_ns for s in (0, 1)} == kept
    # ... the rest ran, and the report is the one a run without interruption gives
    assert _seed_values(out) == _seed_values(fresh)
    assert json.loads((out / "summary.json").read_text()) == json.loads((fresh / "summary.json").read_text())
    assert json.loads((out / "experiment.json").read_text())["seeds"] == 4
    (moved,) = list((out / "unfinished").iterdir())
    assert moved.name.startswith("2-") and (moved / "notes.txt").read_text() == "mine"
    # a corrupt result.json counts as unfinished: that seed runs again, its old folder kept aside
    (out / "seeds/3/result.json").write_text("{trunc")
    run_experiment("trivial", 4, 1, out, quick=True, progress=False, resume=True)
    assert _seed_values(out) == _seed_values(fresh)
    assert len(list((out / "unfinished").iterdir())) == 2


def test_resume_refuses_what_it_cannot_continue(tmp_path):
    out = tmp_path / "exp"
    with pytest.raises(RunDirError, match="no experiment.json"):
        run_experiment("trivial", 2, 1, out, quick=True, progress=False, resume=True)
    run_experiment("trivial", 2, 1, out, quick=True, progress=False)
    with pytest.raises(RunDirError, match="quick was True in that run, now False"):
        run_experiment("trivial", 2, 1, out, quick=False, progress=False, resume=True)
    with pytest.raises(RunDirError, match="first_seed was 0 in that run, now 5"):
        run_experiment("trivial", 2, 1, out, quick=True, progress=False, resume=True, first_seed=5)
    with pytest.raises(RunDirError, match="fewer than the run's 2"):
        run_experiment("trivial", 1, 1, out, quick=True, progress=False, resume=True)
    with pytest.raises(RunDirError, match="choose one"):
        run_experiment("trivial", 2, 1, out, quick=True, progress=False, resume=True, force=True)
    # other options: named (sim2real is the experiment with options; nothing runs before the check)
    s2r = tmp_path / "s2r"
    s2r.mkdir()
    (s2r / "experiment.json").write_text(
        json.dumps(
            {"name": "sim2real", "seeds": 2, "quick": True, "options": {"goals": "5"}, "first_seed": 0}
        )
    )
    with pytest.raises(RunDirError, match="options was"):
        run_experiment("sim2real", 2, 1, s2r, quick=True, progress=False, resume=True, options={"goals": "6"})
    # nothing was changed by the refusals
    assert sorted(p.parent.name for p in out.glob("seeds/*/result.json")) == ["0", "1"]
    assert not (out / "unfinished").exists()


def test_resume_flag_on_the_command_line(tmp_path, capsys):
    from teachbot.cli import main

    out = tmp_path / "exp"
    assert (
        main(["experiment", "trivial", "--seeds", "1", "--workers", "1", "--quick", "--out", str(out)]) == 0
    )
    assert (
        main(
            [
                "experiment",
                "trivial",
                "--seeds",
                "2",
                "--workers",
                "1",
                "--quick",
                "--out",
                str(out),
                "--resume",
            ]
        )
        == 0
    )
    assert sorted(p.parent.name for p in out.glob("seeds/*/result.json")) == ["0", "1"]
    # without --resume the same folder is refused, as before
    assert (
        main(["experiment", "trivial", "--seeds", "2", "--workers", "1", "--quick", "--out", str(out)]) != 0
    )
