"""teachbot: teach robots tasks by learning, in simulation first, then on real low-cost hardware."""

from teachbot.registry import entries, install_gym_hook, make, make_env, register

__version__ = "0.1.0"
__all__ = ["entries", "make", "make_env", "register", "__version__"]

# Register every teachbot env with gymnasium (``gymnasium.make("teachbot/ArmReach-v0")``) without
# importing gymnasium, MuJoCo or torch here: a source scan finds the env names, and gymnasium gets
# them when it is imported (at once if it already is). So ``import teachbot`` stays light, and a
# numpy-only install (the Pi grasper) imports it without MuJoCo or torch.
install_gym_hook()
