"""Issue 21: a local experiment's Ray starts its own instance on 127.0.0.1 only, usage stats off.

Checked from the running cluster itself: its node table (``ray.nodes()``), the cluster metadata the
head wrote into its GCS, and the TCP sockets its processes listen on (read from /proc).
"""

from __future__ import annotations

import os

import pytest

from cluster.procnet import descendants, listening

pytestmark = [
    pytest.mark.skipif(not os.path.isdir("/proc/net"), reason="reads sockets from Linux /proc"),
    pytest.mark.slow,  # starts a local Ray instance (tens of seconds)
]


def test_local_ray_binds_and_advertises_loopback_only(monkeypatch):
    import ray

    from teachbot.experiments.runner import cluster_info, init_ray

    # a cluster "found" on the machine must not be joined: before the fix, ray.init() read
    # RAY_ADDRESS and failed with ConnectionError (or num_cpus ValueError on a live one)
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")
    monkeypatch.delenv("RAY_USAGE_STATS_ENABLED", raising=False)
    if ray.is_initialized():
        ray.shutdown()
    init_ray(None, 1)
    try:

        @ray.remote(num_cpus=1)
        def where() -> tuple[str, bool]:
            from ray._common.usage import usage_lib

            return ray.util.get_node_ip_address(), usage_lib.usage_stats_enabled()

        worker_ip, worker_usage = ray.get(where.remote())
        info = cluster_info()
        socks = listening(descendants(os.getpid()))
    finally:
        ray.shutdown()
    assert [n["node_ip"] for n in info["nodes"]] == ["127.0.0.1"]
    assert info["nodes"][0]["node_name"] == "127.0.0.1"
    assert info["gcs_address"].startswith("127.0.0.1:")
    assert worker_ip == "127.0.0.1"
    assert info["usage_stats_enabled"] is False and worker_usage is False
    # gcs_server, raylet, object manager, agents and the worker: several listeners, all loopback
    assert len(socks) >= 3, socks
    assert {a for a, _ in socks} == {"127.0.0.1"}, sorted(socks)
    # the env switch used to keep Ray on loopback is restored for the rest of the process
    from ray._private import ray_constants

    assert ray_constants.ENABLE_RAY_CLUSTER is True
