"""The hostile-input set, table-driven: every input a hostile (or careless) user can give teachbot's
command line, its robot drivers and its files, each checked for the same properties.

    python benchmarks/hostile_inputs.py            # every case -> benchmarks/results/hostile_inputs.json
    python benchmarks/hostile_inputs.py --smoke    # a handful (seconds), for CI
    python benchmarks/hostile_inputs.py --only seed --only port    # cases whose name holds a word

Classes of cases: ``bad-value`` (out-of-range, NaN, inf, huge or malformed option values of every
command), ``config-file`` (malformed TOML / JSON config files), ``run-folder`` (damaged or edited
run directories), ``dataset``, ``annotations`` (damaged annotation files and label expressions),
``one-commander`` (two clients of one arm or rover, moves the server cuts short), ``deadline``
(servers that drip their headers or body, or never answer), ``snapshot`` (a kill between the
buffer and the checkpoint, two resumes at once, a failed resume), ``links`` (symbolic links and
user files inside a run), ``failure-exit`` (a sweep whose trials all fail), ``half-made`` (a
refused command leaves no folder, the corrected one runs), ``rover-reply`` (hostile replies of a
serial rover) and ``walk-through`` (what a new user runs into: misspelt options, output that names
its files, progress).

Every command-line case runs ``python -m teachbot.cli`` in a fresh folder holding copies of a
trained run, an annotation file, a dataset and a user's folder. Checked for each case:

* no Python traceback in the output;
* bad input: a non-zero exit and one error line that names the bad value or file;
* no file outside the output folder changed (for a refusal: no file changed at all);
* no half-made folder left (a refusal creates nothing).

Driver-level cases (servers, ptys) run in this process against real loopback servers. The table
(case, class, expected, got, PASS/FAIL) is printed and saved as JSON; the exit code is 1 if any
case fails.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "hostile_inputs.json"
ENV = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa", "PYTHONUNBUFFERED": "1"}
ENV.pop("TEACHBOT_FUZZ_PROFILE", None)
TRAIN = ["train", "--env", "point-reach", "--agent", "random", "--set", "progress=false"]
TRAIN += ["--set", "eval_episodes=1", "--set", "checkpoint_every=5"]
LONG = "é" * 200  # 400 bytes of UTF-8: longer than a file name may be
ANN = (
    '{"format": "teachbot-hitl-annotations/1", "readings_cm": %s, "labels": %s, "annotator": "", "meta": {}}'
)


@dataclass
class Result:
    rc: int | None
    out: str
    err: str
    seconds: float
    timed_out: bool = False

    @property
    def text(self) -> str:
        return self.out + self.err


@dataclass
class Case:
    """One hostile input. ``argv``: a command line (run in the sandbox); ``fn``: a driver-level
    check (returns "" when it holds, else what went wrong). ``expect``: "refuse" (exit != 0, one
    error line holding every word of ``words``), "ok" (exit 0; files only under ``out``), "usage"
    (a parse error: the subcommand's usage and ``words``), "serve" (a long-running command that
    must still be running after ``timeout`` s, i.e. accepted) or "check" (``fn`` decides)."""

    name: str
    cls: str
    expect: str
    argv: list[str] = field(default_factory=list)
    words: tuple[str, ...] = ()
    out: str | None = None  # the output folder an accepted command may write (relative)
    setup: Callable[[Path], None] | None = None
    check: Callable[[Path, Result], str] | None = None  # extra check after the run: "" = holds
    fn: Callable[[Path], str] | None = None
    smoke: bool = False
    timeout: float = 120.0
    rc: int | None = None  # the exact exit code wanted (default: 2 for refuse, 0 for ok)


# -- the sandbox ------------------------------------------------------------------------------------
def digest(root: Path) -> dict[str, str]:
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = "link->" + os.readlink(p)
        elif p.is_file() and p.name != "run.lock":
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
        elif p.is_dir():
            out[rel] = "dir"
    return out


def cli(argv: list[str], cwd: Path, timeout: float = 120.0) -> Result:
    t = time.monotonic()
    p = subprocess.Popen(
        [sys.executable, "-m", "teachbot.cli", *argv],
        cwd=cwd,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        errors="replace",
        start_new_session=True,
    )
    try:
        out, err = p.communicate(timeout=timeout)
        return Result(p.returncode, out, err, time.monotonic() - t)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGINT)
        try:
            out, err = p.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            out, err = p.communicate()
        return Result(p.returncode, out, err, time.monotonic() - t, timed_out=True)


def make_pristine(root: Path) -> Path:
    """A trained run, an annotation file, a dataset and a user's folder; copied for every case."""
    base = root / "pristine"
    base.mkdir()
    r = cli([*TRAIN, "--steps", "10", "--out", "run"], base)
    if r.rc != 0:
        raise SystemExit(f"could not make the trained run: {r.err[-2000:]}")
    (base / "walk.json").write_text(ANN % ("[[10, 20, 30, 40], [5, 6, 7, 8]]", '[null, "forward"]'))
    r = cli(
        [
            "record",
            "--robot",
            "sim",
            "--camera",
            "none",
            "--drive",
            "ik",
            "--episodes",
            "1",
            "--steps",
            "5",
            "--out",
            "ds",
        ],
        base,
    )
    if r.rc != 0:
        raise SystemExit(f"could not record the dataset: {r.err[-2000:]}")
    user = base / "user"
    user.mkdir()
    (user / "notes.txt").write_text("a user's file")
    (user / "learning_curve.png").write_bytes(b"a user's picture")
    return base


def lines_of(err: str) -> list[str]:
    """stderr's lines less progress bars and blank lines."""
    return [x for x in err.strip().splitlines() if x.strip() and "%|" not in x and "it/s]" not in x]


def run_case(case: Case, pristine: Path, work_root: Path) -> tuple[bool, str, float]:
    box = work_root / case.name.replace(" ", "_").replace("/", "_")[:60]
    shutil.copytree(pristine, box, symlinks=True)
    if case.setup is not None:
        case.setup(box)
    t0 = time.monotonic()
    if case.fn is not None and not case.argv:
        try:
            why = case.fn(box)
        except Exception as e:  # a driver-level case that raised: that is the failure
            import traceback

            why = f"raised {type(e).__name__}: {e} | {traceback.format_exc(limit=3)[-300:]}"
        return not why, why or "holds", time.monotonic() - t0
    before = digest(box)
    argv = [a.replace("{LONG}", LONG) for a in case.argv]
    timeout = case.timeout if case.expect != "serve" else case.timeout
    res = cli(argv, box, timeout)
    after = digest(box)
    problems: list[str] = []
    if "Traceback" in res.text:
        tb = res.text[res.text.index("Traceback") :]
        problems.append("traceback: " + tb.strip().splitlines()[-1][:200])
    last = (lines_of(res.err) or [""])[-1]
    if case.expect == "refuse":
        want = case.rc if case.rc is not None else 2
        if res.timed_out:
            problems.append(f"accepted: still running after {case.timeout:g} s")
        elif res.rc != want:
            problems.append(f"exit {res.rc} (wanted {want})")
        n = len(lines_of(res.err))
        if n != 1 and want == 2:
            problems.append(f"{n} error lines")
        miss = [w for w in case.words if w not in last]
        if miss:
            problems.append(f"message lacks {miss}")
        changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
        if changed and case.rc is None:
            problems.append(f"refused but changed {changed[:4]}")
    elif case.expect == "usage":
        if res.rc != 2 or "usage:" not in res.err:
            problems.append(f"exit {res.rc}, no usage")
        miss = [w for w in case.words if w not in res.err]
        if miss:
            problems.append(f"output lacks {miss}")
    elif case.expect == "serve":
        if not res.timed_out:
            problems.append(f"exited {res.rc} instead of serving: {last[:160]}")
    else:  # ok
        if res.timed_out or res.rc != (case.rc or 0):
            problems.append(f"exit {res.rc}{' (timed out)' if res.timed_out else ''}: {last[:200]}")
        out = case.out or ""
        outside = sorted(
            k
            for k in set(before) | set(after)
            if before.get(k) != after.get(k) and not (out and (k == out or k.startswith(out + "/")))
        )
        if outside:
            problems.append(f"changed outside {out or 'its output'}: {outside[:4]}")
    if case.check is not None and not problems:
        why = case.check(box, res)
        if why:
            problems.append(why)
    if problems and last and not problems[0].startswith("traceback"):
        problems.append(f"said: {last[:200]}")
    got = "; ".join(problems) if problems else (f"exit {res.rc}: {last[:150]}" if last else f"exit {res.rc}")
    return not problems, got, time.monotonic() - t0


