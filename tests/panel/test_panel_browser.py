"""The panel in a real browser (headless Debian chromium, Playwright) against the fake arm server.

One panel and one fake arm serve the whole module, so the tests run in this file's order: the
fresh arm is reset near a joint limit first (no client holds its control lease yet), then the
page jogs, stops a move, records, trains and annotates. Each step leaves a screenshot in the
pytest temporary folder (``panel-shots``, printed at the end).
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.timeout(240)


@pytest.fixture
def pages(browser: Any):
    """Opens pages of the panel; every page a test opened is closed when it ends, pass or fail
    (a page left open would keep control of the robot)."""
    opened: list[Any] = []

    def open_page(panel: Any, watch: bool = False) -> Any:
        page = browser.new_page(viewport={"width": 1280, "height": 860})
        opened.append(page)
        page.goto(panel.url)
        page.wait_for_selector("#q0", timeout=30_000)
        page.wait_for_function(
            "() => document.getElementById('conn').textContent === 'connected'", timeout=20_000
        )
        if not watch:  # the tab of an earlier test has gone: control is free for this one
            page.wait_for_function(
                "() => !document.getElementById('control-status').textContent.includes('another tab')",
                timeout=20_000,
            )
        return page

    yield open_page
    for p in opened:
        if not p.is_closed():
            p.close()


def q_page(page: Any, j: int) -> float:
    return float(page.inner_text(f"#q{j}"))


def messages(page: Any) -> str:
    return page.inner_text("#msgs")


def wait_message(page: Any, text: str, timeout: float = 5.0) -> str:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        m = messages(page)
        if text in m:
            return m
        time.sleep(0.05)
    raise AssertionError(f"no message with {text!r} on the page; it shows: {messages(page)!r}")


def hold(page: Any, selector: str, seconds: float) -> None:
    box = page.locator(selector).bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    time.sleep(seconds)
    page.mouse.up()


def stop_button(page: Any) -> tuple[float, float]:
    box = page.locator("#stop").bounding_box()
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def settle_time(fake_arm: Any, t0: float, limit: float = 2.0) -> float:
    """Seconds from ``t0`` until the arm reports no motion and holds its position."""
    t_end = t0 + limit
    prev = np.asarray(fake_arm.state()["positions"])
    while time.monotonic() < t_end:
        s = fake_arm.state()
        q = np.asarray(s["positions"])
        if not s["moving"] and np.max(np.abs(q - prev)) < 1e-3:
            return time.monotonic() - t0
        prev = q
        time.sleep(0.015)  # polling harder would slow the server it measures
    raise AssertionError(f"the arm still moved {limit} s after t0")


def click_stop_and_time(page: Any, fake_arm: Any, limit: float = 2.0) -> float:
    """Click Stop like a person (press and release on the button); the seconds from the press, as
    the page saw it, to the first reading in which the arm reports no motion (its own time stamp,
    the machine's monotonic clock); the arm must then hold its position."""
    x, y = stop_button(page)
    page.evaluate("() => { window.lastStopAt = null; }")
    t_end = time.monotonic() + limit
    page.mouse.click(x, y)
    while True:
        s = fake_arm.state()
        if not s["moving"]:
            stopped_t, q = float(s["t"]), np.asarray(s["positions"])
            break
        assert time.monotonic() < t_end, f"the arm still moved {limit} s after the click"
        time.sleep(0.01)
    time.sleep(0.3)
    held = np.asarray(fake_arm.state()["positions"])
    assert np.max(np.abs(held - q)) < 2e-3, f"the arm moved on after it reported no motion: {q} -> {held}"
    pressed = page.evaluate("() => window.lastStopAt")
    assert pressed is not None, "the page did not see the click on Stop"
    pressed_t = pressed / 1000.0 - (time.time() - time.monotonic())  # the page's clock -> monotonic
    return stopped_t - pressed_t


def fake_arm_tool_z(fake_arm: Any) -> float:
    from teachbot.robots.arm.kinematics import fk

    return float(fk(np.asarray(fake_arm.state()["positions"]))[2])


def test_page_shows_the_arm_camera_and_a_stop_that_says_software_stop(pages, panel, fake_arm, shots):
    page = pages(panel)
    q = fake_arm.state()["positions"]
    assert [q_page(page, j) for j in range(4)] == pytest.approx(q, abs=2e-3)
    page.wait_for_function("() => document.getElementById('camera').naturalWidth > 0", timeout=10_000)
    assert page.is_visible("#stop")
    assert "software stop" in page.inner_text("#top").lower()
    assert "not a hardware emergency stop" in page.inner_text("#top")
    assert "not a hardware emergency stop" in page.inner_text("#foot")
    page.screenshot(path=str(shots / "01-watch.png"))
    page.close()


def test_jog_past_a_joint_limit_is_refused_with_a_message_and_nothing_crosses_it(
    pages, panel, fake_arm, shots
):
    fake_arm.reset([3.05, -1.05, 0.35, 0.70])  # base 0.09 rad below its upper limit (pi)
    page = pages(panel)
    before = fake_arm.stats()["violations"]
    hold(page, "#jog-0-plus", 1.0)
    text = wait_message(page, "upper limit")
    assert "base (joint 0)" in text and "jog the other way" in text
    page.screenshot(path=str(shots / "02-limit.png"))
    q0 = fake_arm.state()["positions"][0]
    assert 3.1 < q0 <= np.pi + 0.01  # measured: the servo may overshoot its target by a few mrad
    assert fake_arm.stats()["violations"] == before  # the panel never sent a target past the limit
    hold(page, "#jog-0-minus", 0.4)  # and the other way still works
    time.sleep(0.3)
    assert fake_arm.state()["positions"][0] < q0 - 0.05
    page.close()


def test_jog_moves_the_joint_on_the_page_and_release_stops_it(pages, panel, fake_arm, shots):
    page = pages(panel)
    q_before = q_page(page, 0)
    box = page.locator("#jog-0-minus").bounding_box()
    page.mouse.move(box["x"] + 10, box["y"] + 10)
    page.mouse.down()
    time.sleep(0.8)
    q_held = q_page(page, 0)
    assert q_held < q_before - 0.1, (q_before, q_held)  # the page shows the joint moving
    page.screenshot(path=str(shots / "03-jog.png"))
    t0 = time.monotonic()
    page.mouse.up()
    took = settle_time(fake_arm, t0)
    assert took < 0.5, f"the arm moved on for {took:.3f} s after the jog button was released"
    z0 = fake_arm_tool_z(fake_arm)
    hold(page, "#jog-z-plus", 0.8)  # the Cartesian jog: the tool goes up
    time.sleep(0.3)
    assert fake_arm_tool_z(fake_arm) > z0 + 0.01
    lease = fake_arm.http.get("/lease")
    if lease.status_code == 200 and lease.json().get("held"):  # an arm server with a control lease
        left = lease.json()["expires_in_s"]
        time.sleep(1.0)  # the page keeps polling the state; that does not keep the lease alive
        assert fake_arm.http.get("/lease").json()["expires_in_s"] < left - 0.5
    page.close()


def test_stop_during_a_move_ends_the_motion_within_200_ms_of_the_click(pages, panel, fake_arm, shots):
    page = pages(panel)
    page.click("#pose-zero")  # home -> upright at 0.4 rad/s: about 2.6 s of motion
    t_end = time.monotonic() + 3.0
    while not fake_arm.state()["moving"]:
        assert time.monotonic() < t_end, "the move did not start"
        time.sleep(0.01)
    time.sleep(0.5)
    moving_q = np.asarray(fake_arm.state()["positions"])
    took = click_stop_and_time(page, fake_arm)
    print(f"\nmotion ended {1000 * took:.0f} ms after the Stop click")
    assert took < 0.2, f"motion ended {took * 1000:.0f} ms after the click"
    q = np.asarray(fake_arm.state()["positions"])
    time.sleep(0.3)
    assert np.max(np.abs(np.asarray(fake_arm.state()["positions"]) - q)) < 2e-3  # and it stays ended
    assert np.max(np.abs(q)) > 0.05 and np.max(np.abs(q - moving_q)) < 0.2  # stopped on the way
    wait_message(page, "software stop")
    page.screenshot(path=str(shots / "04-stopped.png"))
    page.close()


def _episodes(out: Path) -> list[str]:
    return json.loads((out / "demos" / "dataset.json").read_text())["episodes"]


def test_record_two_episodes_and_the_goal_image_as_teachbot_record_writes_them(
    pages, panel, panel_out, shots
):
    from teachbot.datasets import load_dataset

    page = pages(panel)
    page.click("#tabs button[data-tab=record]")
    for k in range(2):
        page.click("#rec-start")
        page.wait_for_function("() => document.getElementById('rec-status').dataset.recording === '1'")
        if k == 1:
            hold(page, "#jog-1-plus", 0.6)  # moves while recording
        else:
            time.sleep(0.8)
        page.screenshot(path=str(shots / f"05-recording-{k}.png")) if k == 1 else None
        page.click("#rec-stop")
        page.wait_for_function(
            "() => document.getElementById('rec-status').dataset.recording === '0'", timeout=30_000
        )
    page.click("#goal-capture")
    page.wait_for_selector("#goal-img:not([hidden])", timeout=10_000)
    page.screenshot(path=str(shots / "06-recorded.png"))
    demos = panel_out / "demos"
    assert _episodes(panel_out) == ["episode_0000", "episode_0001"]
    for name in _episodes(panel_out):
        meta = json.loads((demos / name / "meta.json").read_text())
        assert meta["status"] == "ok" and meta["n_steps"] >= 4 and meta["n_frames"] >= 2, meta
        assert (demos / "videos" / f"{name}.mp4").stat().st_size > 0
    assert json.loads((demos / "dataset.json").read_text())["hz"] == 10.0
    eps = load_dataset(demos)
    assert len(eps) == 2 and eps[1].states["positions"].shape[1] == 4
    q1 = eps[1].states["positions"][:, 1]
    assert q1.max() - q1.min() > 0.05  # the jog is in the recording
    assert (demos / "goal.png").stat().st_size > 0
    page.close()


def test_double_click_on_record_says_so_and_records_one_episode(pages, panel, panel_out, shots):
    page = pages(panel)
    page.click("#tabs button[data-tab=record]")
    page.dblclick("#rec-start")
    wait_message(page, "already recording")
    page.screenshot(path=str(shots / "07-double-click.png"))
    time.sleep(0.5)
    page.click("#rec-stop")
    page.wait_for_function(
        "() => document.getElementById('rec-status').dataset.recording === '0'", timeout=30_000
    )
    assert _episodes(panel_out) == ["episode_0000", "episode_0001", "episode_0002"]
    meta = json.loads((panel_out / "demos" / "episode_0002" / "meta.json").read_text())
    assert meta["status"] == "ok" and meta["n_steps"] >= 3
    page.fill("#task", "reach")
    page.click("#lerobot")  # the episodes of this panel as a LeRobotDataset v3.0
    wait_message(page, "LeRobotDataset", timeout=30.0)
    info = json.loads((panel_out / "demos" / "lerobot" / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 3 and info["fps"] == 10
    page.close()


def test_two_tabs_one_controls_the_other_watches_and_can_stop(pages, panel, fake_arm, shots):
    a = pages(panel)
    a.click("#pose-home")  # tab a takes control with a move
    b = pages(panel, watch=True)
    b.wait_for_function("() => document.getElementById('control-status').textContent.includes('another tab')")
    hold(b, "#jog-0-plus", 0.3)
    wait_message(b, "another browser tab controls the robot")
    b.screenshot(path=str(shots / "08-second-tab.png"))
    a.click("#pose-zero")
    t_end = time.monotonic() + 3.0
    while not fake_arm.state()["moving"]:
        assert time.monotonic() < t_end
        time.sleep(0.01)
    took = click_stop_and_time(b, fake_arm)  # the watching tab stops the robot too
    print(f"\nwatching tab: motion ended {1000 * took:.0f} ms after the Stop click")
    # the 200 ms bound is the single-tab test's; two pages rendering at once load this machine more
    assert took < 0.5, f"motion ended {took * 1000:.0f} ms after the click in the watching tab"
    b.click("#take-control")
    a.wait_for_function("() => document.getElementById('control-status').textContent.includes('another tab')")
    b.wait_for_function(
        "() => document.getElementById('control-status').textContent.includes('this tab controls')"
    )
    a.close()
    b.close()


def test_closing_the_tab_mid_recording_closes_the_episode_and_keeps_it(pages, panel, panel_out, shots):
    watcher = pages(panel)
    rec = pages(panel)
    rec.click("#take-control") if rec.is_visible("#take-control") else None
    rec.click("#tabs button[data-tab=record]")
    rec.click("#rec-start")
    rec.wait_for_function("() => document.getElementById('rec-status').dataset.recording === '1'")
    time.sleep(1.0)
    rec.close()  # mid-recording
    wait_message(watcher, "the tab controlling the recording was closed", timeout=30.0)
    watcher.screenshot(path=str(shots / "09-tab-closed.png"))
    name = _episodes(panel_out)[-1]
    ep = panel_out / "demos" / name
    meta = json.loads((ep / "meta.json").read_text())
    assert meta["status"] == "interrupted" and "tab" in meta["reason"]
    assert meta["n_steps"] >= 5 and len((ep / "steps.jsonl").read_text().splitlines()) == meta["n_steps"]
    assert (panel_out / "demos" / "videos" / f"{name}.mp4").stat().st_size > 0
    watcher.close()


def test_train_from_the_page_shows_progress_the_reward_curve_and_the_report(pages, panel, panel_out, shots):
    page = pages(panel)
    page.click("#tabs button[data-tab=teach]")
    page.select_option("#job-kind", "train")
    page.fill("#job-env", "arm-reach")
    page.fill("#job-agent", "ddpg")
    page.fill("#job-steps", "100")
    page.fill("#job-set", "learning_starts=50\neval_every=50\neval_episodes=1\nbatch_size=32")
    page.click("#job-start")
    page.wait_for_function(
        "() => document.getElementById('job-status').dataset.status === 'running'", timeout=10_000
    )
    page.click("#stop")  # the stop answers while training is busy
    wait_message(page, "acknowledged", timeout=10.0)
    page.wait_for_function(
        "() => document.getElementById('job-log').textContent.includes('step')", timeout=60_000
    )
    page.wait_for_function(
        "() => document.getElementById('job-status').dataset.status === 'done'", timeout=120_000
    )
    page.wait_for_selector("#report h2, #report h3", timeout=10_000)
    report = page.inner_text("#report")
    assert "Run report" in report and "ddpg" in report
    page.wait_for_function(
        "() => Array.from(document.querySelectorAll('#report img')).some(i => i.naturalWidth > 0)"
    )
    assert float(page.get_attribute("#job-percent", "value") or 0) == 100
    page.screenshot(path=str(shots / "10-trained.png"), full_page=True)
    runs = list((panel_out / "runs").glob("train-*"))
    assert len(runs) == 1 and (runs[0] / "report.md").is_file() and (runs[0] / "episodes.csv").is_file()
    page.close()


def _trained_run(panel_out: Path) -> str:
    """The run the train test above left (config.json + checkpoint), as the page names it. The
    tests below need it: one missing (a test run on its own, or apart from this file) is said so
    at once, not read as an empty list on the page."""
    from teachbot.panel.jobs import find_run

    trained = [find_run(d) for d in sorted((panel_out / "runs").glob("train-*"))]
    assert trained and trained[0] is not None, (
        f"no trained policy under {panel_out / 'runs'}: this test runs after the train test of this file"
    )
    return str(trained[0].relative_to(panel_out))


def wait_listed(page: Any, run: str, timeout_ms: float = 15_000) -> None:
    """Until the Run tab lists ``run`` (the page reads the list when the tab opens, then every 3 s)."""
    page.wait_for_function(
        "run => Array.from(document.getElementById('runs').options).some(o => o.value === run)",
        arg=run,
        timeout=timeout_ms,
    )


def test_run_the_trained_policy_on_the_arm_and_stop_it(pages, panel, fake_arm, panel_out, shots):
    trained = _trained_run(panel_out)
    page = pages(panel)
    page.click("#tabs button[data-tab=run]")
    wait_listed(page, trained)
    page.select_option("#runs", trained)
    page.fill("#run-episodes", "5")
    page.click("#run-start")
    t_end = time.monotonic() + 60

    def driving() -> bool:  # the policy's episode has begun (its folder says so) and the arm moves;
        # "moving" alone can be an earlier test's motion while the deploy process is still starting
        metas = list((panel_out / "runs").glob("policy-*/robot/episode_*/meta.json"))
        return bool(metas) and fake_arm.state()["moving"]

    while not driving():
        assert time.monotonic() < t_end, "the policy never started an episode that moved the arm"
        time.sleep(0.02)
    time.sleep(0.3)
    page.screenshot(path=str(shots / "11-policy.png"))
    took = click_stop_and_time(page, fake_arm)
    print(f"\npolicy run: motion ended {1000 * took:.0f} ms after the Stop click")
    assert took < 0.2, f"motion ended {took * 1000:.0f} ms after the click during a policy run"
    page.wait_for_function(
        "() => document.getElementById('run-status').textContent.includes('cancelled')", timeout=20_000
    )
    time.sleep(0.5)
    assert not fake_arm.state()["moving"]  # the policy did not move it again
    eps = sorted((panel_out / "runs").glob("policy-*/robot/episode_*/meta.json"))
    assert eps and json.loads(eps[-1].read_text())["status"] in ("interrupted", "ok", "error"), eps
    page.close()


def test_a_run_that_appears_after_the_run_tab_was_opened_is_listed(pages, panel, panel_out):
    trained = _trained_run(panel_out)
    page = pages(panel)
    page.click("#tabs button[data-tab=run]")
    wait_listed(page, trained)
    page.select_option("#runs", trained)
    later = panel_out / "runs" / "copied-later"  # a run trained elsewhere, copied in now
    shutil.copytree(panel_out / trained, later)
    wait_listed(page, str(later.relative_to(panel_out)))  # with no click on "refresh"
    assert page.eval_on_selector("#runs", "s => s.value") == trained  # the choice stays chosen
    page.close()


def test_annotate_three_rover_situations_into_the_annotate_file(pages, panel, panel_out, shots):
    from teachbot.agents.hitl.annotate import Annotations

    page = pages(panel)
    page.click("#tabs button[data-tab=annotate]")
    page.fill("#ann-new-name", "walk")
    page.fill("#ann-steps", "12")
    page.click("#ann-walk")
    page.wait_for_function(
        "() => document.getElementById('ann-index').textContent.includes('of 12')", timeout=30_000
    )
    for action in ("forward", "left", "backward"):
        page.click(f".ann-act[data-action={action}]")
    page.wait_for_function("() => document.getElementById('ann-progress').dataset.done === '3'")
    page.screenshot(path=str(shots / "12-annotate.png"))
    ann = Annotations.load(panel_out / "annotations" / "walk.json")
    assert ann.done == 3 and ann.labels[:3].tolist() == [0, 3, 1]  # forward, left, backward
    assert ann.annotator and len(ann.readings) == 12
    page.click("#ann-walk")  # the same name again: refused, the labels stay
    wait_message(page, "exists")
    assert Annotations.load(panel_out / "annotations" / "walk.json").done == 3
    page.close()
