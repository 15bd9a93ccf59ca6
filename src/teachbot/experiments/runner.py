"""Run a registered experiment over N seeds in parallel on Ray and write one aggregated report.

Without ``address`` the runner always starts its own Ray instance (``address="local"``: it never
joins a cluster it happens to find) whose services bind and advertise 127.0.0.1 only, with
usage statistics off — see :func:`local_ray`. ``address`` joins an existing cluster (see
docs/reference/cli.md, "Experiments on a cluster"); the cluster's node table is saved as
``cluster.json`` beside the report.
Each seed's :class:`SeedResult` is saved as ``seeds/<seed>/result.json`` as soon as it finishes,
so a crash loses at most the seeds still running, and ``teachbot report`` can re-aggregate.
``resume=True`` (``teachbot experiment … --resume``) continues such a run in the same ``out``: the
same experiment, options and quick flag (checked against ``experiment.json``), seeds whose
``result.json`` is there are kept as they are, the others run (``--seeds`` may be larger than
before, to add seeds); an unfinished seed's folder is moved to ``unfinished/<seed>-<time>`` first,
never deleted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from teachbot.experiments.base import Experiment
from teachbot.experiments.summary import result_from_dict, write_experiment_report  # noqa: F401 (re-exported)
from teachbot.extras import require
from teachbot.io import atomic_write_json
from teachbot.registry import get


def _run_one(name: str, options: dict[str, Any], seed: int, out_dir: str, quick: bool) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)  # one core per seed; parallelism comes from Ray
    exp: Experiment = get("experiment", name).factory(**options)
    d = Path(out_dir) / "seeds" / str(seed)
    d.mkdir(parents=True, exist_ok=True)
    t0, c0 = time.perf_counter(), time.process_time()
    res = exp.run_seed(seed, d, quick)
    out = dataclasses.asdict(res)
    out["seed"] = seed
    out["seconds"] = time.perf_counter() - t0
    # CPU of this process (all its threads) for the seed: with one torch thread per seed, what one
    # unloaded core would need; wall time above grows with the machine's load, this does not
    out["cpu_seconds"] = time.process_time() - c0
    atomic_write_json(d / "result.json", out)
    return out


LOOPBACK = "127.0.0.1"


def _is_loopback(host: str) -> bool:
    return host == "localhost" or host.startswith("127.") or host == "::1"


@contextlib.contextmanager
def _loopback_node_ip() -> Iterator[None]:
    """Let Ray keep 127.0.0.1 as this node's address while ``ray.init`` runs.

    Departure from Ray's default: on Linux Ray replaces a loopback node address by the host's
    network address (``services.resolve_ip_for_localhost``; ray-project/ray#26293), so its raylet,
    object manager and GCS listen on the LAN. Ray's own switch for the loopback behaviour it uses
    on macOS/Windows is ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``; it is read when ``ray`` is first
    imported, so the parsed constant is set too. The processes started inside inherit the
    variable; both are restored afterwards.
    """
    from ray._private import ray_constants

    var = ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR
    old_env, old_const = os.environ.get(var), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[var] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = old_const
        if old_env is None:
            os.environ.pop(var, None)
        else:
            os.environ[var] = old_env


def _worker_env() -> dict[str, str]:
    src = str(Path(__file__).resolve().parents[2])
    return {
        "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa"),
        "RAY_USAGE_STATS_ENABLED": "0",
    }


def init_ray(address: str | None, num_cpus: int) -> None:
    """Start a private loopback-only Ray instance (``address=None``) or join the cluster at ``address``.

    A local instance gets ``num_cpus`` CPUs, no dashboard and no usage statistics. For a cluster,
    ``address`` is its GCS ``host:port``; a loopback host keeps its loopback address (see
    :func:`_loopback_node_ip`). Usage statistics of a cluster are the head's setting
    (``RAY_USAGE_STATS_ENABLED=0 ray start --head …``); this process never reports any.
    """
    import ray

    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    # Ray renices its workers by +15 (raylet's worker_niceness): on a busy machine the seeds then
    # starve behind everything else. Workers keep the driver's priority (``nice -n 5 teachbot …``
    # still lowers them); a user's own RAY_worker_niceness wins.
    os.environ.setdefault("RAY_worker_niceness", "0")
    common: dict[str, Any] = dict(
        log_to_driver=False, runtime_env={"env_vars": _worker_env()}, logging_level=logging.ERROR
    )
    if address is None:
        with _loopback_node_ip():
            ray.init(
                address="local",
                num_cpus=num_cpus,
                _node_ip_address=LOOPBACK,
                include_dashboard=False,
                dashboard_host=LOOPBACK,
                **common,
            )
        return
    # Ray authenticates to a cluster with its token (RAY_AUTH_TOKEN, RAY_AUTH_TOKEN_PATH or
    # ~/.ray/auth_token) only when it found the cluster itself; with an explicit address it needs
    # RAY_AUTH_MODE=token. Turn that on when a token is at hand, as Ray does for a found cluster.
    from ray._private.authentication.authentication_token_setup import (
        maybe_enable_token_auth_if_token_available,
    )

    maybe_enable_token_auth_if_token_available(warn_if_disabled=False)
    host = address.rsplit(":", 1)[0].removeprefix("ray://").strip("[]")
    ctx = _loopback_node_ip() if _is_loopback(host) else contextlib.nullcontext()
    with ctx:
        ray.init(address=address, **common)


def cluster_info() -> dict[str, Any]:
    """The connected cluster's node table (addresses, ports, CPUs) and its usage-statistics state."""
    import ray
    from ray._common.usage import usage_lib

    nodes = [
        {
            "node_ip": n["NodeManagerAddress"],
            "node_name": n["NodeName"],
            "ports": {
                k: n[k] for k in ("NodeManagerPort", "ObjectManagerPort", "MetricsExportPort") if k in n
            },
            "cpus": n["Resources"].get("CPU", 0.0),
            "alive": n["Alive"],
        }
        for n in ray.nodes()
    ]
    worker: Any = ray._private.worker.global_worker  # private API: gcs_client is set at connect time
    gcs = worker.gcs_client
    meta = usage_lib.get_cluster_metadata(gcs)
    return {
        "gcs_address": ray.get_runtime_context().gcs_address,
        "nodes": nodes,
        # the head records git_commit/os/session start in the cluster metadata only when usage
        # statistics are enabled (ray/_common/usage/usage_lib.py, _generate_cluster_metadata)
        "usage_stats_enabled": "session_start_timestamp_ms" in meta,
        "ray_version": meta.get("ray_version"),
    }


def _resume_state(
    out: Path, name: str, quick: bool, options: dict[str, Any], first_seed: int, seeds: int
) -> set[int]:
    """Check that ``out`` holds this experiment's earlier run; the seeds (in this run's range) it
    finished. Unfinished seed folders of the range are moved to ``out/unfinished/``."""
    import json

    from teachbot.rundir import RunDirError

    meta_p = out / "experiment.json"
    if not meta_p.is_file():
        raise RunDirError(f"--resume {str(out)!r}: no experiment.json there (nothing to resume)")
    try:
        meta = json.loads(meta_p.read_text())
    except ValueError as e:
        raise RunDirError(f"--resume {str(out)!r}: experiment.json is not valid JSON: {e}") from None
    want = {"name": name, "quick": quick, "options": options, "first_seed": first_seed}
    # JSON round trip: what experiment.json holds is what the options look like once written
    for k, v in json.loads(json.dumps(want)).items():
        if meta.get(k) != v:
            raise RunDirError(
                f"--resume {str(out)!r}: {k} was {meta.get(k)!r} in that run, now {v!r}; resume with the "
                "same experiment, options, --quick and --first-seed (or use another --out)"
            )
    if seeds < int(meta.get("seeds", 0)):
        raise RunDirError(
            f"--resume {str(out)!r}: --seeds {seeds} is fewer than the run's {meta.get('seeds')}; "
            "resume with at least as many"
        )
    done: set[int] = set()
    stamp = time.strftime("%Y%m%dT%H%M%S")
    for s in range(first_seed, first_seed + seeds):
        d = out / "seeds" / str(s)
        if not d.exists():
            continue
        try:
            r = json.loads((d / "result.json").read_text())
            ok = isinstance(r, dict) and r.get("seed") == s and "scalars" in r
        except (OSError, ValueError):
            ok = False
        if ok:
            done.add(s)
            continue
        dest = out / "unfinished" / f"{s}-{stamp}"
        dest.parent.mkdir(exist_ok=True)
        os.rename(d, dest)  # kept for whoever wants to look; the seed runs again from scratch
        logging.getLogger(__name__).warning("seed %d had not finished: its folder moved to %s", s, dest)
    return done


def run_experiment(
    name: str,
    seeds: int,
    workers: int,
    out: str | Path,
    quick: bool = False,
    address: str | None = None,
    options: dict[str, Any] | None = None,
    first_seed: int = 0,
    progress: bool = True,
    force: bool = False,
    resume: bool = False,
) -> Path:
    from tqdm import tqdm

    from teachbot.rundir import RunDirError, check_experiment_out

    options = options or {}
    # an unknown name or a misspelt/out-of-range option: fail here, once, before Ray starts
    get("experiment", name).factory(**options)
    if resume and force:
        raise RunDirError("--resume keeps an earlier run's seeds and --force removes them: choose one")
    done: set[int] = set()
    if resume:
        done = _resume_state(Path(out), name, quick, options, first_seed, seeds)
    else:
        # an earlier run's seeds in ``out`` would mix into the report (``force`` removes only them)
        check_experiment_out(out, force=force)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(
        out / "experiment.json",
        {
            "name": name,
            "seeds": seeds,
            "workers": workers,
            "quick": quick,
            "options": options,
            "first_seed": first_seed,
        },
    )
    seed_list = [s for s in range(first_seed, first_seed + seeds) if s not in done]
    total = len(seed_list) + len(done)
    if done:
        logging.getLogger(__name__).warning(
            "resuming %s: %d of %d seeds already finished, %d to run", out, len(done), total, len(seed_list)
        )
    if not seed_list:
        pass
    elif workers <= 1 and address is None:
        it = (_run_one(name, options, s, str(out), quick) for s in seed_list)
        for _ in tqdm(it, total=total, initial=len(done), disable=not progress, desc=name, unit="seed"):
            pass
    else:
        ray = require("ray", "seeds in parallel (--workers > 1) or on a cluster (--address)")
        started_here = not ray.is_initialized()
        if started_here:
            init_ray(address, workers)
        try:
            atomic_write_json(out / "cluster.json", cluster_info())
            remote = ray.remote(num_cpus=1)(_run_one)
            pending = [remote.remote(name, options, s, str(out), quick) for s in seed_list]
            with tqdm(total=total, initial=len(done), disable=not progress, desc=name, unit="seed") as bar:
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    ray.get(done)  # re-raise a worker's error here, with its traceback
                    bar.update(len(done))
        finally:
            if started_here:
                ray.shutdown()
    return write_experiment_report(out)
