"""Dynamics perturbation of the arm model: the "real" arm and dynamics randomization (Deep RL for Robotic Manipulation §2.1.5).

Following Peng et al. (Deep RL for Robotic Manipulation [20], §2.1.5) the randomised quantities are the link masses, the
joint damping, the position-controller gain, observation noise and (in place of the time step
between actions) a one-step action delay. Joint friction is randomised too (XM430 servos differ).
:class:`ArmDynamics` is one concrete perturbation, :class:`DynamicsRanges` the distribution it
is drawn from; :func:`apply_dynamics` writes a perturbation into an ``MjModel`` from its nominal
values, so it can be re-applied every episode without drift.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from teachbot.robots.arm.model import LINK_BODIES


def _ones() -> tuple[float, ...]:
    return (1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class ArmDynamics:
    """One perturbation of the nominal arm. Scales are per link/joint (4 values each).

    mass_scale: link masses (and inertias) x this.
    damping_scale: joint damping x this.
    kp_scale: servo position gain x this.
    friction_scale: joint frictionloss x this.
    obs_noise_pos: std of Gaussian noise added to joint-angle readings [rad].
    obs_noise_vel: std of Gaussian noise added to joint-velocity readings [rad/s].
    action_delay: commands take effect this many control steps late (0 or more).
    """

    mass_scale: tuple[float, ...] = field(default_factory=_ones)
    damping_scale: tuple[float, ...] = field(default_factory=_ones)
    kp_scale: tuple[float, ...] = field(default_factory=_ones)
    friction_scale: tuple[float, ...] = field(default_factory=_ones)
    obs_noise_pos: float = 0.0
    obs_noise_vel: float = 0.0
    action_delay: int = 0

    def __post_init__(self) -> None:
        for name in ("mass_scale", "damping_scale", "kp_scale", "friction_scale"):
            v = np.asarray(getattr(self, name), float)
            if v.shape != (4,) or not np.all(v > 0):
                raise ValueError(f"ArmDynamics.{name}={getattr(self, name)}: need 4 positive scales")
        if self.obs_noise_pos < 0 or self.obs_noise_vel < 0 or self.action_delay < 0:
            raise ValueError(f"ArmDynamics: noise stds and action_delay must be >= 0, got {self}")


NOMINAL = ArmDynamics()


@dataclass(frozen=True)
class DynamicsRanges:
    """Uniform ranges the perturbation scales are drawn from (per link/joint, independently).

    action_delays: the delay is drawn uniformly from these values.
    """

    mass: tuple[float, float] = (0.8, 1.2)  # issue: masses +-20%
    damping: tuple[float, float] = (0.6, 1.5)
    kp: tuple[float, float] = (0.8, 1.2)
    friction: tuple[float, float] = (0.6, 1.5)
    obs_noise_pos: float = 0.002  # ~1.3 encoder ticks of an XM430 (0.088 deg/tick)
    obs_noise_vel: float = 0.02
    action_delays: tuple[int, ...] = (0, 1)

    def sample(self, rng: np.random.Generator) -> ArmDynamics:
        u = lambda lohi: tuple(float(x) for x in rng.uniform(lohi[0], lohi[1], 4))  # noqa: E731
        mass, damping, kp, friction = u(self.mass), u(self.damping), u(self.kp), u(self.friction)
        delay = int(self.action_delays[int(rng.integers(len(self.action_delays)))])
        return ArmDynamics(mass, damping, kp, friction, self.obs_noise_pos, self.obs_noise_vel, delay)


# The stand-in for hardware: drawn once per real_seed from these ranges, always one step late.
REAL_RANGES = DynamicsRanges(action_delays=(1,))


@dataclass
class Nominal:
    """Nominal values of the randomised model fields (copied once, so re-applying never drifts)."""

    body_ids: np.ndarray
    body_mass: np.ndarray
    body_inertia: np.ndarray
    damping: np.ndarray
    friction: np.ndarray
    gain: np.ndarray
    bias: np.ndarray

    @classmethod
    def of(cls, model) -> Nominal:  # model: mujoco.MjModel
        import mujoco

        ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in LINK_BODIES])
        return cls(
            ids,
            model.body_mass[ids].copy(),
            model.body_inertia[ids].copy(),
            model.dof_damping.copy(),
            model.dof_frictionloss.copy(),
            model.actuator_gainprm[:, 0].copy(),
            model.actuator_biasprm[:, 1].copy(),
        )


def apply_dynamics(model, nominal: Nominal, dyn: ArmDynamics) -> None:
    """Write ``dyn`` into ``model`` (masses, inertias, damping, friction, servo gain) from ``nominal``."""
    ms = np.asarray(dyn.mass_scale)
    model.body_mass[nominal.body_ids] = nominal.body_mass * ms
    model.body_inertia[nominal.body_ids] = nominal.body_inertia * ms[:, None]
    model.dof_damping[:] = nominal.damping * np.asarray(dyn.damping_scale)
    model.dof_frictionloss[:] = nominal.friction * np.asarray(dyn.friction_scale)
    kp = np.asarray(dyn.kp_scale)
    model.actuator_gainprm[:, 0] = nominal.gain * kp  # position servo: force = kp (ctrl - q)
    model.actuator_biasprm[:, 1] = nominal.bias * kp
