"""Fuzz tests of bad input (integration and property tests).

Issue 5's promise: every bad input ends in a clear error, never in a
traceback from deep inside or in silently wrong output, and (issue 10) on
one printable line. Three doors are fuzzed (hostile files, bombs and
devices are in ``tests/test_hostile.py``):

* the config loader and :meth:`Config.build`, on random mutations of every
  config of ``configs/`` (generated from the folder): each outcome is a
  :class:`~trajscale.TrajscaleError` naming its key and file, or a config
  whose short closed-loop run has finite metrics;
* the sweep loader, on random mutations of every sweep of ``configs/sweeps/``
  (and of the sweep module's example and a sweep of path files): a
  :class:`~trajscale.ConfigError` naming its key and file, or a sweep whose
  first and last runs are configs, or errors located in the sweep;
* ``python -m trajscale run`` on broken copies of a few configs: exit 0 with
  finite metrics in the JSON, or status 2 and one line on stderr;
* :meth:`VSFilter.step` on extreme and non-finite numbers: a finite command
  and state, or the :class:`ValueError` its module documents.

Hypothesis runs derandomised (``tests/conftest.py``): a failure repeats.
"""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from trajscale import Bounds, TrajscaleError, VSFilter
from trajscale._resources import configs_dir
from trajscale.config import Config
from trajscale.exceptions import one_line
from trajscale.scaling import run_config

CONFIGS = sorted(configs_dir().glob("*.yaml"))

#: Longest simulated stretch of a run that passed validation [periods].
SHORT_PERIODS = 50
#: Most plant Runge-Kutta steps a short run may take (a tiny max_step).
SHORT_PLANT_STEPS = 2000

#: Values a mutation puts in place of a config value.
BAD_VALUES = [
    "strong",
    "",
    "1/0",
    "2*pi",
    "no/such.urdf",
    None,
    math.nan,
    math.inf,
    -math.inf,
    -1.0,
    -3,
    0,
    1e-300,
    1e300,
    -1e300,
    10**400,
    [],
    [1.0],
    [[]],
    {"zz": 1},
    True,
    False,
    # Issue 10: expressions that hung or recursed, text that drove the terminal.
    "(((((9**64)**64)**64)**64)**64)",
    "1+" * 2000 + "1",
    "[" * 2000,
    "7" * 5000,
    "bad\n\x1b[2Jvalue",
]
#: Factors a mutation multiplies a number by: values that may well be valid.
SCALES = [-1.0, 0.0, 1e-6, 1e-3, 0.5, 0.9, 1.1, 2.0, 1e3, 1e6]


def _keys(node) -> set[str]:
    if isinstance(node, dict):
        return set(node) | {k for v in node.values() for k in _keys(v)}
    if isinstance(node, list):
        return {k for v in node for k in _keys(v)}
    return set()


#: Key names a mutation adds: every name of the catalogue (so a valid key
#: lands in the wrong section), optional ones no config uses, an unknown one.
KEY_NAMES = sorted(
    set().union(*(_keys(yaml.safe_load(p.read_text())) for p in CONFIGS))
    | {"end_effector", "frame", "knots", "start_direction", "turns", "tolerance"}
    | {"locked_joints", "damping", "position_lower", "position_upper"}
    | {"margin", "grid", "end_velocity", "velocity_saturation", "enabled"}
    | {"unknown_key", "bad\n\x1b[31mkey"}
)


def _paths(node, prefix=()) -> list[tuple]:
    """Every key path in ``node``, itself first."""
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


def _at(node, path):
    for k in path:
        node = node[k]
    return node


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _scalable(v) -> bool:
    """A number that a float factor can multiply (not a 400-digit integer)."""
    return _is_number(v) and abs(v) <= 1e300


#: Mutations, weighted: a value replaced or scaled, a key deleted or added, a
#: list made shorter or longer.
OPERATIONS = ["replace"] * 3 + ["scale"] * 3 + ["delete", "add", "resize"]