# -- driver-level cases: arm servers, dripping servers, hostile rover replies -------------------------
def _fake_arm(**kw: Any) -> Any:
    import numpy as np

    from teachbot.robots.arm.server.fake import FakeArm
    from teachbot.robots.point import SimPointRobot

    return FakeArm(SimPointRobot(), np.full(2, -1.0), np.full(2, 1.0), dt=0.05, **kw)


def two_clients(_: Path) -> str:
    import httpx
    import numpy as np

    from teachbot.robots.arm.rest import RestArm
    from teachbot.robots.arm.server.app import ServerThread, create_app
    from teachbot.robots.base import RobotError

    arm = _fake_arm()
    try:
        with ServerThread(create_app(arm)) as srv, RestArm(srv.url, client_name="first") as a:
            try:
                RestArm(srv.url, client_name="second").connect()
                return "a second driver was let in"
            except RobotError as e:
                if "commanded by another client" not in str(e) or "first" not in str(e):
                    return f"refusal does not name the holder: {e}"
            r = httpx.post(srv.url + "/move", json={"id": "b1", "joints": [-0.5, 0.5]})
            if r.status_code != 409:
                return f"a raw move without the lease got {r.status_code}"
            a.move(np.array([0.3, -0.2]))
            if not a.last_move or a.last_move.get("state") != "reached":
                return f"the holder's move: {a.last_move}"
            pos = a.read().positions
            if np.abs(pos - [0.3, -0.2]).max() > 0.05:
                return f"arm at {pos}, not the holder's target"
            if httpx.post(srv.url + "/stop").status_code != 200:
                return "a stop from another client was refused"
        return ""
    finally:
        arm.shutdown()


def two_clients_race(_: Path) -> str:
    import httpx

    from teachbot.robots.arm.server.app import ServerThread, create_app

    arm = _fake_arm()
    codes: list[int] = []
    try:
        with ServerThread(create_app(arm)) as srv:
            go = threading.Barrier(6)

            def grab(i: int) -> None:
                go.wait()
                codes.append(httpx.post(srv.url + "/lease", json={"client": f"c{i}"}).status_code)

            ts = [threading.Thread(target=grab, args=(i,)) for i in range(6)]
            [t.start() for t in ts]
            [t.join() for t in ts]
        return "" if sorted(codes) == [200] + [409] * 5 else f"lease codes {sorted(codes)}"
    finally:
        arm.shutdown()


def state_while_commanded(box: Path) -> str:
    """``teachbot robot state`` reads an arm that another client commands (reading is not commanding)."""
    import numpy as np

    from teachbot.robots.arm.rest import RestArm
    from teachbot.robots.arm.server.app import ServerThread, create_app

    arm = _fake_arm()
    try:
        with ServerThread(create_app(arm)) as srv, RestArm(srv.url, client_name="holder") as a:
            a.move(np.array([0.25, -0.25]))
            r = cli(["robot", "state", srv.url], box, timeout=60)
            if r.rc != 0:
                return f"exit {r.rc}: {(lines_of(r.err) or [''])[-1][:200]}"
            pos = json.loads(r.out)["positions"]
            if abs(pos[0] - 0.25) > 0.05:
                return f"read {pos}"
            a.move(np.array([0.0, 0.0]))  # the holder still commands
            if not a.last_move or a.last_move.get("state") != "reached":
                return f"the holder lost control: {a.last_move}"
        return ""
    finally:
        arm.shutdown()


def cut_short(_: Path) -> str:
    import numpy as np

    from teachbot.robots.arm.rest import MoveNotReached, RestArm
    from teachbot.robots.arm.server.app import ServerThread, create_app

    arm = _fake_arm(max_ticks=10)
    try:
        with ServerThread(create_app(arm)) as srv, RestArm(srv.url) as a:
            try:
                a.move(np.array([0.9, 0.0]), speed=1.0)
                return f"a move cut short reported {a.last_move}"
            except MoveNotReached as e:
                if "cut_short" not in str(e):
                    return f"not told why: {e}"
        return ""
    finally:
        arm.shutdown()


BODY = b'{"positions": [0.0, 0.0], "velocities": [0.0, 0.0], "moving": false, "recent_ids": []}'
HEAD = b"HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: %d\r\n\r\n" % len(BODY)


class Dripper:
    """A TCP server on loopback that drips its reply a byte every 0.1 s ("headers", "body") or never
    answers ("silent")."""

    def __init__(self, what: str):
        self.what = what
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.sock.settimeout(0.1)
        self.stop = threading.Event()
        threading.Thread(target=self._serve, daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.sock.getsockname()[1]}"

    def _serve(self) -> None:
        while not self.stop.is_set():
            try:
                c, _ = self.sock.accept()
            except OSError:
                continue
            threading.Thread(target=self._answer, args=(c,), daemon=True).start()

    def _answer(self, c: socket.socket) -> None:
        try:
            c.recv(65536)
            if self.what == "silent":
                self.stop.wait(30)
                return
            if self.what == "body":
                c.sendall(HEAD)
            for b in HEAD + BODY if self.what == "headers" else BODY:
                if self.stop.wait(0.1):
                    return
                c.sendall(bytes([b]))
        except OSError:
            pass
        finally:
            c.close()

    def close(self) -> None:
        self.stop.set()
        self.sock.close()


def dripping(what: str) -> Callable[[Path], str]:
    def case(_: Path) -> str:
        from teachbot.robots.arm.rest import RestArm
        from teachbot.robots.base import RobotTimeout

        d = Dripper(what)
        arm = RestArm(d.url, timeout=0.5, read_retries=1, backoff_s=0.0, connect_timeout=0.2, lease=False)
        try:
            t = time.monotonic()
            try:
                arm.connect()
                return "a dripped reply was accepted as on time"
            except RobotTimeout as e:
                took = time.monotonic() - t
                if took > 2 * 0.5 + 0.5:
                    return f"a 0.5 s deadline (2 tries) took {took:.2f} s"
                if "0.50" not in str(e) and "0.5" not in str(e):
                    return f"the error does not name the deadline: {e}"
            return ""
        finally:
            arm.close()
            d.close()

    return case


def _rover_with(reply: Callable[[str, str, list[str]], bytes | None]) -> Any:
    """A FakeRover whose replies ``reply(cmd, seq, args)`` gives (None: the normal reply)."""
    from teachbot.robots.rover.fake import FakeRover
    from teachbot.robots.rover.serial import decode

    class Hostile(FakeRover):
        def handle(self, line: bytes) -> bytes | None:
            try:
                cmd, seq, args = decode(line)
            except Exception:
                return super().handle(line)
            out = reply(cmd, seq, args)
            return out if out is not None else super().handle(line)

    return Hostile()


