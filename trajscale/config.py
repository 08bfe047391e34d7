"""YAML run configurations: the schema, as pydantic models, checked up front.

A config names a robot, a path, a time-law, the controller and the
simulation. :func:`load_config` reads it (:mod:`trajscale._yaml`, bounded)
and validates it before anything runs: unknown keys (with the closest valid
name), wrong types, missing fields, non-finite or out-of-range numbers, a
simulation of no period or of too many raise :class:`~trajscale.ConfigError`
naming the key, the file and the line. Numbers may be arithmetic on ``pi``
and ``e`` (``2*pi``), parsed, never ``eval``-ed; a path's or time-law's
``type`` picks the class whose parameters are its keys. :meth:`Config.build`
builds the run (:mod:`trajscale.scenario`); :func:`json_schema` (``trajscale
schema``) gives editors the schema.
"""

from __future__ import annotations

import difflib
import functools
import inspect
import math
import operator
import os
import re
from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    PlainValidator,
    PrivateAttr,
    Tag,
    ValidationError,
    WithJsonSchema,
    create_model,
    model_validator,
)
from pydantic_core import PydanticCustomError

from ._numbers import parse_number
from ._yaml import kind_of as _kind
from ._yaml import line_of, read_yaml_file
from .exceptions import ConfigError
from .plant import (
    ENGINES,
    INTEGRATORS,
    NOISE_DISTRIBUTIONS,
    MeasurementNoise,
    Payload,
    PlantMismatch,
    inertia_problem,
)
from .scenario import (
    MAX_STEPS_PER_PERIOD,
    PATH_TYPES,
    Scenario,
    _periods_problem,
    build_scenario,
    resolve_gains,
)
from .timelaw import TIME_LAW_TYPES

__all__ = ["Config", "Scenario", "json_schema", "load_config", "parse_number"]

#: Largest magnitude of a finite number in a config (beyond, arithmetic on
#: the values can overflow: a torque of kp * error * inertia, say).
MAX_MAGNITUDE = 1e15
#: Largest config file [bytes]; configs are a few kB. The YAML within is
#: bounded too (:mod:`trajscale._yaml`).
MAX_CONFIG_BYTES = 256 * 2**10
#: Deepest nesting of lists in a path or time-law parameter (a YAML file is
#: bounded by its loader; this bounds a dict built in Python).
_MAX_NESTING = 16
#: Parameters of path and time-law classes that are names, not numbers.
_TEXT_PARAMS = {"frame", "orientation", "ends", "waypoints_file"}

# --------------------------------------------------------------------------
# Values: each validator raises our message; the key is its field's.


def _fail(message: str, hint: str | None = None, sub: str = "", key=None):
    """A validation error in our words; ``sub`` extends the field's key."""
    ctx = {"message": message, "hint": hint, "sub": sub, "key": key}
    return PydanticCustomError("trajscale", "{message}", ctx)


def _show(value, width: int = 60) -> str:
    """``repr(value)``, cut to ``width`` characters (a 400-digit integer)."""
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _number(value, sub="", *, positive=False, nonnegative=False, finite=True, below=0):
    try:
        v = parse_number(value)
    except ValueError as exc:
        raise _fail(str(exc), sub=sub) from None
    if finite and not math.isfinite(v):
        raise _fail(f"must be finite, got {_show(value)}", sub=sub)
    if v != v:
        raise _fail(f"expected a number, got {_show(value)}", sub=sub)
    if finite and abs(v) > MAX_MAGNITUDE:
        hint = "numbers of a config are physical values in SI units, within +-"
        raise _fail(f"{v:g} is too large", f"{hint}{MAX_MAGNITUDE:g}", sub)
    if positive and not v > 0.0:
        raise _fail(f"must be > 0, got {value!r}", sub=sub)
    if nonnegative and not v >= 0.0:
        raise _fail(f"must be >= 0, got {value!r}", sub=sub)
    if below and not v < below:
        raise _fail(f"must be below 1, got {value!r}", "a fraction, 0.3 for 30 %", sub)
    return v


def _numbers(value, *, keep_scalar=False, **checks):
    if not isinstance(value, (list, tuple)):
        v = _number(value, **checks)
        return v if keep_scalar else (v,)
    if not value:
        raise _fail("expected at least one number, got []")
    out = [_number(v, f"[{i}]", **checks) for i, v in enumerate(value)]
    return out if keep_scalar else tuple(out)