@st.composite
def mutated(draw, base, names=KEY_NAMES):
    """``(data, what)``: a deep copy of ``base`` with 1 to 3 mutations; a key
    a mutation adds is one of ``names``."""
    holder = {"root": copy.deepcopy(base)}
    what = []
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(holder["root"], ("root",))
        op = draw(st.sampled_from(OPERATIONS))
        if op == "scale":
            paths = [p for p in paths if _scalable(_at(holder, p))] or paths
        path = draw(st.sampled_from(paths))
        parent, key, node = _at(holder, path[:-1]), path[-1], _at(holder, path)
        if op == "replace" or (op == "delete" and len(path) == 1):
            parent[key] = copy.deepcopy(draw(st.sampled_from(BAD_VALUES)))
            what.append(f"{path[1:]} = {parent[key]!r}"[:120])
        elif op == "delete":
            del parent[key]
            what.append(f"del {path[1:]}")
        elif op == "add" and isinstance(node, dict):
            name = draw(st.sampled_from(names))
            node[name] = copy.deepcopy(draw(st.sampled_from(BAD_VALUES)))
            what.append(f"{path[1:]}.{name} = {node[name]!r}"[:120])
        elif op == "resize" and isinstance(node, list):
            if node and draw(st.booleans()):
                node.pop()
            else:
                node.append(copy.deepcopy(node[-1]) if node else 1.0)
            what.append(f"{path[1:]} now has {len(node)} items")
        elif _scalable(node):
            parent[key] = node * draw(st.sampled_from(SCALES))
            what.append(f"{path[1:]} = {parent[key]!r}")
        else:
            parent[key] = copy.deepcopy(draw(st.sampled_from(BAD_VALUES)))
            what.append(f"{path[1:]} = {parent[key]!r}"[:120])
    return holder["root"], what


def assert_clear(exc: TrajscaleError, source: str) -> None:
    """The error names its key and where it comes from, on one printable line."""
    assert exc.key, f"no key in: {exc}"
    assert str(exc).isprintable(), repr(str(exc))
    assert one_line(exc.key) in str(exc) and exc.message
    # The config file, or the URDF file it names (whose line is known).
    assert exc.source == source or exc.key.endswith("urdf"), str(exc)


def finite_or_none(value) -> bool:
    if value is None:
        return True
    if isinstance(value, list):
        return all(finite_or_none(v) for v in value)
    return math.isfinite(value)


def short_run(cfg: Config, scenario, *, noise: bool, use_filter: bool):
    """The closed loop of ``cfg`` over a few periods, as scale_trajectory runs it."""
    sim, period = cfg.simulation, cfg.controller.period
    duration = sim.duration if sim.duration is not None else math.inf
    plant_steps = math.ceil(period / sim.max_step - 1e-9)
    periods = min(
        round(duration / period) if math.isfinite(duration) else SHORT_PERIODS,
        SHORT_PERIODS,
        max(1, SHORT_PLANT_STEPS // plant_steps),
    )
    return run_config(
        cfg, scenario, use_filter=use_filter, noise=noise, duration=periods * period
    )


def _examples(data) -> int:
    """Examples per config: an IK pass, several arms, or the third order's
    viable set (a pre-pass of seconds) cost more to build."""
    kind = data.get("path", {}).get("type", "")
    limits = (data.get("robot") or {}).get("limits")
    if (
        limits is not None
        and not isinstance(limits, dict)
        or (
            isinstance(limits, dict)
            and {"jerk", "torque_rate", "profile"} & set(limits)
        )
    ):
        return 8
    return 50 if "robots" in data or kind.startswith("cartesian") else 150


# --------------------------------------------------------------------------
# The config loader


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: p.stem)
def test_mutated_config_fails_clearly_or_runs_finite(config):
    base = yaml.safe_load(config.read_text())
    source = str(config)

    @settings(max_examples=_examples(base))
    @given(mutation=mutated(base), noise=st.booleans(), use_filter=st.booleans())
    def check(mutation, noise, use_filter):
        data, what = mutation
        try:
            cfg = Config.from_dict(data, source=source)
            scenario = cfg.build()
        except TrajscaleError as exc:
            assert_clear(exc, source)
            return
        res = short_run(cfg, scenario, noise=noise, use_filter=use_filter)
        bad = {k: v for k, v in res.metrics.items() if not finite_or_none(v)}
        assert not bad, f"{what}: {bad}"
        assert np.all(np.isfinite(res.tau)) and np.all(np.isfinite(res.q)), what

    check()


