"""``sim-arm``: the simulated OpenMANIPULATOR-X (MuJoCo) behind the :class:`RobotDriver` interface.

read() -> RobotState(positions = 4 joint angles [rad], velocities [rad/s], efforts = servo torques
``actuator_force`` [N m], sensors = {"tool": tool-centre xyz [m], "goal": goal-marker xyz [m]}).
command(target) sets the 4 servo position targets and advances ``n_substeps`` physics steps in one
``mujoco.mj_step(model, data, nstep)`` call (no Python work per substep).
render(width, height, camera) -> uint8 (H, W, 3) via a lazily made ``mujoco.Renderer``.

The same driver is the "real" arm (fixed perturbed :class:`ArmDynamics`, noise, delay) and the
dynamics-randomised arm (``randomize=DynamicsRanges(...)``: re-drawn at every ``reset(rng=...)``).
``appearance_randomization`` re-draws link/floor colours and the light at every seeded reset
(domain randomization of rendered frames).
"""

from __future__ import annotations

import os
from collections import deque
from typing import Any

if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    # Headless: GLFW needs a display and EGL does not work on the project's machines. Must be set
    # before mujoco is first imported; an explicit MUJOCO_GL from the user wins.
    os.environ.setdefault("MUJOCO_GL", "osmesa")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from teachbot.registry import register  # noqa: E402
from teachbot.robots.arm.dynamics import (  # noqa: E402
    NOMINAL,
    REAL_RANGES,
    ArmDynamics,
    DynamicsRanges,
    Nominal,
    apply_dynamics,
)
from teachbot.robots.arm.model import HOME, JOINT_HIGH, JOINT_LOW, N_SUBSTEPS, ArmModelSpec, load_model  # noqa: E402
from teachbot.robots.base import RobotDriver, RobotError, RobotState  # noqa: E402

REAL_TIMESTEP, REAL_N_SUBSTEPS = 0.002, 25  # the "real" arm's physics: 2 ms x 25 = the same 50 ms
ARM_GEOMS = ("link1_geom", "link2_geom", "link3_geom", "palm", "finger_l", "finger_r", "base_plate")


