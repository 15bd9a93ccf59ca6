"""MJCF model of the 4-joint ROBOTIS OpenMANIPULATOR-X, written from its published dimensions.

Frames (metres, base frame at the centre of the base plate on the table, z up, x forward):

* joint 1 (yaw, z axis) at (0.012, 0, 0.017 + 0.019);
* joint 2 (pitch, y axis) 0.0595 m above joint 1;
* joint 3 (pitch) at (0.024, 0, 0.128) from joint 2;
* joint 4 (pitch) at (0.124, 0, 0) from joint 3;
* the ``tool`` site (tool centre) 0.126 m beyond joint 4 (gripper palm at 0.0817 m).

With all joints at 0 the upper arm points up and forearm + gripper point forward. A positive
pitch angle tilts the link forward/down (right-hand rule about +y), as on the real arm.

XM430-W350 servos are MuJoCo ``position`` actuators: torque = kp (target - q) - kv qdot with
kp = 50 N m/rad, clamped to +-4.1 N m (stall torque); kv = 2.1 N m s/rad (the servo's D gain, not
given in the issue) makes a 0.1 rad step settle in ~0.15 s with ~5% overshoot. The joints carry
frictionloss 0.1, armature 0.1 and viscous damping 0.85 N m s/rad = stall torque / no-load speed
(4.1 N m / 4.8 rad/s, the motor's back-EMF), so a saturated servo tops out at the XM430's 46 rpm.
Primitive geoms only. The forearm and gripper collide with the
floor; nothing collides with itself (self-collision of this 4-link arm is rare in its joint ranges
and contact detection would cost time every substep).

Physics: ``timestep`` 10 ms with the ``implicitfast`` integrator (damping integrated implicitly;
omega*dt = 0.22 for this servo, so the step is stable), 5 substeps per command: a 50 ms control
period (20 Hz). Measured against a 1 ms-step reference over 200 random env commands: one 50 ms
command moves the tool to within 0.8 mm (mean 0.26 mm) of the reference (5 ms steps: 0.33 mm, at
twice the cost) -- small against the 4 cm goal radius, and a batched env step costs only five
MuJoCo steps. (``arm-reach-real`` can use finer steps: discretisation is part of its reality gap.)
The constraint solver's warm start is disabled, so a step depends only on (qpos, qvel, ctrl):
``mujoco.rollout`` of many envs is then bit-identical to stepping each MjData (costs nothing here).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# --- published geometry -------------------------------------------------------------------
J1_POS = (0.012, 0.0, 0.017 + 0.019)
J2_OFFSET = (0.0, 0.0, 0.0595)
J3_OFFSET = (0.024, 0.0, 0.128)
J4_OFFSET = (0.124, 0.0, 0.0)
TOOL_OFFSET = 0.126
PALM_OFFSET = 0.0817

JOINT_NAMES = ("joint1", "joint2", "joint3", "joint4")
JOINT_LOW = np.array([-np.pi, -1.5, -1.5, -1.7])
JOINT_HIGH = np.array([np.pi, 1.5, 1.4, 1.97])
# ROBOTIS's "init pose" of the OpenMANIPULATOR-X: tool at about (0.134, 0, 0.260) m.
HOME = np.array([0.0, -1.05, 0.35, 0.70])
LINK_MASSES = (0.12, 0.14, 0.13, 0.10)  # link1..link4 (link4 includes the gripper) [kg]
LINK_BODIES = ("link1", "link2", "link3", "link4")

KP = 50.0
FORCE_LIMIT = 4.1
FRICTIONLOSS = 0.1
ARMATURE = 0.1
DAMPING = 0.85  # N m s/rad: back-EMF, stall torque / no-load speed = 4.1 / 4.8
KV = 2.1  # N m s/rad: the servo's derivative gain (inside the 4.1 N m clamp)
TIMESTEP = 0.01
N_SUBSTEPS = 5
# Physical joint stops sit slightly outside the commanded ranges: the safety layer never commands
# beyond JOINT_LOW/HIGH, and the stops only catch overshoot.
STOP_MARGIN = 0.05


@dataclass(frozen=True)
class ArmModelSpec:
    """Knobs of the generated MJCF (defaults = the nominal arm)."""

    timestep: float = TIMESTEP
    kp: float = KP
    damping: float = DAMPING
    kv: float = KV
    floor_collision: bool = True
    offscreen_size: int = 640


def _rod_inertia(mass: float, length: float, radius: float) -> str:
    """Diagonal inertia of a rod along its local x axis: (m r^2/2, m L^2/12, m L^2/12) +."""
    ax = 0.5 * mass * radius**2
    tr = mass * (3 * radius**2 + length**2) / 12.0
    return f"{ax:.6g} {tr:.6g} {tr:.6g}"


def _vec(v: tuple[float, ...]) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def arm_mjcf(spec: ArmModelSpec | None = None) -> str:
    """The MJCF text of the arm (with a floor, a light, a fixed ``workspace`` camera, a goal marker)."""
    spec = spec or ArmModelSpec()
    lo, hi = JOINT_LOW - STOP_MARGIN, JOINT_HIGH + STOP_MARGIN
    rng = [f"{a:.4f} {b:.4f}" for a, b in zip(lo, hi)]
    m1, m2, m3, m4 = LINK_MASSES
    tip_col = 'contype="2" conaffinity="0"' if spec.floor_collision else ""  # forearm + gripper hit the floor
    floor_col = 'contype="0" conaffinity="2"' if spec.floor_collision else 'contype="0" conaffinity="0"'
    s = spec.offscreen_size
    l2 = float(np.hypot(J3_OFFSET[0], J3_OFFSET[2]))
    return f"""
