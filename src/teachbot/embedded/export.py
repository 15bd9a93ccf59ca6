"""Export a trained grasper Q-network (Robotic Grasper using Raspberry Pi) to the numpy-only weights file that ``qpolicy`` reads.

    python -m teachbot.embedded.export runs/grasp-grid-idk-dqn-s0 idk_policy.npz [float16|float32]

Sources: an :class:`~teachbot.agents.idk_dqn.agent.IdkDQN` agent (``export_agent``), its
``state_dict()`` / a Trainer checkpoint (``export_state``), or raw arrays (``export_npz``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from teachbot.embedded.qpolicy import FORMAT
from teachbot.io import atomic_write


def export_npz(
    path: str | Path,
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    grid: int,
    idk: int = 7,
    n_greedy: int = 8,
    dtype: str = "float16",
    heads: int = 1,
    idk_agree: float = 0.6,
    idk_spread: float = 0.0,
) -> Path:
    """Write W1..W3 ((in, out) layout), b1..b3 and meta as an uncompressed, pickle-free ``.npz``.

    ``heads`` > 1: the last layer stacks that many heads (the ``idk_rule="heads"`` agent), and a
    ``heads`` array [K, idk_agree, idk_spread] tells :class:`~teachbot.embedded.qpolicy.QPolicy` to
    say "I don't know" where they disagree.
    """
    if dtype not in ("float16", "float32"):
        raise ValueError(f"dtype={dtype!r}: float16 or float32")
    arrays: dict[str, np.ndarray] = {}
    for k, (w, b) in enumerate(zip(weights, biases), start=1):
        arrays[f"W{k}"] = np.asarray(w, np.float32).astype(dtype)
        arrays[f"b{k}"] = np.asarray(b, np.float32).astype(dtype)
    n_actions = int(np.asarray(weights[-1]).shape[1]) // heads
    if heads > 1:
        arrays["heads"] = np.array([heads, idk_agree, idk_spread], np.float64)
    arrays["meta"] = np.array([FORMAT, grid, n_actions, idk, n_greedy], np.int64)
    return atomic_write(path, lambda f: np.savez(f, **arrays))  # type: ignore[arg-type]


def export_state(
    state: dict[str, Any], path: str | Path, grid: int | None = None, dtype: str = "float16"
) -> Path:
    """From an ``IdkDQN.state_dict()`` (``q`` holds nn.Linear-layout tensors: weight (out, in))."""
    q = state["q"]
    weights = [np.asarray(q[f"l{k}.weight"].detach().cpu().numpy()).T for k in (1, 2, 3)]
    biases = [np.asarray(q[f"l{k}.bias"].detach().cpu().numpy()) for k in (1, 2, 3)]
    n_in = weights[0].shape[0]
    g = grid if grid is not None else int(round(np.sqrt(n_in)))
    if g * g != n_in:
        raise ValueError(f"network has {n_in} inputs: not an N x N image (grid={grid})")
    heads = int(state.get("heads", 1))
    n_greedy = 8 if state.get("mode", "idk") == "idk" and heads == 1 else 7
    rule = list(state.get("idk_rule") or [0.6, 0.0])
    return export_npz(
        path,
        weights,
        biases,
        g,
        n_greedy=n_greedy,
        dtype=dtype,
        heads=heads,
        idk_agree=float(rule[0]),
        idk_spread=float(rule[1]),
    )


def export_agent(agent: Any, path: str | Path, grid: int | None = None, dtype: str = "float16") -> Path:
    """From a live agent (its numpy weights, no torch round trip)."""
    n_in = agent.q.W[0].shape[0]
    g = grid if grid is not None else int(round(np.sqrt(n_in)))
    c = agent.cfg
    return export_npz(
        path,
        agent.q.W,
        agent.q.b,
        g,
        n_greedy=agent.n_greedy,
        dtype=dtype,
        heads=agent.n_heads,
        idk_agree=c.idk_agree,
        idk_spread=c.idk_spread,
    )


def export_checkpoint(run_dir: str | Path, path: str | Path, dtype: str = "float16") -> Path:
    """From a Trainer run directory's ``checkpoint.pt`` (weights-only load)."""
    from teachbot.io import load_torch
    from teachbot.rundir import RunDir

    ck = load_torch(RunDir(run_dir, create=False).checkpoint_path)
    return export_state(ck["agent"], path, dtype=dtype)


if __name__ == "__main__":
    import sys

    if len(sys.argv) not in (3, 4):
        print("usage: python -m teachbot.embedded.export RUN_DIR OUT.npz [float16|float32]", file=sys.stderr)
        raise SystemExit(2)
    out = export_checkpoint(sys.argv[1], sys.argv[2], *(sys.argv[3:4] or ["float16"]))
    print(f"wrote {out} ({out.stat().st_size} bytes)")
