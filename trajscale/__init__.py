"""trajscale: online trajectory scaling for robot manipulators.

The automatic time-law scaler (:class:`VSFilter`) tracks a reference time-law
``r(t)`` at best within the path-acceleration and path-velocity bounds that
the kinematic bounds estimator (:class:`BoundsEstimator`) derives, once per
control period, from the robot's joint torque and velocity limits.

Front doors: :func:`scale_trajectory` runs a YAML config in closed loop;
:func:`sweep` runs many variants of one (a sweep file) on Dask;
:class:`OnlineScaler` is the per-period object for a real control loop.

The filter and the exceptions import nothing heavy; the names that need
Pinocchio are loaded on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from .exceptions import (
    ConfigError,
    InfeasibleError,
    PathError,
    RobotModelError,
    TrajscaleError,
)
from .filter import Bounds, FilterStatus, FilterTrace, VSFilter, filter_reference

__version__ = "0.1.0"

#: Public names loaded on first access, with their modules.
_LAZY = {
    "BoundsEstimator": "bounds",
    "Command": "command",
    "ComputedTorque": "control",
    "Config": "config",
    "ConstantJerkLimits": "jerkfilter",
    "DefaultGains": "gains",
    "Ellipse": "path",
    "JerkFilter": "jerkfilter",
    "JerkStatus": "jerkfilter",
    "JointTrajectory": "trajectory",
    "LimitMargins": "pathlimits",
    "Linear": "timelaw",
    "Margin": "online",
    "MeasurementNoise": "plant",
    "MujocoPlant": "mujoco_plant",
    "OnlineScaler": "online",
    "Path": "path",
    "PathJerkLimits": "viability",
    "Payload": "plant",
    "PiecewisePolynomial": "timelaw",
    "Plant": "plant",
    "PlantMismatch": "plant",
    "Robot": "robot",
    "ScalerStatus": "command",
    "ScalingResult": "scaling",
    "Segment": "path",
    "Spline": "path",
    "Sweep": "sweeps",
    "SweepResult": "sweeps",
    "TimeLaw": "timelaw",
    "Trapezoidal": "timelaw",
    "available_robots": "robot",
    "bandwidth_gains": "control",
    "default_gains": "gains",
    "dynamics_profiles": "dynamics",
    "joint_trajectory": "trajectory",
    "limit_profiles": "robot",
    "load_config": "config",
    "load_robot": "robot",
    "load_sweep": "sweeps",
    "read_trajectory": "trajectory",
    "scale_trajectory": "scaling",
    "simulate": "scaling",
    "sweep": "sweeps",
    "write_trajectory": "trajectory",
}

__all__ = [
    "Bounds",
    "BoundsEstimator",
    "Command",
    "ComputedTorque",
    "Config",
    "ConfigError",
    "ConstantJerkLimits",
    "DefaultGains",
    "Ellipse",
    "FilterStatus",
    "FilterTrace",
    "InfeasibleError",
    "JerkFilter",
    "JerkStatus",
    "JointTrajectory",
    "LimitMargins",
    "Linear",
    "Margin",
    "MeasurementNoise",
    "MujocoPlant",
    "OnlineScaler",
    "Path",
    "PathError",
    "PathJerkLimits",
    "Payload",
    "PiecewisePolynomial",
    "Plant",
    "PlantMismatch",
    "Robot",
    "RobotModelError",
    "ScalerStatus",
    "ScalingResult",
    "Segment",
    "Spline",
    "Sweep",
    "SweepResult",
    "TimeLaw",
    "TrajscaleError",
    "Trapezoidal",
    "VSFilter",
    "__version__",
    "available_robots",
    "bandwidth_gains",
    "default_gains",
    "dynamics_profiles",
    "filter_reference",
    "joint_trajectory",
    "limit_profiles",
    "load_config",
    "load_robot",
    "load_sweep",
    "read_trajectory",
    "scale_trajectory",
    "simulate",
    "sweep",
    "write_trajectory",
]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'trajscale' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:  # for type checkers and IDEs
    from .bounds import BoundsEstimator
    from .command import Command, ScalerStatus
    from .config import Config, load_config
    from .control import ComputedTorque, bandwidth_gains
    from .dynamics import dynamics_profiles
    from .gains import DefaultGains, default_gains
    from .jerkfilter import ConstantJerkLimits, JerkFilter, JerkStatus
    from .mujoco_plant import MujocoPlant
    from .online import Margin, OnlineScaler
    from .path import Ellipse, Path, Segment, Spline
    from .pathlimits import LimitMargins
    from .plant import MeasurementNoise, Payload, Plant, PlantMismatch
    from .robot import Robot, available_robots, limit_profiles, load_robot
    from .scaling import ScalingResult, scale_trajectory, simulate
    from .sweeps import Sweep, SweepResult, load_sweep, sweep
    from .timelaw import Linear, PiecewisePolynomial, TimeLaw, Trapezoidal
    from .trajectory import (
        JointTrajectory,
        joint_trajectory,
        read_trajectory,
        write_trajectory,
    )
    from .viability import PathJerkLimits
