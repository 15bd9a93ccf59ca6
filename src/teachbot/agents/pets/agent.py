"""``pets``: model-based RL with a probabilistic ensemble and CEM model-predictive control.

Teaching Real Robots §2.5 (Fig. 7): (1) interact with the environment, (2) learn the transition model with an
ensemble of probabilistic networks (:mod:`.ensemble`), (3) plan with model predictive control,
(4) optimise the plan with the cross-entropy method (:mod:`.cem`) over particles propagated
through the ensemble (:mod:`.propagation`). The agent replans at every step and executes only the
first action of the plan (receding horizon); the next plan is warm-started from the previous one
shifted by one step.

Loop (with :class:`teachbot.train.Trainer`): the trainer's ``learning_starts`` steps are uniform
random actions (``random_warmup = True``), then after every ``train_every_episodes`` episodes the
model is retrained on the whole replay buffer in :meth:`PETSAgent.on_episode_end`
(``wants_updates = False``: no per-step gradient updates), alternating with planned rollouts.

State and cost. For goal-conditioned (Fetch-style dict) observations the model's state is
``[observation, achieved_goal]``, so the predicted achieved goal (the arm's tool position) is the
last ``G`` entries of the predicted state, and the default per-step cost is its Euclidean distance
to ``desired_goal`` (plus ``action_cost * ||a||^2``). For plain Box observations the model also
predicts the reward and the cost is its negation. Any other cost plugs in with
:meth:`PETSAgent.set_cost_fn` (``cost_fn(states[..., S], actions[..., A]) -> cost[...]``; the
perception issue's latent distance to a goal embedding goes there).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
import torch

from teachbot.agents.base import Agent
from teachbot.agents.pets import frames
from teachbot.agents.pets.cem import CEM, PlanResult, RandomShooting
from teachbot.agents.pets.ensemble import FoldedModel, ProbabilisticEnsemble, fit_ensemble, with_onednn
from teachbot.agents.pets.frames import Frame
from teachbot.agents.pets.propagation import CostFn, ParticleEvaluator, goal_distance_cost
from teachbot.config import check, field
from teachbot.devices import DeviceError, check_device_spec, resolve_device, to_cpu
from teachbot.registry import register


@dataclass(frozen=True)
class PETSConfig:
    """Model defaults are PETS' (Chua et al. 2018, App. A); the planner defaults are the 10 Hz
    real-time preset. PETS' reacher planner (20 particles, H 25, CEM 400/40 x 5) is the ``paper``
    preset of :mod:`teachbot.agents.pets.presets` (``configs/arm-reach-pets-paper.toml``)."""

    ensemble_size: int = field(5, "members of the probabilistic ensemble")
    hidden: int = field(200, "units per hidden layer (swish)")
    layers: int = field(4, "hidden layers")
    num_elites: int = field(5, "members with the lowest hold-out MSE that the planner uses")
    lr: float = field(1e-3, "Adam learning rate of the model")
    model_batch_size: int = field(32, "minibatch per member when training the model")
    max_epochs: int = field(100, "max epochs per retraining (early stopping usually ends sooner)")
    patience: int = field(10, "epochs without >1% hold-out improvement before stopping")
    holdout_ratio: float = field(0.1, "fraction of transitions held out for early stopping / elites")
    max_train_steps: int = field(300, "cap on gradient steps per retraining (0: no cap)")
    train_every_episodes: int = field(1, "retrain the model every N episodes")
    optimizer: Literal["cem", "random"] = field("cem", "action-sequence optimiser: CEM or random shooting")
    propagation: Literal["ts_inf", "ts1", "expectation"] = field("ts_inf", "particle propagation scheme")
    particles: int = field(5, "particles per candidate (multiple of num_elites); PETS: 20")
    horizon: int = field(10, "planning horizon H (steps); PETS: 25")
    population: int = field(100, "candidate action sequences per CEM iteration; PETS: 400")
    elites: int = field(10, "J: elites kept per CEM iteration; PETS: 40")
    iterations: int = field(3, "m: CEM iterations per action; PETS: 5")
    alpha: float = field(
        0.9, "CEM smoothing weight of the new elite statistics (the alpha of Teaching Real Robots)"
    )
    action_cost: float = field(0.0, "weight of ||a||^2 in the default goal-distance cost")
    yaw_cost: float = field(
        0.0,
        "arm_yaw frame: weight of the base-facing term rho_goal * max(0, |q1 - goal azimuth| - 0.3 rad) "
        "added to the goal distance (0: off); it stops the planner reaching backwards over the top",
    )
    warm_start: bool = field(True, "initialise CEM with the previous plan shifted by one step")
    threads: int = field(0, "torch threads (0: leave torch's setting)")
    cpu_matmul: Literal["onednn", "mkl"] = field(
        "onednn",
        "planner forward on a CPU: onednn (packed weights, bias and swish fused; 1.4-1.9x faster at the "
        "realtime and paper presets on AMD EPYC, small models stay on bmm; rounding differs in the last "
        "bits) or mkl (torch.bmm, the earlier planner bit for bit)",
    )
    device: str = field("auto", "where model and planner run: auto (CUDA when present), cpu, cuda, cuda:N")
    state_frame: Frame = field(
        "raw", "model state: raw [obs, achieved_goal] or arm_yaw (arm in the joint-1 frame, q1 not an input)"
    )

    def __post_init__(self) -> None:
        try:
            check_device_spec(self.device)
        except DeviceError as e:
            check(False, "device", self.device, str(e).split(": ", 1)[1])
        for name in (
            "ensemble_size",
            "hidden",
            "layers",
            "num_elites",
            "model_batch_size",
            "max_epochs",
            "patience",
            "train_every_episodes",
            "particles",
            "horizon",
            "population",
            "elites",
            "iterations",
        ):
            check(getattr(self, name) >= 1, name, getattr(self, name), "must be >= 1")
        check(
            self.num_elites <= self.ensemble_size, "num_elites", self.num_elites, "must be <= ensemble_size"
        )
        check(
            self.propagation == "expectation" or self.particles % self.num_elites == 0,
            "particles",
            self.particles,
            f"must be a multiple of num_elites={self.num_elites}",
        )
        check(self.elites <= self.population, "elites", self.elites, "must be <= population")
        check(0 < self.alpha <= 1, "alpha", self.alpha, "must be in (0, 1]")
        check(0 <= self.holdout_ratio < 1, "holdout_ratio", self.holdout_ratio, "must be in [0, 1)")
        check(self.lr > 0, "lr", self.lr, "must be > 0")
        check(self.max_train_steps >= 0, "max_train_steps", self.max_train_steps, "must be >= 0")
        check(self.action_cost >= 0, "action_cost", self.action_cost, "must be >= 0")
        check(self.yaw_cost >= 0, "yaw_cost", self.yaw_cost, "must be >= 0")
        check(
            self.yaw_cost == 0 or self.state_frame == "arm_yaw",
            "yaw_cost",
            self.yaw_cost,
            "needs state_frame='arm_yaw' (the term reads the base angle q1)",
        )
        check(self.threads >= 0, "threads", self.threads, "must be >= 0")
        check(self.cpu_matmul in ("onednn", "mkl"), "cpu_matmul", self.cpu_matmul, "one of onednn, mkl")
        check(self.state_frame in frames.FRAMES, "state_frame", self.state_frame, f"one of {frames.FRAMES}")


#: rad: how far from facing the goal the base may be before ``yaw_cost`` adds anything
YAW_SLACK = 0.3


def base_facing_term(weight: float, tool: torch.Tensor) -> Callable[[torch.Tensor], torch.Tensor] | None:
    """The arm's base-facing planner term, or None when ``weight`` is 0: states (..., 8) (joint 1
    first) -> ``weight * rho_g * max(0, |q1 - phi_g| - YAW_SLACK)``, ``(rho_g, phi_g)`` the horizontal
    distance and azimuth of the goal's tool position ``tool`` (3 values)."""
    if not weight:
        return None
    scale = weight * float(torch.linalg.vector_norm(tool[:2]))
    phi_g = float(torch.atan2(tool[1], tool[0]))

    def term(states: torch.Tensor) -> torch.Tensor:
        return scale * ((states[..., 0] - phi_g).abs_() - YAW_SLACK).clamp_(min=0.0)

    return term