def _number_schema(positive=False, nonnegative=False, below=0, **_) -> dict:
    number: dict = {"type": "number"}
    if positive or nonnegative:
        number["exclusiveMinimum" if positive else "minimum"] = 0
    if below:
        number["exclusiveMaximum"] = below
    text = {"type": "string", "description": "arithmetic on pi and e: 2*pi/3"}
    return {"anyOf": [number, text]}


def _field(validate, schema: dict, optional: bool = False):
    """A value ``validate`` checks (``None`` too, if ``optional``)."""
    if optional:
        schema = {"anyOf": [schema, {"type": "null"}]}

    def check(value):
        return None if value is None and optional else validate(value)

    return Annotated[Any, PlainValidator(check), WithJsonSchema(schema)]


def _num(optional=False, **checks):
    """A number (arithmetic allowed), with the checks of :func:`_number`."""
    return _field(lambda v: _number(v, **checks), _number_schema(**checks), optional)


def _nums(keep_scalar=True, **checks):
    """One number or a list of them (one per joint)."""
    one = _number_schema(**checks)
    check = functools.partial(_numbers, keep_scalar=keep_scalar, **checks)
    return _field(check, {"anyOf": [one, {"type": "array", "items": one}]})


def _check(test, message: str, schema: dict, optional: bool = False):
    """A value ``test`` accepts; ``message`` (a format of it) says why not."""

    def validate(value):
        if not test(value):
            raise _fail(message.format(value))
        return value

    return _field(validate, schema, optional)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _integer(low: int, high: int, shown: str | None = None):
    return _check(
        lambda v: _is_int(v) and low <= v <= high,
        f"expected an integer from {low} to {shown or high}, got {{!r}}",
        {"type": "integer", "minimum": low, "maximum": high},
    )


Num, Pos, NonNeg = _num(), _num(positive=True), _num(nonnegative=True)
Fraction = _num(nonnegative=True, below=1)
Text = _check(
    lambda v: isinstance(v, str) and v.strip(),
    "expected a non-empty string, got {!r}",
    {"type": "string", "minLength": 1},
)
Name = _check(
    lambda v: isinstance(v, str) and v.strip(),
    "expected a non-empty string, got {!r}",
    {"type": "string"},
    optional=True,
)
Flag = _check(
    lambda v: isinstance(v, bool),
    "expected true or false, got {!r}",
    {"type": "boolean"},
)


def _vector3(value) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise _fail(f"expected a list of 3 numbers, got {value!r}")
    return tuple(_number(v, f"[{i}]") for i, v in enumerate(value))


_LIST3 = {"type": "array", "items": _number_schema(), "minItems": 3, "maxItems": 3}
Vector3 = _field(_vector3, _LIST3)


def _inertia(value) -> tuple[float, ...]:
    """``[ixx, iyy, izz]`` or with ``ixy, ixz, iyz`` [kg m^2]: a physical one."""
    if not isinstance(value, list) or len(value) not in (3, 6):
        raise _fail(
            "expected [ixx, iyy, izz] or [ixx, iyy, izz, ixy, ixz, iyz] "
            f"[kg m^2], got {_show(value)}"
        )
    nums = [_number(v, f"[{i}]") for i, v in enumerate(value)]
    inertia = tuple(nums + [0.0] * (6 - len(nums)))
    problem = inertia_problem(inertia)
    if problem:
        raise _fail(*problem)
    return inertia


