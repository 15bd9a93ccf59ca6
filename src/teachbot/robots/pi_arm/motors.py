"""Motor drivers for the low-cost grasper arm (Robotic Grasper using Raspberry Pi §IV-A), on a Raspberry Pi's GPIO or a recording fake.

The paper's arm: the hip is a 1.8 degree/step **stepper** through a ~1:7 pulley (STEP/DIR
driver); shoulder and elbow are DC gear motors behind a window-comparator servo taking a **PWM**
duty cycle of 10 % to 90 % for the joint's 90 degree range; the gripper is switched on/off.

GPIO backends (``gpio_backend("auto")``): ``RPi.GPIO`` when importable (BCM numbering), else
``gpiozero``, else :class:`FakeGPIO`, which records every level change and duty cycle with its time
so that tests (and users without a Pi) can check exactly which pulses a command produced.

:class:`ArmMotors` is the :class:`~teachbot.robots.base.RobotDriver` over these motors: joint
targets in degrees ``[hip, shoulder, elbow, gripper(0 open / 1 closed)]``. Targets must come
through a :class:`~teachbot.safety.SafetyLayer` (see :func:`arm_safety`); the driver still refuses
non-finite or out-of-range targets itself.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from teachbot.registry import register
from teachbot.robots.base import RobotDriver, RobotError, RobotState
from teachbot.safety import SafetyLayer, SafetyLimits


class GPIOBackend(Protocol):
    name: str

    def setup_output(self, pin: int) -> None: ...

    def write(self, pin: int, level: bool) -> None: ...

    def pwm(self, pin: int, freq_hz: float, duty_pct: float) -> None: ...

    def cleanup(self) -> None: ...


class FakeGPIO:
    """Records ``(time, pin, kind, value)`` for every write ("level") and PWM change ("duty")."""

    name = "fake"

    def __init__(self) -> None:
        self.events: list[tuple[float, int, str, float]] = []
        self.levels: dict[int, bool] = {}
        self.duty: dict[int, float] = {}
        self.outputs: set[int] = set()

    def setup_output(self, pin: int) -> None:
        self.outputs.add(pin)
        self.levels[pin] = False

    def write(self, pin: int, level: bool) -> None:
        if pin not in self.outputs:
            raise RobotError(f"fake GPIO: pin {pin} written before setup_output")
        self.levels[pin] = bool(level)
        self.events.append((time.monotonic(), pin, "level", float(level)))

    def pwm(self, pin: int, freq_hz: float, duty_pct: float) -> None:
        if pin not in self.outputs:
            raise RobotError(f"fake GPIO: PWM on pin {pin} before setup_output")
        self.duty[pin] = float(duty_pct)
        self.events.append((time.monotonic(), pin, "duty", float(duty_pct)))

    def rising_edges(self, pin: int) -> int:
        """Pulses on ``pin``: low-to-high transitions recorded."""
        n, prev = 0, False
        for _, p, kind, v in self.events:
            if p == pin and kind == "level":
                n += int(v > 0.5 and not prev)
                prev = v > 0.5
        return n

    def cleanup(self) -> None:
        self.levels = {p: False for p in self.levels}


class RPiGPIO:  # pragma: no cover - needs a Raspberry Pi
    name = "RPi.GPIO"

    def __init__(self) -> None:
        import RPi.GPIO as GPIO  # type: ignore[import-not-found]

        self.G = GPIO
        GPIO.setmode(GPIO.BCM)
        GPIO.setwarnings(False)
        self._pwm: dict[int, Any] = {}

    def setup_output(self, pin: int) -> None:
        self.G.setup(pin, self.G.OUT, initial=self.G.LOW)

    def write(self, pin: int, level: bool) -> None:
        self.G.output(pin, self.G.HIGH if level else self.G.LOW)

    def pwm(self, pin: int, freq_hz: float, duty_pct: float) -> None:
        if pin not in self._pwm:
            self._pwm[pin] = self.G.PWM(pin, freq_hz)
            self._pwm[pin].start(duty_pct)
        else:
            self._pwm[pin].ChangeDutyCycle(duty_pct)

    def cleanup(self) -> None:
        for p in self._pwm.values():
            p.stop()
        self.G.cleanup()


class GpiozeroGPIO:  # pragma: no cover - needs gpiozero and a pin factory
    name = "gpiozero"

    def __init__(self) -> None:
        import gpiozero  # type: ignore[import-not-found]

        self.gz = gpiozero
        self.dev: dict[int, Any] = {}

    def setup_output(self, pin: int) -> None:
        self.dev[pin] = self.gz.DigitalOutputDevice(pin)

    def write(self, pin: int, level: bool) -> None:
        self.dev[pin].value = int(level)

    def pwm(self, pin: int, freq_hz: float, duty_pct: float) -> None:
        d = self.dev.get(pin)
        if not isinstance(d, self.gz.PWMOutputDevice):
            if d is not None:
                d.close()
            self.dev[pin] = d = self.gz.PWMOutputDevice(pin, frequency=freq_hz)
        d.value = duty_pct / 100.0

    def cleanup(self) -> None:
        for d in self.dev.values():
            d.close()


def gpio_backend(kind: str = "auto") -> GPIOBackend:
    """``auto``: RPi.GPIO, else gpiozero, else the recording fake; or name one of them."""
    tries = {
        "auto": ("rpi", "gpiozero", "fake"),
        "rpi": ("rpi",),
        "gpiozero": ("gpiozero",),
        "fake": ("fake",),
    }
    if kind not in tries:
        raise ValueError(f"gpio backend {kind!r}: auto, rpi, gpiozero or fake")
    errors = []
    for k in tries[kind]:
        try:
            if k == "rpi":
                return RPiGPIO()
            if k == "gpiozero":
                return GpiozeroGPIO()
            return FakeGPIO()
        except Exception as e:  # noqa: BLE001 - ImportError, or RuntimeError off a Pi
            errors.append(f"{k}: {type(e).__name__}: {e}")
    raise RobotError(f"no GPIO backend available ({'; '.join(errors)})")


class StepperMotor:
    """A STEP/DIR stepper driver: ``move(deg)`` emits round(|deg| * steps_per_degree) pulses.

    Default: 1.8 degree/step motor through a 1:7 pulley = 7 / 1.8 = 3.89 motor steps per joint
    degree (the paper's hip). Fractions of a step are carried over, so positions never drift.
    """

    def __init__(
        self,
        gpio: GPIOBackend,
        step_pin: int,
        dir_pin: int,
        steps_per_degree: float = 7 / 1.8,
        pulse_s: float = 0.0,
        cw_level: bool = True,
    ):
        self.gpio, self.step_pin, self.dir_pin = gpio, step_pin, dir_pin
        self.steps_per_degree, self.pulse_s, self.cw_level = steps_per_degree, pulse_s, cw_level
        gpio.setup_output(step_pin)
        gpio.setup_output(dir_pin)
        self.steps = 0  # signed motor steps from the start position (+: CW)
        self._carry = 0.0

    @property
    def degrees(self) -> float:
        return self.steps / self.steps_per_degree

    def move(self, degrees: float) -> int:
        """Turn the joint by ``degrees`` (+: CW); returns the number of pulses sent."""
        exact = degrees * self.steps_per_degree + self._carry
        n = int(np.round(exact))
        self._carry = exact - n
        if n == 0:
            return 0
        self.gpio.write(self.dir_pin, self.cw_level if n > 0 else not self.cw_level)
        for _ in range(abs(n)):
            self.gpio.write(self.step_pin, True)
            if self.pulse_s:
                time.sleep(self.pulse_s)
            self.gpio.write(self.step_pin, False)
            if self.pulse_s:
                time.sleep(self.pulse_s)
        self.steps += n
        return abs(n)


class PWMJoint:
    """A window-comparator servo: duty ``duty_min``..``duty_max`` % maps linearly to ``lo``..``hi`` deg."""

    def __init__(
        self,
        gpio: GPIOBackend,
        pin: int,
        lo: float = 0.0,
        hi: float = 90.0,
        duty_min: float = 10.0,
        duty_max: float = 90.0,
        freq_hz: float = 50.0,
        start: float | None = None,
    ):
        if not (hi > lo and 0 <= duty_min < duty_max <= 100):
            raise ValueError(
                f"PWMJoint: need lo < hi and 0 <= duty_min < duty_max <= 100, got {lo, hi, duty_min, duty_max}"
            )
        self.gpio, self.pin, self.lo, self.hi = gpio, pin, lo, hi
        self.duty_min, self.duty_max, self.freq_hz = duty_min, duty_max, freq_hz
        gpio.setup_output(pin)
        self.angle = lo if start is None else start
        self.set_angle(self.angle)

    def duty_for(self, angle: float) -> float:
        a = float(np.clip(angle, self.lo, self.hi))
        return self.duty_min + (self.duty_max - self.duty_min) * (a - self.lo) / (self.hi - self.lo)

    def set_angle(self, angle: float) -> float:
        d = self.duty_for(angle)
        self.gpio.pwm(self.pin, self.freq_hz, d)
        self.angle = float(np.clip(angle, self.lo, self.hi))
        return d


@dataclass(frozen=True)
class ArmPins:
    """BCM pin numbers of the arm (defaults are free pins of a Pi 3's header)."""

    hip_step: int = 17
    hip_dir: int = 27
    shoulder_pwm: int = 18
    elbow_pwm: int = 13
    gripper: int = 22


JOINT_LOW = np.array([-90.0, 0.0, 0.0, 0.0])
JOINT_HIGH = np.array([90.0, 90.0, 90.0, 1.0])


def arm_safety(
    step_deg: float = 1.0, low: np.ndarray = JOINT_LOW, high: np.ndarray = JOINT_HIGH
) -> SafetyLayer:
    """Joint limits, and at most one fixed step (Robotic Grasper using Raspberry Pi: 1 degree) per joint per command."""
    return SafetyLayer(
        SafetyLimits(
            low=np.asarray(low, float),
            high=np.asarray(high, float),
            max_delta=np.array([step_deg, step_deg, step_deg, 1.0]),
        )
    )


@register(
    "robot",
    "pi-arm",
    description="the Pi grasper's 3-DOF arm: hip stepper, PWM shoulder/elbow, gripper (GPIO or fake)",
)
class ArmMotors(RobotDriver):
    """[hip, shoulder, elbow, gripper] in degrees (gripper 0/1) over a GPIO backend."""

    n_joints = 4

    def __init__(
        self,
        gpio: GPIOBackend | str = "auto",
        pins: ArmPins = ArmPins(),
        start: np.ndarray | None = None,
        steps_per_degree: float = 7 / 1.8,
        pulse_s: float = 0.0,
    ):
        self._gpio_spec, self.pins = gpio, pins
        self.steps_per_degree, self.pulse_s = steps_per_degree, pulse_s
        self.start = np.array([0.0, 45.0, 0.0, 0.0]) if start is None else np.asarray(start, float)
        self.gpio: GPIOBackend | None = None
        self.connected = False

    def connect(self) -> None:
        if self.connected:
            return
        self.gpio = gpio_backend(self._gpio_spec) if isinstance(self._gpio_spec, str) else self._gpio_spec
        p = self.pins
        self.hip = StepperMotor(self.gpio, p.hip_step, p.hip_dir, self.steps_per_degree, self.pulse_s)
        self.hip_zero = float(self.start[0])
        self.shoulder = PWMJoint(
            self.gpio, p.shoulder_pwm, JOINT_LOW[1], JOINT_HIGH[1], start=float(self.start[1])
        )
        self.elbow = PWMJoint(self.gpio, p.elbow_pwm, JOINT_LOW[2], JOINT_HIGH[2], start=float(self.start[2]))
        self.gpio.setup_output(p.gripper)
        self.gripper = float(self.start[3] > 0.5)
        self.gpio.write(p.gripper, bool(self.gripper))
        self.connected = True

    def positions(self) -> np.ndarray:
        return np.array(
            [self.hip_zero + self.hip.degrees, self.shoulder.angle, self.elbow.angle, self.gripper]
        )

    def read(self) -> RobotState:
        if not self.connected:
            raise RobotError("pi-arm: read() before connect()")
        return RobotState(self.positions(), np.zeros(4), None, {})

    def command(self, target: np.ndarray, **kwargs: Any) -> None:
        if not self.connected or self.gpio is None:
            raise RobotError("pi-arm: command() before connect()")
        t = np.asarray(target, float)
        if (
            t.shape != (4,)
            or not np.isfinite(t).all()
            or np.any(t < JOINT_LOW - 1e-9)
            or np.any(t > JOINT_HIGH + 1e-9)
        ):
            raise RobotError(f"pi-arm: refusing target {t} (limits {JOINT_LOW} .. {JOINT_HIGH})")
        self.hip.move(t[0] - self.positions()[0])
        self.shoulder.set_angle(t[1])
        self.elbow.set_angle(t[2])
        g = float(t[3] > 0.5)
        if g != self.gripper:
            self.gpio.write(self.pins.gripper, bool(g))
            self.gripper = g

    def stop(self) -> None:
        """Steppers hold between pulses and PWM servos hold their duty: nothing moves unless commanded."""

    def close(self) -> None:
        if self.gpio is not None and self.connected:
            self.gpio.cleanup()
        self.connected = False
