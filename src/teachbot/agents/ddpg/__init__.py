"""DDPG (Deep RL for Robotic Manipulation, Algorithm 1, Table 4.1); pair it with :mod:`teachbot.agents.her` for goal tasks."""

from teachbot.agents.ddpg.agent import DDPGAgent, DDPGConfig, DDPGLosses, soft_update
from teachbot.agents.ddpg.normalizer import Normalizer

__all__ = ["DDPGAgent", "DDPGConfig", "DDPGLosses", "Normalizer", "soft_update"]
