"""One way to pick a robot: ``make_robot(spec, family)``, through the ``robot`` registry.

Every robot-backed env takes ``robot=`` as one of (LeRobot's ``--robot.type=...`` idea):

* a :class:`~teachbot.robots.base.RobotDriver` instance -- used as is;
* a registered robot name -- ``"sim-arm"``, ``"serial-rover:/dev/ttyACM0"``, any plugin's name;
* a short spec, read for the env's robot ``family`` (``arm``, ``rover``, ``point``, ``pi-arm``)::

      arm:    sim | sim-real[:REAL_SEED] | rest:http://HOST:PORT (or the bare URL) | dynamixel:/dev/ttyUSB0
      rover:  sim | serial:/dev/ttyACM0[@BAUD]
      point:  sim
      pi-arm: pi-gpio | pi-fake

  ``scheme[:argument]``: the scheme names a robot (the alias table below, else the registered
  robot ``<scheme>-<family>``, else ``<scheme>`` itself); the argument (a URL, a port, a seed) is
  the factory's first parameter;
* a dict config -- ``{"type": "rest-arm", "url": "http://...", "timeout": 2.0}``: ``type`` is a
  spec as above, every other key a keyword argument of that robot's factory.

(``arm-reach-rest`` also takes ``fake`` / ``fake-real``: an in-process fake arm server it starts
and stops itself.) An env hands over its own ``defaults`` (e.g. the rover sim's arena size, the arm sim's substeps);
only those the chosen factory accepts are passed, and the spec's own keys win. A new robot needs
nothing here: register its driver (``@register("robot", NAME)``) in its own folder and pass
``robot="my-arm"`` (or ``"my:ARG"`` for family ``arm``). :func:`register_alias` adds a short name.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

from teachbot.registry import UnknownNameError, get, has, names, register
from teachbot.robots.base import RobotDriver

#: (family, scheme) -> registered robot name, for the built-in short specs
_ALIASES: dict[tuple[str, str], str] = {
    ("arm", "sim"): "sim-arm",
    ("arm", "sim-real"): "sim-real-arm",
    ("arm", "rest"): "fk-rest-arm",
    ("arm", "http"): "fk-rest-arm",  # a bare URL: rest:http://... without the "rest:"
    ("arm", "https"): "fk-rest-arm",
    ("arm", "dynamixel"): "dynamixel-arm",
    ("rover", "sim"): "sim-rover",
    ("rover", "serial"): "serial-rover",
    ("point", "sim"): "sim-point",
    ("pi-arm", "pi-gpio"): "pi-arm",
    ("pi-arm", "pi-fake"): "pi-arm",
    ("pi-arm", "sim"): "pi-arm",
}
#: keyword arguments a short spec implies (``pi-fake`` is the pi-arm on the recording fake GPIO)
_IMPLIED: dict[tuple[str, str], dict[str, Any]] = {
    ("pi-arm", "pi-gpio"): {"gpio": "auto"},
    ("pi-arm", "pi-fake"): {"gpio": "fake"},
    ("pi-arm", "sim"): {"gpio": "fake"},
}
#: schemes whose argument is the whole spec (a URL keeps its "http:")
_WHOLE_SPEC = {"http", "https"}


def register_alias(family: str, scheme: str, robot: str, **implied: Any) -> None:
    """Let ``robot=scheme[:arg]`` mean the registered robot ``robot`` for envs of ``family``."""
    key = (family, scheme)
    if key in _ALIASES and _ALIASES[key] != robot:
        raise ValueError(f"robot spec {scheme!r} of family {family!r} already means {_ALIASES[key]!r}")
    _ALIASES[key] = robot
    if implied:
        _IMPLIED[key] = dict(implied)


def known_specs(family: str) -> list[str]:
    """The short specs of ``family`` plus every registered robot name (for error messages)."""
    return sorted({s for (f, s) in _ALIASES if f == family}) + names("robot")


def resolve(spec: str, family: str) -> tuple[str, str | None, dict[str, Any]]:
    """``spec`` -> (registered robot name, argument or None, implied kwargs)."""
    if has("robot", spec):  # imports only the module registering it (no MuJoCo for a rover)
        return spec, None, {}
    scheme, sep, arg = spec.partition(":")
    key = (family, scheme)
    if key in _ALIASES:
        name = _ALIASES[key]
    elif has("robot", f"{scheme}-{family}"):
        name = f"{scheme}-{family}"
    elif has("robot", scheme):
        name = scheme
    else:
        raise UnknownNameError(
            f"robot={spec!r}: not a robot spec for {'an' if family[:1] in 'aeiou' else 'a'} {family} env; known: {', '.join(known_specs(family))} "
            "(scheme[:argument], a registered robot name, a dict with 'type', or a RobotDriver)"
        )
    if scheme in _WHOLE_SPEC:
        return name, spec, dict(_IMPLIED.get(key, {}))
    return name, (arg if sep else None), dict(_IMPLIED.get(key, {}))


def _accepted(factory: Any, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    sig = inspect.signature(factory)
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return dict(kwargs)
    return {k: v for k, v in kwargs.items() if k in sig.parameters}


def _first_param(factory: Any) -> str | None:
    for p in inspect.signature(factory).parameters.values():
        if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY):
            return p.name
    return None


def make_robot(
    spec: str | Mapping[str, Any] | RobotDriver | None,
    family: str,
    defaults: Mapping[str, Any] | None = None,
    default: str = "sim",
) -> RobotDriver:
    """Build the robot ``spec`` names for an env of robot ``family`` (see the module docstring).

    ``None`` or ``""`` means ``default``. ``defaults``: the env's settings for its robot (passed
    where the factory accepts them). Raises UnknownNameError naming the spec when nothing matches,
    TypeError for anything that is not a spec.
    """
    if isinstance(spec, RobotDriver):
        return spec
    if spec is None or spec == "":
        spec = default
    explicit: dict[str, Any] = {}
    if isinstance(spec, Mapping):
        explicit = dict(spec)
        if "type" not in explicit:
            raise ValueError(f"robot config {dict(spec)!r}: needs a 'type' (a robot spec or registered name)")
        spec = str(explicit.pop("type"))
    if not isinstance(spec, str):
        raise TypeError(f"robot={spec!r}: expected a spec string, a dict config or a RobotDriver")
    name, arg, implied = resolve(spec, family)
    factory = get("robot", name).factory
    kwargs = {**_accepted(factory, defaults or {}), **implied, **explicit}
    if arg is not None:
        first = _first_param(factory)
        if first is None:
            raise ValueError(f"robot={spec!r}: robot {name!r} takes no argument")
        kwargs[first] = arg
    robot = factory(**kwargs)
    if not isinstance(robot, RobotDriver):
        raise TypeError(f"robot {name!r} built {type(robot).__name__}, not a RobotDriver")
    return robot


# -- built-in robots that are configurations of a driver registered elsewhere --------------------
# (lazy imports: building a spec table must not load MuJoCo or httpx)


@register("robot", "sim-real-arm", description="the perturbed 'real' MuJoCo arm of arm-reach-real")
def make_sim_real_arm(real_seed: int | str = 0, appearance_randomization: bool = False) -> RobotDriver:
    from teachbot.robots.arm.sim import real_arm

    return real_arm(int(real_seed), appearance_randomization=appearance_randomization)


@register("robot", "fk-rest-arm", description="REST arm whose tool position is the FK of its joint angles")
def make_fk_rest_arm(url: str = "http://127.0.0.1:8765", **config: Any) -> RobotDriver:
    from teachbot.robots.arm.rest import FKRestArm

    return FKRestArm(url, **config)