def rover_ping(reply: Callable[[str, str, list[str]], bytes | None], words: tuple[str, ...]) -> Callable:
    """``teachbot rover ping`` of a rover that answers with ``reply``: refused in one line."""

    def case(box: Path) -> str:
        fake = _rover_with(reply)
        port = fake.start()
        try:
            r = cli(["rover", "ping", port, "--timeout", "0.3"], box, timeout=60)
        finally:
            fake.close()
        errs = lines_of(r.err)
        if "Traceback" in r.text:
            return "traceback: " + r.text.strip().splitlines()[-1][:200]
        if r.rc != 2 or len(errs) != 1:
            return f"exit {r.rc}, {len(errs)} lines: {r.text[-200:]}"
        miss = [w for w in words if w not in errs[0]]
        return f"message lacks {miss}: {errs[0][:200]}" if miss else ""

    return case


def _s(seq: str, fields: list[Any]) -> bytes:
    from teachbot.robots.rover.serial import encode

    return encode("S", seq, *fields)


def rover_hello(version: str) -> Callable[[str, str, list[str]], bytes | None]:
    from teachbot.robots.rover.serial import encode

    return lambda cmd, seq, args: encode("OK", seq, "rover", version, "pose") if cmd == "H" else None


def rover_state(fields: list[Any]) -> Callable[[str, str, list[str]], bytes | None]:
    return lambda cmd, seq, args: _s(seq, fields) if cmd == "Q" else None


def rover_outside_arena(_: Path) -> str:
    import numpy as np

    from teachbot.robots.base import RobotError
    from teachbot.robots.rover.sim import SimRover

    for pose in ([500.0, 500.0, 0.0], [float("nan"), 10.0, 0.0], [-5.0, 75.0, 0.0]):
        try:
            SimRover().reset(np.array(pose))
            return f"placed at {pose}"
        except RobotError as e:
            if "pose" not in str(e):
                return f"unclear: {e}"
    return ""


def rover_second_host(_: Path) -> str:
    from teachbot.robots.base import RobotError
    from teachbot.robots.rover.fake import FakeRover

    fake = FakeRover()
    port = fake.start()
    try:
        out = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "import sys, time\nfrom teachbot.robots.rover.serial import SerialRover\n"
                "r = SerialRover(sys.argv[1]); r.connect(); print('held', flush=True); time.sleep(30)",
                port,
            ],
            stdout=subprocess.PIPE,
            text=True,
            env=ENV,
        )
        try:
            if out.stdout is None or out.stdout.readline().strip() != "held":
                return "the first host could not connect"
            from teachbot.robots.rover.serial import SerialRover

            try:
                SerialRover(port).connect()
                return "a second host was let in"
            except RobotError as e:
                return "" if "in use by another program" in str(e) else f"unclear: {e}"
        finally:
            out.kill()
            out.wait()
    finally:
        fake.close()


# -- snapshot cases -------------------------------------------------------------------------------
def _rows(csv: Path) -> list[int]:
    import csv as csvmod

    with csv.open() as f:
        return [int(float(r["step"])) for r in csvmod.DictReader(f)]


def kill_between_buffer_and_checkpoint(box: Path) -> str:
    from teachbot.rundir import NEXT, read_snapshot

    run = box / "run"
    (run / NEXT).mkdir(exist_ok=True)
    (run / NEXT / "buffer.npz").write_bytes(b"a newer buffer that never got its checkpoint")
    r = cli(["train", "--resume", "run", "--steps", "20"], box)
    if r.rc != 0 or "Traceback" in r.text:
        return f"resume exit {r.rc}: {lines_of(r.err)[-1:]}"
    if read_snapshot(run)["step"] != 20:
        return f"snapshot at {read_snapshot(run)['step']}"
    steps = _rows(run / "episodes.csv")
    return "" if steps == sorted(set(steps)) else f"duplicated rows {steps}"


def real_kill_then_resume(box: Path) -> str:
    """A real SIGKILL at some point of a run, then --resume: equal to the uninterrupted run."""
    argv = [*TRAIN, "--steps", "4000", "--set", "checkpoint_every=20", "--seed", "3"]
    ref = cli([*argv, "--out", "ref"], box)
    if ref.rc != 0:
        return f"the uninterrupted run failed: {lines_of(ref.err)[-1:]}"
    p = subprocess.Popen(
        [sys.executable, "-m", "teachbot.cli", *argv, "--out", "cut"],
        cwd=box,
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # killed once a few snapshots stand, far from the end (a fast machine runs 4,000 random steps in seconds)
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end and p.poll() is None:
        try:
            if json.loads((box / "cut" / "checkpoints" / "snapshot.json").read_text()).get("step", 0) >= 100:
                break
        except (OSError, ValueError):
            pass
        time.sleep(0.005)
    p.kill()
    p.wait()
    r = cli(["train", "--resume", "cut", "--steps", "4000"], box)
    if r.rc != 0 or "Traceback" in r.text:
        if p.returncode == 0:
            return "the run ended before the kill (make it longer)"
        return f"resume exit {r.rc}: {lines_of(r.err)[-1:]}"
    a, b = _rows(box / "ref" / "episodes.csv"), _rows(box / "cut" / "episodes.csv")
    if a != b:
        return f"resumed rows differ from the uninterrupted run ({len(b)} vs {len(a)})"
    ja = json.loads((box / "ref" / "eval.json").read_text()) if (box / "ref" / "eval.json").exists() else None
    jb = json.loads((box / "cut" / "eval.json").read_text()) if (box / "cut" / "eval.json").exists() else None
    return "" if ja == jb else "final evaluation differs from the uninterrupted run"


def two_resumes(box: Path) -> str:
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "teachbot.cli", "train", "--resume", "run", "--steps", "300"],
            cwd=box,
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    rcs = sorted(p.returncode for p in procs)
    errs = " ".join(e for _, e in outs)
    if "Traceback" in errs:
        return "traceback"
    if rcs != [0, 2]:
        return f"exit codes {rcs} (wanted one 0, one 2)"
    if "another teachbot process" not in errs:
        return f"the refusal does not say why: {errs[-200:]}"
    steps = _rows(box / "run" / "episodes.csv")
    return "" if steps == sorted(set(steps)) else "rows logged twice"


def failed_resume_keeps_config(box: Path) -> str:
    cfg = (box / "run" / "config.json").read_bytes()
    for argv in (["--steps", "5"], ["--steps", "0"], ["--set", "batch_size=8"], ["--env", "arena"]):
        r = cli(["train", "--resume", "run", *argv], box)
        if r.rc != 2 or "Traceback" in r.text:
            return f"{argv}: exit {r.rc}"
    if (box / "run" / "config.json").read_bytes() != cfg:
        return "config.json rewritten by a failed resume"
    r = cli(["train", "--resume", "run", "--steps", "20"], box)
    return "" if r.rc == 0 else f"the plain resume then failed: {lines_of(r.err)[-1:]}"


# -- setups ---------------------------------------------------------------------------------------
def write(rel: str, data: str | bytes) -> Callable[[Path], None]:
    def setup(box: Path) -> None:
        p = box / rel
        if p.is_symlink() or p.is_file():
            p.unlink()
        elif p.is_dir():
            shutil.rmtree(p)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data if isinstance(data, bytes) else data.encode())

    return setup


def delete(rel: str) -> Callable[[Path], None]:
    def setup(box: Path) -> None:
        p = box / rel
        shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()

    return setup


def link(rel: str, to: str) -> Callable[[Path], None]:
    def setup(box: Path) -> None:
        p = box / rel
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()
        p.symlink_to(box / to)

    return setup


def edit_json(rel: str, change: Callable[[Any], Any]) -> Callable[[Path], None]:
    def setup(box: Path) -> None:
        p = box / rel
        p.write_text(json.dumps(change(json.loads(p.read_text()))))

    return setup


def both(*fs: Callable[[Path], None]) -> Callable[[Path], None]:
    def setup(box: Path) -> None:
        for f in fs:
            f(box)

    return setup


def hold_port(box: Path) -> None:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    HELD.append(s)
    (box / "port.txt").write_text(str(s.getsockname()[1]))


HELD: list[socket.socket] = []


