"""teachbot: teach robots tasks by learning, in simulation first, then on real low-cost hardware."""

from teachbot.registry import entries, make, make_env, register

__version__ = "0.1.0"
__all__ = ["entries", "make", "make_env", "register", "__version__"]

# Register every teachbot env with gymnasium (``gymnasium.make("teachbot/ArmReach-v0")``).
# Env modules import only numpy/mujoco at top level, so this stays cheap.
try:
    entries("env")
except ModuleNotFoundError as _e:  # a numpy-only install (the Pi grasper, issue 19): no MuJoCo envs
    if _e.name not in ("mujoco", "torch"):
        raise
