"""YAML run configurations, validated up front.

A config names a robot, a path, a time-law, the controller and the
simulation. :func:`load_config` reads and checks it before anything runs:
unknown keys (with the closest valid name), wrong types, missing fields,
non-finite or out-of-range numbers all raise :class:`~trajscale.ConfigError`
naming the key, the file and the line. :meth:`Config.build` then loads the
robot and checks what needs it: gains of the right length, a path with one
value per joint inside the joint position limits, a time-law from 0 to the
path's end.

Numbers may be written as arithmetic on ``pi`` and ``e`` (``2*pi``,
``pi/12``); they are parsed, never ``eval``-ed.

Example::

    robot: {urdf: prismatic_xy}
    path: {type: ellipse, center: [0.4, 0], axis_a: [-0.4, 0], axis_b: [0, 0.8]}
    time_law: {type: linear, rate: 1.0, x_final: 2*pi}
    controller: {kp: 200, kv: 60, period: 1.0e-3}
"""

from __future__ import annotations

import ast
import difflib
import inspect
import math
import operator
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

from .exceptions import ConfigError, TrajscaleError
from .path import PATH_TYPES, Path
from .plant import MeasurementNoise
from .timelaw import TIME_LAW_TYPES, TimeLaw

__all__ = ["Config", "Scenario", "load_config"]


# --------------------------------------------------------------------------
# Safe numbers: arithmetic on literals, pi and e.

_BINOPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_NAMES = {"pi": math.pi, "e": math.e, "inf": math.inf}


def parse_number(value: Any) -> float:
    """A float from a YAML number or an arithmetic string like ``"2*pi"``.

    Raises:
        ValueError: Anything else (the caller names the key).
    """
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        try:
            tree = ast.parse(value.strip(), mode="eval")
            return float(_eval_node(tree.body))
        except (SyntaxError, ValueError, TypeError, ZeroDivisionError, OverflowError):
            pass
    raise ValueError(f"expected a number, got {value!r}")


def _eval_node(node: ast.AST) -> float:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
        if isinstance(node.value, bool):
            raise ValueError("booleans are not numbers")
        return node.value
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _eval_node(node.operand)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        left, right = _eval_node(node.left), _eval_node(node.right)
        if isinstance(node.op, ast.Pow) and abs(right) > 64:
            raise ValueError("exponent too large")
        return _BINOPS[type(node.op)](left, right)
    raise ValueError("not an arithmetic expression")


# --------------------------------------------------------------------------
# The parsed config


@dataclass(frozen=True)
class RobotConfig:
    """``robot:`` section.

    ``urdf`` is a file, a name in ``robots/``, or an example-robot-data name.
    """

    urdf: str
    end_effector: str | None = None
    limits: Mapping[str, Any] = field(default_factory=dict)
    locked_joints: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ControllerConfig:
    """``controller:`` section: gains and the control period [s]."""

    kp: tuple[float, ...]
    kv: tuple[float, ...]
    period: float = 1e-3


@dataclass(frozen=True)
class SimulationConfig:
    """``simulation:`` section: simulated time [s], plant step [s], noise."""

    duration: float | None = None
    max_step: float = 1e-4
    velocity_saturation: bool = True
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)


@dataclass(frozen=True)
class FilterConfig:
    """``filter:`` section.

    ``enabled`` scales the time-law at all; ``guard`` is the look-ahead
    velocity guard (:mod:`trajscale.guard`): ``False`` for the paper's filter
    alone, else the options of :class:`~trajscale.guard.VelocityGuard`
    (empty for its defaults). On unless a config says ``guard: false``.
    """

    enabled: bool = True
    guard: Mapping[str, Any] | None = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """The objects a config builds: robot, path and time-law."""

    robot: Any
    path: Path
    time_law: TimeLaw


