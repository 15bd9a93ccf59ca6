"""``hitl``: the human-in-the-loop transfer learner (Human-in-the-loop Transfer Learning, Algorithms 1-3) as a teachbot agent.

Construction runs Algorithm 1 lines 2-11: with ``pretrain=True`` it loads an annotated data set
(``annotations=FILE`` written by ``teachbot annotate``) or, without one, performs the 100-step
random walk from the centre of the default ``arena`` sim and labels it with Algorithm 2 (or the
``rule`` expression), pre-trains the 4-30-4 network and expands it to the observation's 12 inputs.
With ``pretrain=False`` the 12-30-4 network starts from random weights (Experiment B).

Online learning (Algorithm 3) is one update per environment step on the step just taken: the agent
supplies a sampler that hands the trainer's ``update`` the newest transition (batch of 1), and
``update`` computes U(a(t)) from that transition's readings, the teaching signal (Eqs 3-4) and one
SGD step. We learn in ``update`` rather than ``on_episode_end`` because the paper updates after
every action, within the run (the policy changes during the 50 steps). Run it with
``teachbot train --env arena --agent hitl --steps 50`` (``trainer_defaults`` sets
learning_starts=0, so the robot's first actions are its own, not the trainer's random warm-up).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from teachbot.agents.base import Agent, refuse_her
from teachbot.agents.hitl.annotate import Annotations, expression_rule, label_all, random_walk, rule_label
from teachbot.agents.hitl.core import (
    HitlNet,
    PretrainResult,
    distance_gain,
    expand_inputs,
    mse_step,
    pretrain,
    teaching_signal,
)
from teachbot.buffers import Batch, LatestSampler, ReplayRequest
from teachbot.config import ConfigError, check, field
from teachbot.devices import DeviceError, check_device_spec, resolve_device, to_cpu
from teachbot.registry import register


@dataclass(frozen=True)
class HitlConfig:
    pretrain: bool = field(True, "pre-train on human-annotated readings and transfer (False: RL only)")
    annotations: str = field("", "annotated data set (teachbot annotate); empty: sim random walk + rule")
    rule: str = field("", "labelling rule expression over front/rear/right/left; empty: Algorithm 2")
    walk_steps: int = field(100, "random actions of the data-acquisition walk (§2.1)")
    hidden: int = field(30, "hidden sigmoid units")
    scale_cm: float = field(50.0, "input normalisation: reading [cm] / scale_cm")
    output_k: float = field(1.0, "output sigmoid slope k of sigmoid(k z) (Experiment G, Eq. 6: 0.5)")
    pretrain_epochs: int = field(200, "pre-training epochs")
    pretrain_lr: float = field(2.0, "pre-training SGD learning rate")
    pretrain_batch: int = field(10, "pre-training minibatch size")
    lr: float = field(0.1, "online SGD learning rate")
    momentum: float = field(0.9, "online SGD momentum (decay factor of past gradients)")
    weight_decay: float = field(1e-4, "online SGD weight decay")
    epsilon: float = field(0.0, "probability of a random action (the paper: 0, always the winner)")
    # default cpu, not auto: a 12-30-4 net updated on a batch of 1 per robot step is latency-bound,
    # and a GPU round trip per step is slower than the CPU (the Human-in-the-loop Transfer Learning paper ran it on a laptop)
    device: str = field("cpu", "where the online network lives: cpu (default), auto, cuda, cuda:N")

    def __post_init__(self) -> None:
        check(self.walk_steps > 0, "walk_steps", self.walk_steps, "must be > 0")
        check(self.hidden > 0, "hidden", self.hidden, "must be > 0")
        check(self.scale_cm > 0, "scale_cm", self.scale_cm, "must be > 0")
        check(self.output_k > 0, "output_k", self.output_k, "must be > 0")
        check(self.pretrain_epochs >= 0, "pretrain_epochs", self.pretrain_epochs, "must be >= 0")
        check(self.lr > 0 and self.pretrain_lr > 0, "lr", self.lr, "learning rates must be > 0")
        check(0 <= self.momentum < 1, "momentum", self.momentum, "must be in [0, 1)")
        check(self.weight_decay >= 0, "weight_decay", self.weight_decay, "must be >= 0")
        check(0 <= self.epsilon <= 1, "epsilon", self.epsilon, "must be in [0, 1]")
        check(self.pretrain_batch > 0, "pretrain_batch", self.pretrain_batch, "must be > 0")
        try:
            check_device_spec(self.device)
        except DeviceError as e:
            check(False, "device", self.device, str(e).split(": ", 1)[1])
        if self.rule:
            try:
                expression_rule(self.rule)
            except ValueError as e:
                check(False, "rule", self.rule, str(e))


def annotated_data(cfg: HitlConfig, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(readings (N, 4), labels (N,)) from ``cfg.annotations`` or a sim random walk + the rule."""
    if cfg.annotations:
        ann = Annotations.load(cfg.annotations)
        if not (ann.labels >= 0).any():  # a config error (one line), not pretrain's ValueError
            raise ConfigError(
                f"agent.annotations={cfg.annotations}: no labelled readings "
                f"(label them: teachbot annotate label {cfg.annotations})"
            )
        return ann.readings, ann.labels
    from teachbot.envs.arena import make_arena

    env = make_arena()
    walk = random_walk(env, cfg.walk_steps, seed)
    env.close()
    rule = expression_rule(cfg.rule) if cfg.rule else rule_label
    return walk["readings"], label_all(walk["readings"], rule)


