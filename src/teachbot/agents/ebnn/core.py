"""The maths of the Lifelong Learning Perspective paper: λ-return targets (Eq. 2), EBNN slopes (Eq. 3), LOB* weights, Tangent-Prop fit.

Episodes are held padded, batched over episodes, so every function here is one loop over time
(at most ``max_episode_steps`` iterations) of batched tensor ops, never a loop over episodes:

    obs, next_obs (E, T, D)   act (E, T) long   reward (E, T)   mask (E, T) bool (valid steps)
    length (E,) long          terminated (E,) bool (False: the episode was cut by the time limit)

Q values are in the env's reward units (±100); networks learn them scaled by ``Q_SCALE``.
"""

from __future__ import annotations

import torch
from torch.func import jacrev, vmap

from teachbot.agents.ebnn.nets import PerActionMLP

Q_SCALE = 100.0  # nets fit Q / 100 and slopes / 100: targets of ±100 would saturate tanh nets


def lambda_targets(
    reward: torch.Tensor,
    q_next_max: torch.Tensor,
    mask: torch.Tensor,
    length: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """Eq. (2), replayed backwards over each episode. Returns (E, T) targets (0 where masked).

    Q_tgt(s_t, a_t) = r_T                                          t = T (final action, terminal)
                    = r_t + γ [(1-λ) max_a Q(s_{t+1}, a) + λ Q_tgt(s_{t+1}, a_{t+1})]   otherwise

    ``q_next_max[e, t]`` = max_a Q(s_{t+1}, a). The paper's rewards arrive only at the end, so r_t
    = 0 before T; we add r_t for generality. Departure: an episode cut by the time limit has no
    final reward, so its last target bootstraps, r_T + γ max_a Q(s_{T+1}, a).
    """
    E, T = reward.shape
    tgt = torch.zeros(E, T, dtype=reward.dtype, device=reward.device)
    # Q_tgt(s_{t+1}, a_{t+1}) of the step after t
    nxt = torch.zeros(E, dtype=reward.dtype, device=reward.device)
    for t in range(T - 1, -1, -1):
        last = length - 1 == t
        boot = torch.where(terminated, torch.zeros_like(nxt), gamma * q_next_max[:, t])
        mid = reward[:, t] + gamma * ((1 - lam) * q_next_max[:, t] + lam * nxt)
        cur = torch.where(last, reward[:, t] + boot, mid)
        cur = torch.where(mask[:, t], cur, torch.zeros_like(cur))
        tgt[:, t] = cur
        nxt = cur
    return tgt


def lob_weights(
    delta: torch.Tensor,
    mask: torch.Tensor,
    length: torch.Tensor,
    delta_max: float,
    include_final: bool = False,
) -> torch.Tensor:
    """LOB*: α_t = Π_{τ=t}^{T-1} (1 - δ_τ / δ_max), δ = model RMS error at (s_τ, a_τ). (E, T).

    The product runs over the transition models the slope at t was chained through (t .. T-1);
    α_T = 1 (the empty product). δ is clipped to δ_max so every factor lies in [0, 1].
    ``include_final`` (not in the paper) extends the product to τ = T, so the final slope, which
    comes from the model at (s_T, a_T), is discounted by that model's error too.
    """
    E, T = delta.shape
    steps = torch.arange(T, device=delta.device)[None, :]
    f = 1.0 - torch.clamp(delta / delta_max, 0.0, 1.0)
    last = length if include_final else length - 1
    f = torch.where((steps < last[:, None]) & mask, f, torch.ones_like(f))
    alpha = torch.flip(torch.cumprod(torch.flip(f, [1]), 1), [1])
    return torch.where(mask, alpha, torch.zeros_like(alpha))


def model_jacobians(
    models: PerActionMLP, s: torch.Tensor, a: torch.Tensor, form: str = "residual"
) -> tuple[torch.Tensor, torch.Tensor]:
    """Jacobians of the action models at (s, a), batched with torch.func.vmap(jacrev).

    s (B, D), a (B,). Returns (∂M(s, a)/∂s (B, D, D), ∂r(M(s, a))/∂s (B, D)) in env units.
    ``form`` (see models.py): ``"direct"``, the net's output is s', so ∂M/∂s is the net's own
    Jacobian; ``"residual"``, it predicts s' = s + Δ(s), so ∂M/∂s = I + ∂Δ/∂s.
    """
    D = s.shape[1]

    def f(x: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return models.one(x, act)

    with torch.no_grad():
        J = vmap(jacrev(f))(s, a)  # (B, D + 1, D)
    jm = J[:, :D] + torch.eye(D, device=s.device)[None] if form == "residual" else J[:, :D]
    return jm, J[:, D] * Q_SCALE


def q_input_grads(q: PerActionMLP, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    """∂Q(s, a)/∂s for a batch (B, D), (B,), in env units, with torch.func.vmap(jacrev)."""

    def f(x: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return q.one(x, act)[0]

    with torch.no_grad():
        return vmap(jacrev(f))(s, a) * Q_SCALE


def ebnn_slopes(
    q: PerActionMLP,
    next_obs: torch.Tensor,
    jac_m: torch.Tensor,
    grad_r: torch.Tensor,
    mask: torch.Tensor,
    length: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """Eq. (3): target slopes ∇_{s_t} Q_tgt(s_t, a_t), (E, T, D), replayed backwards.

    g_T = ∂r(M(s, a_T))/∂s |_{s_T}                                              (final action)
    g_t = γ [(1-λ) ∂Q(s, a*_{t+1})/∂s |_{s_{t+1}} + λ g_{t+1}] · ∂M(s, a_t)/∂s |_{s_t}  (otherwise)

    jac_m (E, T, D, D) and grad_r (E, T, D) are the frozen models' derivatives at the observed
    (s_t, a_t). Departure: the paper writes Q(s, a_{t+1}) in the (1-λ) term; we differentiate the
    max of Eq. (2), i.e. a* = argmax_a Q(s_{t+1}, a) (the same when the next action was greedy), so
    that the slope is exactly the derivative of Eq. (2)'s target. A time-limit cut (no final reward)
    uses g_T = γ ∂Q(s, a*)/∂s |_{s_{T+1}} · ∂M(s, a_T)/∂s |_{s_T}.
    """
    E, T, D = next_obs.shape
    flat = next_obs.reshape(E * T, D)
    with torch.no_grad():
        a_star = q.all(flat)[..., 0].argmax(-1)
        gq = q.taken_with_input_grad(flat, a_star)[1].reshape(E, T, D) * Q_SCALE
    g = torch.zeros(E, T, D, device=next_obs.device)
    nxt = torch.zeros(E, D, device=next_obs.device)
    for t in range(T - 1, -1, -1):
        last = (length - 1 == t)[:, None]
        mid = gamma * torch.einsum("ei,eij->ej", (1 - lam) * gq[:, t] + lam * nxt, jac_m[:, t])
        cut = gamma * torch.einsum("ei,eij->ej", gq[:, t], jac_m[:, t])
        fin = torch.where(terminated[:, None], grad_r[:, t], cut)
        cur = torch.where(last, fin, mid)
        cur = torch.where(mask[:, t, None], cur, torch.zeros_like(cur))
        g[:, t] = cur
        nxt = cur
    return g


def fit_q(
    q: PerActionMLP,
    opt: torch.optim.Optimizer,
    s: torch.Tensor,
    a: torch.Tensor,
    y: torch.Tensor,
    slope: torch.Tensor | None,
    weight: torch.Tensor | None,
    slope_gain: float,
    steps: int,
) -> dict[str, float]:
    """Minimise E = Σ E_value + α·α_t·E_slope over all stored transitions (full batch, ``steps`` Adam steps).

    E_value = (Q(s, a) - Q_tgt)² is plain Backpropagation; E_slope = |∂Q(s, a)/∂s - ∇Q_tgt|² is
    Tangent-Prop (the net's input gradient, in closed form, differentiated w.r.t. the weights).
    s (N, D), a (N,), y (N,) env units; slope (N, D), weight (N,) = LOB* α_t, or None (plain Q).
    """
    use_slopes = slope is not None and weight is not None and slope_gain > 0
    ev = es = torch.zeros(())
    for _ in range(steps):
        out, gx = q.taken_with_input_grad(s, a)
        ev = ((out - y / Q_SCALE) ** 2).mean()
        loss = ev
        if use_slopes:
            es = (weight * ((gx - slope / Q_SCALE) ** 2).sum(-1)).mean()  # type: ignore[operator]
            loss = ev + slope_gain * es
        opt.zero_grad()
        loss.backward()
        opt.step()
    return {"loss_value": float(ev.detach()), "loss_slope": float(es.detach())}