@register(
    "robot", "sim-arm", description="simulated OpenMANIPULATOR-X (MuJoCo), 4 position servos, tool sensor"
)
class SimArm(RobotDriver):
    """MuJoCo OpenMANIPULATOR-X.

    dynamics: a fixed perturbation of the nominal arm (default nominal).
    randomize: if given, a new perturbation is drawn from it at every ``reset(rng=...)``.
    n_substeps: physics steps per command (timestep 10 ms -> 50 ms control period by default).
    appearance_randomization: re-draw colours/lighting at every ``reset(rng=...)``.
    """

    n_joints = 4
    #: render sizes kept open at once (each Renderer holds an offscreen GL context)
    MAX_RENDERERS = 4

    def __init__(
        self,
        dynamics: ArmDynamics | None = None,
        randomize: DynamicsRanges | None = None,
        n_substeps: int = N_SUBSTEPS,
        appearance_randomization: bool = False,
        spec: ArmModelSpec | None = None,
        noise_seed: int = 0,
    ):
        if n_substeps < 1:
            raise ValueError(f"n_substeps={n_substeps}: must be >= 1")
        self.model = load_model(spec or ArmModelSpec())
        self.data = mujoco.MjData(self.model)
        self.n_substeps = int(n_substeps)
        self.control_dt = self.n_substeps * float(self.model.opt.timestep)
        self.nominal = Nominal.of(self.model)
        self.randomize = randomize
        self.appearance_randomization = appearance_randomization
        self._rgba0 = self.model.geom_rgba.copy()
        self._mat_rgba0 = self.model.mat_rgba.copy()
        self._light0 = (self.model.light_diffuse.copy(), self.model.light_pos.copy())
        self._tool = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "tool")
        self._noise_rng = np.random.default_rng(noise_seed)
        self._pending: deque[np.ndarray] = deque()
        self._renderers: dict[tuple[int, int], Any] = {}  # (h, w) -> Renderer, least recent first
        self.connected = False
        self.dynamics = NOMINAL
        self.set_dynamics(dynamics or NOMINAL)

    # --- RobotDriver ---------------------------------------------------------------------------
    def connect(self) -> None:
        self.connected = True

    def set_dynamics(self, dyn: ArmDynamics) -> None:
        apply_dynamics(self.model, self.nominal, dyn)
        self.dynamics = dyn

    def read(self) -> RobotState:
        if not self.connected:
            raise RobotError("sim-arm: read() before connect()")
        d = self.data
        q, v = self.noisy(d.qpos.copy(), d.qvel.copy())
        sensors = {"tool": d.site_xpos[self._tool].copy(), "goal": d.mocap_pos[0].copy()}
        return RobotState(q, v, d.actuator_force.copy(), sensors)

    def noisy(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint readings with this arm's observation noise added (in place; from the seeded stream)."""
        dyn = self.dynamics
        if dyn.obs_noise_pos > 0:
            q += self._noise_rng.normal(0.0, dyn.obs_noise_pos, 4)
        if dyn.obs_noise_vel > 0:
            v += self._noise_rng.normal(0.0, dyn.obs_noise_vel, 4)
        return q, v

    def command(self, target: np.ndarray, **kwargs: Any) -> None:
        if not self.connected:
            raise RobotError("sim-arm: command() before connect()")
        t = np.asarray(target, dtype=np.float64)
        if t.shape != (4,) or not np.isfinite(t).all():
            raise RobotError(f"sim-arm: refusing target {t}")
        self.advance(t)
        mujoco.mj_kinematics(self.model, self.data)  # so site_xpos matches the integrated qpos

    def advance(self, target: np.ndarray) -> None:
        """Unchecked command for callers that already validated ``target``: apply the action delay,
        set the servo targets, step ``n_substeps`` (site positions are not refreshed)."""
        self.data.ctrl[:] = self.delayed(target)
        mujoco.mj_step(self.model, self.data, nstep=self.n_substeps)

    def delayed(self, target: np.ndarray) -> np.ndarray:
        """The target that takes effect now: ``target`` itself, or the one ``action_delay`` commands ago."""
        if self.dynamics.action_delay == 0:
            return target
        self._pending.append(np.array(target, dtype=np.float64))
        return self._pending.popleft()

    def stop(self) -> None:
        """Hold the present angles (servos keep torque on, as a Dynamixel in position mode)."""
        hold = np.clip(self.data.qpos, JOINT_LOW, JOINT_HIGH)
        self.data.ctrl[:] = hold
        self._pending = deque(hold.copy() for _ in range(self.dynamics.action_delay))

    def close(self) -> None:
        self.connected = False
        for r in self._renderers.values():
            close_renderer(r)
        self._renderers.clear()

    def reset(
        self, positions: np.ndarray | None = None, rng: np.random.Generator | None = None
    ) -> RobotState:
        """Jump to ``positions`` (default HOME) at rest. With ``rng``: re-draw randomised dynamics,
        appearance and the observation-noise stream from it (reproducible per seed)."""
        self.connect()
        q0 = np.asarray(HOME if positions is None else positions, dtype=np.float64)
        if q0.shape != (4,) or not np.isfinite(q0).all():
            raise RobotError(f"sim-arm: bad reset angles {q0}")
        if rng is not None:
            if self.randomize is not None:
                self.set_dynamics(self.randomize.sample(rng))
            self._noise_rng = np.random.default_rng(int(rng.integers(2**63)))
            if self.appearance_randomization:
                self.randomize_appearance(rng)
        m, d = self.model, self.data
        goal = d.mocap_pos.copy()
        mujoco.mj_resetData(m, d)
        d.mocap_pos[:] = goal
        d.qpos[:] = q0
        d.ctrl[:] = q0
        self._pending = deque(q0.copy() for _ in range(self.dynamics.action_delay))
        mujoco.mj_forward(m, d)
        return self.read()

    # --- extras -------------------------------------------------------------------------------
    def get_state(self) -> np.ndarray:
        """The full physics state (time, 4 qpos, 4 qvel) for save/restore, e.g. by planners."""
        out = np.zeros(mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(self.model, self.data, out, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        return out

    def set_state(self, state: np.ndarray) -> None:
        """Restore a :meth:`get_state` snapshot (servo targets and delay queue are left as they are)."""
        mujoco.mj_setState(
            self.model, self.data, np.asarray(state, dtype=np.float64), mujoco.mjtState.mjSTATE_FULLPHYSICS
        )
        mujoco.mj_forward(self.model, self.data)

    def set_goal(self, xyz: np.ndarray) -> None:
        """Move the (visual only) goal marker."""
        self.data.mocap_pos[0] = np.asarray(xyz, dtype=np.float64)

    def restore_appearance(self) -> None:
        """Undo :meth:`randomize_appearance`: the model's own colours and light."""
        m = self.model
        m.geom_rgba[:] = self._rgba0
        m.mat_rgba[:] = self._mat_rgba0
        m.light_diffuse[:], m.light_pos[:] = self._light0

    def randomize_appearance(self, rng: np.random.Generator) -> None:
        """Domain randomization of rendered frames: link/floor colours, light colour and position."""
        m = self.model
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in ARM_GEOMS]
        m.geom_rgba[:] = self._rgba0
        m.geom_rgba[ids, :3] = rng.uniform(0.1, 1.0, (len(ids), 3))
        m.mat_rgba[:] = self._mat_rgba0
        m.mat_rgba[:, :3] = rng.uniform(0.5, 1.5, (m.nmat, 3)) * self._mat_rgba0[:, :3]
        diffuse, pos = self._light0
        m.light_diffuse[:] = np.clip(diffuse * rng.uniform(0.4, 1.3, diffuse.shape), 0, 1)
        m.light_pos[:] = pos + rng.uniform(-0.3, 0.3, pos.shape)

    def render(self, width: int = 128, height: int = 128, camera: str | int = "workspace") -> np.ndarray:
        """An RGB frame (height, width, 3) uint8 from ``camera`` ("workspace", "top" or -1 free)."""
        key = (int(height), int(width))
        if key[0] < 1 or key[1] < 1:
            raise ValueError(f"render size {width}x{height}: width and height must be >= 1")
        r = self._renderers.pop(key, None)
        if r is None:
            r = mujoco.Renderer(self.model, height=key[0], width=key[1])
            while len(self._renderers) >= self.MAX_RENDERERS:  # each holds a GL context: bound them
                close_renderer(self._renderers.pop(next(iter(self._renderers))))  # least recently used
        self._renderers[key] = r  # (re)inserted last: dict order is the recency order
        r.update_scene(self.data, camera=camera)
        return np.asarray(r.render(), dtype=np.uint8)

    def __del__(self) -> None:
        for r in getattr(self, "_renderers", {}).values():
            try:
                close_renderer(r)
            except Exception:  # noqa: BLE001 - interpreter shutdown
                pass


def close_renderer(r: Any) -> None:
    """Close a mujoco Renderer in its own GL context. ``Renderer.close`` frees the MjrContext's GL
    objects in whatever context is current; with several renderers that is another one's, whose
    textures and buffers it then deletes (measured: later frames of the others came out garbled)."""
    ctx = getattr(r, "_gl_context", None)
    if ctx is not None:
        ctx.make_current()
    r.close()


def real_arm(real_seed: int = 0, appearance_randomization: bool = False) -> SimArm:
    """The "real" arm: REAL_RANGES drawn with ``real_seed``, one-step delay, noise, and finer physics
    (2 ms steps instead of the sim's 10 ms, so time discretisation is part of the reality gap)."""
    dyn = REAL_RANGES.sample(np.random.default_rng(real_seed))
    return SimArm(
        dynamics=dyn,
        n_substeps=REAL_N_SUBSTEPS,
        spec=ArmModelSpec(timestep=REAL_TIMESTEP),
        appearance_randomization=appearance_randomization,
    )
