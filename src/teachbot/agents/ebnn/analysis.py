"""What a learned Q controller attends to, and how its test episodes end (Lifelong Learning Perspective, §IV mechanism).

The paper's explanation of EBNN's obstacle result (§IV, Fig. 7): the action models' slopes make the
controller depend on the marker (camera) features and ignore the sonar changes that obstacles
cause, so a controller trained without obstacles still steers at the marker when one is in the way.
Three measurements test that on the simulated robot:

* :func:`attention`: the mean |∂Q(s, a*)/∂s| of the greedy action per sensor group (24 sonars,
  10 laser values, 12 camera values), summed over the group and per sensor;
* :func:`greedy_outcomes`: greedy test episodes in a :class:`~teachbot.envs.nav.world.NavBatch`,
  each ending as ``success``, ``lost`` (marker out of view, -100) or ``cut`` (25-action limit, a
  dead-lock), with the visited percepts; beside each percept, the percept the robot would have
  had at the same pose with the obstacles removed;
* ``invariance``: the fraction of those states where the greedy action is the same with and without
  the obstacles' effect on the percept (1: the obstacles' sonar/laser change is ignored).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from teachbot.envs.nav.world import N_CAMERA, N_LASER, N_SONAR, TURN_DEG, NavBatch

GROUPS: dict[str, slice] = {
    "sonar": slice(0, N_SONAR),
    "laser": slice(N_SONAR, N_SONAR + N_LASER),
    "camera": slice(N_SONAR + N_LASER, N_SONAR + N_LASER + N_CAMERA),
}


def steer_policy(batch: NavBatch, gain: float = 0.8) -> np.ndarray:
    """The bearing-steering reference: the action whose turn is nearest ``gain`` x the true bearing."""
    br, _, _ = batch.bearing()
    return np.argmin(np.abs(np.deg2rad(TURN_DEG)[None] - gain * br[:, None]), 1)


def camera_steer_policy(obs: np.ndarray, batch: NavBatch, gain: float = 0.8) -> np.ndarray:
    """A reference that sees only the percept: steer by the bearing the 12 camera values code
    (their weighted mean), straight on while the camera sees nothing (the marker hidden)."""
    cam = np.asarray(obs)[:, N_SONAR + N_LASER :]
    total = cam.sum(1)
    br = (cam * batch.cam_centres[None]).sum(1) / np.maximum(total, 1e-9)
    a = np.argmin(np.abs(np.deg2rad(TURN_DEG)[None] - gain * br[:, None]), 1)
    return np.where(total > 1e-6, a, int(np.flatnonzero(TURN_DEG == 0.0)[0]))


def attention(q: Any, obs: np.ndarray) -> dict[str, float]:
    """Mean over states of |∂Q(s, a*)/∂s| (env units) per group: ``<group>`` summed over the group's
    sensors, ``<group>_per_sensor`` averaged over them. ``q`` is a ``PerActionMLP`` of Q / 100."""
    x = torch.as_tensor(np.asarray(obs, np.float32)).to(q.w1.device)
    with torch.no_grad():
        a = q.all(x)[..., 0].argmax(-1)
        _, g = q.taken_with_input_grad(x, a)
    g = g.abs().cpu().numpy() * 100.0
    out: dict[str, float] = {}
    for name, sl in GROUPS.items():
        out[name] = float(g[:, sl].sum(1).mean())
        out[f"{name}_per_sensor"] = float(g[:, sl].mean())
    return out


def greedy_outcomes(
    policy: Callable[[np.ndarray, NavBatch], np.ndarray], batch: NavBatch, seeds: list[int]
) -> dict[str, Any]:
    """Run ``policy(obs, batch)`` greedily on all robots of ``batch`` from ``seeds``.

    Returns the outcome fractions, the percepts of every live step (``obs``), the same poses'
    obstacle-free percepts (``obs_free``) and whether an obstacle changed the percept (``near``).
    """
    n = batch.n
    obs = batch.reset(seeds=seeds)
    done = np.zeros(n, bool)
    outcome = np.full(n, "cut", dtype=object)
    seen, free = [], []
    boxes = batch.obstacles.copy()
    for _ in range(batch.max_steps):
        live = ~done
        batch.obstacles[:] = -10.0  # park the obstacles: what the robot would sense without them
        free.append(batch.observe()[live])
        batch.obstacles[:] = boxes
        seen.append(obs[live])
        obs, _, term, trunc, info = batch.step(policy(obs, batch))
        new = live & (term | trunc)
        outcome[new & info["is_success"]] = "success"
        outcome[new & info["lost"]] = "lost"
        done |= term | trunc
        if done.all():
            break
    o, f = np.concatenate(seen), np.concatenate(free)
    return {
        **{k: float(np.mean(outcome == k)) for k in ("success", "lost", "cut")},
        "obs": o,
        "obs_free": f,
        "near": np.abs(o[:, : N_SONAR + N_LASER] - f[:, : N_SONAR + N_LASER]).max(1) > 0.05,
    }


def q_policy(q_values: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray, NavBatch], np.ndarray]:
    return lambda obs, batch: q_values(obs).argmax(-1)


def diagnose(agent: Any, n: int, seed_of: Callable[[int], int], **env: Any) -> dict[str, float]:
    """Outcomes with obstacles, attention with/without obstacles, and obstacle invariance of ``agent``."""
    res = greedy_outcomes(q_policy(agent.q_values), NavBatch(n, **env), [seed_of(i) for i in range(n)])
    near = res["near"]
    out = {k: res[k] for k in ("success", "lost", "cut")}
    if near.any():
        a_with = agent.q_values(res["obs"][near]).argmax(-1)
        a_free = agent.q_values(res["obs_free"][near]).argmax(-1)
        out["invariance"] = float(np.mean(a_with == a_free))
        for k, v in attention(agent.q, res["obs"][near]).items():
            out[f"att_obstacle_{k}"] = v
    for k, v in attention(agent.q, res["obs"][~near] if (~near).any() else res["obs"]).items():
        out[f"att_free_{k}"] = v
    return out


def attention_figure(results: list[Any], conditions: tuple[str, ...], path: Any) -> None:
    """Bars: mean |∂Q/∂s| per sensor of each group, near obstacles and away, per condition (± 95 % CI)."""
    import matplotlib.pyplot as plt

    from teachbot.plots import savefig
    from teachbot.stats import mean_ci

    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    colours = {"ebnn": "tab:blue", "qlambda": "tab:orange", "ebnn-own": "tab:green"}
    bars = [(w, g) for w in ("obstacle", "free") for g in GROUPS]
    width = 0.8 / len(conditions)
    for j, c in enumerate(conditions):
        vals = [[r.scalars[c].get(f"att_{w}_{g}_per_sensor", np.nan) for r in results] for w, g in bars]
        mu, h = mean_ci(np.array(vals).T, axis=0)
        x = np.arange(len(bars)) + (j - (len(conditions) - 1) / 2) * width
        ax.bar(x, mu, width, yerr=h, capsize=3, label=c, color=colours.get(c, f"C{j}"))
    ax.set_xticks(
        np.arange(len(bars)),
        [f"{g}\n({'near obstacle' if w == 'obstacle' else 'no obstacle'})" for w, g in bars],
        fontsize=8,
    )
    ax.set_xlabel("sensor group (near an obstacle / with none in the percept)")
    ax.set_ylabel("mean |dQ(s, a*)/ds| per sensor")
    ax.set_title("What the greedy Q attends to (static marker, tested with one obstacle)")
    ax.legend()
    savefig(fig, path)


def model_slope_summary(
    models: Any, obs: np.ndarray, act: np.ndarray, next_obs: np.ndarray
) -> dict[str, float]:
    """What the action models' slopes ∂M(s, a)/∂s look like (the paper's Fig. 5) on transitions.

    Over the given (s, a, s') (data the models did not see): ``sonar_diag`` the mean diagonal entry
    of the 24 x 24 sonar block, ``sonar_diag_pos`` the fraction of those entries > 0,
    ``sonar_diag_dominance`` mean |diagonal| / mean |off-diagonal| of that block, ``eff_rank`` the
    entropy effective rank exp(H(σ / Σσ)) of the full 46 x 46 ∂M/∂s and ``rank_1pct`` the number of
    its singular values above 1 % of the largest (both means over transitions), ``rmse`` the RMS
    error of the predicted next percept. ``straight_*``: the same diagonal numbers for the
    straight-ahead action only (no turn: its true sonar slopes lie on the main diagonal; a turn
    shifts them by the turn over the 15 ° sonar spacing).
    """
    from teachbot.agents.ebnn import core

    s = torch.as_tensor(np.asarray(obs, np.float32))
    a = torch.as_tensor(np.asarray(act)).long()
    sn = torch.as_tensor(np.asarray(next_obs, np.float32))
    jac, _ = core.model_jacobians(models.net, s, a, models.form)
    block = jac[:, :N_SONAR, :N_SONAR]
    diag = torch.diagonal(block, dim1=1, dim2=2)
    off = block.abs().sum((1, 2)) - diag.abs().sum(1)
    sv = torch.linalg.svdvals(jac)
    p = sv / sv.sum(1, keepdim=True)
    eff = torch.exp(-(p * torch.log(p.clamp(min=1e-30))).sum(1))
    out = {
        "sonar_diag": float(diag.mean()),
        "sonar_diag_pos": float((diag > 0).float().mean()),
        "sonar_diag_dominance": float(diag.abs().mean() / (off / (N_SONAR * (N_SONAR - 1))).mean()),
        "eff_rank": float(eff.mean()),
        "rank_1pct": float((sv > 0.01 * sv[:, :1]).sum(1).float().mean()),
        "rmse": float(models.rms_error(s, a, sn).mean()),
    }
    straight = torch.as_tensor(np.asarray(TURN_DEG) == 0)[a]
    if straight.any():
        d = diag[straight]
        out["straight_sonar_diag"] = float(d.mean())
        out["straight_sonar_diag_pos"] = float((d > 0).float().mean())
    return out