def _load(stem: str) -> dict:
    return yaml.safe_load((configs_dir() / f"{stem}.yaml").read_text())


#: Inputs the fuzzing found that once escaped as another exception (or as
#: NaN in the metrics, or without a key), with the key the error must name.
FOUND = [
    ("paper_xy", "path.center", lambda d: d["path"]["center"].__setitem__(0, {})),
    ("paper_xy", "path.x_final", lambda d: d["path"].update(x_final=[1.0, 2.0])),
    ("paper_xy", "time_law.type", lambda d: d["time_law"].update(type=[1.0])),
    ("panda_line", "path.orientation", lambda d: d["path"].update(orientation=[1])),
    ("paper_xy", "controller.period", lambda d: d["controller"].update(period=10**400)),
    ("paper_xy", "controller.kp", lambda d: d["controller"].update(kp=1e300)),
    ("paper_xy", "simulation.duration", lambda d: d["controller"].update(period=1e-9)),
    ("paper_xy", "simulation.duration", lambda d: d["controller"].update(period=100)),
    (
        "paper_xy",
        "simulation.max_step",
        lambda d: d["simulation"].update(max_step=1e-9),
    ),
    (
        "paper_xy",
        "simulation.duration",  # the default: the time-law's 6e12 s + 2 s
        lambda d: (
            d["simulation"].pop("duration"),
            d.update(time_law={"type": "linear", "rate": 1e-12, "x_final": "2*pi"}),
        ),
    ),
    (
        "paper_xy",
        "simulation.max_step",  # RK4 unstable: the plant blew up to NaN
        lambda d: d["robot"].update(limits={"damping": 1e9}),
    ),
    (
        "paper_xy",
        "time_law.pieces[0].coeffs[1]",
        lambda d: d["time_law"]["pieces"][0].update(coeffs=[0, [1.0]]),
    ),
    ("paper_xy", "robot.end_effector", lambda d: d["robot"].update(end_effector="x")),
    ("paper_xy", "robot.urdf", lambda d: d["robot"].update(urdf="talos")),
    (
        "double_pendulum",
        "path.waypoints",
        lambda d: d["path"]["waypoints"].__setitem__(2, [2.2]),
    ),
    ("double_pendulum", "time_law.a_max", lambda d: d["time_law"].update(a_max=[1])),
    (
        "double_pendulum",
        "path",  # the guard's pre-pass, now in build(): with file and line
        lambda d: d["path"]["waypoints"][2].__setitem__(1, -3),
    ),
    ("panda_line", "path.q_start", lambda d: d["path"].update(q_start={"a": 1})),
    ("panda_line", "path.frame", lambda d: d["path"].update(frame="nope")),
    ("panda_line", "path.samples", lambda d: d["path"].update(samples=10**9)),
    ("panda_circle", "path.q_start", lambda d: d["path"]["q_start"].pop()),
    ("panda_circle", "path.radius", lambda d: d["path"].update(radius=[0.1])),
    (
        "two_pandas",
        "robots[1].end_effector",
        lambda d: d["robots"][1].update(end_effector="nope"),
    ),
]


@pytest.mark.slow
@pytest.mark.parametrize(
    "stem, key, mutate", FOUND, ids=[f"{c[0]}-{c[1]}" for c in FOUND]
)
def test_inputs_the_fuzzing_found_name_their_key(stem, key, mutate):
    data = _load(stem)
    mutate(data)
    source = str(configs_dir() / f"{stem}.yaml")
    with pytest.raises(TrajscaleError) as info:
        Config.from_dict(data, source=source).build()
    assert info.value.key == key, str(info.value)
    assert info.value.source == source
    assert "0" * 80 not in str(info.value), "a 400-digit number, cut short"