def pretrain_from_config(
    cfg: HitlConfig, seed: int, readings: np.ndarray | None = None, labels: np.ndarray | None = None
) -> PretrainResult:
    if readings is None or labels is None:
        readings, labels = annotated_data(cfg, seed)
    return pretrain(
        readings,
        labels,
        scale_cm=cfg.scale_cm,
        hidden=cfg.hidden,
        epochs=cfg.pretrain_epochs,
        lr=cfg.pretrain_lr,
        batch_size=cfg.pretrain_batch,
        seed=seed,
    )


@register(
    "agent",
    "hitl",
    description="human-in-the-loop transfer learning: pre-train 4-30-4, transfer, online U(a) (Oriyama et al. 2025)",
)
class HitlAgent(Agent):
    config_cls = HitlConfig
    contract_env = "arena"  # the registry-wide contract test builds us on this env
    # online learning from the first step: no random warm-up (the Human-in-the-loop Transfer Learning paper learns on every action)
    trainer_defaults = {"learning_starts": 0}

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: HitlConfig | None = None,
        seed: int = 0,
        pretrained: PretrainResult | None = None,
    ):
        config = config or HitlConfig()
        super().__init__(observation_space, action_space, config, seed)
        if (
            not isinstance(observation_space, gym.spaces.Box)
            or len(observation_space.shape) != 1
            or observation_space.shape[0] % 4
        ):
            raise ValueError(
                f"hitl needs a flat Box observation of 4 x history sensor readings, got {observation_space}"
            )
        self.continuous = isinstance(action_space, gym.spaces.Box)
        n_act = (
            int(np.prod(action_space.shape or (0,)))
            if self.continuous
            else int(getattr(action_space, "n", 0))
        )
        if n_act != 4:
            raise ValueError(f"hitl needs 4 actions (forward, backward, right, left), got {action_space}")
        self.n_in = int(observation_space.shape[0])
        gen = torch.Generator().manual_seed(seed + 1)
        self.pretrained: PretrainResult | None = None
        if config.pretrain:
            self.pretrained = pretrained or pretrain_from_config(config, seed)
            self.net = expand_inputs(self.pretrained.net, self.n_in, gen)
        else:
            self.net = HitlNet(self.n_in, config.hidden, 4, 1.0, gen)
        self.net.k = config.output_k
        self.device = resolve_device(config.device)  # pre-training (Algorithm 1) stays on the CPU
        self.net.to(self.device)
        self.opt = torch.optim.SGD(
            self.net.parameters(), lr=config.lr, momentum=config.momentum, weight_decay=config.weight_decay
        )
        self.rng = np.random.default_rng(seed)

    def outputs(self, obs: np.ndarray) -> np.ndarray:
        """The four output activations for one observation."""
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, np.float32) / self.config.scale_cm, device=self.device)
            return self.net(x).cpu().numpy()

    def act(self, obs: Any, explore: bool) -> np.ndarray:
        out = self.outputs(obs)
        if explore and self.config.epsilon > 0 and self.rng.random() < self.config.epsilon:
            out = self.rng.uniform(0.0, 1.0, 4).astype(np.float32)  # a random winner (and speed)
        return out.astype(np.float32) if self.continuous else np.asarray(int(np.argmax(out)), dtype=np.int64)

    def learn(self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray) -> dict[str, float]:
        """Algorithm 3 lines 7-15 on a batch (B, 4 x history): U, teaching signal, one SGD step."""
        state = torch.as_tensor(np.asarray(obs, np.float32), device=self.device)
        next_state = torch.as_tensor(np.asarray(next_obs, np.float32), device=self.device)
        actions = np.asarray(action)
        winner = torch.as_tensor(
            actions.argmax(-1) if self.continuous else actions.reshape(-1), device=self.device
        ).long()
        gain = distance_gain(state[:, :4].double(), next_state[:, :4].double()).float()
        target = teaching_signal(winner, gain)
        loss = mse_step(self.net, self.opt, state / self.config.scale_cm, target)
        return {"loss": loss, "U": float(gain.mean()), "good": float((gain >= 0).float().mean())}

    def update(self, batch: Batch) -> dict[str, float]:
        return self.learn(np.asarray(batch.obs), np.asarray(batch.action), np.asarray(batch.next_obs))

    def make_sampler(self, env: Any, replay: ReplayRequest) -> LatestSampler:
        refuse_her(self, replay, "learns online from the newest transition (Algorithm 3)")
        return LatestSampler(once=False)

    def state_dict(self) -> dict[str, Any]:
        return {  # CPU copies: a checkpoint written on a GPU loads on a CPU-only machine
            "net": to_cpu(dict(self.net.state_dict())),
            "opt": to_cpu(self.opt.state_dict()),
            "rng": self.rng.bit_generator.state,
            "k": self.net.k,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["net"])  # copies onto the net's device
        self.opt.load_state_dict(state["opt"])  # torch moves optimizer state to the params' device
        self.rng.bit_generator.state = state["rng"]
        self.net.k = float(state["k"])
