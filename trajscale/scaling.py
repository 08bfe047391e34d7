"""Closed-loop simulation: the online object around a simulated robot.

:func:`simulate` closes the loop of the paper's Fig. 1 around a simulated
:class:`~trajscale.plant.Plant` with the very :class:`~trajscale.online.OnlineScaler`
a robot runs, and records a :class:`ScalingResult`; :func:`scale_trajectory`
does it from a config, and :func:`compute_metrics` scores a run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ._compiled import kernel
from .filter import FilterStatus
from .jerkfilter import JerkStatus
from .online import Margin, OnlineScaler, ScalerStatus
from .path import Path
from .plant import ENGINES, MeasurementNoise, Plant, PlantMismatch
from .robot import Robot
from .timelaw import TimeLaw

__all__ = [
    "ScalingResult",
    "compute_metrics",
    "scale_trajectory",
    "simulate",
]

#: |x - r| [path units] above which tracking of r counts as lost.
TRACKING_TOLERANCE = 1e-6

_TORQUE_OFF = int(ScalerStatus.TORQUE_OFF)

#: The compiled recording of simulate's series and loop of the tool error's
#: forward kinematics (``trajscale._plant``; None: the Python).
_plant = kernel("_plant")
_MISMATCH = int(ScalerStatus.MODEL_MISMATCH)


@dataclass
class ScalingResult:
    """Time series and metrics of one closed-loop run.

    Arrays have one row per control instant ``t_k = k T``, ``k = 0..N-1``,
    holding the state measured at ``t_k`` and the command applied over
    ``[t_k, t_k + T)``.

    Attributes:
        t: Control instants [s].
        r: Reference ``r(t_k)`` [path units].
        x: Path parameter [path units].
        x_dot: Path velocity [path units/s].
        x_ddot: Path acceleration applied [path units/s^2].
        acc_min: ``U-`` [path units/s^2].
        acc_max: ``U+`` [path units/s^2].
        vel_max: ``xdot+`` [path units/s].
        q: True joint positions [m or rad], shape ``(N, n)``.
        q_dot: True joint velocities [m/s or rad/s].
        q_meas: Measured joint positions [m or rad], as passed to
            :meth:`OnlineScaler.update` at ``t_k`` (before its screening of
            bad measurements): ``q`` plus the measurement noise, ``q``
            itself in a noiseless run.
        q_dot_meas: Measured joint velocities [m/s or rad/s].
        q_d: Desired joint positions ``Gamma(x_k)`` [m or rad].
        q_dot_d: Desired joint velocities [m/s or rad/s].
        tau_cmd: Computed torque before saturation [N or N m].
        tau: Applied (saturated) torque [N or N m].
        status: :class:`~trajscale.FilterStatus` bits per step (or
            :class:`~trajscale.jerkfilter.JerkStatus` bits, third order).
        metrics: Summary figures, see :func:`compute_metrics`.
        scaler_status: :class:`~trajscale.ScalerStatus` bits per step.
        residual: The scaler's torque residual per step, the largest
            ``|r_i| / tau_max_i`` (:class:`~trajscale.monitor.TorqueResidual`).
        robot: The robot simulated.
        path: The path followed.
        use_filter: Whether the time-law was scaled.
        wall_time: Wall-clock time of the loop [s].
        x_dddot: Path jerk over each period [path units/s^3] (0 but in
            the third order).
    """

    t: np.ndarray
    r: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    acc_min: np.ndarray
    acc_max: np.ndarray
    vel_max: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    q_d: np.ndarray
    q_dot_d: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    q_meas: np.ndarray
    q_dot_meas: np.ndarray
    status: np.ndarray
    robot: Robot
    path: Path
    use_filter: bool
    wall_time: float
    metrics: dict[str, Any] = field(default_factory=dict)
    x_dddot: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.x_dddot is None:
            self.x_dddot = np.zeros_like(self.t)

    scaler_status: np.ndarray | None = None
    residual: np.ndarray | None = None

    def commanded_rates(self) -> dict[str, np.ndarray]:
        """The commands' rates, by differences at the period, as a robot checks.

        ``acceleration`` (``diff(q_dot_d) / T``) [m/s^2 or rad/s^2],
        ``jerk`` (``diff(q_dot_d, 2) / T^2``) [m/s^3 or rad/s^3] and
        ``torque_rate`` (``diff(tau) / T``, the torque sent) [N/s or N m/s], each of
        shape ``(steps, n)``: row ``k`` ends at step ``k``, the first rows
        (with nothing before them) are NaN.
        """
        steps, n = self.q_dot_d.shape
        T = float(self.t[1] - self.t[0]) if steps > 1 else math.nan

        def padded(values, order):
            out = np.full((steps, n), np.nan)
            if steps > order:
                out[order:] = np.diff(values, n=order, axis=0) / T**order
            return out

        return {
            "acceleration": padded(self.q_dot_d, 1),
            "jerk": padded(self.q_dot_d, 2),
            "torque_rate": padded(self.tau, 1),
        }

    def series(self) -> dict[str, np.ndarray]:
        """The time series by name, for ``numpy.savez`` or a CSV."""
        names = [
            "t",
            "r",
            "x",
            "x_dot",
            "x_ddot",
            "x_dddot",
            "acc_min",
            "acc_max",
            "vel_max",
            "q",
            "q_dot",
            "q_meas",
            "q_dot_meas",
            "q_d",
            "q_dot_d",
            "tau_cmd",
            "tau",
            "status",
            "scaler_status",
            "residual",
        ]
        return {
            name: getattr(self, name)
            for name in names
            if getattr(self, name) is not None
        }


def simulate(
    robot: Robot,
    path: Path,
    time_law: TimeLaw,
    *,
    kp,
    kv,
    period: float = 1e-3,
    duration: float | None = None,
    max_step: float = 1e-4,
    noise: MeasurementNoise | None = None,
    use_filter: bool = True,
    guard: bool | dict = False,
    third_order: dict | None = None,
    velocity_saturation: bool | None = None,
    mismatch: PlantMismatch | None = None,
    margin: Margin | dict | None = None,
    progress: Callable[[float], None] | None = None,
    integrator: str = "adaptive",
    inertia_weighted=False,
    engine: str = "builtin",
) -> ScalingResult:
    """Close the loop of Fig. 1 around a simulated robot.

    Starts at rest on the path (``q = Gamma(0)``, ``x = xdot = 0``).

    Args:
        robot: The robot.
        path: The joint-space path.
        time_law: The reference ``r(t)``.
        kp: Proportional gains [N/m or N m/rad].
        kv: Derivative gains [N s/m or N m s/rad].
        period: Control and filter period [s].
        duration: Simulated time [s]; default: the time-law's duration + 2 s.
        max_step: Largest step of the plant's fixed-step RK4 [s] (see
            :class:`~trajscale.plant.Plant`).
        noise: Measurement noise, or ``None``.
        use_filter: Scale the time-law (``False``: the unscaled comparison).
        guard: Look-ahead velocity guard, as for :class:`OnlineScaler`.
        third_order: Options of the third-order scaling, as for
            :class:`OnlineScaler` (on when the robot has jerk or torque-rate
            limits).
        velocity_saturation: Saturate joint velocities in the plant
            (``None``: the engine's default, on in the built-in plant; the
            MuJoCo plant has none, and refuses ``True``).
        mismatch: How the simulated plant differs from the scaler's model
            (payload, mass and friction scales, armature, damping,
            friction), or ``None``.
        margin: The scaler's :class:`~trajscale.online.Margin` for model
            error, or ``None``.
        progress: Called with the fraction done, about every 1 %.
        integrator: The plant's integrator, ``"adaptive"`` or ``"rk4"``
            (:data:`~trajscale.plant.INTEGRATORS`).
        inertia_weighted: Feedback in computed-torque form, as for
            :class:`OnlineScaler` (``kp`` [1/s^2], ``kv`` [1/s]).
        engine: The simulated robot's physics, ``"builtin"`` or
            ``"mujoco"`` (:data:`~trajscale.plant.ENGINES`; MuJoCo always
            integrates by its RK4 at ``max_step``, ``integrator`` is the
            built-in plant's).

    Returns:
        The :class:`ScalingResult`.

    Raises:
        ValueError: A duration shorter than a period, an unknown engine,
            or velocity saturation asked of the MuJoCo plant.
        TrajscaleError: MuJoCo missing, or a robot it cannot build.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r}: expected one of " + ", ".join(ENGINES))
    if engine == "mujoco" and velocity_saturation:
        raise ValueError(
            "the MuJoCo plant has no velocity saturation: "
            "velocity_saturation must be None or False"
        )
    if duration is None:
        duration = time_law.duration + 2.0
    n_steps = int(round(duration / period))
    if n_steps < 1:
        raise ValueError(
            f"duration = {duration!r} s is shorter than one period ({period!r} s)"
        )
    scaler = OnlineScaler(
        robot,
        path,
        time_law,
        kp,
        kv,
        period,
        use_filter=use_filter,
        guard=guard,
        third_order=third_order,
        margin=margin,
        inertia_weighted=inertia_weighted,
    )
    q0 = path.evaluate(0.0)[0]
    if engine == "mujoco":
        from .mujoco_plant import MujocoPlant

        plant = MujocoPlant(
            robot, q0, max_step=max_step, noise=noise, mismatch=mismatch
        )
    else:
        plant = Plant(
            robot,
            q0,
            max_step=max_step,
            noise=noise,
            velocity_saturation=True
            if velocity_saturation is None
            else bool(velocity_saturation),
            mismatch=mismatch,
            integrator=integrator,
        )
    n = robot.n
    scalars = np.empty((n_steps, 12))
    vectors = np.empty((8, n_steps, n))
    # The rows of each series (indexing a row of a 2-D array costs a
    # quarter of indexing the 3-D one).
    q_rec, q_dot_rec, q_d_rec, q_dot_d_rec, tau_cmd_rec, tau_rec, qm_rec, vm_rec = (
        vectors
    )

    def record(k, cmd, q_meas, q_dot_meas):
        """Row ``k`` of the series: the measurement, the command, the state."""
        b = cmd.bounds
        scalars[k] = (
            k * period,
            cmd.r,
            cmd.x,
            cmd.x_dot,
            cmd.x_ddot,
            b.acc_min,
            b.acc_max,
            b.vel_max,
            cmd.filter_status,
            cmd.status,
            scaler.residual.level,
            cmd.x_dddot,
        )
        q_rec[k] = plant.q
        q_dot_rec[k] = plant.q_dot
        q_d_rec[k] = cmd.q_d
        q_dot_d_rec[k] = cmd.q_dot_d
        tau_cmd_rec[k] = cmd.tau_cmd
        tau_rec[k] = cmd.tau
        qm_rec[k] = q_meas
        vm_rec[k] = q_dot_meas

    # The same recording compiled (None: the Python above).
    row = None if _plant is None else _plant.Recorder(scalars, vectors).row
    measure, update, advance = plant.measure, scaler.update, plant.advance
    every = max(1, n_steps // 100)
    start = time.perf_counter()
    for k in range(n_steps):
        q_meas, q_dot_meas = measure()
        cmd = update(q_meas, q_dot_meas)
        if row is None:
            record(k, cmd, q_meas, q_dot_meas)
        else:
            try:
                row(
                    k, k * period, cmd, scaler.residual.level, plant, q_meas, q_dot_meas
                )
            except (TypeError, ValueError, BufferError):  # not float64 arrays
                record(k, cmd, q_meas, q_dot_meas)
        # The brakes hold the arm when the scaler turns the torque off.
        advance(cmd.tau, period, brake=bool(cmd.status & _TORQUE_OFF))
        if progress is not None and k % every == 0:
            progress(k / n_steps)
    wall = time.perf_counter() - start
    if progress is not None:
        progress(1.0)
    s = scalars.T
    result = ScalingResult(
        t=s[0].copy(),
        r=s[1].copy(),
        x=s[2].copy(),
        x_dot=s[3].copy(),
        x_ddot=s[4].copy(),
        acc_min=s[5].copy(),
        acc_max=s[6].copy(),
        vel_max=s[7].copy(),
        status=s[8].astype(np.int64),
        scaler_status=s[9].astype(np.int64),
        residual=s[10].copy(),
        q=vectors[0],
        q_dot=vectors[1],
        q_d=vectors[2],
        q_dot_d=vectors[3],
        tau_cmd=vectors[4],
        tau=vectors[5],
        q_meas=vectors[6],
        q_dot_meas=vectors[7],
        robot=robot,
        path=path,
        use_filter=use_filter,
        wall_time=wall,
        x_dddot=s[11].copy(),
    )
    result.metrics = compute_metrics(
        result, x_end=scaler.filter.x if use_filter else None
    )
    return result


def compute_metrics(res: ScalingResult, x_end: float | None = None) -> dict[str, Any]:
    """Summary figures of a run.

    Path errors [m or rad], over the control instants ``t_k``, against the
    true joint positions ``q`` or the measured ones ``q_meas`` (what the
    scaler was fed, and all a user on a real robot sees; the two differ by
    the measurement noise), in the Euclidean norm or the largest component:

    - ``e_max``: ``max_k ||Gamma(x_k) - q(t_k)||``, the paper's noiseless
      figures;
    - ``e_max_component``: ``max_k max_i |Gamma_i(x_k) - q_i(t_k)|``;
    - ``e_max_measured``: ``max_k ||Gamma(x_k) - q_meas(t_k)||``;
    - ``e_max_measured_component``:
      ``max_k max_i |Gamma_i(x_k) - q_meas_i(t_k)|``.

    Other keys:
    ``t_end`` [s]; ``x_final`` [path units]; ``torque_excess`` [N or N m],
    the largest ``|tau_cmd_i| - tau_max_i`` (0 if never exceeded by more
    than 1e-9 of the limit, i.e. rounding);
    ``torque_usage``, the largest ``|tau_cmd_i| / tau_max_i``;
    ``velocity_excess`` [m/s or rad/s], the largest ``|qdot_d_i| - qdot_max_i``
    (0 if never); ``saturated_steps``; ``infeasible_steps``, the steps where
    no command kept every bound (filter status ``INFEASIBLE``: an empty
    interval, or a limit that could not be held); ``must_brake_steps`` and
    ``must_accelerate_steps``, the steps whose bounds excluded zero
    acceleration without being empty (``MUST_BRAKE``, ``MUST_ACCELERATE``:
    the motion rides the boundary of what the robot can do);
    ``tracking_lost_at`` / ``tracking_regained_at`` [s], the
    instants ``|x - r|`` crosses :data:`TRACKING_TOLERANCE`;
    ``t_arrival`` [s], the first instant ``x`` reaches the path end (None if
    never); ``us_per_period``, wall time per control period [us];
    ``e_tool_max`` [m], the largest distance between the desired and the
    actual position of a tool frame (``robot.tool_frames``);
    ``infeasible_intervals`` [s], the ``[start, end]`` of each stretch of
    infeasible steps; ``residual_max``, the largest torque residual the
    scaler measured (the persistent torque the model missed, as a fraction
    of the torque limit) and ``mismatch_steps``, the steps it reported
    ``MODEL_MISMATCH`` (both ``None`` without the scaler's series).
    """
    robot = res.robot
    tau_max = robot.torque_limit
    err = res.q_d - res.q
    err_meas = res.q_d - res.q_meas
    # Excesses below 1e-9 of a limit are rounding, not excess.
    excess_tau = np.abs(res.tau_cmd) - tau_max * (1.0 + 1e-9)
    excess_vel = np.abs(res.q_dot_d) - robot.velocity_limit * (1.0 + 1e-9)
    lost = np.abs(res.x - res.r) > TRACKING_TOLERANCE
    change = np.flatnonzero(np.diff(lost.astype(np.int8)))
    lost_at = [float(res.t[i + 1]) for i in change if lost[i + 1]]
    regained_at = [float(res.t[i + 1]) for i in change if not lost[i + 1]]
    x_f = res.path.x_final
    arrived = np.flatnonzero(res.x >= x_f - 1e-9 * max(1.0, x_f))
    steps = res.t.size
    infeasible = (res.status & _INFEASIBLE) != 0
    return {
        "e_max": float(np.linalg.norm(err, axis=1).max()),
        "e_max_component": float(np.abs(err).max()),
        "e_max_measured": float(np.linalg.norm(err_meas, axis=1).max()),
        "e_max_measured_component": float(np.abs(err_meas).max()),
        "t_end": float(res.t[-1] + (res.t[1] - res.t[0] if steps > 1 else 0.0)),
        "x_final": float(res.x[-1] if x_end is None else x_end),
        "torque_excess": float(max(0.0, excess_tau.max())),
        "torque_usage": float((np.abs(res.tau_cmd) / tau_max).max()),
        "velocity_excess": float(max(0.0, excess_vel.max())),
        "saturated_steps": int(np.count_nonzero(np.any(excess_tau > 0.0, axis=1))),
        "infeasible_steps": int(np.count_nonzero(infeasible)),
        "infeasible_intervals": _intervals(res.t, infeasible),
        "must_brake_steps": int(np.count_nonzero(res.status & _MUST_BRAKE)),
        "must_accelerate_steps": int(np.count_nonzero(res.status & _MUST_ACCEL)),
        "e_tool_max": _tool_error(robot, res.q_d, res.q),
        "tracking_lost_at": lost_at,
        "tracking_regained_at": regained_at,
        "t_arrival": float(res.t[arrived[0]]) if arrived.size else None,
        "us_per_period": 1e6 * res.wall_time / max(1, steps),
        "velocity_usage_actual": float(
            (np.abs(res.q_dot) / robot.velocity_limit).max()
        ),
        **_command_usage(res),
        "residual_max": None if res.residual is None else float(res.residual.max()),
        "mismatch_steps": None
        if res.scaler_status is None
        else int(np.count_nonzero(res.scaler_status & _MISMATCH)),
    }


def _command_usage(res: ScalingResult) -> dict[str, float | None]:
    """How much of the higher-order limits the commanded series uses.

    The largest ratio to the limit of :meth:`ScalingResult.commanded_rates`,
    over the joints that have that limit (``None`` where none has, or the
    run is too short).
    """
    robot = res.robot
    rates = res.commanded_rates()
    out: dict[str, float | None] = {}
    for key, limit in (
        ("acceleration", robot.acceleration_limit),
        ("jerk", robot.jerk_limit),
        ("torque_rate", robot.torque_rate_limit),
    ):
        limited = np.isfinite(limit)
        values = rates[key][:, limited]
        finite = np.isfinite(values).all(axis=1)
        if not limited.any() or not finite.any():
            out[f"{key}_usage"] = None
            continue
        out[f"{key}_usage"] = float((np.abs(values[finite]) / limit[limited]).max())
    return out


_INFEASIBLE = int(FilterStatus.INFEASIBLE) | int(JerkStatus.INFEASIBLE)
_MUST_BRAKE = int(FilterStatus.MUST_BRAKE)
_MUST_ACCEL = int(FilterStatus.MUST_ACCELERATE)


def _intervals(t: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """``[start, end]`` times of the runs of ``True`` in ``mask``."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [
        [float(t[a]), float(t[b - 1])]
        for a, b in zip(edges[::2], edges[1::2], strict=True)
    ]


def _tool_error(robot: Robot, q_d: np.ndarray, q: np.ndarray) -> float | None:
    """Largest distance [m] between desired and actual tool positions."""
    if not robot.tool_frames:
        return None
    model, data = robot.model, robot.new_data()
    frames = tuple(robot.frame_id(f) for f in robot.tool_frames)
    fk, place = pin.forwardKinematics, pin.updateFramePlacement
    # Pinocchio hands out references into data.oMf: each of these reads
    # the translation its frame's last update left (a third of the cost of
    # fetching the placement again for each sample).
    where = tuple(data.oMf[f].translation for f in frames)

    def positions(qs: np.ndarray) -> np.ndarray:  # (frames, samples, 3) [m]
        out = np.empty((len(frames), len(qs), 3))
        if _plant is not None:  # the same calls, looped in C
            qs = np.ascontiguousarray(qs, dtype=float)
            q_buf = np.empty(qs.shape[1])
            _plant.frame_positions(
                fk, place, model, data, frames, where, q_buf, qs, out
            )
            return out
        each = list(zip(frames, where, out, strict=True))
        for k, q_k in enumerate(qs):
            fk(model, data, q_k)
            for f, translation, rows in each:
                place(model, data, f)
                rows[k] = translation
        return out

    d = positions(q_d) - positions(q)
    return float(np.sqrt((d * d).sum(axis=-1)).max(initial=0.0))


def scale_trajectory(
    config, *, use_filter: bool = True, noise: bool = False, progress=None
):
    """Run the closed loop described by a config: the front door.

    Args:
        config: A YAML file path or a loaded :class:`~trajscale.config.Config`.
        use_filter: Scale the time-law; ``False`` runs the unscaled reference.
        noise: Add the config's measurement noise.
        progress: Called with the fraction done.

    Returns:
        A :class:`ScalingResult`.

    Raises:
        TrajscaleError: For any problem with the config, robot or path.
    """
    from .config import Config, load_config

    cfg = config if isinstance(config, Config) else load_config(config)
    return run_config(
        cfg, cfg.build(), use_filter=use_filter, noise=noise, progress=progress
    )


def scaler_options(cfg, scenario, *, use_filter: bool = True) -> dict[str, Any]:
    """The :class:`~trajscale.OnlineScaler` keywords of a built config.

    What ``trajscale run`` simulates and a robot client runs: the gains, the
    control period [s], the filter (on where asked and the config enables
    it), the guard, the third order's options, the margins and the inertia
    weighting.

    Args:
        cfg: The :class:`~trajscale.config.Config`.
        scenario: What ``cfg.build()`` returned (robot, path, time-law, gains).
        use_filter: Scale the time-law; ``False`` runs the unscaled reference.
    """
    return {
        "kp": scenario.kp,
        "kv": scenario.kv,
        "period": cfg.controller.period,
        "use_filter": use_filter and cfg.filter.enabled,
        "guard": cfg.filter.guard_option,
        "third_order": dict(cfg.filter.third_order),
        "margin": dict(cfg.filter.margin) or None,
        "inertia_weighted": scenario.inertia_weighted,
    }


def run_config(
    cfg,
    scenario,
    *,
    use_filter: bool = True,
    noise: bool = False,
    duration: float | None = None,
    progress=None,
) -> ScalingResult:
    """Simulate an already built config (``scenario = cfg.build()``).

    Args:
        cfg: The :class:`~trajscale.config.Config`.
        scenario: What ``cfg.build()`` returned (robot, path, time-law, gains).
        use_filter: Scale the time-law; ``False`` runs the unscaled reference.
        noise: Add the config's measurement noise.
        duration: Simulated time [s]; default: the config's.
        progress: Called with the fraction done.
    """
    sim = cfg.simulation
    return simulate(
        scenario.robot,
        scenario.path,
        scenario.time_law,
        **scaler_options(cfg, scenario, use_filter=use_filter),
        duration=sim.duration if duration is None else duration,
        max_step=sim.max_step,
        noise=sim.noise if noise else None,
        # The MuJoCo plant has none (the config refuses it set true).
        velocity_saturation=sim.velocity_saturation and sim.engine == "builtin",
        mismatch=sim.plant,
        progress=progress,
        integrator=sim.integrator,
        engine=sim.engine,
    )