def test_extreme_values_the_fuzzing_found_are_errors_or_finite():
    from trajscale import PathError, PiecewisePolynomial, Spline, Trapezoidal

    with pytest.raises(PathError, match="overflows"):
        Spline([[0.0, 0.0], [1e300, -1e300], [-1e300, 1e300]])
    with pytest.raises(PathError, match="overflow"):
        PiecewisePolynomial([2.0], [[0.0, 0.0, 1e300, 1e300]])
    law = Trapezoidal(1.0, 2.0, 1e-300)  # was an OverflowError
    assert math.isfinite(law.duration) and law.r(1.0) >= 0.0
    f = VSFilter(1e-3)
    assert f.step(1.0, 0.0, Bounds(-5e-324, 5e-324, 0.0, 1.0)) == 5e-324
    with pytest.raises(ValueError, match="beyond"):  # was a state of 5e293
        f.step(0.0, 0.0, Bounds(1e300, 1e300, 0.0, math.inf))
    assert (f.x, f.x_dot) == (0.0, 0.0)


# --------------------------------------------------------------------------
# The sweep loader

SWEEPS = sorted((configs_dir() / "sweeps").glob("*.yaml"))
#: Key names a mutation adds to a sweep: the config's, the sweep file's own.
SWEEP_KEY_NAMES = sorted(
    set(KEY_NAMES)
    | set().union(*(_keys(yaml.safe_load(p.read_text())) for p in SWEEPS))
    | {"set", "zip", "random", "count", "seed", "values", "pass", "max", "min"}
    | {"range", "linspace", "geomspace", "files", "folder", "pattern", "size"}
    | {"uniform", "log_uniform", "normal", "integers", "within", "time_law.speed"}
    | {"path.x_final", "controller.kp[0]", "simulation.noise.seed", "a..b"}
)


def _sweep_examples(tmp_path) -> dict[str, dict]:
    """Sweeps to mutate: the bundled ones, the module docstring's example
    (``set`` and ``zip``), and a grid of path files in ``tmp_path``."""
    from trajscale.sweeps import spec

    out = {p.stem: yaml.safe_load(p.read_text()) for p in SWEEPS}
    text = spec.__doc__.split(".. code-block:: yaml\n")[1].split("\nThe runs are")[0]
    out["docstring"] = yaml.safe_load(text)
    (tmp_path / "paths").mkdir()
    segment = {"type": "segment", "start": [0.1, 0.0], "end": [0.5, 0.3]}
    (tmp_path / "paths" / "a.yaml").write_text(yaml.safe_dump(segment))
    out["path_files"] = {
        "base": "paper_xy_guard",
        "grid": {"path": {"folder": "paths", "pattern": "*.yaml"}},
        "zip": {"path.x_final": {"linspace": [1.0, 2.0, 2]}},
        "pass": {"e_max": {"max": 0.1}, "t_arrival": None},
    }
    return out


@pytest.mark.integration
@pytest.mark.parametrize("stem", [p.stem for p in SWEEPS] + ["docstring", "path_files"])
def test_mutated_sweep_fails_clearly_or_gives_configs(stem, tmp_path):
    from trajscale import ConfigError
    from trajscale.sweeps.cases import parse_config
    from trajscale.sweeps.spec import load_sweep

    base = _sweep_examples(tmp_path)[stem]
    f = tmp_path / "sweep.yaml"
    ours = {str(f), str((tmp_path / "paths" / "a.yaml").resolve())}

    @settings(max_examples=40)
    @given(mutation=mutated(base, SWEEP_KEY_NAMES))
    def check(mutation):
        data, what = mutation
        f.write_text(yaml.safe_dump(data, sort_keys=False))
        try:
            sw = load_sweep(f)
        except ConfigError as exc:
            assert_sweep_clear(exc, ours, what)
            return
        for index in sorted({0, len(sw) - 1}):
            try:
                parse_config(sw.config(index), sw.base_source, sw.base_lines)
            except TrajscaleError as exc:
                assert_sweep_clear(sw.locate(exc, index), ours, what)

    check()


