"""Is the arm server's memory bounded? Its resident memory over many HTTP requests, alone.

The fuzz (``fuzz_arm_server.py``) reports the RSS of its own process, which also holds hypothesis
(whose per-run data grows with the examples it drew) and the client. This measures the server by
itself: the fake arm server on loopback (uvicorn on a thread), one httpx keep-alive client, a
seeded random mix of requests (moves with ids of 32 or 64 hex digits at random speeds and targets
partly outside the limits, camera frames at random sizes up to 640 x 480, garbage bodies up to
70 kB, status/state/stop), RSS sampled every ``--every`` requests after a warm-up.

    python benchmarks/mem_arm_server.py                  # -> benchmarks/results/mem_arm_server.json
    python benchmarks/mem_arm_server.py --backend arm    # the MuJoCo arm (slower: rendering)
    python benchmarks/mem_arm_server.py --smoke          # a few hundred requests, JSON to the temp dir
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import uuid
from pathlib import Path

import httpx
import numpy as np

RESULTS = Path(__file__).parent / "results" / "mem_arm_server.json"


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def one_request(c: httpx.Client, rng: np.random.Generator, n: int) -> int:
    k = int(rng.integers(6))
    if k == 0:
        r = c.get("/camera.jpg", params={"w": int(rng.integers(1, 641)), "h": int(rng.integers(1, 481))})
    elif k == 1:
        body = {
            "id": uuid.uuid4().hex * int(rng.integers(1, 3)),
            "joints": rng.uniform(-1.2, 1.2, n).tolist(),
            "speed": float(rng.uniform(0.01, 10)),
        }
        r = c.post("/move", json=body)
    elif k == 2:
        junk = os.urandom(int(rng.integers(1, 70_000)))
        r = c.post("/move", content=junk, headers={"content-type": "application/json"})
    elif k == 3:
        r = c.get("/status")
    elif k == 4:
        r = c.post("/stop")
    else:
        r = c.get("/state")
    return r.status_code


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true")
    p.add_argument("--backend", choices=("point", "arm"), default="point")
    p.add_argument("--requests", type=int, default=20_000)
    p.add_argument("--warmup", type=int, default=1_000)
    p.add_argument("--every", type=int, default=2_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    if a.smoke:
        a.requests, a.warmup, a.every = 300, 100, 100
    out = a.out or (Path(tempfile.gettempdir()) / "mem_arm_server_smoke.json" if a.smoke else RESULTS)

    from teachbot.robots.arm.server.app import ServerThread, create_app
    from teachbot.robots.arm.server.fake import FakeArm, make_fake_arm
    from teachbot.robots.point import SimPointRobot

    if a.backend == "point":
        arm = FakeArm(SimPointRobot(), np.full(2, -1.0), np.full(2, 1.0), dt=0.05)
    else:
        arm = make_fake_arm(real=True)
    rng = np.random.default_rng(a.seed)
    samples: list[dict[str, float]] = []
    statuses: dict[str, int] = {}
    t0, c0, load0 = time.perf_counter(), time.process_time(), list(os.getloadavg())
    with ServerThread(create_app(arm)) as srv, httpx.Client(base_url=srv.url, timeout=60.0) as c:
        c.headers["X-Lease"] = c.post("/lease", json={"client": "mem"}).json()["lease"]  # the commander
        for i in range(1, a.warmup + a.requests + 1):
            code = str(one_request(c, rng, arm.n))
            statuses[code] = statuses.get(code, 0) + 1
            if i >= a.warmup and (i - a.warmup) % a.every == 0:
                samples.append({"requests": i, "rss_mb": rss_mb()})
                print(f"  {i} requests: RSS {samples[-1]['rss_mb']:.1f} MB", flush=True)
    arm.shutdown()
    growth = samples[-1]["rss_mb"] - samples[0]["rss_mb"]
    res = {
        "backend": a.backend,
        "requests_after_warmup": a.requests,
        "warmup": a.warmup,
        "seed": a.seed,
        "samples": samples,
        "rss_growth_after_warmup_mb": growth,
        "by_status": statuses,
        "server_5xx": sum(v for k, v in statuses.items() if k.startswith("5")),
        "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
        "loadavg_before": load0,
        "loadavg_after": list(os.getloadavg()),
        "smoke": a.smoke,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"RSS growth after warm-up: {growth:+.1f} MB over {a.requests} requests; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
