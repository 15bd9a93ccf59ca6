"""The whole no-code path through the panel's API (no browser): record three demonstrations of the
simulated arm, capture the goal image, run a tiny ``teach`` on them and read its report -- the
files and the command line a person would have used."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import httpx
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.timeout(400)]


def test_record_goal_and_teach_from_the_panel(tmp_path: Path, proc_class):
    from websockets.sync.client import connect

    panel = proc_class(
        ["panel", "--robot", "sim", "--port", "0", "--out", str(tmp_path / "out")],
        r"open (http://\S+)",
        tmp_path,
    )
    try:
        base, key = panel.url.split("/?key=")
        headers = {"X-Panel-Key": key, "Origin": base, "Content-Type": "application/json"}
        c = httpx.Client(base_url=base, headers=headers, timeout=120)
        with connect(
            base.replace("http", "ws", 1) + "/ws?tab=t1", origin=base, additional_headers={"X-Panel-Key": key}
        ) as ws:

            def drain() -> None:  # a page reads every state message
                try:
                    while True:
                        ws.recv()
                except Exception:  # noqa: BLE001 - closed at the end of the test
                    pass

            threading.Thread(target=drain, daemon=True).start()
            t_end = time.monotonic() + 20
            while c.get("/api/state").json()["robot"]["positions"] is None:
                assert time.monotonic() < t_end
                time.sleep(0.1)
            for ep in range(3):  # episodes of ~4.5 s: the time-contrastive loss needs >= 34 frames
                r = c.post("/api/record/start", json={"tab": "t1", "dataset": "demos"})
                assert r.status_code == 200, r.text
                assert (
                    c.post(
                        "/api/move", json={"tab": "t1", "pose": "zero" if ep % 2 == 0 else "home"}
                    ).status_code
                    == 200
                )
                time.sleep(4.5)
                r = c.post("/api/record/stop", json={"tab": "t1"})
                assert r.status_code == 200 and r.json()["status"] == "ok" and r.json()["video"], r.text
            assert c.post("/api/goal", json={"tab": "t1", "dataset": "demos"}).status_code == 200
            body = {
                "kind": "teach",
                "dataset": "demos",
                "learner": "ddpg",  # the quickest to a report at a few env steps
                "steps": 60,
                "set": ["perception.steps=20", "holdout=1", "eval_episodes=1", "learning_starts=20"],
            }
            r = c.post("/api/job/start", json={"tab": "t1", **body})
            assert r.status_code == 200, r.text
            t_end = time.monotonic() + 300
            while (job := c.get("/api/job").json())["running"]:
                assert time.monotonic() < t_end, job["lines"][-5:]
                time.sleep(2)
        assert job["status"] == "done", job["lines"]
        assert job["report"] and job["curve"]["return"], job
        report = c.get("/api/file", params={"path": job["report"]})
        assert report.status_code == 200 and "goal" in report.text.lower()
        out = tmp_path / "out" / job["out"]
        assert json.loads((out / "report.json").read_text())["cpu_seconds"]
        assert "--videos" in job["lines"][0] and str(tmp_path / "out" / "demos" / "videos") in job["lines"][0]
    finally:
        panel.close()