@dataclass(frozen=True)
class Config:
    """A validated run configuration (see the module docstring)."""

    robot: RobotConfig
    path: Mapping[str, Any]
    time_law: Mapping[str, Any]
    controller: ControllerConfig
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    name: str = ""
    description: str = ""
    source: str | None = None
    lines: Mapping[str, int] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_dict(cls, data: Any, source: str | None = None, lines=None) -> Config:
        """Validate a loaded mapping (as from YAML) into a :class:`Config`.

        Raises:
            ConfigError: Naming the key, and the file and line if known.
        """
        return _Parser(source, lines or {}).config(data)

    def build(self) -> Scenario:
        """Load the robot, build the path and time-law, check them together.

        Raises:
            TrajscaleError: A robot, path or time-law problem, with the key
                and the config file's line where known.
        """
        from .robot import load_robot

        base = os.path.dirname(self.source) if self.source else None
        try:
            robot = load_robot(
                self.robot.urdf,
                limits=self.robot.limits,
                locked_joints=self.robot.locked_joints,
                end_effector=self.robot.end_effector,
                base_dir=base,
            )
            path = _build(PATH_TYPES, self.path, "path", robot=robot)
            time_law = _build(TIME_LAW_TYPES, self.time_law, "time_law")
            self._check_together(robot, path, time_law)
        except TrajscaleError as exc:
            raise self._located(exc) from exc
        return Scenario(robot=robot, path=path, time_law=time_law)

    def _check_together(self, robot, path: Path, time_law: TimeLaw) -> None:
        n = robot.n
        if path.n != n:
            raise ConfigError(
                f"the path has {path.n} joints, robot '{robot.name}' has {n}",
                key="path",
                hint=f"give {n} values in every path vector, in the order "
                + ", ".join(robot.joint_names),
            )
        for name in ("kp", "kv"):
            gains = getattr(self.controller, name)
            if len(gains) not in (1, n):
                raise ConfigError(
                    f"{len(gains)} gains for a robot with {n} joints",
                    key=f"controller.{name}",
                    hint=f"give one number or {n}",
                )
        path.check_limits(robot.position_lower, robot.position_upper, robot.joint_names)
        x_end = time_law.x_final
        if abs(x_end - path.x_final) > 1e-9 * max(1.0, path.x_final):
            raise ConfigError(
                f"the time-law ends at r = {x_end:.9g}, the path at "
                f"x_final = {path.x_final:.9g}",
                key="time_law",
                hint="make the time-law end where the path does",
            )

    def _located(self, exc: TrajscaleError) -> TrajscaleError:
        if exc.source is not None or self.source is None:
            return exc
        line = _line_of(self.lines, exc.key)
        return type(exc)(
            exc.message, key=exc.key, source=self.source, line=line, hint=exc.hint
        )

    def gains(self, n: int) -> tuple[list[float], list[float]]:
        """``(kp, kv)`` broadcast to ``n`` joints."""
        kp, kv = self.controller.kp, self.controller.kv
        return (
            list(kp) * n if len(kp) == 1 else list(kp),
            list(kv) * n if len(kv) == 1 else list(kv),
        )


def _line_of(lines: Mapping[str, int], key: str | None) -> int | None:
    """Line of ``key`` or of its nearest enclosing key."""
    while key:
        if key in lines:
            return lines[key]
        cut = max(key.rfind("."), key.rfind("["))
        key = key[:cut] if cut > 0 else None
    return None


def _build(registry: Mapping[str, type], spec: Mapping[str, Any], section: str, **ctx):
    kind = spec["type"]
    cls = registry[kind]
    params = {k: v for k, v in spec.items() if k != "type"}
    factory = getattr(cls, "from_config", None)
    if factory is not None:
        return factory(**params, **ctx)
    return cls(**params)