def test_a_sweep_base_too_long_for_a_file_name_is_not_found(tmp_path):
    """Found by the sweep fuzz: the bundled configs' lookup raised OSError."""
    from trajscale import ConfigError
    from trajscale.sweeps.spec import load_sweep

    f = tmp_path / "sweep.yaml"
    f.write_text(yaml.safe_dump({"base": "1+" * 2000, "grid": {"noise": [1]}}))
    with pytest.raises(ConfigError, match=r"base: config '1\+1\+") as info:
        load_sweep(f)
    assert info.value.key == "base" and info.value.source == str(f)


def assert_sweep_clear(exc, ours: set[str], what) -> None:
    """As :func:`assert_clear`, from the sweep, its path files or a bundled base."""
    assert exc.key, f"{what}: no key in: {exc}"
    assert str(exc).isprintable() and "\n" not in str(exc), repr(str(exc))
    assert one_line(exc.key) in str(exc) and exc.message, (what, str(exc))
    bundled = str(configs_dir())
    assert exc.source in ours or str(exc.source).startswith(bundled), (what, str(exc))


# --------------------------------------------------------------------------
# The command line


def _short(data: dict) -> dict:
    data = copy.deepcopy(data)
    data.setdefault("simulation", {})["duration"] = SHORT_PERIODS * 1e-3
    return data


def _leaves(data) -> list[tuple]:
    """Key paths of the numbers of ``data``."""
    return [p for p in _paths(data) if _is_number(_at(data, p))]