def _deep(value, sub: str = "", depth: int = 0):
    """Numbers (or lists of them, nested) with expressions parsed."""
    if isinstance(value, (list, tuple, Mapping)) and depth >= _MAX_NESTING:
        raise _fail(f"lists nested more than {_MAX_NESTING} deep", sub=sub)
    if isinstance(value, (list, tuple)):
        return [_deep(v, f"{sub}[{i}]", depth + 1) for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        return {k: _deep(v, f"{sub}.{k}", depth + 1) for k, v in value.items()}
    if _is_int(value) and abs(value) <= 2**53:
        return value  # counts stay integers (samples, turns)
    return _number(value, sub)


_DEEP = {
    "anyOf": [*_number_schema()["anyOf"], {"type": "array"}, {"type": "object"}],
    "description": "a number, or a list of numbers (nested for points)",
}
Deep = _field(_deep, _DEEP)


def _either(first, first_tag: str, test, second, second_tag: str):
    """``first`` where ``test(value)``, else ``second``: a tagged union."""
    return Annotated[
        Annotated[first, Tag(first_tag)] | Annotated[second, Tag(second_tag)],
        Discriminator(lambda v: first_tag if test(v) else second_tag),
    ]


def _as_dict(model) -> dict:
    """A validated section as the plain dict of the keys it was given."""
    return {
        name: _as_dict(v) if isinstance(v := getattr(model, name), BaseModel) else v
        for name in type(model).model_fields
        if name in model.model_fields_set
    }


# --------------------------------------------------------------------------
# Sections


class _Section(BaseModel):
    """A mapping of known keys: an unknown one is named, with the closest."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, value):
        if not isinstance(value, Mapping):
            raise _fail(f"expected a mapping of keys, got {_kind(value)}")
        allowed = sorted(f.alias or name for name, f in cls.model_fields.items())
        for k in value:
            if not isinstance(k, str) or k not in allowed:
                close = difflib.get_close_matches(str(k), allowed, n=1)
                hint = f"did you mean '{close[0]}'?" if close else None
                raise _fail(
                    "unknown key", hint or "valid keys: " + ", ".join(allowed), f".{k}"
                )
        return value


def _docs(cls) -> dict[str, str]:
    """``{parameter: description}`` from the Google-style docstrings."""
    out: dict[str, str] = {}
    for owner in (vars(cls).get("from_config"), *cls.__mro__):
        text = inspect.getdoc(owner) or ""
        block = re.search(r"^Args:\n((?:[ \t]+.*\n?|\n)*)", text, re.MULTILINE)
        args = block.group(1) if block else ""
        for names, desc in re.findall(
            r"^ {4}([\w, ]+):\s*(.*(?:\n {8}.*)*)", args, re.M
        ):
            for name in names.split(", "):
                if not desc.startswith("As for"):
                    out.setdefault(name, " ".join(desc.split()))
    return out


def _typed_model(kind: str, cls, section: str):
    """The model of a ``type: kind`` section: the parameters of its class."""
    fn = cls.from_config if "from_config" in vars(cls) else cls.__init__
    docs, fields = _docs(cls), {}
    for name, p in inspect.signature(fn).parameters.items():
        if name in ("self", "cls", "robot", "base", "base_dir") or p.kind in (
            p.VAR_KEYWORD,
            p.VAR_POSITIONAL,
        ):
            continue
        default = ... if p.default is inspect.Parameter.empty else p.default
        field = Name if name in _TEXT_PARAMS else Deep
        fields[name] = (field, Field(default, description=docs.get(name)))
    summary = (inspect.getdoc(cls) or kind).split("\n")[0]
    return create_model(
        cls.__name__ + section.title().replace("_", ""),
        __base__=_Section,
        __doc__=summary,
        type=(Literal[kind], Field(description=summary)),
        **fields,
    )


def _tagged(registry: Mapping[str, type], section: str):
    """A section whose ``type`` picks the model (a discriminated union)."""
    models = [_typed_model(k, c, section) for k, c in registry.items()]
    union = functools.reduce(operator.or_, models)
    return Annotated[union, Field(discriminator="type"), AfterValidator(_as_dict)]


PathSection = _tagged(PATH_TYPES, "path")
TimeLawSection = _tagged(TIME_LAW_TYPES, "time_law")


class _Limits(_Section):
    """Limits over the URDF's: one number for every joint, or one per joint."""

    profile: Text = Field(None, description="a profile of robots/limit_profiles.yaml")
    torque_limit: _nums(positive=True) = Field(None, description="[N or N m]")
    velocity_limit: _nums(positive=True) = Field(None, description="[m/s or rad/s]")
    position_lower: _nums(finite=False) = Field(None, description="[m or rad]")
    position_upper: _nums(finite=False) = Field(None, description="[m or rad]")
    damping: _nums(nonnegative=True) = Field(None, description="viscous friction")
    torque: _nums(positive=True) = Field(None, description="as torque_limit")
    velocity: _nums(positive=True) = Field(None, description="as velocity_limit")
    acceleration: _nums(positive=True) = Field(None, description="[/s^2]")
    jerk: _nums(positive=True) = Field(None, description="[m/s^3 or rad/s^3]")
    torque_rate: _nums(positive=True) = Field(None, description="[N/s or N m/s]")


Limits = Annotated[
    _either(Text, "#name", lambda v: isinstance(v, str), _Limits, "#limits"),
    AfterValidator(lambda v: {"profile": v} if isinstance(v, str) else _as_dict(v)),
]


class _Dynamics(_Section):
    """Joint dynamics over the model file's: one number, or one per joint."""

    profile: Text = Field(
        None, description="a profile of robots/dynamics_profiles.yaml"
    )
    armature: _nums(nonnegative=True) = Field(
        None, description="rotor inertia [kg m^2 or kg]"
    )
    damping: _nums(nonnegative=True) = Field(
        None, description="viscous friction [N m s/rad or N s/m]"
    )
    friction: _nums(nonnegative=True) = Field(
        None, description="Coulomb friction [N m or N]"
    )


Dynamics = Annotated[
    _either(Text, "#name", lambda v: isinstance(v, str), _Dynamics, "#dynamics"),
    AfterValidator(lambda v: {"profile": v} if isinstance(v, str) else _as_dict(v)),
]
Gains, Positives = _nums(False, nonnegative=True), _nums(False, positive=True)


class _Base(_Section):
    xyz: Vector3 = Field((0.0, 0.0, 0.0), description="[m]")
    rpy: Vector3 = Field((0.0, 0.0, 0.0), description="[rad]")


class RobotConfig(_Section):
    """``robot:``: a URDF file, a name in ``robots/`` or of example-robot-data.

    ``limits`` override the URDF's (or name a profile of
    ``robots/limit_profiles.yaml``); ``dynamics`` the joints' armature,
    viscous and Coulomb friction (or name a profile of
    ``robots/dynamics_profiles.yaml``); ``locked_joints`` are held at a
    position. ``urdf`` may also name a MuJoCo MJCF file (``.xml``, ``.mjcf``).
    """

    urdf: Text
    end_effector: Text = None
    limits: Limits = Field(default_factory=dict)
    dynamics: Dynamics = Field(default_factory=dict)
    locked_joints: dict[str, Num] = {}


class MemberConfig(RobotConfig):
    """An entry of ``robots:``: a robot, its name, base and path.

    ``base`` is its placement ``{xyz: [m], rpy: [rad]}`` in the world; it may
    have gains of its own.
    """

    name: Text
    path: PathSection
    base: Annotated[_Base, AfterValidator(lambda b: (b.xyz, b.rpy))] = None
    kp: Gains = None
    kv: Gains = None
    bandwidth: Positives = None
    damping: Positives = None


class ControllerConfig(_Section):
    """``controller:``: gains and the control period [s].

    Either the paper's ``kp`` [N/m or N m/rad] and ``kv`` [N s/m or N m s/rad]
    (one number for every joint, or one per joint of every robot), or a
    ``bandwidth`` [rad/s] and ``damping`` ratio: feedback weighted by the
    inertia, the same closed loop for every joint (the one not given:
    :data:`~trajscale.control.DEFAULT_BANDWIDTH`,
    :data:`~trajscale.control.DEFAULT_DAMPING`). With no gains at all, the
    default gains chosen from the robot along the path and the period
    (:func:`~trajscale.gains.default_gains`). The gains must hold the path
    within ``tolerance`` [m or rad] against a torque of 1 % of the limits.
    """

    kp: Gains = None
    kv: Gains = None
    bandwidth: Positives = Field(None, description="natural frequency [rad/s]")
    damping: Positives = Field(None, description="damping ratio")
    tolerance: Pos = Field(0.05, description="largest static path error [m or rad]")
    period: Pos = Field(1e-3, description="control period [s]")

    @model_validator(mode="after")
    def _one_form(self):
        given = self.model_fields_set
        if given & {"kp", "kv"} and given & {"bandwidth", "damping"}:
            raise _fail(
                "give either kp and kv or a bandwidth (and damping), not both",
                sub=".bandwidth" if "bandwidth" in given else ".damping",
            )
        return self


def _integrator(value) -> str:
    names = list(INTEGRATORS)
    if not isinstance(value, str) or value not in INTEGRATORS:
        raise _fail(f"unknown integrator {_show(value)}", "one of " + ", ".join(names))
    return value


def _engine(value) -> str:
    names = list(ENGINES)
    if not isinstance(value, str) or value not in ENGINES:
        raise _fail(f"unknown engine {_show(value)}", "one of " + ", ".join(names))
    return value


def _distribution(value) -> str:
    names = list(NOISE_DISTRIBUTIONS)
    if not isinstance(value, str):
        raise _fail(f"expected {' or '.join(names)}, got {_kind(value)}")
    if value not in NOISE_DISTRIBUTIONS:
        close = difflib.get_close_matches(value, names, n=1)
        hint = f"did you mean '{close[0]}'?" if close else "one of " + ", ".join(names)
        raise _fail(f"unknown distribution {_show(value)}", hint)
    return value


class _Noise(_Section):
    """Measurement noise (``--noise``): half-widths, or standard deviations."""

    seed: _check(
        lambda v: _is_int(v) and v >= 0,
        "expected an integer >= 0, got {!r}",
        {"type": "integer", "minimum": 0},
    ) = 0
    distribution: _field(_distribution, {"enum": list(NOISE_DISTRIBUTIONS)}) = "uniform"
    q: NonNeg = Field(0.0, description="on the positions [m or rad]")
    q_dot: NonNeg = Field(0.0, description="on the velocities [m/s or rad/s]")


class _Payload(_Section):
    """A payload at the tool: ``com`` [m] and ``inertia`` in the tool frame."""

    mass: Pos = Field(description="[kg]")
    com: Vector3 = (0.0, 0.0, 0.0)
    inertia: _field(_inertia, {"type": "array"}) = Field(
        (0.0,) * 6, description="[ixx, iyy, izz(, ixy, ixz, iyz)] [kg m^2]"
    )
    frame: Text = None


class _Plant(_Section):
    """How the simulated robot differs from the model the scaler uses."""

    payload: _Payload = None
    mass_scale: _nums(positive=True) = 1.0
    friction_scale: _nums(positive=True) = 1.0
    armature: _nums(nonnegative=True) = Field(
        None, description="the true arm's rotor inertia [kg or kg m^2]"
    )
    damping: _nums(nonnegative=True) = Field(
        None, description="the true arm's viscous friction [N s/m or N m s/rad]"
    )
    friction: _nums(nonnegative=True) = Field(
        None, description="the true arm's Coulomb friction [N or N m]"
    )


def _plant(model: _Plant) -> PlantMismatch:
    scales = {
        k: tuple(v) if isinstance(v, list) else v
        for k, v in _as_dict(model).items()
        if k != "payload"
    }
    p = model.payload
    payload = p and Payload(mass=p.mass, com=p.com, inertia=p.inertia, frame=p.frame)
    return PlantMismatch(payload=payload, **scales)


class SimulationConfig(_Section):
    """``simulation:``: simulated time [s], plant step [s], noise, plant.

    ``plant`` says how the simulated robot differs from the model the
    scaler uses (``None``: it does not): a ``payload`` at the tool (``mass``
    [kg], ``com`` [m] and ``inertia`` [kg m^2] in the tool frame, an
    optional ``frame``), a ``mass_scale`` and a ``friction_scale`` (one
    number, or one per joint).

    ``integrator`` is the plant's, ``"adaptive"`` (the default) or
    ``"rk4"`` (:data:`~trajscale.plant.INTEGRATORS`): ``max_step`` is the
    fixed-step RK4's step, wherever the adaptive one leaves a period to it.

    ``engine`` is the physics of the simulated robot
    (:data:`~trajscale.plant.ENGINES`): ``"builtin"`` (the default) or
    ``"mujoco"`` (:mod:`trajscale.mujoco_plant`, the optional extra), which
    always runs MuJoCo's RK4 at ``max_step`` (``integrator`` is the
    built-in plant's) and has no velocity saturation
    (``velocity_saturation: true`` is refused with it).
    """

    duration: _num(positive=True, optional=True) = Field(
        None, description="[s]; default (or null) the time-law's + 2 s"
    )
    max_step: Pos = Field(1e-4, description="Runge-Kutta step of the plant [s]")
    integrator: _field(_integrator, {"enum": list(INTEGRATORS)}) = Field(
        "adaptive", description="the plant's integrator"
    )
    velocity_saturation: Flag = Field(
        True, description="the built-in plant's joint velocity saturation"
    )
    engine: _field(_engine, {"enum": list(ENGINES)}) = Field(
        "builtin", description="the simulated robot's physics engine"
    )
    noise: Annotated[_Noise, AfterValidator(lambda m: MeasurementNoise(**dict(m)))] = (
        Field(default_factory=MeasurementNoise)
    )
    plant: Annotated[_Plant, AfterValidator(_plant)] = None

    @model_validator(mode="after")
    def _not_too_long(self):
        if self.duration is not None and self.duration > 1e5:
            raise _fail(f"{self.duration:g} s is too long to simulate", sub=".duration")
        if (
            self.engine == "mujoco"
            and self.velocity_saturation
            and "velocity_saturation" in self.model_fields_set
        ):
            raise _fail(
                "the MuJoCo plant has no velocity saturation",
                "drop simulation.velocity_saturation or set it false, "
                "or use engine: builtin",
                sub=".velocity_saturation",
            )
        return self


class _Guard(_Section):
    """Options of the look-ahead velocity guard."""

    margin: Fraction = Field(None, description="torque fraction kept for feedback")
    grid: _integer(2, 10**6, "1e6") = None
    end_velocity: NonNeg = None


class _Margin(_Section):
    """Room the plan leaves for model error (:class:`trajscale.Margin`)."""

    torque: Fraction = Field(None, description="fraction of the torque limits")
    velocity: Fraction = Field(None, description="fraction of the velocity limits")
    observer: NonNeg = Field(None, description="momentum observer bandwidth [1/s]")
    disturbance: NonNeg = Field(
        None, description="disturbance estimate bandwidth [1/s]; 0: off"
    )
    estimate: Flag = Field(None, description="filtered state for the feedback")


class _LimitMargins(_Section):
    """Fractions of each limit the third-order plan leaves unused."""

    torque: Fraction = None
    velocity: Fraction = None
    acceleration: Fraction = None
    jerk: Fraction = None
    torque_rate: Fraction = None
    jerk_reserve: Fraction = None


class _ThirdOrder(_Section):
    """Options of the third-order scaling (jerk and torque-rate limits)."""

    grid: _integer(10, 10**5) = None
    rows: _integer(4, 256) = None
    margins: _LimitMargins = None
    lead: Pos = Field(
        None, description="how far q_d may run ahead of the arm [m or rad]"
    )
    lead_time: Pos = Field(None, description="the lead governor's time constant [s]")


class FilterConfig(_Section):
    """``filter:``: the scaling and its look-ahead.

    ``enabled`` scales the time-law at all; ``guard`` is the look-ahead
    velocity guard (:mod:`trajscale.guard`): ``False`` for the paper's filter
    alone, else the options of :class:`~trajscale.guard.VelocityGuard`
    (empty for its defaults). On unless a config says ``guard: false``.
    ``third_order`` holds the options of the third-order scaling, used when
    the robot has jerk or torque-rate limits (``grid``, ``rows`` and
    ``margins``, see :meth:`trajscale.viability.PathJerkLimits.cached`, and
    the lead governor's ``lead`` and ``lead_time``, see
    :class:`~trajscale.online.OnlineScaler`);
    ``margin`` those of :class:`~trajscale.online.Margin`.
    """

    enabled: Flag = True
    guard: Annotated[
        _either(Flag, "#flag", lambda v: isinstance(v, bool), _Guard, "#options"),
        AfterValidator(lambda v: v if isinstance(v, bool) else _as_dict(v)),
        AfterValidator(lambda v: {} if v is True else None if v is False else v),
    ] = Field(default_factory=dict)
    margin: Annotated[_Margin, AfterValidator(_as_dict)] = Field(default_factory=dict)
    third_order: Annotated[_ThirdOrder, AfterValidator(_as_dict)] = Field(
        default_factory=dict
    )

    @property
    def guard_option(self) -> bool | dict:
        """``guard`` as :func:`trajscale.simulate` takes it.

        ``False``, ``True`` for the defaults, or a dict of options.
        """
        return False if self.guard is None else dict(self.guard) or True


class Config(_Section):
    """A validated run configuration (see the module docstring).

    Attributes:
        robots: The robot, or the robots scaled together on one path
            parameter (``robots:`` in YAML).
        path: The path of a single robot as the dict of its keys (``None``
            with ``robots:``, where each robot has its own).
        source: The file it was read from, if any.
    """

    robot_entry: RobotConfig = Field(None, alias="robot")
    members: tuple[MemberConfig, ...] = Field(
        None, alias="robots", description="several robots on one path parameter"
    )
    path: PathSection = None
    controller: ControllerConfig
    simulation: SimulationConfig = Field(default_factory=SimulationConfig)
    filter: FilterConfig = Field(default_factory=FilterConfig)
    time_law: TimeLawSection
    name: Text = Field("", description="shown with the metrics and replays")
    description: Annotated[str, BeforeValidator(str)] = ""
    _source: str | None = PrivateAttr(None)
    _lines: dict = PrivateAttr(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, value):
        value = super()._known_keys.__func__(cls, value)
        for k in ("controller", "time_law"):
            if k not in value:
                raise _fail("missing", f"add '{k}' to the top-level section", key=k)
        if ("robot" in value) == ("robots" in value):
            raise _fail(
                "give either 'robot' (with a top-level 'path') or 'robots' "
                "(a list, each with its own 'path')",
                key="robot",
            )
        if "robot" in value and "path" not in value:
            raise _fail("missing", "add a 'path' section", key="path")
        robots = value.get("robots", [None])
        if not isinstance(robots, list) or not robots:
            raise _fail(f"expected a list of robots, got {_kind(robots)}", key="robots")
        if "robots" in value and "path" in value:
            hint = "move the path into the entries of 'robots'"
            raise _fail("with 'robots', each robot has its own path", hint, key="path")
        return value

    @model_validator(mode="after")
    def _together(self):
        period, sim = self.controller.period, self.simulation
        observer = self.filter.margin.get("observer", 0.0)
        if observer * period >= 1.0:
            raise _fail(
                f"{observer:g} 1/s is not below 1 / controller.period = "
                f"{1.0 / period:g} 1/s",
                "a discrete observer needs bandwidth x period < 1; try 0.4 / period",
                key="filter.margin.observer",
            )
        problem = sim.duration and _periods_problem(sim.duration, period)
        if problem:
            raise _fail(*problem, key="simulation.duration")
        steps = period / sim.max_step
        if steps > MAX_STEPS_PER_PERIOD:
            raise _fail(
                f"{sim.max_step:g} s makes {steps:.3g} plant steps per control "
                f"period of {period:g} s, more than {MAX_STEPS_PER_PERIOD:.0e}",
                "raise simulation.max_step or shorten controller.period",
                key="simulation.max_step",
            )
        problem = sim.duration and _periods_problem(sim.duration, period, sim.max_step)
        if problem:
            raise _fail(*problem, key="simulation.duration")
        if sim.engine == "mujoco" and self.members is not None:
            raise _fail(
                "the MuJoCo plant compiles one robot's own file, not robots "
                "joined under 'robots:'",
                "use engine: builtin",
                key="simulation.engine",
            )
        names = [m.name for m in self.members or ()]
        for i, name in enumerate(names):
            if "/" in name or name in names[:i]:
                what = (
                    "must not contain '/'" if "/" in name else f"'{name}' is used twice"
                )
                raise _fail(what, key=f"robots[{i}].name")
        return self

    robots = property(
        lambda self: (self.robot_entry,) if self.members is None else self.members,
        doc="Every robot: the one of ``robot:``, or those of ``robots:``.",
    )
    robot = property(lambda self: self.robots[0], doc="The (first) robot.")
    source = property(lambda self: self._source, doc="The file read, if any.")
    lines = property(lambda self: self._lines, doc="The line of every key.")

    @classmethod
    def from_dict(cls, data: Any, source: str | None = None, lines=None) -> Config:
        """Validate a loaded mapping (as from YAML) into a :class:`Config`.

        Raises:
            ConfigError: Naming the key, and the file and line if known.
        """
        try:
            cfg = cls.model_validate(data)
        except ValidationError as exc:
            raise _config_error(exc, source, lines or {}) from None
        cfg._source, cfg._lines = source, dict(lines or {})
        return cfg

    def build(self) -> Scenario:
        """The run: robots, paths, time-law and gains, checked together.

        See :func:`trajscale.scenario.build_scenario`.

        Raises:
            TrajscaleError: A robot, path, time-law or gain problem, with the
                key and the config file's line where known.
        """
        return build_scenario(self)

    def gains(self, n: int) -> tuple[list[float], list[float]]:
        """``(kp, kv)`` of a single robot with ``n`` joints, broadcast.

        With a ``bandwidth`` they are the inertia-weighted gains (pass
        ``inertia_weighted=True`` with them, or use :attr:`Scenario.gains`).
        With no gains given they are the default gains, which the robot and
        the path decide (:func:`~trajscale.gains.default_gains`): the
        config is built for them.
        """
        if not self.controller.model_fields_set & {"kp", "kv", "bandwidth", "damping"}:
            sc = self.build()
            return list(sc.kp), list(sc.kv)
        kp, kv, _, _ = resolve_gains(self, [n])
        return list(kp), list(kv)


#: Sections that are tagged unions, and the registries of their tags.
_UNIONS = {"path": PATH_TYPES, "time_law": TIME_LAW_TYPES}
_TAGS = {"#name", "#limits", "#dynamics", "#flag", "#options"}  # those of _either


def _config_error(exc: ValidationError, source, lines) -> ConfigError:
    """The first error pydantic found, in our words, with key, file, line."""
    err = exc.errors(include_url=False)[0]
    loc = err["loc"]
    loc = [
        p
        for i, p in enumerate(loc)
        if p not in _TAGS and not (i and p in _UNIONS.get(loc[i - 1], ()))
    ]
    key = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc)
    key, kind, ctx, hint = key.lstrip("."), err["type"], err.get("ctx") or {}, None
    section, value = (loc[-1] if loc else None), err["input"]
    if kind == "trajscale":
        key = ctx["key"] or (key + ctx["sub"]).lstrip(".")
        message, hint = ctx["message"], ctx["hint"]
    elif kind == "missing":
        parent = key.rpartition(".")[0] if "." in key else "top-level"
        message, hint = "missing", f"add '{loc[-1]}' to the {parent} section"
    elif kind.startswith("union_tag"):
        names = list(_UNIONS[section])
        tag = value.get("type") if isinstance(value, dict) else None
        close = difflib.get_close_matches(str(tag), names, n=1)
        hint = f"did you mean '{close[0]}'?" if close else "one of " + ", ".join(names)
        key, message = f"{key}.type", "missing"
        if kind == "union_tag_invalid":
            message = f"unknown {section.replace('_', '-')} type {tag!r}"
    elif kind.endswith("_type"):
        what = "with a 'type'" if section in _UNIONS else "of keys"
        message = f"expected a mapping {what}, got {_kind(value)}"
    else:  # not one of ours: pydantic's own words
        message = err["msg"]
    line = line_of(lines, key)
    return ConfigError(
        message, key=key or "config", source=source, line=line, hint=hint
    )


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a config file, for editors (``trajscale schema``)."""
    schema = Config.model_json_schema(by_alias=True)
    url = "https://json-schema.org/draft/2020-12/schema"
    return {"$schema": url, **schema, "title": "trajscale config"}


def load_config(path: str | os.PathLike) -> Config:
    """Read and validate a YAML config file.

    The file must be a regular file of at most :data:`MAX_CONFIG_BYTES`,
    in UTF-8, holding one YAML document within the bounds of
    :mod:`trajscale._yaml` (nesting, aliases expanded, long numbers).

    Raises:
        ConfigError: Missing, unreadable or oversized file, YAML syntax
            error, or any schema problem, with the file and line.
    """
    path = os.fspath(path)
    data, lines = read_yaml_file(
        path,
        "config file",
        MAX_CONFIG_BYTES,
        missing_hint="give the path to a YAML file; ready ones are in configs/",
        size_hint="give a YAML file (configs are a few kB; "
        f"at most {MAX_CONFIG_BYTES // 2**10} KiB)",
    )
    return Config.from_dict(data, source=os.path.abspath(path), lines=lines)