def load_config(path: str | os.PathLike) -> Config:
    """Read and validate a YAML config file.

    Raises:
        ConfigError: Missing or unreadable file, YAML syntax error, or any
            schema problem, with the file and line.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise ConfigError(
            f"config file '{path}' not found",
            hint="give the path to a YAML file; ready ones are in configs/",
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config file '{path}': {exc}") from None
    try:
        data = yaml.safe_load(text)
        lines = _key_lines(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(
            f"not valid YAML: {problem}",
            source=path,
            line=mark.line + 1 if mark else None,
        ) from None
    return Config.from_dict(data, source=os.path.abspath(path), lines=lines)


def _key_lines(text: str) -> dict[str, int]:
    """1-based line of every key, as dotted paths (``pieces[1].until``)."""
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    out: dict[str, int] = {}

    def walk(node, prefix: str) -> None:
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                key = f"{prefix}.{k.value}" if prefix else str(k.value)
                out[key] = k.start_mark.line + 1
                walk(v, key)
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                key = f"{prefix}[{i}]"
                out[key] = v.start_mark.line + 1
                walk(v, key)

    if root is not None:
        walk(root, "")
    return out


# --------------------------------------------------------------------------
# Schema checks


class _Parser:
    def __init__(self, source: str | None, lines: Mapping[str, int]):
        self.source = source
        self.lines = lines

    def error(self, key: str, message: str, hint: str | None = None) -> ConfigError:
        return ConfigError(
            message,
            key=key,
            source=self.source,
            line=_line_of(self.lines, key),
            hint=hint,
        )

    def mapping(
        self, value, key: str, allowed: set[str], required: set[str] = frozenset()
    ):
        if not isinstance(value, Mapping):
            raise self.error(
                key or "config", f"expected a mapping of keys, got {_kind(value)}"
            )
        for k in value:
            if not isinstance(k, str) or k not in allowed:
                close = difflib.get_close_matches(str(k), sorted(allowed), n=1)
                raise self.error(
                    f"{key}.{k}" if key else str(k),
                    "unknown key",
                    hint=f"did you mean '{close[0]}'?"
                    if close
                    else "valid keys: " + ", ".join(sorted(allowed)),
                )
        for k in sorted(required):
            if k not in value:
                raise self.error(
                    f"{key}.{k}" if key else k,
                    "missing",
                    hint=f"add '{k}' to the {key or 'top-level'} section",
                )
        return value

    def number(
        self, value, key: str, *, positive=False, nonnegative=False, finite=True
    ):
        try:
            v = parse_number(value)
        except ValueError:
            raise self.error(key, f"expected a number, got {value!r}") from None
        if finite and not math.isfinite(v):
            raise self.error(key, f"must be finite, got {value!r}")
        if positive and not v > 0.0:
            raise self.error(key, f"must be > 0, got {value!r}")
        if nonnegative and not v >= 0.0:
            raise self.error(key, f"must be >= 0, got {value!r}")
        return v

    def numbers(self, value, key: str, **checks) -> tuple[float, ...]:
        if isinstance(value, (list, tuple)):
            if not value:
                raise self.error(key, "expected at least one number, got []")
            return tuple(
                self.number(v, f"{key}[{i}]", **checks) for i, v in enumerate(value)
            )
        return (self.number(value, key, **checks),)

    def string(self, value, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, f"expected a non-empty string, got {value!r}")
        return value

    def boolean(self, value, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {value!r}")
        return value

    def deep_numbers(self, value, key: str):
        """Numbers (or lists of them, nested) with expressions parsed."""
        if isinstance(value, (list, tuple)):
            return [self.deep_numbers(v, f"{key}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, Mapping):
            return {k: self.deep_numbers(v, f"{key}.{k}") for k, v in value.items()}
        return self.number(value, key)

    # ---- sections

    def config(self, data) -> Config:
        top = {"name", "description", "robot", "path", "time_law", "controller",
               "simulation", "filter"}  # fmt: skip
        data = self.mapping(data, "", top, {"robot", "path", "time_law", "controller"})
        return Config(
            robot=self.robot(data["robot"]),
            path=self.typed(data["path"], "path", PATH_TYPES),
            time_law=self.typed(data["time_law"], "time_law", TIME_LAW_TYPES),
            controller=self.controller(data["controller"]),
            simulation=self.simulation(data.get("simulation", {})),
            filter=self.filter(data.get("filter", {})),
            name=self.string(data["name"], "name") if "name" in data else "",
            description=str(data.get("description", "")),
            source=self.source,
            lines=dict(self.lines),
        )

    def robot(self, value) -> RobotConfig:
        from .robot import LIMIT_KEYS

        value = self.mapping(
            value,
            "robot",
            {"urdf", "end_effector", "limits", "locked_joints"},
            {"urdf"},
        )
        limits = {}
        if "limits" in value:
            lim = self.mapping(value["limits"], "robot.limits", set(LIMIT_KEYS))
            for k, v in lim.items():
                key = f"robot.limits.{k}"
                if k in ("position_lower", "position_upper"):
                    nums = self.numbers(v, key, finite=False)
                elif k == "damping":
                    nums = self.numbers(v, key, nonnegative=True)
                else:
                    nums = self.numbers(v, key, positive=True)
                limits[k] = (
                    nums[0]
                    if len(nums) == 1 and not isinstance(v, list)
                    else list(nums)
                )
        locked = {}
        if "locked_joints" in value:
            lj = value["locked_joints"]
            if not isinstance(lj, Mapping):
                raise self.error(
                    "robot.locked_joints",
                    f"expected a mapping joint: position, got {_kind(lj)}",
                )
            for k, v in lj.items():
                locked[str(k)] = self.number(v, f"robot.locked_joints.{k}")
        return RobotConfig(
            urdf=self.string(value["urdf"], "robot.urdf"),
            end_effector=self.string(value["end_effector"], "robot.end_effector")
            if "end_effector" in value
            else None,
            limits=limits,
            locked_joints=locked,
        )

    def typed(self, value, key: str, registry: Mapping[str, type]) -> dict[str, Any]:
        """A ``type:``-tagged section whose keys are the class's parameters."""
        if not isinstance(value, Mapping):
            raise self.error(
                key, f"expected a mapping with a 'type', got {_kind(value)}"
            )
        if "type" not in value:
            raise self.error(
                f"{key}.type", "missing", hint="one of " + ", ".join(registry)
            )
        kind = value["type"]
        if kind not in registry:
            close = difflib.get_close_matches(str(kind), list(registry), n=1)
            raise self.error(
                f"{key}.type",
                f"unknown {key.replace('_', '-')} type {kind!r}",
                hint=f"did you mean '{close[0]}'?"
                if close
                else "one of " + ", ".join(registry),
            )
        cls = registry[kind]
        params = _parameters(cls)
        required = {p for p, has_default in params.items() if not has_default}
        self.mapping(value, key, set(params) | {"type"}, required)
        out: dict[str, Any] = {"type": kind}
        for k, v in value.items():
            if k != "type":
                out[k] = (
                    self.deep_numbers(v, f"{key}.{k}") if k not in _TEXT_PARAMS else v
                )
        return out

    def controller(self, value) -> ControllerConfig:
        value = self.mapping(value, "controller", {"kp", "kv", "period"}, {"kp", "kv"})
        return ControllerConfig(
            kp=self.numbers(value["kp"], "controller.kp", nonnegative=True),
            kv=self.numbers(value["kv"], "controller.kv", nonnegative=True),
            period=self.number(
                value.get("period", 1e-3), "controller.period", positive=True
            ),
        )

    def simulation(self, value) -> SimulationConfig:
        value = self.mapping(
            value,
            "simulation",
            {"duration", "max_step", "velocity_saturation", "noise"},
        )
        noise = MeasurementNoise()
        if "noise" in value:
            nz = self.mapping(
                value["noise"], "simulation.noise", {"q", "q_dot", "seed"}
            )
            seed = nz.get("seed", 0)
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise self.error(
                    "simulation.noise.seed", f"expected an integer >= 0, got {seed!r}"
                )
            noise = MeasurementNoise(
                q=self.number(nz.get("q", 0.0), "simulation.noise.q", nonnegative=True),
                q_dot=self.number(
                    nz.get("q_dot", 0.0), "simulation.noise.q_dot", nonnegative=True
                ),
                seed=seed,
            )
        duration = value.get("duration")
        max_step = self.number(
            value.get("max_step", 1e-4), "simulation.max_step", positive=True
        )
        if duration is not None:
            duration = self.number(duration, "simulation.duration", positive=True)
            if duration > 1e5:
                raise self.error(
                    "simulation.duration", f"{duration:g} s is too long to simulate"
                )
        return SimulationConfig(
            duration=duration,
            max_step=max_step,
            velocity_saturation=self.boolean(
                value.get("velocity_saturation", True), "simulation.velocity_saturation"
            ),
            noise=noise,
        )

    def filter(self, value) -> FilterConfig:
        value = self.mapping(value, "filter", {"enabled", "guard"})
        enabled = self.boolean(value.get("enabled", True), "filter.enabled")
        guard = value.get("guard", True)
        if isinstance(guard, bool):
            return FilterConfig(enabled=enabled, guard={} if guard else None)
        options = self.mapping(
            guard, "filter.guard", {"margin", "grid", "end_velocity"}
        )
        out: dict[str, Any] = {}
        if "margin" in options:
            margin = self.number(
                options["margin"], "filter.guard.margin", nonnegative=True
            )
            if margin >= 1.0:
                raise self.error(
                    "filter.guard.margin", f"must be below 1, got {margin!r}"
                )
            out["margin"] = margin
        if "grid" in options:
            grid = options["grid"]
            if (
                isinstance(grid, bool)
                or not isinstance(grid, int)
                or not 2 <= grid <= 10**6
            ):
                raise self.error(
                    "filter.guard.grid",
                    f"expected an integer from 2 to 1e6, got {grid!r}",
                )
            out["grid"] = grid
        if "end_velocity" in options:
            out["end_velocity"] = self.number(
                options["end_velocity"], "filter.guard.end_velocity", nonnegative=True
            )
        return FilterConfig(enabled=enabled, guard=out)


#: Parameters of path and time-law classes that are not numbers.
_TEXT_PARAMS = {"frame"}


def _parameters(cls) -> dict[str, bool]:
    """Config parameters of a path or time-law class: ``{name: has_default}``."""
    fn = getattr(cls, "from_config", None) or cls.__init__
    sig = inspect.signature(fn)
    return {
        name: p.default is not inspect.Parameter.empty
        for name, p in sig.parameters.items()
        if name not in ("self", "cls", "robot")
        and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)
    }


def _kind(value) -> str:
    if value is None:
        return "nothing"
    return {dict: "a mapping", list: "a list", str: "a string"}.get(
        type(value), type(value).__name__
    ) + ("" if isinstance(value, (dict, list)) else f" ({value!r})")
