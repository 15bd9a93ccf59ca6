"""Doc lines for ``teachbot config show`` where the code itself has none (env and robot kwargs).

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
    ("arena", "start"): "start mark (the paper's §4.2): bottom-left | bottom-centre | bottom-right | centre",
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
    ("grasp-grid", "grid"): "image side N (N x N cells; the paper uses 10 and 20)",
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
    {
        (
            "arm-reach",
            "dynamics_randomization",
        ): "re-draw masses, damping, servo gain, friction, noise and a 0/1-step delay every episode (REAL_RANGES)",
        (
            "arm-reach",
            "domain_randomization",
        ): "re-draw the colours and light of rendered frames every episode",
        (
            "arm-reach",
            "robot",
        ): "an arm spec (sim, sim-real[:SEED], rest:URL, dynamixel:PORT, a registered robot name, a dict) or a driver",
        (
            "arm-reach-real",
            "domain_randomization",
        ): "re-draw the colours and light of rendered frames every episode",
        (
            "arm-reach-image",
            "model",
        ): "a perception model file (teachbot perception train); None: an untrained stand-in embedding",
        ("arm-reach-image", "goal_image"): "the goal: a png/jpg, or a video whose last frame is the goal",
        (
            "arm-reach-image",
            "goal_xyz",
        ): "the goal's true tool position, for reporting only (None: goal.json beside the image)",
        (
            "arm-reach-image",
            "camera",
        ): "read frames from a camera (USB index, file or URL) instead of the sim renderer",
        ("arm-reach-image", "torch_threads"): "torch CPU threads of the encoder (0: leave torch's setting)",
        (
            "arm-reach-image",
            "reward",
        ): "squared: -||y(x) - y(goal)||^2 (the paper); distance: -||y(x) - y(goal)||",
        (
            "arm-reach-image",
            "robot",
        ): "an arm spec (sim, rest:URL, a registered robot name, a dict) or a driver",
        ("arm-reach-rest", "url"): "the arm's REST API (None: start a fake server in this process)",
        (
            "arena",
            "robot",
        ): "a rover spec: sim (default), serial:/dev/ttyUSB0[@115200], a registered robot name, a dict, or a driver",
        ("arena", "render_size"): "(height, width) of the top-down frames [px]",
        ("nav-marker", "render_size"): "(height, width) of the top-down frames [px]",
        (
            "point-reach",
            "robot",
        ): "a point-robot spec: sim (default), a registered robot name, a dict, or a driver with 2 positions",
        ("point-reach", "render_size"): "(height, width) of the top-down frames [px]",
    }
)
ENV_SPECIFIC_DOCS.update(
    {("grasp-grid-undecidable", k): v for (e, k), v in ENV_SPECIFIC_DOCS.items() if e == "grasp-grid"}
)

#: RestArmConfig fields without a trailing comment in teachbot.robots.arm.rest_config
REST_DRIVER_DOCS: dict[str, str] = {
    "connect_timeout": "TCP connect timeout of one call [s]",
    "read_retries": "retries of a failed read call (0..20), with backoff_s doubling pauses",
    "stop_timeout": "timeout of a stop call [s]",
}

#: (robot name, kwarg) -> doc line, for the robot drivers' keyword arguments
ROBOT_KWARG_DOCS: dict[tuple[str, str], str] = {
    ("dynamixel-arm", "port"): "serial device of the U2D2 / OpenCR",
    ("dynamixel-arm", "baudrate"): "bus baud rate (the servos' setting)",
    (
        "dynamixel-arm",
        "calibration",
    ): "calibration JSON or object (None: the packaged openmanipulator_x.json)",
    ("dynamixel-arm", "retries"): "re-reads of a packet lost or corrupt before it counts as a fault",
    ("dynamixel-arm", "reset_speed"): "joint speed of a reset's drive to the start pose [rad/s]",
    ("dynamixel-arm", "control_dt"): "control period [s]: one goal write per period",
    (
        "dynamixel-arm",
        "pace",
    ): "wait out each control period in wall-clock time (False: as fast as the bus answers)",
    (
        "dynamixel-arm",
        "latency_timer_ms",
    ): "the USB adapter's latency timer [ms]; the SDK waits 2 x this + 2 ms for a reply",
    ("fk-rest-arm", "url"): "the arm's REST API",
    ("rest-arm", "url"): "the arm's REST API",
    ("rest-arm", "endpoints"): "paths and JSON field names of the arm's API (None: teachbot's own API)",
    ("rest-arm", "n_joints"): "number of joints (None: read from the arm's state)",
    (
        "pi-arm",
        "gpio",
    ): "auto (RPi.GPIO, else gpiozero, else the recording fake), rpi, gpiozero, fake, or a backend",
    ("pi-arm", "pins"): "BCM pin numbers of the hip stepper, the two servos and the gripper",
    ("pi-arm", "start"): "start angles [deg] of hip, shoulder, elbow, gripper (None: 0, 45, 0, 0)",
    ("pi-arm", "steps_per_degree"): "hip stepper steps per joint degree (1.8 deg steps through a 1:7 pulley)",
    ("pi-arm", "pulse_s"): "length of each STEP pulse [s] (0: as fast as the GPIO library toggles)",
    (
        "serial-rover",
        "port",
    ): "serial device: /dev/ttyUSB0, /dev/rfcomm0, a pty of the fake; PORT@BAUD sets the baud rate",
    ("serial-rover", "baudrate"): "serial baud rate",
    ("serial-rover", "step_ms"): "duration of one drive command [ms] (1..2000; the rover stops after it)",
    ("serial-rover", "timeout_s"): "seconds to wait for a reply before a retry",
    ("serial-rover", "retries"): "re-sends of a request whose reply was lost or garbled",
    ("serial-rover", "exclusive"): "lock the port so that one program commands the rover at a time",
    (
        "sim-arm",
        "dynamics",
    ): "a fixed perturbation of the nominal arm's masses, damping, gains and friction (None: nominal)",
    ("sim-arm", "randomize"): "ranges to draw a new perturbation from at every reset (None: fixed dynamics)",
    ("sim-arm", "n_substeps"): "10 ms physics steps per command (5: a 50 ms control period)",
    ("sim-arm", "appearance_randomization"): "re-draw colours and lighting of rendered frames at every reset",
    ("sim-arm", "spec"): "the arm model's geometry and physics settings (None: the OpenMANIPULATOR-X)",
    ("sim-arm", "noise_seed"): "seed of the observation noise stream",
    ("sim-point", "gain"): "fraction of the way to the target moved per step (0, 1]",
    ("sim-point", "effort_gain"): "effort reported per unit of distance still to go",
    ("sim-point", "dim"): "number of axes",
    ("sim-real-arm", "real_seed"): "which perturbed arm: dynamics drawn once from REAL_RANGES with this seed",
    (
        "sim-real-arm",
        "appearance_randomization",
    ): "re-draw colours and lighting of rendered frames at every reset",
    ("sim-rover", "width_cm"): "arena width [cm]",
    ("sim-rover", "height_cm"): "arena height [cm]",
    ("sim-rover", "panels_per_side"): "wall panels per side of the arena",
    ("sim-rover", "step_s"): "duration of one drive command [s]",
    ("sim-rover", "sensor_noise"): "noisy ultrasonic readings",
    ("sim-rover", "motion_noise"): "track speeds x (1 + N(0, motion_noise)) per command (slip)",
    ("sim-rover", "moving_obstacle"): "an obstacle robot driving back and forth (Experiment D)",
    ("sim-rover", "obstacle_duty"): "the obstacle robot's speed as a fraction of full duty",
    (
        "sim-rover",
        "obstacle_line",
    ): "(y, x_from, x_to) [cm] of the obstacle robot's lane (None: 72 % up, 20-80 % across)",
    ("sim-rover", "substeps"): "collision-checking substeps per drive command",
    ("sim-rover", "body"): "the rover's size, track width and top speed (None: a Zumo-like body)",
}
