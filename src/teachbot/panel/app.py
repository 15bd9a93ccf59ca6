"""The panel's web app: one page, a WebSocket for live state and jogging, a small JSON API.

:class:`Panel` holds the robot link, camera, recorder, jobs and the folder everything is written
to; :func:`create_app` serves it with FastAPI behind :class:`teachbot.panel.security.PanelGuard`.

Control: one browser tab at a time controls the robot (jog, moves, recording, running a policy).
The first tab that asks gets control; another tab sees who has it and may take it over (the first
tab is told and its jog ends). **Stop is accepted from every tab**, controlling or not, and from
the WebSocket and a plain POST alike. When the controlling tab closes or loses its connection,
its jog stops at once and an episode it was recording is closed (status ``interrupted``, its
steps and video kept).
"""

# No `from __future__ import annotations`: FastAPI reads the handlers' annotations at run time.

import asyncio
import json
import math
import os
import re
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from teachbot.panel import annotate as ann_files
from teachbot.panel.jobs import Job, find_run
from teachbot.panel.recorder import Recorder, RecordingError
from teachbot.panel.robot import Link
from teachbot.panel.security import COOKIE, OutsideFolders, PanelGuard, confined
from teachbot.robots.base import RobotError

STATIC = Path(__file__).parent / "static"
STATIC_FILES = {"panel.js": "text/javascript", "panel.css": "text/css", "index.html": "text/html"}
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")
SETTING = re.compile(r"^[A-Za-z0-9_.]{1,64}=[A-Za-z0-9_.,:+\-]{0,64}$")
SOFTWARE_STOP = (
    "Stop is a software stop: it asks the robot's controller to halt. It is not a hardware "
    "emergency stop; keep the robot's own power switch or e-stop within reach."
)
MEDIA = {
    ".md": "text/markdown; charset=utf-8",
    ".json": "application/json",
    ".csv": "text/csv; charset=utf-8",
    ".txt": "text/plain; charset=utf-8",
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".gif": "image/gif",
    ".mp4": "video/mp4",
    ".webm": "video/webm",
}


