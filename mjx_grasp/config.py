"""The task's configuration: frozen dataclasses, so an override makes a new config and never leaks.

`default_config()` returns the paper's setup. Every constant that the paper leaves open is a field
here, with the choice made and why. `override(config, {"reward.dist_scale": 10})` changes fields by
dotted name (the command line uses it too).
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from typing import Any, Mapping


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """The paper's two-phase dense reward (Section IV-C). Weights multiply each named term."""

    # r_dist = 1 - tanh(dist_scale * d). The paper writes no scale (so 1); robosuite's Lift uses 10.
    dist_scale: float = 1.0
    # r_vel = 1 - tanh(|v_ee| / vel_divisor) within vel_radius of the object, v_ee the grip site's
    # 6-D (linear, angular) velocity; the paper divides by N_dim = 6.
    vel_divisor: float = 6.0
    vel_radius: float = 0.08
    # The lifting phase holds while the grip site is within lift_radius of the object.
    lift_radius: float = 0.025
    # Not in the paper: the lifting phase also holds while both fingers touch the object. As written,
    # a held cube that slips towards 2.5 cm in the fingers (as it does when lifted high) flips the
    # phase, and with it r_grip from "close" to "open": off by default, as written.
    grasp_keeps_lifting: bool = False
    # Reaching phase: 0.6 r_dist + 0.3 r_vel + 0.1 r_grip(open)
    reach_dist: float = 0.6
    reach_vel: float = 0.3
    reach_grip: float = 0.1
    # Lifting phase: r_dist + r_vel + w_grip r_grip(close) + r_grasp + r_success.
    lift_dist: float = 1.0
    lift_vel: float = 1.0
    lift_grip: float = 1.0  # w_grip: not given in the paper; 1 like the other unweighted terms
    # Not in the paper: in the lifting phase r_grip = (1 + a_g) / 2, which pays for any move
    # towards closing, where the paper's max(a_g, 0) pays nothing until a_g > 0. The reaching
    # phase's term (paid for opening) keeps a policy's gripper mean far on the open side; with the
    # paper's term its samples near the cube then hardly ever close, so closing is seldom paid (the
    # GPU nominal run at 72M steps: both fingers on the cube, the mean 3.8 std from closing).
    # Off, as written.
    lift_grip_linear: bool = False
    grasp: float = 0.5  # both fingers touch the object
    success: float = 2.0  # object higher than its start by lift_height
    lift_height: float = 0.1
    # Not in the paper: while grasped in the lifting phase, lift * clip(rise / lift_height, 0, 1),
    # a ramp up to the success height. The paper's reward has nothing between holding the object
    # (0.5) and holding it 10 cm up (2): off (0) by default, as written.
    lift: float = 0.0
    # Not in the paper: the rise at which that ramp tops out; 0 means lift_height. Set above it, the
    # ramp keeps paying for height past the success height (on CPU, cylinders held near the robot
    # stopped 8-10 cm up, where a ramp topping out at lift_height gives little reason to go on).
    lift_ramp_height: float = 0.0
    # Not in the paper: while grasped in the lifting phase, -tilt * (the object's tilt, rad: the
    # angle of its z axis from the vertical; every object here starts upright), to favour grasps
    # that hold the object as it was: off (0) by default, as written.
    tilt: float = 0.0
    # Not in the paper: near * (1 - tanh(near_scale * d)) in both phases, a second reach term that
    # is steep within a few cm of the object where r_dist (scale 1 or 2.5) is nearly flat: from
    # scratch on the GPU, runs hovered 8-20 cm from the cube for tens of millions of steps, where
    # r_dist pays little more for the last few cm than for hovering. With near 1 on the GPU (two
    # seeds) both came within 8 cm sooner, neither lifted sooner (docs/experiments.md). Off (0).
    near: float = 0.0
    near_scale: float = 10.0