def user_intact(box: Path, _: Result) -> str:
    u = box / "user"
    ok = (u / "notes.txt").read_text() == "a user's file" and (
        u / "learning_curve.png"
    ).read_bytes() == b"a user's picture"
    return (
        ""
        if ok and sorted(p.name for p in u.iterdir()) == ["learning_curve.png", "notes.txt"]
        else ("a user's file changed")
    )


def not_link(rel: str) -> Callable[[Path, Result], str]:
    def check(box: Path, r: Result) -> str:
        return user_intact(box, r) or ("" if not (box / rel).is_symlink() else f"{rel} still a link")

    return check


def says(*words: str) -> Callable[[Path, Result], str]:
    def check(box: Path, r: Result) -> str:
        miss = [w for w in words if w not in r.text]
        return f"output lacks {miss}" if miss else ""

    return check


def faster_than(s: float, *words: str) -> Callable[[Path, Result], str]:
    def check(box: Path, r: Result) -> str:
        return f"took {r.seconds:.1f} s (checked too late?)" if r.seconds > s else says(*words)(box, r)

    return check


def video_in_report(box: Path, r: Result) -> str:
    rep = (box / "run" / "report.md").read_text()
    return "" if "videos/" in rep else "report.md does not show the video"


def no_learning_starts_hint(box: Path) -> str:
    p = subprocess.Popen(
        [sys.executable, "-m", "teachbot.cli", "rover", "serve-fake"],
        cwd=box,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert p.stdout is not None
        lines = [p.stdout.readline() for _ in range(3)]
    finally:
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=20)
    text = "".join(lines)
    if "learning_starts=0" in text:
        return "still suggests learning_starts=0"
    if "Traceback" in err or p.returncode != 0:
        return f"stopping it: exit {p.returncode}"
    return "" if "teachbot rover ping" in text else f"no usable hint: {text[:200]}"