def finite(v: Any) -> Any:
    """``v`` with every NaN / infinity replaced by None (JSON has neither; the page parses JSON)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [finite(x) for x in v]
    return v


class PanelError(Exception):
    """A request the panel refuses, with the message for the page (and the HTTP status)."""

    def __init__(self, text: str, status: int = 409):
        super().__init__(text)
        self.status = status


def _name(v: Any, what: str) -> str:
    if not isinstance(v, str) or not NAME.match(v):
        raise PanelError(f"{what} {str(v)[:70]!r}: letters, digits, '-', '_', '.' (at most 64)", 422)
    return v


def _int(v: Any, what: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise PanelError(f"{what} {str(v)[:30]!r}: a whole number from {lo} to {hi}", 422)
    return v


class Panel:
    """Everything one ``teachbot panel`` serves (see the module docstring)."""

    def __init__(
        self,
        link: Link,
        camera: Any,
        root: Path,
        robot_spec: dict[str, Any],
        extra_roots: tuple[Path, ...] = (),
        hz: float = 10.0,
    ):
        self.link, self.camera = link, camera
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.roots = [self.root, *extra_roots]
        self.robot_spec = robot_spec  # {"spec", "url", "token"}: how a child process reaches the robot
        self.recorder = Recorder(
            link, camera, self.root, {"robot": robot_spec.get("spec"), "camera": robot_spec.get("camera")}, hz
        )
        self.messages = link.messages
        self.owner: str | None = None
        self.tabs: dict[str, float] = {}  # tab id -> connected since
        self.lock = threading.Lock()
        self.job: Job | None = None
        self.policy: Job | None = None
        self.stop_pool = ThreadPoolExecutor(2, thread_name_prefix="panel-stop")
        self.work_pool = ThreadPoolExecutor(4, thread_name_prefix="panel-work")
        link.on_stop.append(self._stop_policy)

    # -- control -------------------------------------------------------------------------------
    def claim(self, tab: Any) -> str:
        """The tab may command the robot (claims control when free); PanelError otherwise."""
        if not isinstance(tab, str) or not NAME.match(tab):
            raise PanelError("this page has no tab id: reload it", 422)
        with self.lock:
            if self.owner is None or self.owner not in self.tabs:
                if tab not in self.tabs:
                    raise PanelError("this tab is not connected (reload the page)", 409)
                self.owner = tab
            elif self.owner != tab:
                raise PanelError(
                    "another browser tab controls the robot; this tab only watches. "
                    "Press 'Take control' to move it from here (Stop works from every tab)."
                )
        return tab

    def take_control(self, tab: str) -> None:
        with self.lock:
            if tab not in self.tabs:
                raise PanelError("this tab is not connected (reload the page)")
            old, self.owner = self.owner, tab
        if old is not None and old != tab:
            self.link.release(old)
            self.messages.add("warn", "control moved to another tab")

    def connect(self, tab: str) -> None:
        with self.lock:
            if tab in self.tabs:
                raise PanelError("this tab id is already connected")
            self.tabs[tab] = time.time()

    def disconnect(self, tab: str) -> None:
        with self.lock:
            self.tabs.pop(tab, None)
            owned = self.owner == tab
            if owned:
                self.owner = None
        if self.link.release(tab):
            self.messages.add("warn", "jog stopped: the page holding it went away")
        if owned and self.recorder.recording:
            self.recorder.abandon("the tab controlling the recording was closed or lost its connection")
        let_go = getattr(self.link, "let_go", None)
        if owned and let_go is not None and not (self.policy is not None and self.policy.running):
            let_go()  # nobody here commands the arm now: its control lease is free for others

    # -- stop ----------------------------------------------------------------------------------
    def stop(self, who: str) -> dict[str, Any]:
        return self.link.stop(who)

    def _stop_policy(self, who: str) -> None:
        p = self.policy
        if p is not None and p.running:
            p.freeze()  # no command of the policy's leaves after this instant

            def keep_halting() -> None:  # a command already on its way is halted too
                for _ in range(3):
                    time.sleep(0.03)
                    self.link.halt()
                p.cancel(grace_s=3.0)  # then Ctrl-C: it stops the arm and closes its episode
                t_end = time.monotonic() + 3.0
                while p.running and time.monotonic() < t_end:
                    time.sleep(0.05)
                    self.link.halt()

            threading.Thread(target=keep_halting, daemon=True).start()
            self.messages.add("warn", "policy run stopped")

    # -- jobs ----------------------------------------------------------------------------------
    def _new_out(self, kind: str) -> Path:
        base = self.root / "runs" / f"{kind}-{time.strftime('%Y%m%d-%H%M%S')}"
        out, k = base, 1
        while out.exists():
            k += 1
            out = base.with_name(f"{base.name}-{k}")
        out.parent.mkdir(parents=True, exist_ok=True)
        return out

    def start_job(self, body: dict[str, Any]) -> dict[str, Any]:
        if self.job is not None and self.job.running:
            raise PanelError(f"a {self.job.kind} job is running ({self.job.out.name}); cancel it or wait")
        kind = body.get("kind")
        steps = body.get("steps")
        if kind == "teach":
            ds = self.root / _name(body.get("dataset", ""), "dataset")
            videos, goal = ds / "videos", ds / "goal.png"
            if not videos.is_dir() or not any(videos.glob("*.mp4")):
                raise PanelError(f"{ds.name} has no recorded videos yet: record some episodes first")
            if not goal.is_file():
                raise PanelError(f"{ds.name} has no goal image yet: press 'Capture goal image'")
            out = self._new_out("teach")
            args = ["teach", "--videos", str(videos), "--goal", str(goal), "--out", str(out)]
            learner = body.get("learner")  # None: teach's own default
            if learner is not None:
                if learner not in ("ddpg", "pets", "pets-head"):
                    raise PanelError(f"learner {str(learner)[:30]!r}: ddpg, pets or pets-head", 422)
                args += ["--learner", learner]
            if steps is not None:
                args += ["--steps", str(_int(steps, "steps", 10, 10_000_000))]
        elif kind == "train":
            env = _name(body.get("env", ""), "env")
            agent = _name(body.get("agent", ""), "agent")
            out = self._new_out("train")
            args = ["train", "--env", env, "--agent", agent, "--out", str(out)]
            if steps is not None:
                args += ["--steps", str(_int(steps, "steps", 10, 10_000_000))]
        else:
            raise PanelError(f"job kind {str(kind)[:20]!r}: teach or train", 422)
        for kv in body.get("set") or []:
            if not isinstance(kv, str) or not SETTING.match(kv):
                raise PanelError(f"setting {str(kv)[:70]!r}: KEY=VALUE (letters, digits, . _ , : + -)", 422)
            if kind == "train":
                args += ["--set", kv]
            elif kv.startswith("perception."):  # teach: perception (embedding / TCN) settings
                args += ["--set", kv.removeprefix("perception.")]
            elif kv.split("=", 1)[0] in ("holdout", "eval_episodes"):
                k, v = kv.split("=", 1)
                args += [f"--{k.replace('_', '-')}", str(_int(int(v) if v.isdigit() else v, k, 0, 1000))]
            else:
                args += ["--learner-set", kv]
        self.job = Job(kind, args, out, self.root, Path.cwd()).start()
        self.messages.add("info", f"{kind} started: {out.relative_to(self.root)}")
        return self.job.progress()

    def start_policy(self, body: dict[str, Any], tab: str) -> dict[str, Any]:
        if self.link.kind != "arm" or not self.robot_spec.get("url"):
            raise PanelError(
                "running a policy from the panel drives REST arms (use teachbot deploy for others)"
            )
        if self.policy is not None and self.policy.running:
            raise PanelError("a policy is already running; press Stop to end it")
        if self.recorder.recording:
            raise PanelError("an episode is recording; stop it before running a policy")
        try:
            src = confined(str(body.get("run", "")), self.roots)
        except OutsideFolders as e:
            raise PanelError(str(e), 403) from None
        run = find_run(src) if src.is_dir() else None
        if run is None:
            raise PanelError(
                f"{body.get('run')!r} holds no trained policy (config.json + checkpoints/last.pt)"
            )
        episodes = _int(body.get("episodes", 3), "episodes", 1, 1000)
        out = self._new_out("policy")
        args = [
            "deploy",
            str(run),
            "--robot",
            self.robot_spec["url"],
            "--episodes",
            str(episodes),
            "--out",
            str(out),
        ]
        if self.robot_spec.get("token"):
            args += ["--token", self.robot_spec["token"]]
        self.link.release(tab)
        let_go = getattr(self.link, "let_go", None)
        if let_go is not None:
            let_go()  # the policy process takes the arm's control lease
        self.link.busy = "running a policy"
        self.policy = p = Job("policy", args, out, self.root, Path.cwd())
        # the command line holds the arm's token: show it without
        p.start()
        p.lines[0] = "$ teachbot deploy " + str(
            run.relative_to(self.root) if self.root in run.parents else run.name
        )

        def watch() -> None:
            p.wait()
            if self.link.busy == "running a policy":
                self.link.busy = ""
            self.messages.add("info", f"policy run ended: {p.progress()['status']}")

        threading.Thread(target=watch, daemon=True).start()
        self.messages.add("warn", f"running the policy of {run.name} on the robot: Stop is at the top")
        return p.progress()

    # -- listings ------------------------------------------------------------------------------
    def datasets(self) -> list[dict[str, Any]]:
        out = []
        for d in sorted(self.root.iterdir()):
            idx = d / "dataset.json"
            if d.is_dir() and (idx.is_file() or (d / "goal.png").is_file()):
                try:
                    eps = json.loads(idx.read_text()).get("episodes", []) if idx.is_file() else []
                except (OSError, json.JSONDecodeError):
                    eps = []
                videos = (
                    sorted(p.name for p in (d / "videos").glob("*.mp4")) if (d / "videos").is_dir() else []
                )
                out.append(
                    {
                        "name": d.name,
                        "episodes": len(eps),
                        "videos": videos,
                        "goal": (d / "goal.png").is_file(),
                    }
                )
        return out

    def runs(self) -> list[dict[str, Any]]:
        """Trained runs (a checkpoint) under the panel's folder and the ``--open`` folders, each
        named relative to its folder (what ``/api/file`` and a policy run take).

        The page reads this every few seconds while its Run tab is open, while other processes
        write into these folders. ``os.walk`` skips a folder that is gone or unreadable by the
        time it is listed (a run deleted, a temporary folder renamed into place); ``Path.rglob``
        raises then, and one such folder would fail the whole list."""
        found = []
        for root in self.roots:
            runs = [
                Path(d)
                for d, subdirs, _ in os.walk(root)  # like rglob: symbolic links to folders not entered
                if "checkpoints" in subdirs and (Path(d) / "checkpoints" / "last.pt").is_file()
            ]
            for run in sorted(runs):
                found.append({"path": str(run.relative_to(root)), "report": (run / "report.md").is_file()})
        return found[:200]

    def annotation_path(self, name: str) -> Path:
        _name(name, "annotation file")
        if not name.endswith(".json"):
            name += ".json"
        return self.root / "annotations" / name

    def close(self) -> None:
        for j in (self.policy, self.job):
            if j is not None and j.running:
                j.cancel(grace_s=2.0)
        if self.recorder.recording:
            self.recorder.stop("interrupted", "the panel was shut down")
        self.stop_pool.shutdown(wait=False)
        self.work_pool.shutdown(wait=False)


def create_app(panel: Panel, secret: str, host: str, port: int) -> Any:
    from fastapi import FastAPI, Request, WebSocket, WebSocketDisconnect
    from fastapi.responses import FileResponse, JSONResponse, Response

    app = FastAPI(title="teachbot panel", docs_url=None, redoc_url=None, openapi_url=None)
    loop_box: dict[str, Any] = {}

    async def run(fn: Any, *args: Any, pool: Any = None) -> Any:
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(pool or panel.work_pool, fn, *args)

    async def body_of(request: Request) -> dict[str, Any]:
        raw = await request.body()
        if not raw:
            return {}
        try:
            data = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise PanelError("the request body is not JSON", 422) from None
        if not isinstance(data, dict):
            raise PanelError("the request body must be a JSON object", 422)
        return data

    @app.exception_handler(PanelError)
    async def panel_error(request: Request, exc: PanelError) -> Any:
        return JSONResponse({"detail": str(exc)}, status_code=exc.status)

    @app.exception_handler(RecordingError)
    async def rec_error(request: Request, exc: RecordingError) -> Any:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(RobotError)
    async def robot_error(request: Request, exc: RobotError) -> Any:
        return JSONResponse({"detail": f"robot: {exc}"}, status_code=409)

    @app.exception_handler(ValueError)
    async def value_error(request: Request, exc: ValueError) -> Any:
        return JSONResponse({"detail": str(exc)}, status_code=422)

    # -- the page ------------------------------------------------------------------------------
    @app.get("/")
    def index(request: Request) -> Any:
        resp = FileResponse(STATIC / "index.html", media_type="text/html")
        resp.headers["Cache-Control"] = "no-store"
        resp.headers["Content-Security-Policy"] = (
            "default-src 'self'; img-src 'self' blob: data:; media-src 'self'; connect-src 'self'; "
            "style-src 'self'; script-src 'self'; frame-ancestors 'none'"
        )
        resp.headers["X-Frame-Options"] = "DENY"
        resp.headers["Referrer-Policy"] = "no-referrer"
        resp.set_cookie(COOKIE, secret, httponly=True, samesite="strict", path="/")
        return resp

    @app.get("/favicon.ico")
    def favicon() -> Any:
        return Response(status_code=204)

    @app.get("/static/{name}")
    def static(name: str) -> Any:
        if name not in STATIC_FILES:
            return JSONResponse({"detail": "no such file"}, status_code=404)
        return FileResponse(
            STATIC / name, media_type=STATIC_FILES[name], headers={"Cache-Control": "no-store"}
        )

    @app.get("/api/info")
    def info() -> Any:
        return {
            "robot": panel.link.info(),
            "folder": str(panel.root),
            "camera": bool(getattr(panel.camera, "present", False)),
            "software_stop": SOFTWARE_STOP,
            "hz": panel.recorder.hz,
        }

    @app.get("/api/state")
    def state() -> Any:
        return finite({"robot": panel.link.snapshot(), "recording": panel.recorder.summary()})

    @app.get("/api/camera.jpg")
    def camera() -> Any:
        jpg, _ = panel.camera.jpeg() if panel.camera is not None else (None, 0.0)
        if jpg is None:
            return Response(status_code=204, headers={"Cache-Control": "no-store"})
        return Response(jpg, media_type="image/jpeg", headers={"Cache-Control": "no-store"})

    # -- stop: never queued behind other work ----------------------------------------------------
    @app.post("/api/stop")
    async def stop(request: Request) -> Any:
        return finite(await run(panel.stop, "page", pool=panel.stop_pool))

    # -- commanding (the controlling tab) --------------------------------------------------------
    @app.post("/api/control")
    async def control(request: Request) -> Any:
        b = await body_of(request)
        panel.take_control(str(b.get("tab", "")))
        return {"ok": True}

    @app.post("/api/move")
    async def move(request: Request) -> Any:
        b = await body_of(request)
        panel.claim(b.get("tab"))
        if panel.link.kind != "arm":
            raise PanelError("named poses are for the arm")
        await run(panel.link.move_to, str(b.get("pose", "")))  # type: ignore[attr-defined]
        return {"ok": True}

    @app.post("/api/clear-lockdown")
    async def clear(request: Request) -> Any:
        b = await body_of(request)
        panel.claim(b.get("tab"))
        fn = getattr(panel.link, "clear_lockdown", None)
        if fn is not None:
            await run(fn)
        return {"ok": True}

    @app.post("/api/record/start")
    async def record_start(request: Request) -> Any:
        b = await body_of(request)
        tab = panel.claim(b.get("tab"))
        return await run(
            panel.recorder.start, _name(b.get("dataset", ""), "dataset"), tab, str(b.get("task", ""))[:200]
        )

    @app.post("/api/record/stop")
    async def record_stop(request: Request) -> Any:
        b = await body_of(request)
        panel.claim(b.get("tab"))
        return await run(panel.recorder.stop)

    @app.post("/api/goal")
    async def goal(request: Request) -> Any:
        b = await body_of(request)
        panel.claim(b.get("tab"))
        return await run(panel.recorder.capture_goal, _name(b.get("dataset", ""), "dataset"))

    @app.post("/api/record/lerobot")
    async def lerobot(request: Request) -> Any:
        b = await body_of(request)
        return await run(
            panel.recorder.export_lerobot,
            _name(b.get("dataset", ""), "dataset"),
            str(b.get("task", ""))[:200],
        )

    @app.get("/api/datasets")
    def datasets() -> Any:
        return panel.datasets()

    # -- teach / train / run ---------------------------------------------------------------------
    @app.post("/api/job/start")
    async def job_start(request: Request) -> Any:
        b = await body_of(request)
        return finite(await run(panel.start_job, b))

    @app.get("/api/job")
    def job() -> Any:
        return finite(panel.job.progress()) if panel.job is not None else {"status": "none"}

    @app.post("/api/job/cancel")
    def job_cancel() -> Any:
        if panel.job is None or not panel.job.running:
            raise PanelError("no job is running")
        panel.job.cancel()
        panel.messages.add("warn", f"{panel.job.kind} cancelled (Ctrl-C sent)")
        return {"ok": True}

    @app.get("/api/runs")
    def runs() -> Any:
        return panel.runs()

    @app.post("/api/policy/start")
    async def policy_start(request: Request) -> Any:
        b = await body_of(request)
        tab = panel.claim(b.get("tab"))
        return finite(await run(panel.start_policy, b, tab))

    @app.get("/api/policy")
    def policy() -> Any:
        return finite(panel.policy.progress()) if panel.policy is not None else {"status": "none"}

    # -- files (confined to the panel's folders) -------------------------------------------------
    @app.get("/api/file")
    def file(path: str = "") -> Any:
        try:
            p = confined(path, panel.roots)
        except OutsideFolders as e:
            return JSONResponse({"detail": str(e)}, status_code=403)
        if not p.is_file():
            return JSONResponse({"detail": f"{path[:80]!r}: no such file"}, status_code=404)
        media = MEDIA.get(p.suffix.lower())
        if media is None:
            return JSONResponse({"detail": f"{p.suffix!r} files are not shown here"}, status_code=415)
        return FileResponse(p, media_type=media, headers={"Cache-Control": "no-store"})

    # -- annotation ------------------------------------------------------------------------------
    @app.get("/api/annotations")
    def annotations() -> Any:
        d = panel.root / "annotations"
        return sorted(p.name for p in d.glob("*.json")) if d.is_dir() else []

    @app.post("/api/annotations/walk")
    async def walk(request: Request) -> Any:
        b = await body_of(request)
        path = panel.annotation_path(str(b.get("name", "")))
        steps = _int(b.get("steps", 100), "steps", 1, 2000)
        seed = _int(b.get("seed", 0), "seed", 0, 2**31 - 1)
        return await run(ann_files.walk, path, steps, seed)

    @app.get("/api/annotations/{name}")
    def annotation(name: str) -> Any:
        path = panel.annotation_path(name)
        if not path.is_file():
            raise PanelError(f"{path.name}: no such annotation file", 404)
        return ann_files.show(path)

    @app.post("/api/annotations/{name}/label")
    async def label(name: str, request: Request) -> Any:
        b = await body_of(request)
        path = panel.annotation_path(name)
        action = b.get("action")
        if action is not None and not isinstance(action, str):
            raise PanelError("action: forward, backward, right, left (or null to clear)", 422)
        return await run(ann_files.label, path, b.get("index"), action, str(b.get("annotator", ""))[:80])

    @app.post("/api/annotations/{name}/rule")
    async def rule(name: str, request: Request) -> Any:
        b = await body_of(request)
        path = panel.annotation_path(name)
        expr = b.get("expr") or None
        if expr is not None and (not isinstance(expr, str) or len(expr) > 300):
            raise PanelError("rule: an expression over front/rear/right/left (at most 300 characters)", 422)
        return await run(ann_files.label_rule, path, expr, bool(b.get("only_unlabelled", True)))

    # -- the live connection ---------------------------------------------------------------------
    @app.websocket("/ws")
    async def ws(websocket: WebSocket) -> None:
        tab = websocket.query_params.get("tab", "")
        await websocket.accept()
        if not NAME.match(tab):
            await websocket.close(code=4422)
            return
        try:
            panel.connect(tab)
        except PanelError as e:
            await websocket.send_text(json.dumps({"t": "msg", "level": "error", "text": str(e)}))
            await websocket.close(code=4409)
            return
        loop_box["loop"] = asyncio.get_running_loop()
        seen = max(0, panel.messages.n - 5)

        async def sender() -> None:
            nonlocal seen
            while True:
                msgs = panel.messages.since(seen)
                if msgs:
                    seen = msgs[-1]["id"]
                job = panel.job.progress() if panel.job is not None else None
                pol = panel.policy.progress() if panel.policy is not None else None
                await websocket.send_text(
                    json.dumps(
                        finite(
                            {
                                "t": "state",
                                "robot": panel.link.snapshot(),
                                "recording": panel.recorder.summary(),
                                "control": {
                                    "you": panel.owner == tab,
                                    "taken": panel.owner is not None and panel.owner != tab,
                                    "tabs": len(panel.tabs),
                                },
                                "job": job,
                                "policy": pol,
                                "msgs": msgs,
                            }
                        )
                    )
                )
                await asyncio.sleep(0.1)

        send_task = asyncio.create_task(sender())
        try:
            while True:
                raw = await websocket.receive_text()
                try:
                    m = json.loads(raw)
                except json.JSONDecodeError:
                    continue
                t = m.get("t") if isinstance(m, dict) else None
                if t == "stop":
                    await run(panel.stop, "page", pool=panel.stop_pool)
                elif t == "jog":
                    try:
                        panel.claim(tab)
                        panel.link.start_jog(str(m.get("axis", "")), float(m.get("sign", 1)), tab)
                    except (PanelError, RobotError, ValueError, TypeError) as e:
                        await websocket.send_text(json.dumps({"t": "msg", "level": "warn", "text": str(e)}))
                elif t == "hold":
                    panel.link.beat(tab)
                elif t == "release":
                    await run(panel.link.release, tab, pool=panel.stop_pool)
        except WebSocketDisconnect:
            pass
        finally:
            send_task.cancel()
            await run(panel.disconnect, tab, pool=panel.stop_pool)

    return PanelGuard(app, secret, host, port)
