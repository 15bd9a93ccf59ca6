"""Property-based fuzzing of the arm server over its own OpenAPI schema (issue 16).

Hypothesis draws *sequences* of requests for every operation the FastAPI app publishes:

* ``schema``: bodies and query parameters generated from the OpenAPI schema itself
  (:func:`from_schema`, for the JSON-schema subset FastAPI emits), so the fuzz follows the API as
  it is, not a hand-written copy;
* ``in_limits``: moves whose joints lie around the joint limits (most schema-valid moves are far
  outside them and are refused at once; these reach the motion planner and the tick loop);
* ``mutated``: a schema-valid body with one field replaced by any JSON value (NaN, ±inf, huge
  numbers, strings, nulls, nested lists, unknown keys);
* ``garbage``: random bytes with a random content type, oversized bodies, random Origin headers.

They go over real HTTP on loopback (uvicorn on a thread, a keep-alive httpx client). After every
sequence the faults are cleared and ``POST /stop`` must answer 200 with the arm idle. Checked
throughout: no 5xx except the server's own injected faults, no transport error unless a drop or
lose rate was set, ``tick_violations == 0`` (no planned waypoint outside the joint limits at any
tick), ``state_excursions == 0`` (no measured position beyond the limits + tolerance), bounded
memory (≤ 256 remembered ids, RSS growth).

    python benchmarks/fuzz_arm_server.py --smoke          # CI: a few hundred requests, no result saved
    python benchmarks/fuzz_arm_server.py --requests 100000 --backend point --backend arm
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hseed
from hypothesis import strategies as st

from teachbot.robots.arm.server.models import MAX_BODY

RESULTS = Path(__file__).parent / "results" / "fuzz_arm_server.json"
SKIP = {"/camera.mjpg"}  # an endless stream: its query parameters are validated like /camera.jpg's


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _inline(node: Any, comps: dict[str, Any]) -> Any:
    if isinstance(node, dict):
        if "$ref" in node:
            return _inline(comps[node["$ref"].rsplit("/", 1)[1]], comps)
        return {k: _inline(v, comps) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline(v, comps) for v in node]
    return node


def from_schema(s: dict[str, Any]) -> st.SearchStrategy[Any]:
    """Values valid for the JSON schema ``s`` (the subset pydantic/FastAPI emit; refs inlined)."""
    if "anyOf" in s:
        return st.one_of([from_schema(x) for x in s["anyOf"]])
    if "enum" in s:
        return st.sampled_from(s["enum"])
    t = s.get("type")
    if t == "null":
        return st.none()
    if t == "boolean":
        return st.booleans()
    if t == "integer":
        lo, hi = s.get("minimum"), s.get("maximum")
        return st.integers(None if lo is None else math.ceil(lo), None if hi is None else math.floor(hi))
    if t == "number":
        return st.floats(
            s.get("minimum", s.get("exclusiveMinimum")),
            s.get("maximum", s.get("exclusiveMaximum")),
            exclude_min="exclusiveMinimum" in s,
            exclude_max="exclusiveMaximum" in s,
            allow_nan=False,
            allow_infinity=False,
        )
    if t == "string":
        lo, hi = s.get("minLength", 0), s.get("maxLength", 40)
        if "pattern" in s:
            return st.from_regex(s["pattern"], fullmatch=True).filter(lambda x: lo <= len(x) <= hi)
        return st.text(min_size=lo, max_size=hi)
    if t == "array":
        return st.lists(
            from_schema(s.get("items", {})), min_size=s.get("minItems", 0), max_size=s.get("maxItems", 8)
        )
    if t == "object":
        props, req = s.get("properties", {}), set(s.get("required", []))
        return st.fixed_dictionaries(
            {k: from_schema(v) for k, v in props.items() if k in req},
            optional={k: from_schema(v) for k, v in props.items() if k not in req},
        )
    return JSON


JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=40),
    lambda kids: st.lists(kids, max_size=6) | st.dictionaries(st.text(max_size=10), kids, max_size=6),
    max_leaves=12,
)


def _dumps(obj: Any) -> bytes:
    return json.dumps(obj, allow_nan=True).encode()  # NaN / Infinity tokens on purpose


def operations(openapi: dict[str, Any]) -> list[tuple[str, str, dict | None, dict]]:
    """(method, path, body schema or None, {param: schema}) of every published operation."""
    comps = openapi.get("components", {}).get("schemas", {})
    ops = []
    for path, methods in openapi["paths"].items():
        if path in SKIP:
            continue
        for method, op in methods.items():
            body = op.get("requestBody", {}).get("content", {}).get("application/json", {}).get("schema")
            params = {p["name"]: _inline(p["schema"], comps) for p in op.get("parameters", [])}
            ops.append((method.upper(), path, None if body is None else _inline(body, comps), params))
    return ops


@st.composite
def request(draw: Any, ops: list, low: np.ndarray, high: np.ndarray) -> dict[str, Any]:
    kind = draw(st.sampled_from(["schema", "schema", "in_limits", "in_limits", "mutated", "garbage"]))
    if kind == "in_limits":  # aim at the motion planner: moves (and resets) near the joint limits
        want = draw(st.sampled_from(["/move"] * 4 + ["/admin/reset"]))
        method, path, body_schema, params = next(o for o in ops if o[1] == want)
    else:
        method, path, body_schema, params = draw(st.sampled_from(ops))
    req: dict[str, Any] = {"method": method, "path": path, "kind": kind, "headers": {}, "content": None}
    if params:
        req["params"] = {k: draw(from_schema(s) if kind == "schema" else JSON) for k, s in params.items()}
    if kind == "in_limits" and path in ("/move", "/admin/reset"):
        lo, hi = low - 0.3, high + 0.3
        j = [draw(st.floats(float(a), float(b))) for a, b in zip(lo, hi)]
        body: Any = {"positions": j} if path == "/admin/reset" else {"id": draw(st.uuids()).hex, "joints": j}
        if path == "/move":
            body["mode"] = draw(st.sampled_from(["absolute", "relative"]))
            if draw(st.booleans()):
                body["speed"] = draw(
                    st.floats(0.01, 10.0)
                    | st.floats(-2.0, 12.0)
                    | st.sampled_from([0.0, -1.0, math.nan, -math.inf])
                )
            if draw(st.booleans()):
                body["ticks"] = draw(st.integers(-2, 60))
        req["content"], req["headers"]["content-type"] = _dumps(body), "application/json"
    elif kind in ("schema", "in_limits", "mutated") and body_schema is not None:
        body = draw(from_schema(body_schema))
        if kind == "mutated":
            if isinstance(body, dict) and body and draw(st.booleans()):
                body[draw(st.sampled_from(sorted(body)))] = draw(JSON)
            else:
                body = (
                    draw(JSON)
                    if not isinstance(body, dict)
                    else {**body, draw(st.text(max_size=8)): draw(JSON)}
                )
        req["content"], req["headers"]["content-type"] = _dumps(body), "application/json"
    elif kind == "garbage":
        size = draw(st.sampled_from([0, 10, 300, 20_000]))
        req["content"] = (
            draw(st.binary(min_size=size, max_size=size + 10)) if size else draw(st.binary(max_size=64))
        )
        req["headers"]["content-type"] = draw(
            st.sampled_from(["application/json", "text/plain", "application/x-www-form-urlencoded", ""])
        )
        if draw(st.booleans()):
            req["headers"]["origin"] = draw(
                st.sampled_from(["http://evil.example", "null", "http://127.0.0.1:1"])
            )
    return req


@dataclass
class Tally:
    requests: int = 0
    sequences: int = 0
    by_kind: dict[str, int] = field(default_factory=dict)
    by_status: dict[str, int] = field(default_factory=dict)
    injected: int = 0
    early_413: int = 0
    max_latency_s: float = 0.0
    n_failures: int = 0
    failures: list[str] = field(default_factory=list)


class Harness:
    """A server on loopback and the checks after each request and each sequence."""

    def __init__(self, backend: str = "point"):
        from teachbot.robots.arm.limits import ARM_TABLE
        from teachbot.robots.arm.server.app import ServerThread, create_app
        from teachbot.robots.arm.server.fake import FakeArm
        from teachbot.robots.arm.server.models import Limits

        if backend == "point":
            from teachbot.robots.point import SimPointRobot

            robot, low, high, dt, home = SimPointRobot(), np.full(2, -1.0), np.full(2, 1.0), 0.05, None
        else:
            from teachbot.robots.arm.model import HOME
            from teachbot.robots.arm.rest import sim_arm_backend

            robot, low, high, dt = sim_arm_backend(real=True)
            home = HOME
        lim = Limits(n=len(low), max_latency_s=0.005)  # injected latency kept short so the fuzz runs
        # the arm gets its table like every arm server (make_fake_arm, arm-reach-rest, serve-dynamixel)
        ws = None if backend == "point" else ARM_TABLE
        self.arm = FakeArm(robot, low, high, dt=dt, home=home, limits=lim, workspace=ws)
        self.low, self.high, self.backend = low, high, backend
        self.srv = ServerThread(create_app(self.arm)).__enter__()
        # generous: a 640x480 software render under a load of 30 can take seconds; a hang cannot
        self.client = httpx.Client(base_url=self.srv.url, timeout=60.0)
        self._take_lease()  # the fuzzer is the arm's commander (a fuzzed /lease/release gives it away)
        from teachbot.robots.arm.server.state import RENDER_SIZES

        for w, h in RENDER_SIZES:  # every cached renderer made before memory is measured
            self.client.get("/camera.jpg", params={"w": w, "h": h})
        self.ops = operations(self.client.get("/openapi.json").json())
        self.faults: dict[str, Any] = {}
        self.tally = Tally()
        self.warm_after, self.rss_warm = 1, rss_mb()

    def _take_lease(self) -> None:
        r = self.client.post("/lease", json={"client": "fuzz"})
        if r.status_code == 200:
            self.client.headers["X-Lease"] = r.json()["lease"]

    def close(self) -> None:
        self.client.close()
        self.srv.__exit__(None, None, None)
        self.arm.shutdown()

    def fail(self, what: str) -> None:
        """Record a failure and go on (a long fuzz counts them; the server keeps its state, so
        hypothesis could not replay a failing sequence faithfully anyway)."""
        self.tally.n_failures += 1
        if len(self.tally.failures) < 50:
            self.tally.failures.append(what[:600])

    def send(self, req: dict[str, Any]) -> None:
        t = self.tally
        t.requests += 1
        t.by_kind[req["kind"]] = t.by_kind.get(req["kind"], 0) + 1
        what = f"{req['method']} {req['path']} ({req['kind']}, body {str(req['content'])[:200]})"
        t0 = time.perf_counter()
        try:
            r = self.client.request(
                req["method"],
                req["path"],
                params=req.get("params"),
                content=req["content"],
                headers=req["headers"],
            )
            if r.status_code == 409 and '"reason"' in r.text:  # the fuzz released or lost our lease
                self._take_lease()
        except httpx.TransportError as e:
            if self.faults.get("drop_rate", 0) > 0 or self.faults.get("lose_rate", 0) > 0:
                t.injected += 1
            elif req["content"] is not None and len(req["content"]) > MAX_BODY:
                t.early_413 += 1  # refused before the body was read: the server closed the connection
            else:
                self.fail(f"{what}: transport error {e!r} with no drop fault")
            return
        t.max_latency_s = max(t.max_latency_s, time.perf_counter() - t0)
        t.by_status[str(r.status_code)] = t.by_status.get(str(r.status_code), 0) + 1
        if r.status_code >= 500:
            if r.status_code == 500 and r.text == '{"detail":"injected HTTP 500"}':
                t.injected += 1
                return
            self.fail(f"{what}: HTTP {r.status_code}: {r.text[:200]}")
        if req["path"] == "/admin/faults" and r.status_code == 200:
            self.faults = r.json()

    def end_sequence(self) -> None:
        """Faults off, then the e-stop must answer and leave the arm idle; no limit was ever left."""
        self.tally.sequences += 1
        if self.tally.sequences % 250 == 0:
            print(
                f"  {self.backend}: {self.tally.sequences} sequences, {self.tally.requests} requests",
                file=sys.stderr,
            )
        try:
            ok = self.client.post("/admin/faults", json={}).status_code == 200
            self.faults = {}
            r = self.client.post("/stop")
            if not (ok and r.status_code == 200 and r.json() == {"stopped": True}):
                self.fail(
                    f"after sequence {self.tally.sequences}: /stop answered {r.status_code} {r.text[:100]}"
                )
            st_ = self.client.get("/status").json()
        except httpx.HTTPError as e:
            self.fail(f"after sequence {self.tally.sequences}: /stop or /status failed: {e!r}")
            return
        if st_["moving"] is not False:
            self.fail(f"after sequence {self.tally.sequences}: still moving after /stop")
        if len(self.arm.recent) > 256 or not self.arm.worker.is_alive():
            self.fail(f"after sequence {self.tally.sequences}: ids {len(self.arm.recent)}, worker dead?")
        if st_["error"] is not None:  # an overload latched by a fuzzed fault: clear it for the next one
            self.client.post("/recover")
        if self.tally.sequences == self.warm_after:
            self.rss_warm = rss_mb()  # renderers, caches and pools exist by now; later growth is a leak


def summary(h: Harness, rss0: float, t0: float, c0: float, seed: int) -> dict[str, Any]:
    t, stats, rss = h.tally, dict(h.arm.stats), rss_mb()
    return {
        "requests": t.requests,
        "sequences": t.sequences,
        "by_kind": t.by_kind,
        "by_status": t.by_status,
        "injected_faults_seen": t.injected,
        "refused_before_reading_body": t.early_413,
        "max_latency_s": round(t.max_latency_s, 3),
        "n_failures": t.n_failures,
        "failures": t.failures,
        "server_stats": stats,
        "tick_violations": stats["tick_violations"],
        "state_excursions": stats["state_excursions"],
        "rss_growth_mb": round(rss - rss0, 1),
        "rss_growth_after_warmup_mb": round(rss - h.rss_warm, 1),
        "warmup_sequences": h.warm_after,
        "wall_s": round(time.perf_counter() - t0, 1),
        "cpu_s": round(time.process_time() - c0, 1),
        "seed": seed,
    }


def run(
    backend: str,
    sequences: int,
    seq_len: int,
    seed: int,
    tally_out: dict[str, Any],
    save: Any = None,
) -> None:
    """Fuzz ``sequences`` request sequences; ``save(partial)`` is called every 100 sequences (a long
    run that is stopped keeps its counts)."""
    h = Harness(backend)
    h.warm_after = max(1, min(sequences // 5, 200))
    rss0 = rss_mb()
    t0, c0 = time.perf_counter(), time.process_time()

    @hseed(seed)
    @settings(
        max_examples=sequences,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
        phases=[Phase.generate],  # the property records failures instead of raising: no shrinking
    )
    @given(st.data())
    def prop(data: Any) -> None:
        n = data.draw(st.integers(1, seq_len))
        for _ in range(n):
            h.send(data.draw(request(h.ops, h.low, h.high)))
        h.end_sequence()
        if save is not None and h.tally.sequences % 100 == 0:
            save({backend: summary(h, rss0, t0, c0, seed), "partial": True})

    try:
        prop()
    except Exception as e:  # noqa: BLE001 - an error of the harness itself is recorded, not hidden
        h.fail(f"{type(e).__name__}: {str(e)[:500]}")
    finally:
        tally_out[backend] = summary(h, rss0, t0, c0, seed)
        h.close()


def merge(files: list[Path]) -> dict[str, Any]:
    """One record of several runs (e.g. parallel processes with different seeds), with totals."""
    runs = []
    for f in files:
        d = json.loads(f.read_text())
        for b in ("point", "arm"):
            if b in d:
                runs.append({"backend": b, "partial": bool(d.get("partial")), **d[b]})
    tot: dict[str, Any] = {"runs": len(runs)}
    for k in ("requests", "sequences", "n_failures", "tick_violations", "state_excursions", "cpu_s"):
        tot[k] = round(sum(r[k] for r in runs), 1)
    for b in ("point", "arm"):
        tot[f"requests_{b}"] = sum(r["requests"] for r in runs if r["backend"] == b)
    by_kind: dict[str, int] = {}
    for r in runs:
        for k, v in r["by_kind"].items():
            by_kind[k] = by_kind.get(k, 0) + v
    tot["by_kind"] = by_kind
    exc = [r["server_stats"]["max_excursion"] for r in runs if "max_excursion" in r["server_stats"]]
    tot["max_excursion_rad"] = max(exc) if exc else None  # runs before the stat existed: not recorded
    tot["max_rss_growth_after_warmup_mb"] = max((r["rss_growth_after_warmup_mb"] for r in runs), default=0.0)
    return {"total": tot, "runs": runs}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--smoke", action="store_true", help="a few hundred requests; results not saved")
    p.add_argument("--requests", type=int, default=100_000, help="approximate total over all backends")
    p.add_argument("--backend", action="append", choices=["point", "arm"], help="default: point and arm")
    p.add_argument("--seq-len", type=int, default=20)
    p.add_argument("--seed", type=int, default=16)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--merge", type=Path, nargs="+", help="merge these result files into --out and exit")
    a = p.parse_args(argv)
    if a.merge:
        m = merge(a.merge)
        (a.out or RESULTS).write_text(json.dumps(m, indent=2) + "\n")
        print(json.dumps(m["total"], indent=1))
        return 0
    backends = a.backend or ["point", "arm"]
    total = 300 if a.smoke else a.requests
    out = a.out or (Path(tempfile.gettempdir()) / "fuzz_arm_server_smoke.json" if a.smoke else RESULTS)
    out.parent.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {"load_avg_start": os.getloadavg()}
    for b in backends:
        # mean sequence length is (1 + seq_len) / 2 requests, plus the 3-4 checks of end_sequence
        per = max(1, int(total / len(backends) / ((1 + a.seq_len) / 2)))
        run(
            b,
            per,
            a.seq_len,
            a.seed,
            res,
            save=lambda part: out.write_text(json.dumps(part, indent=2) + "\n"),
        )
        print(json.dumps({b: {k: v for k, v in res[b].items() if k != "server_stats"}}, indent=1), flush=True)
    res["load_avg_end"] = os.getloadavg()
    res["total_requests"] = sum(res[b]["requests"] for b in backends)
    out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"total fuzzed requests: {res['total_requests']}; saved {out}")
    bad = [
        b for b in backends if res[b]["n_failures"] or res[b]["tick_violations"] or res[b]["state_excursions"]
    ]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