# -- the table ------------------------------------------------------------------------------------
def cases() -> list[Case]:
    R = "refuse"
    c: list[Case] = []

    def add(name: str, cls: str, expect: str, argv: list[str] | None = None, *words: str, **kw: Any) -> None:
        c.append(Case(name, cls, expect, argv or [], tuple(words), **kw))

    train = ["train", "--env", "point-reach", "--agent", "random", "--steps", "5", "--out", "new"]
    ddpg = ["train", "--env", "point-reach", "--agent", "ddpg", "--steps", "5", "--out", "new"]
    rec = ["record", "--robot", "sim", "--camera", "none", "--out", "d"]
    dep = ["deploy", "ik", "--robot", "fake", "--out", "dep"]
    # the earlier list: tracebacks and accepted nonsense
    add("seed -1", "bad-value", R, [*train, "--seed", "-1"], "--seed -1", smoke=True)
    add("seed 2**70", "bad-value", R, [*train, "--seed", str(2**70)], str(2**70))
    add("port 70000", "bad-value", R, ["robot", "serve-fake", "--port", "70000"], "--port 70000", timeout=30)
    add("port in use", "bad-value", R, ["robot", "serve-fake", "--port", "{PORT}"], "in use", setup=hold_port)
    add("hz 0", "bad-value", R, [*rec, "--hz", "0"], "--hz 0", smoke=True)
    add("hz -5", "bad-value", R, [*rec, "--hz", "-5"], "--hz -5")
    add("hz nan", "bad-value", R, [*rec, "--hz", "nan"], "--hz nan")
    add("duration -1", "bad-value", R, [*rec, "--duration", "-1"], "--duration -1")
    add("steps 0", "bad-value", R, [*train[:-2], "--steps", "0"], "--steps 0")
    add("episodes -2", "bad-value", R, ["eval", "run", "--episodes", "-2"], "--episodes -2")
    add("max_episode_steps -3", "bad-value", R, [*train, "--set", "env.max_episode_steps=-3"], "-3")
    add("actor_lr inf", "bad-value", R, [*ddpg, "--set", "agent.actor_lr=inf"], "actor_lr", "inf")
    add("eval set noeq", "bad-value", R, ["eval", "run", "--set", "noeq"], "noeq")
    add("eval env other spaces", "bad-value", R, ["eval", "run", "--env", "arm-reach"], "arm-reach")
    add(
        "make-demos size 0",
        "bad-value",
        R,
        ["perception", "make-demos", "--out", "d", "--size", "0"],
        "--size 0",
    )
    add(
        "make-demos size 100000",
        "bad-value",
        R,
        ["perception", "make-demos", "--out", "d", "--size", "100000"],
        "--size 100000",
    )
    add("long non-ASCII out", "bad-value", R, [*train[:-1], "{LONG}"], "400 bytes")
    add(
        "huge expr",
        "annotations",
        R,
        ["annotate", "label", "walk.json", "--expr", "front+" * 15_000 + "1"],
        "2000 characters",
    )
    # new values of the same class, other commands
    add("seed nan", "bad-value", R, [*train, "--seed", "nan"], "--seed nan")
    add("steps 1e30", "bad-value", R, [*train[:-2], "--steps", "1e30"], "--steps 1e30")
    add("train seeds 0", "bad-value", R, [*ddpg, "--seeds", "0"], "--seeds 0")
    add("eval video -1", "bad-value", R, ["eval", "run", "--video", "-1"], "--video -1")
    add("eval video 1e9", "bad-value", R, ["eval", "run", "--video", "1000000000"], "--video 1000000000")
    add("eval seed inf", "bad-value", R, ["eval", "run", "--seed", "inf"], "--seed inf")
    add("deploy episodes 0", "bad-value", R, [*dep, "--episodes", "0"], "--episodes 0")
    add("deploy move-ticks -1", "bad-value", R, [*dep, "--move-ticks", "-1"], "--move-ticks -1")
    add("deploy move-ticks 0", "bad-value", R, [*dep, "--move-ticks", "0"], "--move-ticks 0")
    add("deploy move-ticks huge", "bad-value", R, [*dep, "--move-ticks", "1e12"], "--move-ticks 1e12")
    add("deploy table-rows -1", "bad-value", R, [*dep, "--table-rows", "-1"], "--table-rows -1")
    add("deploy into a user folder", "bad-value", R, [*dep[:-1], "user", "--episodes", "1"], "user")
    add(
        "deploy twice into one folder",
        "walk-through",
        "ok",
        [*dep, "--episodes", "1"],
        out="dep",
        setup=lambda b: cli([*dep, "--episodes", "1"], b) and None,
        check=lambda b, r: (
            ""
            if len(json.loads((b / "dep/robot/dataset.json").read_text())["episodes"]) == 2
            else "episodes not appended"
        ),
    )
    add("deploy unknown run", "bad-value", R, ["deploy", "nope", "--robot", "fake"], "nope")
    add("record episodes 0", "bad-value", R, [*rec, "--episodes", "0"], "--episodes 0")
    add("record steps -1", "bad-value", R, [*rec, "--steps", "-1"], "--steps -1")
    add("record max-age nan", "bad-value", R, [*rec, "--max-age", "nan"], "--max-age nan")
    add("record goal nan", "bad-value", R, [*rec, "--drive", "ik", "--goal", "nan,0,0.1"], "nan")
    add("record goal 2 values", "bad-value", R, [*rec, "--drive", "ik", "--goal", "0.1,0.2"], "0.1,0.2")
    add(
        "record unknown robot",
        "bad-value",
        R,
        ["record", "--robot", "nosuch", "--camera", "none", "--out", "d"],
        "nosuch",
    )
    add(
        "record camera missing file",
        "bad-value",
        R,
        ["record", "--robot", "sim", "--camera", "nofile.mp4", "--out", "d"],
        "nofile.mp4",
    )
    add(
        "sweep samples 0",
        "bad-value",
        R,
        ["sweep", "--env", "point-reach", "--agent", "random", "--samples", "0"],
        "--samples 0",
    )
    add(
        "sweep seeds -1",
        "bad-value",
        R,
        ["sweep", "--env", "point-reach", "--agent", "random", "--seeds", "-1"],
        "--seeds -1",
    )
    add(
        "sweep workers 0",
        "bad-value",
        R,
        ["sweep", "--env", "point-reach", "--agent", "random", "--workers", "0"],
        "--workers 0",
    )
    add(
        "sweep steps nan",
        "bad-value",
        R,
        ["sweep", "--env", "point-reach", "--agent", "random", "--steps", "nan"],
        "--steps nan",
    )
    add(
        "experiment first-seed -1",
        "bad-value",
        R,
        ["experiment", "trivial", "--first-seed", "-1"],
        "--first-seed -1",
    )
    add("experiment seeds 1e9", "bad-value", R, ["experiment", "trivial", "--seeds", "1e9"], "--seeds 1e9")
    add("teach holdout -1", "bad-value", R, ["teach", "--goal", "g.png", "--holdout", "-1"], "--holdout -1")
    add(
        "teach eval-episodes 0",
        "bad-value",
        R,
        ["teach", "--goal", "g.png", "--eval-episodes", "0"],
        "--eval-episodes 0",
    )
    add(
        "annotate walk steps 0",
        "bad-value",
        R,
        ["annotate", "walk", "--out", "w.json", "--steps", "0"],
        "--steps 0",
    )
    add(
        "annotate walk seed -1",
        "bad-value",
        R,
        ["annotate", "walk", "--out", "w.json", "--seed", "-1"],
        "--seed -1",
    )
    add(
        "make-demos n 1e9",
        "bad-value",
        R,
        ["perception", "make-demos", "--out", "d", "--n", "1e9"],
        "--n 1e9",
    )
    add("serve-fake latency -1", "bad-value", R, ["robot", "serve-fake", "--latency", "-1"], "--latency -1")
    add(
        "serve-fake drop-rate 2", "bad-value", R, ["robot", "serve-fake", "--drop-rate", "2"], "--drop-rate 2"
    )
    add("serve-fake error-rate nan", "bad-value", R, ["robot", "serve-fake", "--error-rate", "nan"], "nan")
    add("serve-fake overcurrent inf", "bad-value", R, ["robot", "serve-fake", "--overcurrent", "inf"], "inf")
    add(
        "serve-fake log-level bogus",
        "bad-value",
        R,
        ["robot", "serve-fake", "--log-level", "bogus"],
        "bogus",
        timeout=30,
    )
    add(
        "serve-fake open host, no token",
        "bad-value",
        R,
        ["robot", "serve-fake", "--host", "0.0.0.0"],
        "--token",
        timeout=30,
    )
    add(
        "robot state refused",
        "bad-value",
        R,
        ["robot", "state", "http://127.0.0.1:1"],
        "127.0.0.1:1",
        timeout=60,
        rc=1,
    )
    add("robot state while another commands", "one-commander", "check", fn=state_while_commanded)
    add("robot state not a URL", "bad-value", R, ["robot", "state", "not a url"], "not a url", timeout=60)
    add(
        "rover ping no port",
        "bad-value",
        R,
        ["rover", "ping", "/dev/nonexistent-port"],
        "/dev/nonexistent-port",
    )
    add("rover ping baud 0", "bad-value", R, ["rover", "ping", "/dev/null", "--baud", "0"], "--baud 0")
    add("rover ping timeout nan", "bad-value", R, ["rover", "ping", "/dev/null", "--timeout", "nan"], "nan")
    add("rover serve-fake width 0", "bad-value", R, ["rover", "serve-fake", "--width", "0"], "--width 0")
    add("rover serve-fake noise nan", "bad-value", R, ["rover", "serve-fake", "--motion-noise", "nan"], "nan")
    add(
        "serve-firmware time-scale 0",
        "bad-value",
        R,
        ["rover", "serve-firmware", "--time-scale", "0"],
        "--time-scale 0",
    )
    add("panel port 70000", "bad-value", R, ["panel", "--port", "70000"], "--port 70000", timeout=30)
    add("panel fps 0", "bad-value", R, ["panel", "--fps", "0"], "--fps 0", timeout=30)
    add("panel hz inf", "bad-value", R, ["panel", "--hz", "inf"], "--hz inf", timeout=30)
    add("panel camera-size 0x0", "bad-value", R, ["panel", "--camera-size", "0x0"], "0x0", timeout=30)
    add(
        "panel camera-size huge",
        "bad-value",
        R,
        ["panel", "--camera-size", "99999x99999"],
        "99999x99999",
        timeout=30,
    )
    add("panel camera-size abc", "bad-value", R, ["panel", "--camera-size", "abc"], "abc", timeout=30)
    add("panel log-level bogus", "bad-value", R, ["panel", "--log-level", "bogus"], "bogus", timeout=30)
    add("config show unknown", "bad-value", R, ["config", "show", "ddgp"], "ddgp")
    add("unknown env", "bad-value", R, ["train", "--env", "point-rech", "--agent", "random"], "point-rech")
    add("unknown agent", "bad-value", R, ["train", "--env", "point-reach", "--agent", "dqnn"], "dqnn")
    add("batch_size 0", "bad-value", R, [*ddpg, "--set", "batch_size=0"], "batch_size")
    add("gamma 2", "bad-value", R, [*ddpg, "--set", "agent.gamma=2"], "gamma")
    add("buffer_size -1", "bad-value", R, [*ddpg, "--set", "buffer_size=-1"], "buffer_size")
    add("eval_every nan", "bad-value", R, [*train, "--set", "eval_every=nan"], "eval_every")
    add("progress maybe", "bad-value", R, [*train, "--set", "progress=maybe"], "progress")
    add(
        "arena start nowhere",
        "bad-value",
        R,
        ["train", "--env", "arena", "--agent", "random", "--steps", "5", "--set", "env.start=nowhere"],
        "nowhere",
    )
    add(
        "arena width 0",
        "bad-value",
        R,
        ["train", "--env", "arena", "--agent", "random", "--steps", "5", "--set", "env.width=0"],
        "width",
    )
    # config files
    cfgf = [*train, "--config", "c.toml"]
    add(
        "toml true",
        "config-file",
        R,
        cfgf,
        "max_episode_steps",
        setup=write("c.toml", "[env]\nmax_episode_steps = true\n"),
        smoke=True,
    )
    add("non-UTF-8 config", "config-file", R, cfgf, "not UTF-8", setup=write("c.toml", b"steps = \xff\xfe\n"))
    add("toml syntax error", "config-file", R, cfgf, "c.toml", setup=write("c.toml", "[trainer\nsteps = 5\n"))
    add(
        "toml batch_size string",
        "config-file",
        R,
        cfgf,
        "batch_size",
        setup=write("c.toml", '[trainer]\nbatch_size = "ten"\n'),
    )
    add("toml unknown table", "config-file", R, cfgf, "bogus", setup=write("c.toml", "[bogus]\nx = 1\n"))
    add(
        "toml run env number",
        "config-file",
        R,
        ["train", "--config", "c.toml", "--steps", "5", "--out", "new"],
        "env",
        setup=write("c.toml", "[run]\nenv = 5\nagent = 'random'\n"),
    )
    add(
        "toml nested table",
        "config-file",
        R,
        cfgf,
        "agent",
        setup=write("c.toml", "[agent.deep.er]\nx = 1\n"),
    )
    add(
        "json config a list",
        "config-file",
        R,
        [*train, "--config", "c.json"],
        "c.json",
        setup=write("c.json", "[1, 2]"),
    )
    add(
        "json config NaN",
        "config-file",
        R,
        [*train, "--config", "c.json"],
        "eval_every",
        setup=write("c.json", '{"trainer": {"eval_every": NaN}}'),
    )
    add("config missing", "config-file", R, [*train, "--config", "nope.toml"], "nope.toml")
    add("config a folder", "config-file", R, [*train, "--config", "user"], "user")
    add(
        "config yaml",
        "config-file",
        R,
        [*train, "--config", "c.yaml"],
        "c.yaml",
        setup=write("c.yaml", "steps: 5\n"),
    )
    # damaged run folders
    add(
        "config.json another env",
        "run-folder",
        R,
        ["eval", "run", "--episodes", "1"],
        "config.json",
        setup=edit_json("run/config.json", lambda d: {**d, "env": "arm-reach"}),
        smoke=True,
    )
    add(
        "config.json bad trainer",
        "run-folder",
        R,
        ["train", "--resume", "run", "--steps", "20"],
        "config.json",
        "batch_size",
        setup=edit_json(
            "run/config.json", lambda d: {**d, "trainer": {**d["trainer"], "batch_size": "many"}}
        ),
    )
    add(
        "config.json trainer a list",
        "run-folder",
        R,
        ["eval", "run", "--episodes", "1"],
        "config.json",
        setup=edit_json("run/config.json", lambda d: {**d, "trainer": [1]}),
    )
    add(
        "config.json a list",
        "run-folder",
        R,
        ["eval", "run", "--episodes", "1"],
        "config.json",
        setup=write("run/config.json", "[1, 2]"),
    )
    add(
        "config.json garbage",
        "run-folder",
        R,
        ["report", "run"],
        "config.json",
        setup=write("run/config.json", b"\x00\xff garbage"),
    )
    add(
        "checkpoint garbage",
        "run-folder",
        R,
        ["eval", "run", "--episodes", "1"],
        "last.pt",
        setup=write("run/checkpoints/last.pt", b"not a checkpoint"),
    )
    add(
        "checkpoint deleted, eval",
        "run-folder",
        R,
        ["eval", "run", "--episodes", "1"],
        "checkpoint",
        setup=delete("run/checkpoints/last.pt"),
    )
    add(
        "snapshot truncated",
        "run-folder",
        R,
        ["train", "--resume", "run", "--steps", "20"],
        "snapshot",
        setup=write("run/checkpoints/snapshot.json", '{"step": 1'),
    )
    add(
        "buffer deleted",
        "run-folder",
        R,
        ["train", "--resume", "run", "--steps", "20"],
        "buffer.npz",
        setup=delete("run/buffer.npz"),
    )
    add(
        "buffer truncated",
        "run-folder",
        R,
        ["train", "--resume", "run", "--steps", "20"],
        "buffer.npz",
        setup=lambda b: (b / "run/buffer.npz").write_bytes((b / "run/buffer.npz").read_bytes()[:100]),
    )
    add(
        "episodes.csv garbage, resume",
        "run-folder",
        R,
        ["train", "--resume", "run", "--steps", "20"],
        "episodes.csv",
        setup=write("run/episodes.csv", b"\x00\x01\x02"),
    )
    add(
        "run.json deleted, resume",
        "run-folder",
        "ok",
        ["train", "--resume", "run", "--steps", "20"],
        out="run",
        setup=delete("run/run.json"),
    )
    add(
        "checkpoints a file",
        "run-folder",
        R,
        ["train", "--resume", "run", "--steps", "20"],
        "checkpoints",
        setup=write("run/checkpoints", "x"),
    )
    add("resume not a run", "run-folder", R, ["train", "--resume", "user", "--steps", "20"], "user")
    add("report of a user folder", "run-folder", R, ["report", "user"], "user")
    add("eval of a file", "run-folder", R, ["eval", "walk.json"], "walk.json")
    add(
        "report damaged csv",
        "run-folder",
        "ok",
        ["report", "run"],
        out="run",
        setup=write("run/episodes.csv", "step,return\n1,abc\n,\n"),
    )
    # datasets
    tol = ["dataset", "to-lerobot", "ds", "lr"]
    add(
        "dataset meta truncated",
        "dataset",
        R,
        tol,
        "meta.json",
        setup=write("ds/episode_0000/meta.json", '{"status": "o'),
        smoke=True,
    )
    add("dataset.json missing", "dataset", R, tol, "ds", setup=delete("ds/dataset.json"))
    add(
        "dataset.json episodes not a list",
        "dataset",
        R,
        tol,
        "dataset.json",
        setup=write("ds/dataset.json", '{"format": "teachbot-episodes", "version": 1, "episodes": 5}'),
    )
    add("dataset episode folder missing", "dataset", R, tol, "ds", setup=delete("ds/episode_0000"))
    add(
        "dataset meta fps NaN",
        "dataset",
        R,
        tol,
        "meta.json",
        setup=write("ds/episode_0000/meta.json", '{"status": "ok", "fps": NaN}'),
    )
    add(
        "dataset meta a list", "dataset", R, tol, "meta.json", setup=write("ds/episode_0000/meta.json", "[1]")
    )
    add(
        "dataset episode escapes",
        "dataset",
        R,
        tol,
        "../user",
        setup=write(
            "ds/dataset.json", '{"format": "teachbot-episodes", "version": 1, "episodes": ["../user"]}'
        ),
    )
    recd = [
        "record",
        "--robot",
        "sim",
        "--camera",
        "none",
        "--drive",
        "ik",
        "--episodes",
        "1",
        "--steps",
        "3",
        "--out",
        "ds",
    ]
    add(
        "record into a damaged dataset.json",
        "dataset",
        R,
        recd,
        "dataset.json",
        setup=write("ds/dataset.json", '{"format": "teachbot-episodes", "episodes": [1'),
    )
    add(
        "record into a foreign dataset",
        "dataset",
        R,
        recd,
        "ds",
        setup=write("ds/dataset.json", '{"format": "other", "episodes": []}'),
    )
    add("record into a user folder", "dataset", R, [*recd[:-1], "user"], "user")
    add(
        "record appends to a dataset",
        "dataset",
        "ok",
        recd,
        out="ds",
        check=lambda b, r: (
            "" if len(json.loads((b / "ds/dataset.json").read_text())["episodes"]) == 2 else "not appended"
        ),
    )
    add("show-lerobot not lerobot", "dataset", R, ["dataset", "show-lerobot", "user"], "user")
    add("show-lerobot missing", "dataset", R, ["dataset", "show-lerobot", "nope"], "nope")
    # annotation files
    show = ["annotate", "show", "a.json"]
    add("annotations a list", "annotations", R, show, "a.json", setup=write("a.json", "[1, 2]"), smoke=True)
    add(
        "annotations no labels",
        "annotations",
        R,
        show,
        "labels",
        setup=write("a.json", '{"format": "teachbot-hitl-annotations/1", "readings_cm": [[1, 2, 3, 4]]}'),
    )
    add(
        "annotations NaN reading",
        "annotations",
        R,
        show,
        "a.json",
        setup=write("a.json", ANN % ("[[NaN, 2, 3, 4]]", "[null]")),
    )
    add(
        "annotations negative reading",
        "annotations",
        R,
        show,
        "a.json",
        setup=write("a.json", ANN % ("[[-500, 2, 3, 4]]", "[null]")),
    )
    add(
        "annotations 1e308 reading",
        "annotations",
        R,
        show,
        "a.json",
        setup=write("a.json", ANN % ("[[1e308, 2, 3, 4]]", "[null]")),
    )
    add(
        "annotations 3 per row",
        "annotations",
        R,
        show,
        "a.json",
        setup=write("a.json", ANN % ("[[1, 2, 3]]", "[null]")),
    )
    add(
        "annotations labels short",
        "annotations",
        R,
        show,
        "a.json",
        setup=write("a.json", ANN % ("[[1, 2, 3, 4], [1, 2, 3, 4]]", "[null]")),
    )
    add(
        "annotations unknown label",
        "annotations",
        R,
        show,
        "sideways",
        setup=write("a.json", ANN % ("[[1, 2, 3, 4]]", '["sideways"]')),
    )
    add("annotations empty file", "annotations", R, show, "a.json", setup=write("a.json", ""))
    add("annotations binary", "annotations", R, show, "a.json", setup=write("a.json", b"\x89PNG\x00\xff"))
    add(
        "annotations other format",
        "annotations",
        R,
        show,
        "a.json",
        setup=write("a.json", '{"format": "something-else"}'),
    )
    lab = ["annotate", "label", "walk.json", "--expr"]
    add("expr syntax error", "annotations", R, [*lab, "'forward' if"], "'forward' if")
    add("expr unknown name", "annotations", R, [*lab, "speed > 3"], "speed")
    add("expr not an action", "annotations", R, [*lab, "'fly'"], "fly")
    add("expr import", "annotations", R, [*lab, "__import__('os').system('true')"], "__import__")
    add("expr attribute", "annotations", R, [*lab, "front.__class__"], "__class__")
    add("label file missing", "annotations", R, ["annotate", "label", "nope.json", "--rule"], "nope.json")
    add(
        "walk out is a folder",
        "annotations",
        R,
        ["annotate", "walk", "--out", "user", "--steps", "5"],
        "user",
    )
    # one commander, deadlines, rover replies (driver level)
    add("two clients command the arm", "one-commander", "check", fn=two_clients, smoke=True)
    add("six clients race for the lease", "one-commander", "check", fn=two_clients_race)
    add("a cut-short move", "one-commander", "check", fn=cut_short)
    add("two hosts on one rover", "one-commander", "check", fn=rover_second_host)
    add("server drips headers", "deadline", "check", fn=dripping("headers"), smoke=True)
    add("server drips body", "deadline", "check", fn=dripping("body"))
    add("server never answers", "deadline", "check", fn=dripping("silent"))
    add("rover protocol x", "rover-reply", "check", fn=rover_ping(rover_hello("x"), ("protocol x",)))
    add(
        "rover -500 cm",
        "rover-reply",
        "check",
        fn=rover_ping(rover_state([-5000, 100, 100, 100, 0, 0, 0]), ("-5000",)),
    )
    add(
        "rover 1e308",
        "rover-reply",
        "check",
        fn=rover_ping(rover_state([100, 100, 100, 100, 0, 0, 0, 1e308, 5.0, 0.0]), ("1e+308",)),
    )
    add(
        "rover NaN state",
        "rover-reply",
        "check",
        fn=rover_ping(rover_state([100, 100, 100, 100, 0, 0, 0, "nan", 5.0, 0.0]), ("nan",)),
    )
    add(
        "rover 8 fields",
        "rover-reply",
        "check",
        fn=rover_ping(rover_state([100, 100, 100, 100, 0, 0, 0, 1]), ("8 fields",)),
    )
    add(
        "rover collision 7",
        "rover-reply",
        "check",
        fn=rover_ping(rover_state([100, 100, 100, 100, 0, 0, 7]), ("collision",)),
    )
    add("rover placed outside the arena", "rover-reply", "check", fn=rover_outside_arena)
    # snapshots, one writer
    add(
        "kill between buffer and checkpoint",
        "snapshot",
        "check",
        fn=kill_between_buffer_and_checkpoint,
        smoke=True,
    )
    add("real kill, then resume", "snapshot", "check", fn=real_kill_then_resume)
    add("two resumes at once", "snapshot", "check", fn=two_resumes)
    add("failed resume keeps config.json", "snapshot", "check", fn=failed_resume_keeps_config)
    add(
        "buffer of another run",
        "snapshot",
        R,
        ["train", "--resume", "run", "--steps", "20"],
        "buffer.npz",
        setup=lambda b: (b / "run/buffer.npz").write_bytes(_other_buffer(b)),
    )
    # links
    force = [*TRAIN, "--steps", "5", "--out", "run", "--force"]
    add(
        "plots a link, --force",
        "links",
        "ok",
        force,
        out="run",
        setup=link("run/plots", "user"),
        check=not_link("run/plots"),
        smoke=True,
    )
    add(
        "plots a link, report",
        "links",
        "ok",
        ["report", "run"],
        out="run",
        setup=link("run/plots", "user"),
        check=not_link("run/plots"),
    )
    add(
        "TensorBoard-named user file",
        "links",
        "ok",
        force,
        out="run",
        setup=write("run/tb/events.out.tfevents.mine", "my notes"),
        check=lambda b, r: (
            "" if (b / "run/tb/events.out.tfevents.mine").read_text() == "my notes" else "deleted"
        ),
    )
    add(
        "episodes.csv a link, resume",
        "links",
        R,
        ["train", "--resume", "run", "--steps", "20"],
        "episodes.csv",
        setup=link("run/episodes.csv", "user/notes.txt"),
    )
    add(
        "config.json a link, --force",
        "links",
        "ok",
        force,
        out="run",
        setup=link("run/config.json", "user/notes.txt"),
        check=not_link("run/config.json"),
    )
    add(
        "report.md a link, report",
        "links",
        "ok",
        ["report", "run"],
        out="run",
        setup=link("run/report.md", "user/notes.txt"),
        check=not_link("run/report.md"),
    )
    add(
        "videos a link, eval --video",
        "links",
        "ok",
        ["eval", "run", "--episodes", "1", "--video", "1"],
        out="run",
        setup=link("run/videos", "user"),
        check=not_link("run/videos"),
    )
    add(
        "checkpoints a link, resume",
        "links",
        R,
        ["train", "--resume", "run", "--steps", "20"],
        "checkpoints",
        setup=link("run/checkpoints", "user"),
    )
    add(
        "out a link to a user folder",
        "links",
        R,
        [*TRAIN, "--steps", "5", "--out", "ln", "--force"],
        "ln",
        setup=lambda b: (b / "ln").symlink_to(b / "user"),
    )
    # failure that says success
    sw = [
        "sweep",
        "--env",
        "point-reach",
        "--agent",
        "random",
        "--steps",
        "10",
        "--out",
        "sw",
        "--set",
        "eval_episodes=1",
    ]
    add("sweep unknown key", "failure-exit", R, [*sw, "--param", "agent.lr=0.1,0.2"], "agent.lr")
    add("sweep empty grid", "failure-exit", R, [*sw, "--param", "env.max_episode_steps="], "no values")
    add("sweep NaN values", "failure-exit", R, [*sw, "--param", "env.max_episode_steps=nan,5"], "nan")
    add("sweep bad range", "failure-exit", R, [*sw, "--param", "agent.actor_lr=loguniform:1:0"], "loguniform")
    add(
        "sweep all trials fail",
        "failure-exit",
        R,
        [*sw, "--param", "env.max_episode_steps=5,6", "--metric", "no_such_figure", "--workers", "1"],
        "no_such_figure",
        rc=1,
        timeout=300,
        check=lambda b, r: (
            "" if "\x1b[" not in (b / "sw" / "report.md").read_text() else "ANSI codes in report.md"
        ),
    )
    add(
        "experiment unknown option", "failure-exit", R, ["experiment", "trivial", "--set", "bogus=1"], "bogus"
    )
    # half-made runs
    add("refused, then corrected", "half-made", "check", fn=refused_then_corrected, smoke=True)
    add("refused resume leaves the run", "half-made", "check", fn=refused_resume_then_plain)
    add(
        "refused --force keeps the run",
        "half-made",
        R,
        [*TRAIN, "--steps", "5", "--out", "run", "--force", "--set", "agent.nope=1"],
        "nope",
    )
    # a new user's walk-through
    add(
        "--stepz",
        "walk-through",
        "usage",
        ["train", "--stepz", "5"],
        "usage: teachbot train",
        "did you mean --steps",
        smoke=True,
    )
    add(
        "--step abbreviation",
        "walk-through",
        "usage",
        ["train", "--step", "5"],
        "usage: teachbot train",
        "--step",
    )
    add(
        "agent.lr did you mean",
        "walk-through",
        R,
        [*ddpg, "--set", "agent.lr=0.1"],
        "did you mean actor_lr, critic_lr",
    )
    add("misspelt subcommand", "walk-through", "usage", ["trian"], "did you mean train")
    add(
        "deploy names its report",
        "walk-through",
        "ok",
        [*dep, "--episodes", "1"],
        out="dep",
        check=says("dep/report.md"),
    )
    add(
        "eval --video updates report.md",
        "walk-through",
        "ok",
        ["eval", "run", "--episodes", "1", "--video", "1"],
        out="run",
        check=video_in_report,
    )
    add("rover serve-fake hint", "walk-through", "check", fn=no_learning_starts_hint)
    add(
        "teach --steps 0 up front",
        "walk-through",
        R,
        ["teach", "--goal", "user/learning_curve.png", "--videos", "user", "--steps", "0"],
        "--steps 0",
        check=faster_than(15),
    )
    add(
        "teach --learner-set up front",
        "walk-through",
        R,
        ["teach", "--goal", "user/learning_curve.png", "--videos", "user", "--learner-set", "agent.horizn=5"],
        "horizn",
        check=faster_than(30),
    )
    add(
        "record names its files",
        "walk-through",
        "ok",
        [*rec, "--drive", "ik", "--episodes", "1", "--steps", "5"],
        out="d",
        check=says("d"),
    )
    add("train names its run", "walk-through", "ok", train, out="new", check=says("new"))
    add(
        "annotate walk names its file",
        "walk-through",
        "ok",
        ["annotate", "walk", "--out", "w.json", "--steps", "5"],
        out="w.json",
        check=says("w.json"),
    )
    # cases not seen before, of the same classes
    add(
        "tb a link, --force",
        "links",
        "ok",
        force,
        out="run",
        setup=link("run/tb", "user"),
        check=not_link("run/tb"),
    )
    add("buffer.npz a link, resume", "links", "check", fn=buffer_link_resume)
    add("snapshot of another step", "snapshot", R, ["train", "--resume", "run", "--steps", "20"], "snapshot",
        setup=edit_json("run/checkpoints/snapshot.json", lambda d: {**d, "step": 7}))  # fmt: skip
    add("config.json unknown env", "run-folder", R, ["eval", "run", "--episodes", "1"], "point-rech",
        setup=edit_json("run/config.json", lambda d: {**d, "env": "point-rech"}))  # fmt: skip
    add("record hz 1e6", "bad-value", R, [*rec, "--hz", "1e6"], "--hz 1e6")
    add("out /dev/null", "bad-value", R, [*train[:-1], "/dev/null"], "/dev/null")
    add("set steps 1e12", "bad-value", R, [*train[:-4], "--out", "new", "--set", "steps=1e12"], "steps")
    add(
        "eval robot unknown",
        "bad-value",
        R,
        ["eval", "run", "--episodes", "1", "--robot", "nosuch"],
        "nosuch",
    )
    add("teach no videos, no goal", "walk-through", R, ["teach", "--goal", "nope.png", "--videos", "user"], "user",
        check=faster_than(15))  # fmt: skip
    add("perception train no videos", "dataset", R, ["perception", "train", "--videos", "user", "--out", "m/model.pt"],
        "user", check=faster_than(20))  # fmt: skip
    add(
        "experiment resume, nothing there",
        "half-made",
        R,
        ["experiment", "trivial", "--resume", "--out", "exp"],
        "exp",
    )
    add("annotate label all done, --rule", "annotations", "ok", ["annotate", "label", "walk.json", "--rule"],
        out="walk.json", check=says("walk.json"))  # fmt: skip
    return c


