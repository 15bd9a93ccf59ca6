"""``qlambda`` and ``ebnn``: Q-learning with λ-returns and episode replay, with and without EBNN (Lifelong Learning Perspective).

Both agents keep one Q net per action (46 -> 8 -> 1) and memorise every episode. After each
episode (:meth:`QLambdaAgent.on_episode_end`, or :meth:`add_episode` from a fast experiment loop)
they *replay* all past episodes as if just observed (§IV): re-estimate every target with Eq. (2)
under the present Q, then fit Q to them. ``ebnn`` also explains each episode with frozen action
models and fits the slopes of Eq. (3) by Tangent-Prop, each weighted by LOB* (§III).

Exploration: ε-greedy with random tie-breaking (Q starts at exactly 0, so the first episode is a
random walk); the paper does not say how Xavier explored.

``device`` (default ``cpu``; ``auto`` | ``cuda`` | ``cuda:N``): where the Q nets, the
memorised episodes and a copy of the action models live. Initial weights are drawn on the CPU (a
seed gives the same initial nets everywhere) and action models are trained on the CPU, then copied
over; checkpoints hold CPU copies, so a GPU run's checkpoint loads on a CPU-only machine.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from teachbot.agents.base import Agent
from teachbot.agents.ebnn import core
from teachbot.agents.ebnn.models import MODEL_FORMS, ActionModels, ModelStore, train_action_models
from teachbot.agents.ebnn.nets import PerActionMLP
from teachbot.config import check, field
from teachbot.devices import DeviceError, check_device_spec, resolve_device, to_cpu
from teachbot.registry import register

_MODEL_CACHE: dict[tuple[Any, ...], ActionModels] = {}


@dataclass(frozen=True)
class QLambdaConfig:
    gamma: float = field(0.9, "discount γ of Eq. (1)-(2) (paper: 0.9)")
    lam: float = field(0.7, "λ of Eq. (2)-(3) (paper: 0.7)")
    hidden: int = field(8, "hidden units of each Q_a net (paper: 8)")
    lr: float = field(3e-3, "Adam learning rate of the Q nets")
    fit_steps: int = field(60, "full-batch Adam steps on all memorised transitions per replay sweep")
    sweeps: int = field(2, "replay sweeps after each episode (re-estimate all targets, then fit)")
    epsilon: float = field(0.1, "ε-greedy exploration while training")
    slope_gain: float = field(0.0, "α: weight of the slope error E_slope (0: plain Q-learning)")
    delta_max: float = field(
        0.0,
        "LOB* δ_max; 0 = 3 x the action models' validation RMS error; -1 = the largest δ of the "
        "memorised transitions (the paper's 0 <= δ <= δ_max, nothing clipped)",
    )
    lob_final: bool = field(False, "also discount the final slope by its model's error (not in the paper)")
    models_path: str = field(
        "", "action-model store file (.pt) to load; '' = train models on exploration data"
    )
    models_room: str = field("A", "room of the exploration data when models are trained here")
    models_examples: int = field(3000, "exploration examples for the action models (paper: 800-3,000)")
    models_seed: int = field(0, "seed of the exploration data and model initialisation")
    model_form: str = field(
        "direct",
        "action models' output when trained here: direct (s', the paper's) or residual (s' - s); "
        "loaded models keep their own",
    )
    # default cpu, not auto: 46-8-1 nets (one per action) are latency-bound; a GPU gains nothing
    device: str = field("cpu", "where the Q nets live: cpu (default), auto (CUDA when present), cuda, cuda:N")

    def __post_init__(self) -> None:
        check(0 <= self.gamma <= 1, "gamma", self.gamma, "must be in [0, 1]")
        check(0 <= self.lam <= 1, "lam", self.lam, "must be in [0, 1]")
        check(
            self.hidden > 0 and self.fit_steps >= 0 and self.sweeps >= 1,
            "hidden/fit_steps/sweeps",
            (self.hidden, self.fit_steps, self.sweeps),
            "must be positive",
        )
        check(0 <= self.epsilon <= 1, "epsilon", self.epsilon, "must be in [0, 1]")
        check(
            self.slope_gain >= 0 and (self.delta_max >= 0 or self.delta_max == -1),
            "slope_gain/delta_max",
            (self.slope_gain, self.delta_max),
            "must be >= 0 (delta_max: or -1)",
        )
        check(self.models_examples >= 100, "models_examples", self.models_examples, "must be >= 100")
        check(self.model_form in MODEL_FORMS, "model_form", self.model_form, f"must be one of {MODEL_FORMS}")
        try:
            check_device_spec(self.device)
        except DeviceError as e:
            check(False, "device", self.device, str(e).split(": ", 1)[1])


@dataclass(frozen=True)
class EBNNConfig(QLambdaConfig):
    # 0.3: chosen on the tuning seeds 900-904 with direct models (docs/guides/ebnn.md)
    slope_gain: float = field(0.3, "α: weight of the slope error E_slope (Tangent-Prop)")


def default_models(room: str, n_examples: int, seed: int, form: str = "direct") -> ActionModels:
    """Action models trained on random exploration in ``room`` (cached per process)."""
    from teachbot.agents.ebnn.explore import collect_exploration

    key = (room, n_examples, seed, form)
    if key not in _MODEL_CACHE:
        d = collect_exploration(n_examples, room=room, seed=seed)
        m = train_action_models(d["obs"], d["action"], d["reward"], d["next_obs"], 7, seed=seed, form=form)
        m.meta["trained_on"] = {
            "room": room,
            "marker": "moving",
            "policy": "random",
            "episodes": int(d["episodes"]),
            "seed": seed,
        }
        _MODEL_CACHE[key] = m
    return _MODEL_CACHE[key]


@register(
    "agent",
    "qlambda",
    description="Q-learning, one 46-8-1 net per action, λ-returns + episode replay (Thrun 1994)",
)
class QLambdaAgent(Agent):
    config_cls: ClassVar[type] = QLambdaConfig
    wants_updates: ClassVar[bool] = False  # learns only in on_episode_end (episode replay)
    contract_env: ClassVar[str] = "nav-marker"
    uses_models: ClassVar[bool] = False

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: QLambdaConfig,
        seed: int = 0,
        models: ActionModels | None = None,
    ):
        super().__init__(observation_space, action_space, config, seed)
        if (
            not isinstance(action_space, gym.spaces.Discrete)
            or not isinstance(observation_space, gym.spaces.Box)
            or len(observation_space.shape) != 1
        ):
            raise ValueError(f"{type(self).__name__} needs a flat Box observation and Discrete actions")
        self.n_actions, self.obs_dim = int(action_space.n), int(observation_space.shape[0])
        # nets of 8 hidden units gain nothing from intra-op threads, and on a shared 2-core machine
        # two threads made these small ops ~15x slower (measured): run them on one thread
        torch.set_num_threads(1)
        self.device = resolve_device(config.device)
        self.gen = torch.Generator().manual_seed(seed)  # initial weights: drawn on the CPU everywhere
        self.q = PerActionMLP(self.n_actions, self.obs_dim, config.hidden, 1, self.gen, zero_output=True)
        self.q.to(self.device)
        self.opt = torch.optim.Adam(self.q.parameters(), lr=config.lr)
        self.rng = np.random.default_rng(seed)
        self.episodes: list[dict[str, torch.Tensor]] = []
        self._seen_buffer_episodes = 0
        self._models = None if models is None else self._on_device(models)

    def _on_device(self, m: ActionModels) -> ActionModels:
        """``m`` itself on the CPU; a copy on another device (a cached or caller's models stay put)."""
        if next(m.net.parameters()).device == self.device:
            return m
        return ActionModels(copy.deepcopy(m.net).to(self.device), m.val_rmse, dict(m.meta), m.form)

    # -- acting ------------------------------------------------------------------------------
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """(B, A) Q values for a batch of percepts (B, D), env units."""
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, np.float32).reshape(-1, self.obs_dim)).to(self.device)
            return (self.q.all(x)[..., 0] * core.Q_SCALE).cpu().numpy()

    def act(self, obs: Any, explore: bool) -> np.ndarray:
        if explore and self.rng.random() < self.config.epsilon:
            return np.asarray(self.rng.integers(self.n_actions))
        q = self.q_values(obs)[0]
        best = np.flatnonzero(q >= q.max() - 1e-9)  # random tie-break: Q starts at exactly 0
        return np.asarray(best[self.rng.integers(len(best))] if explore else best[0])

    # -- models ------------------------------------------------------------------------------
    @property
    def models(self) -> ActionModels | None:
        if not self.uses_models:
            return None
        if self._models is None:
            c = self.config
            if c.models_path:
                from pathlib import Path

                p = Path(c.models_path)
                self._models = self._on_device(ModelStore(p.parent).load(p.stem))
            else:
                self._models = self._on_device(
                    default_models(c.models_room, c.models_examples, c.models_seed, c.model_form)
                )
        return self._models

    # -- learning ----------------------------------------------------------------------------
    def on_episode_end(self, buffer: Any) -> dict[str, float]:
        """Take the episode that just ended from the trainer's buffer, then replay all episodes."""
        if buffer.n_episodes <= self._seen_buffer_episodes:
            return {}
        self._seen_buffer_episodes = buffer.n_episodes
        eps = buffer.episodes()
        if not eps:
            return {}
        episode = buffer.gather(eps[-1])
        return self.add_episode(
            episode.obs, episode.action, episode.reward, episode.next_obs, bool(episode.terminated[-1])
        )

    def add_episode(
        self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray, next_obs: np.ndarray, terminated: bool
    ) -> dict[str, float]:
        """Memorise one episode (T steps) and replay every memorised episode."""
        ep = {
            "obs": torch.as_tensor(np.asarray(obs, np.float32)),
            "next_obs": torch.as_tensor(np.asarray(next_obs, np.float32)),
            "action": torch.as_tensor(np.asarray(action).reshape(-1), dtype=torch.long),
            "reward": torch.as_tensor(np.asarray(reward, np.float32).reshape(-1)),
            "terminated": torch.tensor(bool(terminated)),
        }
        ep = {k: v.to(self.device) for k, v in ep.items()}
        m = self.models
        if m is not None:  # explain the episode once: the models are frozen, so this is cached
            jac, gr = core.model_jacobians(m.net, ep["obs"], ep["action"], m.form)
            ep["jac_m"], ep["grad_r"] = jac, gr
            ep["delta"] = m.rms_error(ep["obs"], ep["action"], ep["next_obs"])
        self.episodes.append(ep)
        return self.replay()

    def _padded(self) -> dict[str, torch.Tensor]:
        E, T = len(self.episodes), max(len(e["action"]) for e in self.episodes)
        dev = self.device
        length = torch.tensor([len(e["action"]) for e in self.episodes], device=dev)
        mask = torch.arange(T, device=dev)[None, :] < length[:, None]
        out: dict[str, torch.Tensor] = {
            "length": length,
            "mask": mask,
            "terminated": torch.stack([e["terminated"] for e in self.episodes]),
        }
        for k in ("obs", "next_obs", "action", "reward", "jac_m", "grad_r", "delta"):
            if k not in self.episodes[0]:
                continue
            first = self.episodes[0][k]
            buf = torch.zeros((E, T, *first.shape[1:]), dtype=first.dtype, device=dev)
            for i, e in enumerate(self.episodes):  # padding only (one copy per episode)
                buf[i, : len(e["action"])] = e[k]
            out[k] = buf
        return out

    def replay(self) -> dict[str, float]:
        """§IV episode replay: re-estimate the targets of all episodes under the present Q, then fit."""
        c, p = self.config, self._padded()
        E, T, D = p["obs"].shape
        m = p["mask"]
        stats: dict[str, float] = {}
        for _ in range(c.sweeps):
            with torch.no_grad():
                qn = (
                    self.q.all(p["next_obs"].reshape(E * T, D))[..., 0].max(-1).values.reshape(E, T)
                    * core.Q_SCALE
                )
            y = core.lambda_targets(p["reward"], qn, m, p["length"], p["terminated"], c.gamma, c.lam)
            slope = weight = None
            if self.uses_models and c.slope_gain > 0:
                g = core.ebnn_slopes(
                    self.q,
                    p["next_obs"],
                    p["jac_m"],
                    p["grad_r"],
                    m,
                    p["length"],
                    p["terminated"],
                    c.gamma,
                    c.lam,
                )
                alpha = core.lob_weights(p["delta"], m, p["length"], self.delta_max, c.lob_final)
                slope, weight = g[m], alpha[m]
                stats["lob_alpha_mean"] = float(weight.mean())
            stats.update(
                core.fit_q(
                    self.q,
                    self.opt,
                    p["obs"][m],
                    p["action"][m],
                    y[m],
                    slope,
                    weight,
                    c.slope_gain,
                    c.fit_steps,
                )
            )
        stats["memory_transitions"] = float(m.sum())
        return stats

    @property
    def delta_max(self) -> float:
        """LOB*'s δ_max: the configured value, the largest memorised δ (-1), or 3 x the validation error (0)."""
        if self.config.delta_max > 0:
            return self.config.delta_max
        if self.config.delta_max == -1:
            deltas = [float(e["delta"].max()) for e in self.episodes if "delta" in e]
            return max(max(deltas, default=0.0), 1e-12)
        m = self.models
        return 3.0 * m.val_rmse if m is not None else 1.0

    # -- persistence -------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        # CPU copies: a checkpoint written on a GPU loads on a CPU-only machine
        state: dict[str, Any] = {
            "q": {k: v.detach().cpu().clone() for k, v in self.q.state_dict().items()},
            "opt": to_cpu(self.opt.state_dict()),
            "rng": self.rng.bit_generator.state,
            "episodes": [{k: v.cpu().clone() for k, v in e.items()} for e in self.episodes],
            "seen": self._seen_buffer_episodes,
        }
        if self._models is not None:
            state["models"] = {
                "weights": {k: v.detach().cpu().clone() for k, v in self._models.net.state_dict().items()},
                "val_rmse": self._models.val_rmse,
                "form": self._models.form,
            }
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.q.load_state_dict(state["q"])  # copies onto the nets' device
        self.opt.load_state_dict(state["opt"])  # torch moves the optimiser state to the params' device
        self.rng.bit_generator.state = state["rng"]
        self.episodes = [{k: v.to(self.device) for k, v in e.items()} for e in state["episodes"]]
        self._seen_buffer_episodes = int(state["seen"])
        if "models" in state and self.uses_models:
            w = state["models"]["weights"]
            n_a, n_in, n_h = w["w1"].shape
            net = PerActionMLP(n_a, n_in, n_h, w["w2"].shape[-1], torch.Generator())
            net.load_state_dict(w)
            for prm in net.parameters():
                prm.requires_grad_(False)
            self._models = ActionModels(
                net.to(self.device),
                float(state["models"]["val_rmse"]),
                form=state["models"].get("form", "residual"),  # checkpoints before the option: residual
            )


@register(
    "agent",
    "ebnn",
    description="EBNN: Q-learning + slopes from frozen neural action models (Tangent-Prop, LOB*)",
)
class EBNNAgent(QLambdaAgent):
    config_cls: ClassVar[type] = EBNNConfig
    uses_models: ClassVar[bool] = True