@dataclasses.dataclass(frozen=True)
class DomainConfig:
    """Per-env object randomisation in MJX training (mjx_grasp.domain), off by default.

    Not in the paper. Each training and evaluation env draws its own values once, at the start of
    a run (Brax's randomization_fn), for every object of the scene, and keeps them: the spread a
    run sees is one draw per env. CPU MuJoCo replay uses the objects as their files describe
    them; `eval.py --suite objects` replays held-out ones. The scripted grasp's start states
    (`scripted_start_fraction`) are recorded with the objects as their files give them.
    """

    # uniform factor on each object's geometry (sizes, offsets, rest height); inertia follows
    object_scale: tuple[float, float] = (1.0, 1.0)
    # uniform mass of each object, kg; (0, 0): the mass its file gives
    object_mass: tuple[float, float] = (0.0, 0.0)
    # uniform sliding friction of each env's object and finger pads, so that the grip has exactly
    # this friction; (0, 0): the files' (1)
    object_friction: tuple[float, float] = (0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """The lift task: scene, control, episode, reward, start-state randomisation."""

    object: str = "cube"  # one of mjx_grasp.scene.OBJECTS
    object_xml: str | None = None  # a user's own object (a body with a free joint); wins over object
    # Train on several objects: each episode puts one of these, drawn uniformly, on the table
    # (the others wait off the table). Empty: just `object`.
    objects: tuple[str, ...] = ()
    sim_dt: float = 0.002  # 500 Hz physics, the robot controller's rate
    ctrl_dt: float = 0.004  # 250 Hz policy: 2 physics steps per policy step
    episode_length: int = 600  # policy steps
    kv: tuple[float, ...] = (8.0, 7.0, 6.0, 4.0, 2.0, 0.5, 0.1)  # tau = Kv (qdot_d - qdot)
    # Action -> desired joint velocity: a * velocity_fraction * datasheet limit. Half the limit keeps
    # the commanded motion well inside what the real robot's controller accepts.
    velocity_fraction: float = 0.5
    # Not in the paper: the contacts' friction cone, "pyramidal" (the scene's) or "elliptic".
    # Elliptic cones hold round objects that pyramidal ones let roll or slide out of the round
    # pads (docs/experiments.md, 2026-12-22: the default policy's held-out cylinders 1/80 ->
    # 25/80, spheres 1/80 -> 19/80, Tables I and II unchanged in CPU MuJoCo). They cost MJX
    # little on a CPU (0.97x) and 0.87x on an H100 (seven objects, drawn, 4096 envs); the README's
    # GPU figures are pyramidal unless a row says elliptic.
    friction_cone: str = "pyramidal"
    reward: RewardConfig = dataclasses.field(default_factory=RewardConfig)
    # Start-state randomisation, off by default (the paper resets to one fixed configuration).
    joint_noise: float = 0.0  # uniform, up to this fraction of each joint's range, each way
    object_xy_range: tuple[float, float] = (0.0, 0.0)  # uniform +- metres in x and y
    object_yaw_range: float = 0.0  # uniform +- radians about z
    object_offset: tuple[float, float] = (0.0, 0.0)  # a fixed shift of the start (Table II)
    domain: DomainConfig = dataclasses.field(default_factory=DomainConfig)

    @property
    def n_substeps(self) -> int:
        return int(round(self.ctrl_dt / self.sim_dt))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)


def default_config() -> TaskConfig:
    """The paper's task: fixed start, nominal cube, 600-step episodes, 2 substeps."""
    return TaskConfig()


def check_ranges(task: TaskConfig) -> None:
    """Raise ValueError (one line) for task settings whose maths is undefined or means nothing (a
    zero divisor, a negative radius or range). Reward weights may take any sign: a negative one is
    an experiment, not a typo."""
    if task.episode_length <= 0:
        raise ValueError(f"episode_length must be positive, got {task.episode_length}")
    r = task.reward
    positive = {"task.sim_dt": task.sim_dt, "task.ctrl_dt": task.ctrl_dt,
                "task.velocity_fraction": task.velocity_fraction,
                "task.reward.dist_scale": r.dist_scale, "task.reward.vel_divisor": r.vel_divisor,
                "task.reward.lift_height": r.lift_height, "task.reward.near_scale": r.near_scale}
    for name, value in positive.items():
        if not value > 0:
            raise ValueError(f"{name} must be positive, got {value}")
    at_least_zero = {"task.reward.vel_radius": r.vel_radius, "task.reward.lift_radius": r.lift_radius,
                     "task.reward.lift_ramp_height": r.lift_ramp_height,
                     "task.object_yaw_range": task.object_yaw_range}
    for name, value in at_least_zero.items():
        if not value >= 0:
            raise ValueError(f"{name} must be 0 or more, got {value}")
    if not 0 <= task.joint_noise <= 1:
        raise ValueError(f"task.joint_noise must be a fraction in [0, 1], got {task.joint_noise}")
    if len(task.object_xy_range) != 2 or not all(v >= 0 for v in task.object_xy_range):
        raise ValueError(f"task.object_xy_range must be two ranges of 0 or more (x,y), got "
                         f"{','.join(str(v) for v in task.object_xy_range)}")
    if len(task.object_offset) != 2:
        raise ValueError(f"task.object_offset must be two numbers (x,y), got "
                         f"{','.join(str(v) for v in task.object_offset)}")
    check_friction_cone(task.friction_cone)
    _check_domain(task.domain)
    if len(task.kv) != 7 or not all(v >= 0 for v in task.kv):
        raise ValueError(f"task.kv must be seven gains of 0 or more, got "
                         f"{','.join(str(v) for v in task.kv)}")