def buffer_link_resume(box: Path) -> str:
    """buffer.npz a link to a user's file: refused naming it, or replaced; never written through."""
    target = box / "user" / "notes.txt"
    link("run/buffer.npz", "user/notes.txt")(box)
    r = cli(["train", "--resume", "run", "--steps", "20"], box)
    if "Traceback" in r.text:
        return "traceback"
    if target.read_text() != "a user's file":
        return "the user's file was written through the link"
    last = (lines_of(r.err) or [""])[-1]
    if r.rc == 2:
        return "" if "buffer.npz" in last else f"refusal names no file: {last[:200]}"
    if r.rc == 0:
        return "" if not (box / "run" / "buffer.npz").is_symlink() else "still a link"
    return f"exit {r.rc}: {last[:200]}"


def _other_buffer(box: Path) -> bytes:
    r = cli([*TRAIN, "--steps", "10", "--out", "other", "--seed", "5"], box)
    data = (box / "other" / "buffer.npz").read_bytes()
    shutil.rmtree(box / "other")
    if r.rc != 0:
        raise RuntimeError("could not train the other run")
    return data


def refused_then_corrected(box: Path) -> str:
    r = cli([*TRAIN, "--steps", "5", "--out", "new", "--set", "env.max_episode_steps=-3"], box)
    if r.rc != 2 or (box / "new").exists():
        return f"refusal: exit {r.rc}, folder left: {(box / 'new').exists()}"
    r = cli([*TRAIN, "--steps", "5", "--out", "new"], box)
    return "" if r.rc == 0 else f"the corrected command failed: {lines_of(r.err)[-1:]}"


