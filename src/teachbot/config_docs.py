"""Doc lines for ``teachbot config show`` where the code itself has none.

Agents and the trainer carry a doc per field (:func:`teachbot.config.field`) and every experiment
declares ``option_docs`` (:class:`teachbot.experiments.base.Experiment`), so nothing here is needed
for them. Env factories are plain functions whose docstrings name only some parameters; their doc
lines live here, next to the command that prints them. ``tests/ux/test_config_show.py`` fails when
a registered env kwarg or an option an experiment reads has no doc line, so a new parameter cannot
be added undocumented.
"""

from __future__ import annotations

#: env kwarg -> doc line, for every env that has the kwarg (an env-specific entry wins)
ENV_KWARG_DOCS: dict[str, str] = {
    "max_episode_steps": "steps per episode before the episode is truncated",
    "action_scale": "largest change per command per unit action (also the safety layer's max change)",
    "distance_threshold": "success radius round the goal: sparse reward 0 inside, -1 outside",
    "goal_mode": "fixed (FIXED_GOAL, in front) | front (Eq. 4.1, x >= 0) | sphere (Eq. 4.1)",
    "fixed_goal": "the goal xyz [m] of goal_mode=fixed (None: FIXED_GOAL = (0.17, 0, 0.17))",
    "start": "start joint angles [rad] at each reset (None: HOME)",
    "effort_limit": "|effort| above which the safety layer locks the robot down (None: no limit)",
    "render_mode": "None, or 'rgb_array': render() returns an RGB frame",
    "render_size": "(height, width) of rendered frames [px]",
    "robot": "a robot spec (teachbot.robots.spec: 'sim', a registered robot name, a dict config) or a driver",
}

#: (env name, kwarg) -> doc line
ENV_SPECIFIC_DOCS: dict[tuple[str, str], str] = {
    ("arm-reach", "n_substeps"): "MuJoCo 10 ms substeps per 50 ms control step (a sim-arm setting)",
    ("arm-reach", "effort_limit"): "|servo torque| [N m] that trips the safety lockdown (None: no limit)",
    (
        "arm-reach-real",
        "real_seed",
    ): "which perturbed arm: dynamics drawn once from REAL_RANGES with this seed",
    ("arm-reach-real", "robot"): "an arm spec or driver (default the sim-real arm, e.g. 'sim-real:3')",
    ("point-reach", "action_scale"): "position change per unit action [table units] (also the max change)",
    ("point-reach", "distance_threshold"): "success radius round the goal [table units]",
    ("point-reach", "fixed_goal"): "True: the goal is always (0.7, 0.5); False: uniform in [-0.9, 0.9]^2",
    ("point-reach", "effort_limit"): "|servo effort| that trips the safety lockdown",
    ("arena", "start"): "start mark (seed 004 §4.2): bottom-left | bottom-centre | bottom-right | centre",
    ("arena", "history"): "reading frames in the observation (t, t-1, ...): 4 values each",
    ("arena", "continuous"): "Experiment G: the action is 4 activations in [0, 1] (direction and speed)",
    ("arena", "faulty_sensor"): "front | rear | right | left: add U(-150, 150) cm to it (Experiment E)",
    ("arena", "faulty_motor"): "left | right: that track runs at half speed (Experiment F)",
    ("arena", "moving_obstacle"): "a moving obstacle robot in the arena (Experiment D; sim rover only)",
    ("arena", "speed_pwm"): "track PWM of the discrete actions (of +-400)",
    ("arena", "max_pwm"): "largest |track PWM| the safety layer lets through (0, 400]",
    ("arena", "width_cm"): "arena width [cm]",
    ("arena", "height_cm"): "arena height [cm]",
    ("arena", "step_s"): "control period [s] (the rover's step time)",
    ("arena", "sensor_noise"): "noisy ultrasonic readings (sim rover)",
    ("arena", "motion_noise"): "track speeds x (1 + N(0, motion_noise)) per command (sim rover)",
    ("nav-marker", "room"): "A | B (teachbot.envs.nav.world.ROOMS)",
    ("nav-marker", "marker"): "fixed (place marker_index throughout) | moving (a random place each episode)",
    ("nav-marker", "obstacles"): "number of 0.8-1.1 m boxes put on the way at each reset",
    ("nav-marker", "marker_index"): "the room's marker place for marker=fixed",
    ("grasp-grid", "grid"): "image side N (N x N cells; seed 003 uses 10 and 20)",
    ("grasp-grid", "max_steps"): "steps per episode (None: 10 x grid)",
    ("grasp-grid", "zoom_levels"): "zoom levels z = 0 .. zoom_levels - 1 (a grasp needs the last)",
    ("grasp-grid", "undecidable"): "the object may leave the image by up to margin cells (Fig. 3e)",
    ("grasp-grid", "margin"): "cells the object may be outside the image when undecidable",
    ("grasp-grid", "render_mode"): "None, or 'rgb_array': render() returns the grid image enlarged",
    ("arm-reach-image", "start_mode"): "random | home: the arm's start pose at each reset",
    ("arm-reach-image", "effort_limit"): "|servo torque| [N m] that trips the safety lockdown (None: off)",
    ("arm-reach-rest", "token"): "bearer token sent to the arm's API (the in-process fake then requires it)",
    ("arm-reach-rest", "effort_limit"): "|current| in the arm's unit that trips the lockdown (fake: N m)",
    (
        "arm-reach-rest",
        "watchdog_s",
    ): "send a stop when no call succeeded for this long in an episode (None: off)",
    ("arm-reach-rest", "place_objects"): "callback(ctx) or 'prompt', run after each reset's start pose",
    (
        "arm-reach-rest",
        "move_ticks",
    ): "1: one 50 ms control period per step on the fake (None: move to completion)",
    ("arm-reach-rest", "real"): "the in-process fake server gets arm-reach-real's perturbed dynamics",
    ("arm-reach-rest", "real_seed"): "which perturbed arm when real=True",
    (
        "arm-reach-rest",
        "jump_reset",
    ): "reset by jumping to the start angles (None: only for the in-process fake)",
    (
        "arm-reach-rest",
        "robot",
    ): "an arm spec ('rest:URL', 'fake', 'fake-real', a dict config) or a REST driver",
}
ENV_SPECIFIC_DOCS.update(
    {("grasp-grid-undecidable", k): v for (e, k), v in ENV_SPECIFIC_DOCS.items() if e == "grasp-grid"}
)

#: RestArmConfig fields without a trailing comment in teachbot.robots.arm.rest_config
REST_DRIVER_DOCS: dict[str, str] = {
    "connect_timeout": "TCP connect timeout of one call [s]",
    "read_retries": "retries of a failed read call (0..20), with backoff_s doubling pauses",
    "stop_timeout": "timeout of a stop call [s]",
}