<mujoco model="open_manipulator_x">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{spec.timestep}" integrator="implicitfast" gravity="0 0 -9.81">
    <flag warmstart="disable"/>
  </option>
  <visual><global offwidth="{s}" offheight="{s}"/><quality shadowsize="0"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35"/></visual>
  <default>
    <joint damping="{spec.damping}" frictionloss="{FRICTIONLOSS}" armature="{ARMATURE}"/>
    <geom contype="0" conaffinity="0" rgba="0.85 0.85 0.88 1"/>
    <position kp="{spec.kp}" kv="{spec.kv}" forcerange="-{FORCE_LIMIT} {FORCE_LIMIT}"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.45 0.33" rgb2="0.5 0.4 0.3" width="256" height="256"/>
    <material name="board" texture="grid" texrepeat="6 6"/>
  </asset>
  <worldbody>
    <light name="key" castshadow="false" pos="0.3 -0.4 1.0" dir="-0.3 0.4 -1" diffuse="0.8 0.8 0.8" specular="0.2 0.2 0.2"/>
    <geom name="floor" type="plane" size="0.6 0.6 0.01" material="board" {floor_col}/>
    <camera name="workspace" pos="0.55 -0.5 0.42" xyaxes="0.700 0.714 0 -0.277 0.271 0.922" fovy="45"/>
    <camera name="top" pos="0 0 0.9" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="base" pos="0 0 0">
      <geom name="base_plate" type="box" pos="0 0 0.0085" size="0.05 0.05 0.0085" rgba="0.2 0.2 0.22 1"/>
      <geom name="base_servo" type="box" pos="0.012 0 0.0255" size="0.0185 0.0145 0.009" rgba="0.15 0.15 0.15 1"/>
      <body name="link1" pos="{_vec(J1_POS)}">
        <joint name="joint1" type="hinge" axis="0 0 1" range="{rng[0]}"/>
        <inertial pos="0 0 0.03" mass="{m1}" diaginertia="{_rod_inertia(m1, 0.0595, 0.02)}"/>
        <geom name="link1_geom" type="cylinder" fromto="0 0 0 0 0 0.0595" size="0.02" rgba="0.9 0.9 0.92 1"/>
        <body name="link2" pos="{_vec(J2_OFFSET)}">
          <joint name="joint2" type="hinge" axis="0 1 0" range="{rng[1]}"/>
          <inertial pos="{_vec(tuple(0.5 * np.array(J3_OFFSET)))}" mass="{m2}"
                    diaginertia="{_rod_inertia(m2, l2, 0.015)}"/>
          <geom name="link2_geom" type="capsule" fromto="0 0 0 {_vec(J3_OFFSET)}" size="0.016"/>
          <body name="link3" pos="{_vec(J3_OFFSET)}">
            <joint name="joint3" type="hinge" axis="0 1 0" range="{rng[2]}"/>
            <inertial pos="0.062 0 0" mass="{m3}" diaginertia="{_rod_inertia(m3, 0.124, 0.014)}"/>
            <geom name="link3_geom" {tip_col} type="capsule" fromto="0 0 0 {_vec(J4_OFFSET)}" size="0.014"/>
            <body name="link4" pos="{_vec(J4_OFFSET)}">
              <joint name="joint4" type="hinge" axis="0 1 0" range="{rng[3]}"/>
              <inertial pos="0.06 0 0" mass="{m4}" diaginertia="{_rod_inertia(m4, 0.12, 0.02)}"/>
              <geom name="palm" {tip_col} type="box" pos="{PALM_OFFSET / 2:.5f} 0 0" size="{PALM_OFFSET / 2:.5f} 0.018 0.014"
                    rgba="0.25 0.25 0.28 1"/>
              <geom name="finger_l" {tip_col} type="box" pos="{(PALM_OFFSET + TOOL_OFFSET) / 2:.5f} 0.012 0"
                    size="{(TOOL_OFFSET - PALM_OFFSET) / 2:.5f} 0.004 0.01" rgba="0.3 0.3 0.32 1"/>
              <geom name="finger_r" {tip_col} type="box" pos="{(PALM_OFFSET + TOOL_OFFSET) / 2:.5f} -0.012 0"
                    size="{(TOOL_OFFSET - PALM_OFFSET) / 2:.5f} 0.004 0.01" rgba="0.3 0.3 0.32 1"/>
              <site name="tool" pos="{TOOL_OFFSET} 0 0" size="0.006" rgba="1 0.2 0.2 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="goal" mocap="true" pos="0.2 0 0.15">
      <geom name="goal_marker" type="sphere" size="0.02" contype="0" conaffinity="0" rgba="0.1 0.9 0.2 0.6"/>
    </body>
  </worldbody>
  <actuator>
    <position name="servo1" joint="joint1"/>
    <position name="servo2" joint="joint2"/>
    <position name="servo3" joint="joint3"/>
    <position name="servo4" joint="joint4"/>
  </actuator>
  <sensor>
    <actuatorfrc name="effort1" actuator="servo1"/>
    <actuatorfrc name="effort2" actuator="servo2"/>
    <actuatorfrc name="effort3" actuator="servo3"/>
    <actuatorfrc name="effort4" actuator="servo4"/>
  </sensor>
</mujoco>
"""


@lru_cache(maxsize=8)
def _compiled(spec: ArmModelSpec) -> object:
    import mujoco

    return mujoco.MjModel.from_xml_string(arm_mjcf(spec))


def load_model(spec: ArmModelSpec | None = None):  # -> mujoco.MjModel
    """A fresh copy of the compiled arm model (compiled once per process and spec, then copied)."""
    import copy

    return copy.deepcopy(_compiled(spec or ArmModelSpec()))