def refused_resume_then_plain(box: Path) -> str:
    r = cli(["train", "--resume", "run", "--set", "agent.actor_lr=inf"], box)
    if r.rc != 2:
        return f"a resume with --set: exit {r.rc}"
    r = cli(["train", "--resume", "run", "--steps", "20"], box)
    return "" if r.rc == 0 else f"the plain resume failed: {lines_of(r.err)[-1:]}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--smoke", action="store_true", help="a handful of cases (seconds)")
    ap.add_argument("--only", action="append", help="run the cases whose name holds this word (repeatable)")
    ap.add_argument("--out", type=Path, help=f"JSON file to write (default {RESULTS.relative_to(ROOT)})")
    args = ap.parse_args()
    table = cases()
    if args.smoke:
        table = [c for c in table if c.smoke]
    if args.only:
        table = [c for c in table if any(w in c.name for w in args.only)]
    out = args.out or (RESULTS if not args.smoke and not args.only else None)
    rows = []
    t_start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="hostile-") as tmp:
        pristine = make_pristine(Path(tmp))
        work = Path(tmp) / "cases"
        work.mkdir()
        for case in table:
            if case.setup is hold_port:
                hold_port(pristine)
                case.argv = [a.replace("{PORT}", (pristine / "port.txt").read_text()) for a in case.argv]
                (pristine / "port.txt").unlink()
                case.setup = None
            ok, got, secs = run_case(case, pristine, work)
            rows.append(
                {
                    "case": case.name,
                    "class": case.cls,
                    "expected": case.expect
                    if not case.words
                    else f"{case.expect}: {', '.join(case.words)}"[:120],
                    "got": got,
                    "pass": ok,
                    "seconds": round(secs, 2),
                }
            )
            print(f"{'PASS' if ok else 'FAIL'}  {case.cls:14s} {case.name:38s} {got[:150]}", flush=True)
    for s in HELD:
        s.close()
    n_pass = sum(r["pass"] for r in rows)
    classes = sorted({r["class"] for r in rows})
    print(f"\n{n_pass} of {len(rows)} cases pass ({len(classes)} classes: {', '.join(classes)})")
    for cls in classes:
        mine = [r for r in rows if r["class"] == cls]
        print(f"  {cls:14s} {sum(r['pass'] for r in mine)} / {len(mine)}")
    summary = {
        "cases": len(rows),
        "passed": n_pass,
        "failed": [r["case"] for r in rows if not r["pass"]],
        "classes": {
            cls: [sum(r["pass"] for r in rows if r["class"] == cls), sum(r["class"] == cls for r in rows)]
            for cls in classes
        },
        "smoke": args.smoke,
        "wall_s": round(time.monotonic() - t_start, 1),
        "rows": rows,
    }
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(summary, indent=2, ensure_ascii=False) + "\n")
        print(f"wrote {out}")
    return 0 if n_pass == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