def _cli_cases(tmp_path) -> list[tuple[str, str]]:
    """``(what, file)`` pairs: broken copies of three configs, a missing file.

    For one number of each config (the first, the middle, the last but
    one): the number replaced by a string, NaN, a negative and a huge
    number, and the key holding it removed; then the file cut in the middle
    and inside its first list.
    """
    cases = []
    for i, stem in enumerate(("paper_xy", "double_pendulum", "panda_line")):
        text = (configs_dir() / f"{stem}.yaml").read_text()
        base = _short(yaml.safe_load(text))
        leaves = _leaves(base)
        field = leaves[(0, len(leaves) // 2, -2)[i]]
        for value in ("strong", math.nan, -1.0, 1e300):
            data = copy.deepcopy(base)
            _at(data, field[:-1])[field[-1]] = value
            cases.append((f"{stem} {field} = {value!r}", data))
        key = max(j for j, k in enumerate(field) if isinstance(k, str))
        data = copy.deepcopy(base)
        del _at(data, field[:key])[field[key]]
        cases.append((f"{stem} without {field[: key + 1]}", data))
        cases.append((f"{stem} cut in the middle", text[: len(text) // 2]))
        first_list = re.search(r"^[^#\n]*\[", text, re.MULTILINE).end()
        cases.append((f"{stem} cut in a list", text[: first_list + 2]))
    paper = yaml.safe_load((configs_dir() / "paper_xy.yaml").read_text())
    cases.append(("paper_xy unchanged", _short(paper)))
    out = []
    for i, (what, data) in enumerate(cases):
        f = tmp_path / f"case{i}.yaml"
        f.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
        out.append((what, str(f)))
    out.append(("missing file", str(tmp_path / "missing.yaml")))
    return out


def _run_cli(case, tmp_path):
    what, config = case
    js = tmp_path / (config.rsplit("/", 1)[-1] + ".json")
    proc = subprocess.run(
        [sys.executable, "-m", "trajscale", "run", config, "--json", str(js)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    return what, config, js, proc


#: Metrics that are None for a reason (never arrived, no tool frame, no
#: acceleration, jerk or torque-rate limit on the robot).
NONE_ALLOWED = {
    "t_arrival",
    "e_tool_max",
    "acceleration_usage",
    "jerk_usage",
    "torque_rate_usage",
}


@pytest.mark.slow
@pytest.mark.integration
def test_cli_on_broken_files_exits_2_with_one_line_or_runs_finite(tmp_path):
    cases = _cli_cases(tmp_path)
    with ThreadPoolExecutor(max_workers=2) as pool:  # two cores
        runs = list(pool.map(lambda c: _run_cli(c, tmp_path), cases))
    outcomes = []
    for what, config, js, proc in runs:
        assert "Traceback" not in proc.stderr, (what, proc.stderr)
        if proc.returncode == 0:
            metrics = json.loads(js.read_text())
            # The JSON writer turns non-finite numbers into null.
            for key, value in metrics.items():
                assert key in NONE_ALLOWED or value is not None, (what, key)
                assert finite_or_none(value), (what, key)
            outcomes.append("ran")
            continue
        assert proc.returncode == 2, (what, proc.stderr)  # 1: an internal error
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1, (what, proc.stderr)
        assert lines[0].startswith("trajscale: error: "), (what, lines[0])
        assert lines[0].isprintable(), (what, lines[0])
        assert config in lines[0] or "robot.urdf" in lines[0], (what, lines[0])
        outcomes.append("error")
    assert "ran" in outcomes and "error" in outcomes  # both doors were used


# --------------------------------------------------------------------------
# The filter

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
EXTREME = st.one_of(
    ANY_FLOAT,
    st.sampled_from(
        [0.0, -0.0, 5e-324, 1e-300, 1e100, -1e100, 1.0000001e100, 1e300, -1e300]
    ),
)
_MAX = 1e100  # the filter's documented largest magnitude


def _in_range(v: float) -> bool:
    return -_MAX <= v <= _MAX


@pytest.mark.slow
@settings(max_examples=1500)
@given(dt=st.one_of(ANY_FLOAT, st.sampled_from([5e-324, 1e-100, 1e100, 1.7e308])))
def test_filter_rejects_a_nonsense_period(dt):
    try:
        f = VSFilter(dt)
    except ValueError as exc:
        assert "dt" in str(exc)
        assert not 1e-100 <= dt <= 1e100
        return
    assert f.dt == dt and 1e-100 <= dt <= 1e100


@pytest.mark.slow
@settings(max_examples=1000)
@given(
    dt=st.one_of(
        st.floats(1e-100, 1e100), st.sampled_from([1e-100, 1e-9, 1e-3, 1e100])
    ),
    x0=st.one_of(st.floats(-_MAX, _MAX), st.just(0.0)),
    xd0=st.one_of(st.floats(-_MAX, _MAX), st.just(0.0)),
    steps=st.lists(st.tuples(*[EXTREME] * 6), min_size=1, max_size=4),
)
def test_filter_step_on_extreme_input_is_finite_or_a_documented_error(
    dt, x0, xd0, steps
):
    f = VSFilter(dt, x0, xd0)
    for r, r_dot, lo, hi, vlo, vhi in steps:
        b = Bounds(lo, hi, vlo, vhi)
        before = (f.x, f.x_dot)
        try:
            u = f.step(r, r_dot, b)
        except ValueError as exc:
            text = str(exc)
            assert (f.x, f.x_dot) == before, "a rejected step must not move"
            if text.startswith("r = "):
                assert not _in_range(r)
            elif text.startswith("r_dot = "):
                assert not _in_range(r_dot)
            elif text.endswith("a bound is NaN"):
                assert any(v != v for v in (lo, hi, vlo, vhi))
            else:  # bounds too large for dt: the state would leave 1e100
                assert "beyond" in text and "state" in text, text
                assert _in_range(r) and _in_range(r_dot)
            continue
        assert math.isfinite(u), (u, b)
        assert _in_range(f.x) and _in_range(f.x_dot), (f.x, f.x_dot)
        if lo <= 0.0 <= hi:
            assert lo <= u <= hi, (u, b)