#: task.friction_cone's values, MuJoCo's friction cone models (mjCONE_PYRAMIDAL, mjCONE_ELLIPTIC).
FRICTION_CONES = ("pyramidal", "elliptic")


def check_friction_cone(cone: str) -> None:
    if cone not in FRICTION_CONES:
        raise ValueError(f"task.friction_cone must be pyramidal or elliptic, got {cone!r}")


def _check_domain(domain: DomainConfig) -> None:
    for name, off in (("object_scale", (1.0, 1.0)), ("object_mass", (0.0, 0.0)),
                      ("object_friction", (0.0, 0.0))):
        values = tuple(getattr(domain, name))
        if values != off and not (len(values) == 2 and 0 < values[0] <= values[1]):
            raise ValueError(f"task.domain.{name} must be two numbers 0 < low <= high (or "
                             f"{off[0]:g},{off[1]:g}: off), got {','.join(map(str, values))}")


def _coerce(value: Any, annotation: Any, name: str) -> Any:
    """Convert a value (a string from the command line, or a JSON value) to a field's declared
    type, strictly: a count that is not a whole number, a bool where a number belongs, a number
    that is not finite, a list where one value belongs or one value where a list belongs is a
    ValueError (one line), never a silent conversion."""
    if isinstance(annotation, str):
        annotation = eval(annotation, vars(typing), {})  # "float", "tuple[float, ...]", ...
    origin = typing.get_origin(annotation)
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        return _coerce(value, args[0], name)
    if origin is tuple:
        if isinstance(value, str):
            value = json.loads(value) if value.strip().startswith("[") else value.split(",")
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{name}: expected a list, got {value!r}")
        args = typing.get_args(annotation)
        item = args[0] if args else float
        return tuple(_coerce(v, item, name) for v in value)
    if isinstance(value, (list, tuple, dict)):
        raise ValueError(f"{name}: expected one {getattr(annotation, '__name__', annotation)}, "
                         f"got {value!r}")
    if annotation is bool:
        if isinstance(value, str) and value.lower() in ("1", "true", "yes", "0", "false", "no"):
            return value.lower() in ("1", "true", "yes")
        if isinstance(value, bool):
            return value
        raise ValueError(f"{name}: expected true or false, got {value!r}")
    if annotation is int:
        return _whole_number(value, name)
    if annotation is float:
        return _finite_number(value, name)
    if annotation is str:
        if not isinstance(value, str):
            raise ValueError(f"{name}: expected a string, got {value!r}")
        return value
    return value


def _finite_number(value: Any, name: str) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected float, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return number


def _whole_number(value: Any, name: str) -> int:
    if isinstance(value, str):
        try:
            value = float(value) if any(c in value for c in ".eE") else int(value)
        except ValueError:
            raise ValueError(f"{name}: expected int, got {value!r}") from None
    number = _finite_number(value, name)
    if number != int(number):
        raise ValueError(f"{name}: expected a whole number, got {value!r}")
    return int(number)


def override(config: Any, changes: Mapping[str, Any], _prefix: str = "") -> Any:
    """A copy of a frozen config dataclass with fields changed by dotted name.

    Raises ValueError (one line) for an unknown field or a value of the wrong type.
    """
    for dotted, value in changes.items():
        head, _, rest = dotted.partition(".")
        fields = {f.name: f for f in dataclasses.fields(config)}
        if head not in fields:
            raise ValueError(
                f"unknown config field {_prefix + dotted!r} (known: {', '.join(fields)})"
            )
        current = getattr(config, head)
        if rest:
            if not dataclasses.is_dataclass(current):
                raise ValueError(f"config field {head!r} has no sub-field {rest!r}")
            new = override(current, {rest: value}, f"{_prefix}{head}.")
        elif dataclasses.is_dataclass(current):
            if not isinstance(value, Mapping):
                raise ValueError(f"config field {head!r} takes a mapping of its fields")
            new = override(current, value, f"{_prefix}{head}.")
        else:
            new = _coerce(value, fields[head].type, _prefix + dotted)
        config = dataclasses.replace(config, **{head: new})
    return config


def from_dict(cls: type, data: Mapping[str, Any]) -> Any:
    """Rebuild a config dataclass from `to_dict()` output (e.g. a saved run's config.json)."""
    return override(cls(), data)