def is_goal_space(space: gym.Space) -> bool:
    return isinstance(space, gym.spaces.Dict) and {"observation", "achieved_goal", "desired_goal"} <= set(
        space.spaces
    )


@register(
    "agent",
    "pets",
    description="PETS: probabilistic ensemble + CEM model-predictive control (Teaching Real Robots §2.5)",
)
class PETSAgent(Agent):
    config_cls = PETSConfig
    wants_updates: ClassVar[bool] = False
    random_warmup: ClassVar[bool | None] = True

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: PETSConfig | None = None,
        seed: int = 0,
    ):
        config = config or PETSConfig()
        super().__init__(observation_space, action_space, config, seed)
        if not isinstance(action_space, gym.spaces.Box):
            raise TypeError(f"pets needs a continuous Box action space, got {action_space}")
        if config.threads:
            torch.set_num_threads(config.threads)
        self.goal_conditioned = is_goal_space(observation_space)
        if self.goal_conditioned:
            sp = observation_space.spaces  # type: ignore[attr-defined]
            self.goal_dim = int(np.prod(sp["achieved_goal"].shape))
            self.state_dim = int(np.prod(sp["observation"].shape)) + self.goal_dim
            frames.check_frame(config.state_frame, self.state_dim - self.goal_dim, self.goal_dim)
        elif isinstance(observation_space, gym.spaces.Box):
            if config.state_frame != "raw":
                raise ValueError(f"state_frame={config.state_frame!r} needs a goal-dict observation space")
            self.goal_dim = 0
            self.state_dim = int(np.prod(observation_space.shape))
        else:
            raise TypeError(
                f"pets needs a Box or Fetch-style dict observation space, got {observation_space}"
            )
        self.action_dim = int(np.prod(action_space.shape))
        self.predicts_reward = not self.goal_conditioned
        self.device = dev = resolve_device(config.device)
        self.low = torch.as_tensor(action_space.low, dtype=torch.float32).reshape(-1).to(dev)
        self.high = torch.as_tensor(action_space.high, dtype=torch.float32).reshape(-1).to(dev)
        self.gen = torch.Generator().manual_seed(seed)  # initial weights: drawn on the CPU everywhere
        self.rng = np.random.default_rng(seed)
        c = config
        self.model = ProbabilisticEnsemble(
            self.state_dim + self.action_dim,
            self.state_dim + int(self.predicts_reward),
            c.ensemble_size,
            c.hidden,
            c.layers,
            c.num_elites,
            generator=self.gen,
        ).to(dev)
        if dev.type != "cpu":  # planner and training noise come from a generator on the device
            self.gen = torch.Generator(device=dev).manual_seed(seed)
        self.optim = torch.optim.Adam(self.model.parameters(), lr=c.lr)
        self.trained = False
        self.episodes_seen = 0
        self.prev_plan: torch.Tensor | None = None
        self.last_plan: PlanResult | None = None
        self._folded: FoldedModel | None = None
        self._cost_fn: CostFn | None = None

    # -- hooks -------------------------------------------------------------------------------------
    def set_cost_fn(self, cost_fn: CostFn | None) -> None:
        """Replace the default cost: ``cost_fn(states (..., S), actions (..., A)) -> (...)``, lower is better.

        ``states`` are model states (``[observation, achieved_goal]`` for dict observations). Pass
        None to go back to the default (goal distance, or the predicted reward).
        """
        self._cost_fn = cost_fn

    def state_of(self, obs: Any) -> np.ndarray:
        """The model state of one observation, or of a batch (leading axis) of them."""
        if self.goal_conditioned:
            o, g = np.asarray(obs["observation"]), np.asarray(obs["achieved_goal"])
            lead = o.shape[:-1] if o.ndim > 1 else ()
            return frames.encode(self.config.state_frame, o.reshape(*lead, -1), g.reshape(*lead, -1))
        return np.asarray(obs, np.float32)

    def _cost(self, obs: Any) -> CostFn | None:
        if self._cost_fn is not None:
            return self._cost_fn
        if self.goal_conditioned:
            goal = torch.as_tensor(np.asarray(obs["desired_goal"], np.float32).reshape(-1)).to(self.device)
            if self.config.state_frame != "raw":
                return self._frame_cost(goal)
            return goal_distance_cost(
                goal, slice(self.state_dim - self.goal_dim, self.state_dim), self.config.action_cost
            )
        return None

    def _frame_cost(self, goal: torch.Tensor) -> CostFn:
        """The default goal-distance cost on a non-raw frame: decode the tool position first.

        With ``yaw_cost`` (arm_yaw frame), ``yaw_cost * rho_g * max(0, |q1 - phi_g| - YAW_SLACK)`` is
        added, ``(rho_g, phi_g)`` the goal's horizontal distance and azimuth (phi_g in [-pi, pi], the
        base's range, so the term points the base the way it can turn). A goal behind the arm is
        otherwise a local minimum of the summed distance over the horizon: bending back over the
        top lowers the distance at once and ends at the joint limits centimetres short, while
        turning the base lowers it slowly at first (the distance's slope in the base angle is ~0
        when facing away). Within ``YAW_SLACK`` of facing the goal the term is 0, so the tool's
        lateral offset costs no precision."""
        frame, G, w = self.config.state_frame, self.goal_dim, self.config.action_cost
        yaw = base_facing_term(self.config.yaw_cost, goal)

        def cost(states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
            c = torch.linalg.vector_norm(frames.decode_goal(frame, states, G) - goal, dim=-1)
            if yaw is not None:
                c = c + yaw(states)
            return c + w * (actions**2).sum(-1) if w else c

        return cost

    def _fold(self) -> FoldedModel:
        """The planning snapshot; inputs the frame drops get zero first-layer weights. On a CPU with
        ``cpu_matmul="onednn"`` the weights are then packed for oneDNN (:func:`.ensemble.with_onednn`)."""
        f = self.model.folded()
        drop = list(frames.dropped_inputs(self.config.state_frame))
        if drop:
            f.weights[0][:, drop, :] = 0.0
        if self.config.cpu_matmul == "onednn":
            f = with_onednn(f)  # after the edit above: packing copies the weights
        return f

    # -- acting ------------------------------------------------------------------------------------
    def _random_action(self) -> np.ndarray:
        sp = self.action_space
        return self.rng.uniform(sp.low, sp.high).astype(sp.dtype)  # type: ignore[attr-defined]

    def _optimizer(self) -> CEM | RandomShooting:
        c = self.config
        if c.optimizer == "random":
            return RandomShooting(self.low, self.high, c.horizon, c.population, generator=self.gen)
        return CEM(
            self.low, self.high, c.horizon, c.population, c.elites, c.iterations, c.alpha, generator=self.gen
        )

    def evaluator(self, obs: Any) -> ParticleEvaluator:
        """The cost of action sequences from ``obs`` under the current model (for planners and tests)."""
        if self._folded is None:
            self._folded = self._fold()
        c = self.config
        cost = self._cost(obs)
        return ParticleEvaluator(
            self._folded,
            self.state_dim,
            c.particles,
            c.propagation,
            cost,
            self.state_dim if cost is None else None,
            self.gen,
        )

    @torch.no_grad()
    def plan(self, obs: Any) -> PlanResult:
        """One MPC step: optimise an H-step action sequence from ``obs`` (warm-started)."""
        s0 = torch.as_tensor(self.state_of(obs).reshape(-1)).to(self.device)
        ev = self.evaluator(obs)
        init = None
        if self.config.warm_start and self.prev_plan is not None:
            mid = ((self.low + self.high) / 2)[None]
            init = torch.cat([self.prev_plan[1:], mid], 0)
        res = self._optimizer().plan(lambda acts: ev(s0, acts), init)
        self.prev_plan = res.mean
        self.last_plan = res
        return res

    def act(self, obs: Any, explore: bool) -> np.ndarray:
        # CEM is stochastic already; ``explore`` changes nothing once the model is trained
        if not self.trained:
            return self._random_action()
        a = self.plan(obs).actions[0].cpu().numpy()
        return a.reshape(self.action_space.shape).astype(self.action_space.dtype)  # type: ignore[union-attr]

    def reset(self) -> None:
        """A new episode: forget the warm start, so no episode starts from the previous one's plan."""
        self.prev_plan = None

    reset_plan = reset  # the older name

    # -- learning ----------------------------------------------------------------------------------
    def dataset(self, buffer: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """(inputs [s, a], targets [s' - s (, r)]) of every transition in the replay buffer."""
        n = len(buffer)
        idx = np.arange(n)
        b = buffer.gather(idx)
        s, s2 = self.state_of(b.obs), self.state_of(b.next_obs)
        a = np.asarray(b.action, np.float32).reshape(n, -1)
        x = np.concatenate([s, a], -1)
        y = s2 - s
        x[:, list(frames.dropped_inputs(self.config.state_frame))] = 0.0  # constant: not an input
        if self.predicts_reward:
            y = np.concatenate([y, np.asarray(b.reward, np.float32)[:, None]], -1)
        return torch.as_tensor(x).to(self.device), torch.as_tensor(y).to(self.device)

    def train_model(self, inputs: torch.Tensor, targets: torch.Tensor) -> dict[str, float]:
        config = self.config
        stats = fit_ensemble(
            self.model,
            inputs,
            targets,
            generator=self.gen,
            optimizer=self.optim,
            max_epochs=config.max_epochs,
            batch_size=config.model_batch_size,
            holdout_ratio=config.holdout_ratio,
            patience=config.patience,
            max_steps=config.max_train_steps or None,
        )
        self._folded = self._fold()
        self.trained = True
        return stats

    def on_episode_end(self, buffer: Any) -> dict[str, float]:
        self.episodes_seen += 1
        self.prev_plan = None
        if self.episodes_seen % self.config.train_every_episodes or len(buffer) < 2:
            return {}
        return self.train_model(*self.dataset(buffer))

    # -- persistence -------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            # CPU copies: a checkpoint written on a GPU loads on a CPU-only machine
            "model": to_cpu(dict(self.model.state_dict())),
            "optim": to_cpu(self.optim.state_dict()),
            "gen": self.gen.get_state(),
            "rng": self.rng.bit_generator.state,
            "trained": self.trained,
            "episodes_seen": self.episodes_seen,
            "prev_plan": self.prev_plan.cpu().clone() if self.prev_plan is not None else torch.empty(0),
            "config": dataclasses.asdict(self.config),
            "dims": [self.state_dim, self.action_dim, int(self.predicts_reward)],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        dims = [self.state_dim, self.action_dim, int(self.predicts_reward)]
        if list(state["dims"]) != dims:
            raise ValueError(
                f"pets checkpoint has (state, action, reward) dims {state['dims']}, env has {dims}"
            )
        self.model.load_state_dict(state["model"])
        self.optim.load_state_dict(state["optim"])
        try:
            self.gen.set_state(state["gen"])
        except (RuntimeError, ValueError, TypeError):  # written on another device type: its stream differs
            self.gen.manual_seed(self.seed)
        self.rng.bit_generator.state = state["rng"]
        self.trained = bool(state["trained"])
        self.episodes_seen = int(state["episodes_seen"])
        p = state["prev_plan"]
        self.prev_plan = p.clone().to(self.device) if p.numel() else None
        self._folded = self._fold()
