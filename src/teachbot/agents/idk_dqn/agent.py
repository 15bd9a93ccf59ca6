"""The "I don't know" Q-learner of Robotic Grasper using Raspberry Pi §V and its epsilon-greedy control (§VI).

**IDK mode** (``idk-dqn``, §V-B2). Act greedily over the 8 outputs. When the IDK output wins
(below), execute an action drawn uniformly from the 7 others (the "random action"). The
**revelation factor** rho decides what an IDK step trains: with probability rho the executed
action ("revealed as if it had been chosen by the model while in that state"), otherwise IDK
itself, so that Q(s, IDK) learns the value of choosing a random action in s. The draw is made each
time the step is replayed ("at a later stage during training", ``reveal_at="replay"``) or once
when it is stored (``"store"``). There is no other exploration (no epsilon).

**When IDK wins** (``idk_margin``, default 0.5): IDK also wins when the best other action beats it
by less than the margin, i.e. wherever the network cannot tell its best action from a random one.
``idk_margin=0`` is the paper's literal rule (IDK only as the strict argmax). Why the default is
not the paper's: with -1 per step and lr 0.3, all 8 values of a network that has not yet found the
goal fall together to one floor, -1/(1-gamma) = -20 (eq. 1's fixed point for an agent never
rewarded, IDK included). There the values differ by noise only (a median spread of 0.12-0.22 over
the sim's images, the top two 0.01-0.05 apart), and the strict argmax picks IDK only where that
noise puts it on top: every other image gets one fixed, noise-chosen action, and the walk loops
(pushing against a joint stop) instead of exploring, so a run may never reach the goal (the
documented ``grasp-grid`` command, 20,000 steps: 0 successes in 200 episodes at seeds 0, 2 and 4
of 20, their final networks' IDK output the argmax in 1-2 of the sim's 201 images, 54-100 % of
their greedy steps no-ops). A margin above that noise turns the floor into random exploration
until the first success separates the values; after it IDK fires only where the values stay close.

**Uncertainty-triggered IDK** (``idk_rule="heads"``; a departure from the paper's mechanism, off
by default): "I don't know" fires where K bootstrapped heads on the shared trunk disagree (Osband
et al. 2016), i.e. from epistemic uncertainty instead of from the IDK output's learned value; the
maths, the measure and why are in :mod:`teachbot.agents.idk_dqn.heads`. ``idk_rule="value"`` (the
default) keeps the rules above unchanged.

**Softmax mode** (``mode="softmax"``, a baseline for comparisons, not in the paper): a Boltzmann
draw over the 7 real actions, P(a) proportional to exp(Q(s, a) / ``temperature``); greedy in
evaluation.

Departures from the paper and open choices, each a config field whose paper value is one setting away:

* ``idk_bias`` (default 0 = Keras' zero bias; the paper: "the weights are randomly initialized" and
  nothing else): an initial bias of the IDK output. 1 (IDK starts above every return) is the
  ``idk-bias1`` condition of the experiments; it is not in the text.
* ``idk_margin`` (default 0.5; 0 = the paper's strict argmax): above. The experiments run both, as
  the ``idk`` (margin 0) and ``idk-margin`` (0.5) conditions
  (docs/reproduction/robotic-grasper-raspberry-pi.md).
* ``target_clip`` (default on) and ``td_clip`` (default off): stabilisations the paper does not have.

**Epsilon-greedy mode** (``egreedy-dqn``, Mnih et al., the paper's control): with probability
epsilon a uniform action among the 7 real ones, otherwise the greedy one among those 7; the same
8-output network, whose IDK output is never chosen nor trained. Epsilon follows the paper's
schedules: ``eps = max(eps_min, eps_start - eps_decay * (epoch // eps_every))``, an epoch being one
episode (one grasp attempt from an edge start, §VI), decayed "every 10 epochs".

**Learning** (§V-A): SGD, learning rate 0.3, a random batch of 30 (without replacement) from a
replay of the last 1,000 transitions, one step after every action (once the replay holds a batch),
targets from eq. (1); gamma 0.95 (the paper only says gamma > 0.9 matters; in 4-seed grid-10 trials
gamma 0.99 with lr 0.3 overflowed to inf/NaN, and gamma 0.9 succeeded in 2 % of attempts against
70 % for 0.95, both with idk_bias 1, revelation 0.5); no target network (the paper has none).
lr 0.3 itself did not diverge with gamma 0.95 (the experiments log max |Q| per epoch).

**Why the agent owns its replay.** The stored action is the agent's decision (revealed action or
IDK), not the executed one that the Trainer's buffer records. So :meth:`make_sampler` hands the
agent only the newest transition of the Trainer's buffer, once; :meth:`update` relabels it from the
decision it remembered in :meth:`act`, stores it in the agent's own 1,000-transition ring and takes
one SGD step on a batch of 30 from that ring. ``trainer_defaults`` sets learning_starts=0 (the paper
has no warm-up; Trainer warm-up actions would be stored under the action the env got).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
import torch

from teachbot.agents.base import Agent, refuse_her
from teachbot.agents.idk_dqn.heads import HeadsQ, head_uncertainty, idk_fires
from teachbot.agents.idk_dqn.network import IDK, N_ACTIONS, NumpyQ, TorchQ
from teachbot.buffers import Batch, LatestSampler, ReplayRequest
from teachbot.config import check, field
from teachbot.devices import DeviceError, check_device_spec, resolve_device
from teachbot.registry import register


@dataclass(frozen=True)
class IdkDQNConfig:
    mode: Literal["idk", "egreedy", "softmax"] = field(
        "idk", "idk: 'I don't know' + revelation; egreedy: control; softmax: Boltzmann exploration"
    )
    hidden: int = field(40, "neurons in each of the two ReLU hidden layers (paper: 40)")
    lr: float = field(0.3, "SGD learning rate (paper: 0.3)")
    batch_size: int = field(30, "transitions per SGD step (paper: 30)")
    replay_size: int = field(1000, "experience replay capacity (paper: 1000)")
    gamma: float = field(0.95, "discount factor of eq. (1) (paper: > 0.9 matters)")
    loss: Literal["keras", "action"] = field(
        "keras", "keras: MSE over the 8 outputs (paper's Keras); action: over Q(s,a)"
    )
    idk_bias: float = field(
        0.0, "initial bias of the IDK output (paper: Keras' zero bias; 1: starts above every return)"
    )
    revelation: float = field(0.9, "rho: P(an IDK step is replayed as its revealed action); else as IDK")
    idk_margin: float = field(
        0.5, "IDK also wins when the best other action beats it by less than this (0: paper's argmax)"
    )
    idk_rule: Literal["value", "heads"] = field(
        "value", "value: the IDK output's value decides (paper); heads: bootstrapped heads disagree"
    )
    heads: int = field(5, "heads rule: bootstrapped output heads on the shared trunk")
    head_p: float = field(1.0, "heads rule: P(a stored transition is in a head's bootstrap sample)")
    idk_agree: float = field(
        0.6, "heads rule: IDK when fewer than this share of heads pick the ensemble's action"
    )
    idk_spread: float = field(
        0.0, "heads rule: IDK also when the heads' std of Q at that action exceeds this; 0 = off"
    )
    temperature: float = field(0.1, "softmax: Boltzmann temperature over the 7 real actions")
    reveal_at: Literal["replay", "store"] = field(
        "replay", "when the revelation draw happens: each time a sample is replayed, or once when stored"
    )
    td_clip: float = field(
        0.0, "clip the TD error of the gradient to [-c, c] (Mnih et al.'s DQN; Huber loss); 0 = off"
    )
    target_clip: bool = field(
        True, "clip eq. (1)'s targets into the return range [-1/(1-gamma), +1] (stabilisation)"
    )
    eps_start: float = field(1.0, "egreedy: epsilon of the first epochs")
    eps_decay: float = field(0.05, "egreedy: epsilon decrement every eps_every epochs")
    eps_every: int = field(10, "egreedy: epochs (episodes) between decrements")
    eps_min: float = field(0.0, "egreedy: lower bound of epsilon")
    # default cpu, not auto: a 100-40-40-8 net stepped on a batch of 30 per action is latency-bound
    # (numpy; a GPU round trip per step is slower), and the paper ran it on a Raspberry Pi
    device: str = field(
        "cpu", "where the Q-network trains: cpu (numpy, default), auto (CUDA when present), cuda, cuda:N"
    )

    def __post_init__(self) -> None:
        check(self.hidden > 0, "hidden", self.hidden, "must be > 0")
        check(self.lr > 0, "lr", self.lr, "must be > 0")
        check(self.batch_size > 0, "batch_size", self.batch_size, "must be > 0")
        check(self.replay_size >= self.batch_size, "replay_size", self.replay_size, "must be >= batch_size")
        check(0 <= self.gamma < 1, "gamma", self.gamma, "must be in [0, 1)")
        check(0 <= self.revelation <= 1, "revelation", self.revelation, "must be in [0, 1]")
        check(
            0 <= self.eps_min <= self.eps_start <= 1,
            "eps_start",
            self.eps_start,
            "need 0 <= eps_min <= eps_start <= 1",
        )
        check(self.mode in ("idk", "egreedy", "softmax"), "mode", self.mode, "must be idk|egreedy|softmax")
        check(self.idk_rule in ("value", "heads"), "idk_rule", self.idk_rule, "must be value|heads")
        check(
            self.idk_rule == "value" or self.mode == "idk",
            "idk_rule",
            self.idk_rule,
            f"heads is an IDK rule: needs mode=idk, not {self.mode}",
        )
        check(
            self.idk_rule == "value" or self.device == "cpu",
            "device",
            self.device,
            "idk_rule=heads trains on the CPU (numpy) only",
        )
        check(self.heads >= 2, "heads", self.heads, "must be >= 2 (disagreement needs two heads)")
        check(0 < self.head_p <= 1, "head_p", self.head_p, "must be in (0, 1]")
        check(0 <= self.idk_agree <= 1, "idk_agree", self.idk_agree, "must be in [0, 1]")
        check(self.idk_spread >= 0, "idk_spread", self.idk_spread, "must be >= 0 (0 = off)")
        check(self.temperature > 0, "temperature", self.temperature, "must be > 0")
        check(self.idk_margin >= 0, "idk_margin", self.idk_margin, "must be >= 0")
        check(self.td_clip >= 0, "td_clip", self.td_clip, "must be >= 0 (0 = no clipping)")
        check(self.reveal_at in ("replay", "store"), "reveal_at", self.reveal_at, "must be replay|store")
        check(self.eps_decay >= 0, "eps_decay", self.eps_decay, "must be >= 0")
        check(self.eps_every > 0, "eps_every", self.eps_every, "must be > 0")
        try:
            check_device_spec(self.device)
        except DeviceError as e:
            check(False, "device", self.device, str(e).split(": ", 1)[1])


class IdkDQN(Agent):
    config_cls: ClassVar[type] = IdkDQNConfig
    contract_env: ClassVar[str] = "grasp-grid"
    trainer_defaults: ClassVar[dict[str, Any]] = {"learning_starts": 0}  # the paper has no warm-up

    def __init__(
        self, observation_space: gym.Space, action_space: gym.Space, config: IdkDQNConfig, seed: int = 0
    ):
        super().__init__(observation_space, action_space, config, seed)
        if not (isinstance(action_space, gym.spaces.Discrete) and action_space.n == N_ACTIONS):
            raise ValueError(f"idk-dqn needs Discrete({N_ACTIONS}) actions (grasp-grid), got {action_space}")
        if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"idk-dqn needs a flat Box image observation, got {observation_space}")
        self.cfg = config
        self.n_in = int(observation_space.shape[0])
        init_rng = np.random.default_rng([int(seed), 30])
        self.n_heads = config.heads if config.idk_rule == "heads" else 1
        q = (
            HeadsQ(self.n_in, config.hidden, N_ACTIONS, self.n_heads, rng=init_rng)
            if self.n_heads > 1
            else NumpyQ(self.n_in, config.hidden, N_ACTIONS, rng=init_rng)
        )
        if config.mode == "idk" and self.n_heads == 1:
            q.b[2][IDK] = config.idk_bias
        # the CPU trains the numpy network (the paper's path); CUDA the same network in torch,
        # initialised from the same draw (network.TorchQ)
        self.device = resolve_device(config.device)
        self.q: NumpyQ | TorchQ = q if self.device.type == "cpu" else TorchQ(q, self.device)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 3]))
        # the heads rule decides IDK from the heads' disagreement: its IDK output is never chosen
        self.n_greedy = N_ACTIONS if config.mode == "idk" and self.n_heads == 1 else IDK
        cap = config.replay_size
        self.r_obs = np.zeros((cap, self.n_in), np.float32)
        self.r_next = np.zeros((cap, self.n_in), np.float32)
        self.r_act = np.zeros(cap, np.int64)  # the executed action (0-6), or IDK
        self.r_idk = np.zeros(cap, bool)  # an "I don't know" step: replayed as r_act or as IDK
        self.r_u = np.zeros(cap, np.float32)  # the storage-time revelation draw (reveal_at=store)
        self.r_rew = np.zeros(cap, np.float32)
        self.r_term = np.zeros(cap, np.float32)
        self.r_mask = np.ones((cap, self.n_heads), bool)  # heads rule: each head's bootstrap sample
        self.r_pos = self.r_size = 0
        self.epoch = 0
        self.counts = {"idk": 0, "eps_random": 0, "steps": 0}
        self.total_idk = self.total_eps_random = 0
        self._pending: tuple[np.ndarray, int, bool] | None = None  # (obs, executed, was IDK) of the last act

    # -- acting --------------------------------------------------------------------------------
    @property
    def epsilon(self) -> float:
        c = self.cfg
        if c.mode != "egreedy":
            return 0.0
        return max(c.eps_min, c.eps_start - c.eps_decay * (self.epoch // c.eps_every))

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q (8,) for one observation (the heads rule: the mean over its heads)."""
        return self.q_batch(np.asarray(obs, np.float32).reshape(1, -1))[0]

    def q_batch(self, x: np.ndarray) -> np.ndarray:
        """Q (B, 8) for x (B, N^2) (the heads rule: the mean over its heads)."""
        q = self.q.forward(x)
        return q if self.n_heads == 1 else q.reshape(len(x), self.n_heads, -1).mean(1)

    def idk_images(self, x: np.ndarray) -> np.ndarray:
        """Where this agent's rule says "I don't know", for a batch x (B, N^2): bool (B,)."""
        c = self.cfg
        q = self.q.forward(np.asarray(x, np.float32))
        if c.mode != "idk":
            return np.zeros(len(x), bool)
        if self.n_heads > 1:
            _, agree, spread = head_uncertainty(q.reshape(len(x), self.n_heads, -1), IDK)
            return idk_fires(agree, spread, c.idk_agree, c.idk_spread)
        best = q[:, :IDK].max(1)
        return q[:, IDK] > best if c.idk_margin == 0 else q[:, IDK] >= best - c.idk_margin

    def decide(self, obs: np.ndarray, explore: bool) -> tuple[int, str]:
        """(executed action, why) for one observation; why in greedy|idk|eps_random.

        IDK mode: IDK wins when Q(s, IDK) >= max_a Q(s, a) - ``idk_margin`` (default 0.5: also
        within the margin, where the network cannot tell its best action from a random one). With
        ``idk_margin=0`` the paper's strict argmax over all 8 outputs (§V-B2: "if the model finds
        that choosing a random action has more value than all other actions then it will execute
        that random action"; a tie goes to the action). ``idk_rule="heads"``: IDK where the bootstrapped
        heads disagree (:mod:`~teachbot.agents.idk_dqn.heads`). Softmax mode: a Boltzmann draw when
        exploring (why: eps_random when it is not the greedy action), the greedy action otherwise.
        """
        if self.cfg.mode == "egreedy" and explore and self.rng.random() < self.epsilon:
            return int(self.rng.integers(IDK)), "eps_random"
        if self.n_heads > 1:  # the heads rule: "I don't know" where the heads disagree (heads.py)
            qk = self.q.forward(np.asarray(obs, np.float32).reshape(1, -1)).reshape(self.n_heads, -1)
            a_star, agree, spread = head_uncertainty(qk, IDK)
            if idk_fires(agree, spread, self.cfg.idk_agree, self.cfg.idk_spread):
                return int(self.rng.integers(IDK)), "idk"
            return int(a_star), "greedy"
        q = self.q_values(obs)
        if self.cfg.mode == "softmax":
            best = int(np.argmax(q[:IDK]))
            if not explore:
                return best, "greedy"
            z = (q[:IDK] - q[best]) / self.cfg.temperature  # Boltzmann over the 7 real actions
            p = np.exp(z)
            a = int(self.rng.choice(IDK, p=p / p.sum()))
            return a, "greedy" if a == best else "eps_random"
        best = int(np.argmax(q[:IDK]))
        m = self.cfg.idk_margin
        idk_wins = q[IDK] > q[best] if m == 0 else q[IDK] >= q[best] - m
        if self.cfg.mode != "idk" or not idk_wins:
            return best, "greedy"
        return int(self.rng.integers(IDK)), "idk"  # "I don't know": a random one of the other seven

    def act(self, obs: Any, explore: bool) -> np.ndarray:
        a, why = self.decide(obs, explore)
        if explore:  # a training step: remember the decision for the transition update() will get
            self._pending = (np.array(obs, np.float32, copy=True).reshape(-1), a, why == "idk")
            self.counts["steps"] += 1
            if why in ("idk", "eps_random"):
                self.counts[why] += 1
        return np.asarray(a, np.int64)

    # -- learning ------------------------------------------------------------------------------
    def make_sampler(self, env: gym.Env, replay: ReplayRequest) -> LatestSampler:
        refuse_her(self, replay, "stores its own decisions and learns from its own replay")
        return LatestSampler(once=True)

    def remember(
        self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, terminated: bool
    ) -> int:
        """Store one transition under the agent's decision.

        Returns the label it would be replayed under with a storage-time draw: the executed action,
        or IDK for an "I don't know" step that the draw did not reveal (with ``reveal_at="replay"``
        that draw is only recorded; each replay draws again). -1: dropped.
        """
        o = np.asarray(obs, np.float32).reshape(-1)
        act, was_idk = int(action), False
        p = self._pending
        if p is not None and p[1] == act and np.array_equal(p[0], o):
            was_idk = p[2]
        self._pending = None
        if act == IDK and self.cfg.mode != "idk":
            return -1  # the env resolved an IDK we did not choose: the control never trains IDK
        i = self.r_pos
        if self.n_heads > 1:  # its bootstrap mask; the heads' IDK output is never a label
            self.r_mask[i] = self.rng.random(self.n_heads) < self.cfg.head_p
            was_idk = False
        u = float(self.rng.random()) if was_idk else 0.0
        self.r_obs[i], self.r_act[i], self.r_rew[i] = o, act, reward
        self.r_idk[i], self.r_u[i] = was_idk, u
        self.r_next[i], self.r_term[i] = np.asarray(next_obs, np.float32).reshape(-1), float(terminated)
        self.r_pos = (i + 1) % self.cfg.replay_size
        self.r_size = min(self.r_size + 1, self.cfg.replay_size)
        return IDK if was_idk and u >= self.cfg.revelation else act

    def replay_labels(self, idx: np.ndarray) -> np.ndarray:
        """The action each replayed sample trains (the revelation factor rho, §V-B2).

        An "I don't know" step is "revealed as if it had been chosen by the model" (its executed
        action) with probability rho, else trained as the choice of a random action (IDK). The paper
        reveals "at a later stage during training": ``reveal_at="replay"`` draws anew each time the
        sample is replayed (so one experience teaches both Q(s, a) and Q(s, IDK)); ``"store"`` uses
        the one draw made when it was stored.
        """
        u = self.rng.random(len(idx)) if self.cfg.reveal_at == "replay" else self.r_u[idx]
        return np.where(self.r_idk[idx] & (u >= self.cfg.revelation), IDK, self.r_act[idx])

    def train_step(self) -> dict[str, float]:
        """One SGD step on a random batch from the replay (none until it holds ``batch_size``)."""
        batch_size = self.cfg.batch_size
        if self.r_size < batch_size:
            return {}
        idx = self.rng.choice(self.r_size, size=batch_size, replace=False)
        extra = {"mask": self.r_mask[idx]} if self.n_heads > 1 else {}
        loss = self.q.sgd_step(
            self.r_obs[idx],
            self.replay_labels(idx),
            self.r_rew[idx],
            self.r_next[idx],
            self.r_term[idx],
            self.cfg.gamma,
            self.n_greedy,
            self.cfg.lr,
            self.cfg.loss,
            self.cfg.td_clip,
            (-1.0 / (1.0 - self.cfg.gamma), 1.0) if self.cfg.target_clip else None,
            **extra,
        )
        return {"loss": loss}

    def update(self, batch: Batch) -> dict[str, float]:
        """Store the batch's transitions (normally the single newest one), then one SGD step."""
        acts = np.asarray(batch.action).reshape(-1)
        obs, nxt = np.asarray(batch.obs), np.asarray(batch.next_obs)  # flat Box observations
        for k in range(len(acts)):
            self.remember(obs[k], int(acts[k]), float(batch.reward[k]), nxt[k], bool(batch.terminated[k]))
        return self.train_step()

    def on_episode_end(self, buffer: Any = None) -> dict[str, float]:
        """Close an epoch: report its IDK / epsilon-random counts, then advance epsilon's schedule."""
        out = {
            "idk": float(self.counts["idk"]),
            "eps_random": float(self.counts["eps_random"]),
            "epsilon": self.epsilon,
        }
        self.total_idk += self.counts["idk"]
        self.total_eps_random += self.counts["eps_random"]
        self.counts = {"idk": 0, "eps_random": 0, "steps": 0}
        self.epoch += 1
        self._pending = None
        return out

    # -- persistence ---------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        n = self.r_size
        return {
            "q": self.q.torch_state(),
            "replay": {
                "obs": torch.from_numpy(self.r_obs[:n].copy()),
                "next_obs": torch.from_numpy(self.r_next[:n].copy()),
                "action": torch.from_numpy(self.r_act[:n].copy()),
                "idk": torch.from_numpy(self.r_idk[:n].copy()),
                "u": torch.from_numpy(self.r_u[:n].copy()),
                "reward": torch.from_numpy(self.r_rew[:n].copy()),
                "terminated": torch.from_numpy(self.r_term[:n].copy()),
                "mask": torch.from_numpy(self.r_mask[:n].copy()),
                "pos": self.r_pos,
                "size": n,
            },
            "rng": self.rng.bit_generator.state,
            "epoch": self.epoch,
            "counts": dict(self.counts),
            "totals": [self.total_idk, self.total_eps_random],
            "mode": self.cfg.mode,
            "n_inputs": self.n_in,
            "hidden": self.cfg.hidden,
            "heads": self.n_heads,
            "idk_rule": [self.cfg.idk_agree, self.cfg.idk_spread] if self.n_heads > 1 else [],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        heads = int(state.get("heads", 1))
        if state["n_inputs"] != self.n_in or state["hidden"] != self.cfg.hidden or heads != self.n_heads:
            raise ValueError(
                f"checkpoint is a {state['n_inputs']}-{state['hidden']} network with {heads} head(s), "
                f"this agent is {self.n_in}-{self.cfg.hidden} with {self.n_heads}"
            )
        self.q.load_torch_state(state["q"])
        rp = state["replay"]
        n = int(rp["size"])
        self.r_obs[:n], self.r_next[:n] = rp["obs"].numpy(), rp["next_obs"].numpy()
        self.r_act[:n], self.r_rew[:n], self.r_term[:n] = (
            rp["action"].numpy(),
            rp["reward"].numpy(),
            rp["terminated"].numpy(),
        )
        if "mask" in rp:
            self.r_mask[:n] = rp["mask"].numpy()
        if "idk" in rp:
            self.r_idk[:n], self.r_u[:n] = rp["idk"].numpy(), rp["u"].numpy()
        else:  # an older checkpoint stored the drawn label: IDK steps are already resolved
            self.r_idk[:n], self.r_u[:n] = False, 0.0
        self.r_pos, self.r_size = int(rp["pos"]), n
        self.rng.bit_generator.state = state["rng"]
        self.epoch = int(state["epoch"])
        self.counts = {k: int(v) for k, v in state["counts"].items()}
        self.total_idk, self.total_eps_random = (int(v) for v in state["totals"])
        self._pending = None


@register(
    "agent",
    "idk-dqn",
    description="the Pi grasper's Q-network with an 'I don't know' output and revelation factor (Sreedhar)",
)
class IdkDQNAgent(IdkDQN):
    pass


@dataclass(frozen=True)
class EgreedyDQNConfig(IdkDQNConfig):
    mode: Literal["idk", "egreedy", "softmax"] = field(
        "egreedy", "idk: 'I don't know' + revelation; egreedy: control; softmax: Boltzmann exploration"
    )


@register(
    "agent",
    "egreedy-dqn",
    description="the Pi grasper paper's control: the same Q-network, epsilon-greedy (Mnih et al.)",
)
class EgreedyDQNAgent(IdkDQN):
    config_cls: ClassVar[type] = EgreedyDQNConfig
