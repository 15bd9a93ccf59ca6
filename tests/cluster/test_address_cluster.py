"""Issue 21: ``teachbot experiment --address`` against a real multi-process Ray cluster.

The test starts ``ray start --head --block`` on 127.0.0.1 (chosen free ports, its own temp dir, 2
CPUs, so two worker processes run seeds side by side), runs ``teachbot experiment trivial
--address`` through it as a separate driver process, checks the report and the cluster's node
table, and stops the cluster by the PID it started (never a global ``ray stop``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from cluster.procnet import descendants, listening

pytestmark = [
    pytest.mark.cluster,
    pytest.mark.slow,
    pytest.mark.skipif(not os.path.isdir("/proc/net"), reason="reads sockets from Linux /proc"),
]


def _killpg(pgid: int) -> None:
    """SIGKILL the process group the test's ``ray start`` leads (start_new_session=True)."""
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _clean_env() -> dict[str, str]:
    """This process's environment without the RAY_*/TUNE_* variables an earlier in-process Ray or
    Tune run left behind (RAY_AUTH_MODE, RAY_CLIENT_MODE, ...): the cluster and the driver start
    as a user's shell would start them."""
    return {k: v for k, v in os.environ.items() if not k.startswith(("RAY_", "TUNE_"))}


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _wait_for_head(log: Path, proc: subprocess.Popen, timeout: float) -> None:
    """Until ``ray start`` says the runtime started: the GCS is up *and* the head's raylet has
    registered (a driver that connects before that finds no node to attach to)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError(f"ray start exited with {proc.returncode}: {log.read_text()[-2000:]}")
        if "Ray runtime started" in log.read_text():
            return
        time.sleep(0.5)
    raise TimeoutError(f"ray start --head not up after {timeout} s: {log.read_text()[-2000:]}")


@pytest.fixture
def loopback_cluster():
    ray_bin = Path(sys.executable).with_name("ray")
    gcs, nm, om, agent, metrics, renv, agrpc, client, dash = _free_ports(9)
    # a short temp dir: Ray's unix socket paths must stay under ~107 characters
    tmp = tempfile.mkdtemp(prefix="tbray", dir="/tmp")
    env = dict(_clean_env(), RAY_USAGE_STATS_ENABLED="0", RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0")
    cmd = [str(ray_bin), "start", "--head", "--block", "--node-ip-address=127.0.0.1"]
    cmd += [f"--port={gcs}", f"--node-manager-port={nm}", f"--object-manager-port={om}"]
    cmd += [f"--dashboard-agent-listen-port={agent}", f"--metrics-export-port={metrics}"]
    cmd += [f"--runtime-env-agent-port={renv}", f"--dashboard-agent-grpc-port={agrpc}"]
    cmd += [f"--ray-client-server-port={client}", f"--dashboard-port={dash}", "--include-dashboard=false"]
    cmd += ["--num-cpus=2", f"--temp-dir={tmp}"]
    log = open(Path(tmp) / "head.log", "w")  # noqa: SIM115 (closed in the teardown)
    head = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        try:
            _wait_for_head(Path(tmp) / "head.log", head, timeout=180)
        except RuntimeError as exc:
            # Ray gives the raylet a hard-coded 30 s to register (ray/_private/node.py); on a machine
            # loaded far beyond its cores that can pass: one more start, on the same ports
            if "timed out during startup" not in str(exc):
                raise
            _killpg(head.pid)  # what the failed start left (its own process group)
            log.truncate(0)
            head = subprocess.Popen(
                cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
            _wait_for_head(Path(tmp) / "head.log", head, timeout=180)
        yield f"127.0.0.1:{gcs}", head, tmp
    finally:
        tree = descendants(head.pid)
        head.send_signal(signal.SIGTERM)  # `ray start --block` stops its processes on SIGTERM
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
        time.sleep(1)
        for pid in tree - {head.pid}:  # anything it left behind, by the PIDs it started
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        _killpg(head.pid)
        log.close()
        shutil.rmtree(tmp, ignore_errors=True)


def test_experiment_through_loopback_cluster(loopback_cluster, tmp_path):
    address, head, tmp = loopback_cluster
    socks = listening(descendants(head.pid))
    assert socks and {a for a, _ in socks} == {"127.0.0.1"}, sorted(socks)
    out = tmp_path / "exp"
    cmd = [sys.executable, "-m", "teachbot.cli", "experiment", "trivial", "--seeds", "4", "--quick"]
    cmd += ["--address", address, "--out", str(out)]
    env = _clean_env()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=400, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert sorted(p.parent.name for p in out.glob("seeds/*/result.json")) == ["0", "1", "2", "3"]
    cluster = json.loads((out / "cluster.json").read_text())
    assert cluster["gcs_address"] == address
    assert [(n["node_ip"], n["cpus"]) for n in cluster["nodes"]] == [("127.0.0.1", 2.0)]
    assert cluster["usage_stats_enabled"] is False
    summary = json.loads((out / "summary.json").read_text())
    # the same known values as the local-Ray test: greedy reaches the goal, a random walk rarely
    assert summary["scalars"]["greedy"]["success_rate"]["mean"] > 0.9
    assert summary["scalars"]["random"]["success_rate"]["mean"] < 0.3
    assert "report.md" in r.stdout and (out / "report.md").is_file()
