"""Sweeps: the file, its errors, the runs on Dask and serially, faults, resume.

Unit tests of the sweep file (grids, zips, draws, dotted keys, speeds, path
files, keys, errors with file and line) and integration tests that run
sweeps of short runs: serially, on a real two-process ``LocalCluster``
(one per module) and on a ``dask scheduler`` and a ``dask worker`` started
as processes on the loopback address, which must all give the same table;
a run that raises, a worker killed mid-sweep, a run that kills every worker
it meets, Ctrl-C (in Python and as SIGINT to the command) and the rerun.
"""

from __future__ import annotations

import gc
import json
import math
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import dask
import numpy as np
import pandas as pd
import pytest
import yaml
from distributed import Client, LocalCluster, WorkerPlugin

import trajscale
from trajscale import ConfigError, InfeasibleError
from trajscale._numbers import parse_number
from trajscale._resources import configs_dir
from trajscale.cli import main
from trajscale.config import Config, load_config
from trajscale.scaling import run_config
from trajscale.sweeps import (
    TIMING_COLUMNS,
    SweepInterrupted,
    cases,
    cluster,
    load_sweep,
    pool,
    read_table,
    spec,
    sweep,
)
from trajscale.timelaw import TIME_LAW_TYPES

cloudpickle.register_pickle_by_value(sys.modules[__name__])

SWEEPS = sorted(p.name for p in (configs_dir() / "sweeps").glob("*.yaml"))

#: A tiny sweep of the paper's case: 0.2 s runs, the payload and the speed.
TINY = {
    "name": "tiny",
    "base": str(configs_dir() / "paper_xy.yaml"),
    "set": {"simulation.duration": 0.2},
    "grid": {"time_law.speed": [1, 3]},
    "random": {
        "count": 2,
        "seed": 5,
        "values": {"simulation.plant.payload.mass": {"uniform": [0.5, 2.0]}},
    },
}

#: A Panda sweep: the Cartesian path built by inverse kinematics in each
#: process, the noise drawn from the seed.
PANDA = {
    "name": "panda",
    "base": "panda_line",
    "noise": True,
    "set": {"simulation.duration": 0.1},
    "grid": {
        "simulation.plant.payload.mass": [0.5, 2.0],
        "simulation.noise.seed": [1, 2],
    },
}


def write(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=[c for c in TIMING_COLUMNS if c in table]).reset_index(
        drop=True
    )


def assert_same_table(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(comparable(a), comparable(b), check_exact=True)


@pytest.fixture(scope="module")
def client():
    """A real LocalCluster of two single-threaded processes, for the module.

    ``allowed-failures`` is 1: a run is given to a second worker if its
    first dies, and fails if that one dies too.
    """
    settings = {
        "distributed.scheduler.allowed-failures": 1,
        # One run at a time on a worker: a death hits the run that caused it.
        "distributed.scheduler.worker-saturation": 1.0,
    }
    with dask.config.set(settings):
        cluster = LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def serial_tiny():
    return sweep(TINY, workers=1)


@pytest.fixture(scope="module")
def serial_panda():
    return sweep(PANDA, workers=1)


# --------------------------------------------------------------------------
# The sweep file


def test_runs_are_grid_times_zip_times_draws_first_key_slowest():
    sw = load_sweep(
        {
            "base": "paper_xy",
            "grid": {"controller.period": [1e-3, 2e-3], "time_law.speed": [1, 2, 4]},
            "zip": {
                "controller.kp": [[200, 200], [100, 100]],
                "controller.kv": [[60, 60], [30, 30]],
            },
            "random": {
                "count": 3,
                "values": {"simulation.plant.mass_scale": {"uniform": [0.9, 1.1]}},
            },
        }
    )
    assert len(sw) == 2 * 3 * 2 * 3
    seen = set()
    for i in range(len(sw)):
        v = sw.values(i)
        seen.add((v["controller.period"], v["time_law.speed"], v["controller.kp"]))
        e = sw.elements(i)
        # Index = ((period * 3 + speed) * 2 + zip) * 3 + draw.
        assert i == ((e[0] * 3 + e[1]) * 2 + e[2]) * 3 + e[4]
        assert e[2] == e[3]  # kp and kv taken together
        data = sw.config(i)
        assert data["controller"]["kp"] == [[200, 200], [100, 100]][e[2]]
        assert data["controller"]["kv"] == [[60, 60], [30, 30]][e[2]]
        assert (
            data["simulation"]["plant"]["mass_scale"]
            == v["simulation.plant.mass_scale"]
        )
    assert len(seen) == 12
    assert (
        sw.values(0)["controller.period"] == 1e-3
        and sw.values(18)["controller.period"] == 2e-3
    )


def test_draws_have_their_distributions_and_each_key_its_own_stream():
    def draws(values, count=20000, seed=3):
        sw = load_sweep(
            {
                "base": "paper_xy",
                "random": {"count": count, "seed": seed, "values": values},
            }
        )
        return {a.key: np.array(a.labels) for a in sw.axes}

    d = draws(
        {
            "controller.period": {"uniform": [1e-3, 3e-3]},
            "simulation.plant.mass_scale": {"log_uniform": [0.5, 2.0]},
            "simulation.plant.friction_scale": {"normal": [1.0, 0.1]},
            "simulation.max_step": {"normal": [1.0, 1.0], "within": [0.5, 2.0]},
            "filter.guard.grid": {"integers": [10, 12]},
        }
    )
    u = d["controller.period"]
    assert u.min() >= 1e-3 and u.max() <= 3e-3
    assert u.mean() == pytest.approx(2e-3, rel=0.01)
    assert u.std() == pytest.approx(2e-3 / math.sqrt(12), rel=0.02)
    lu = np.log(d["simulation.plant.mass_scale"])  # log-uniform: uniform logs
    assert lu.min() >= math.log(0.5) and lu.max() <= math.log(2.0)
    assert lu.mean() == pytest.approx(0.0, abs=0.01)
    n = d["simulation.plant.friction_scale"]
    assert n.mean() == pytest.approx(1.0, abs=0.003) and n.std() == pytest.approx(
        0.1, rel=0.03
    )
    t = d["simulation.max_step"]  # truncated: only the window, its shape kept
    assert t.min() >= 0.5 and t.max() <= 2.0
    assert np.mean(t < 1.0) == pytest.approx(
        (0.5 - 0.308538) / (0.841345 - 0.308538), abs=0.015
    )  # (Phi(0) - Phi(-0.5)) / (Phi(1) - Phi(-0.5))
    ints = d["filter.guard.grid"]
    assert set(ints.tolist()) == {10, 11, 12}  # both ends included
    assert all(isinstance(v, int) for v in ints.tolist())
    # The same seed, the same draws; another key added leaves these as drawn.
    again = draws({"controller.period": {"uniform": [1e-3, 3e-3]}})
    np.testing.assert_array_equal(again["controller.period"], u)
    other = draws({"controller.period": {"uniform": [1e-3, 3e-3]}}, seed=4)
    assert not np.array_equal(other["controller.period"], u)


def test_a_vector_draw_has_size_values():
    sw = load_sweep(
        {
            "base": "panda_line",
            "random": {
                "count": 4,
                "values": {
                    "simulation.plant.payload.com": {"uniform": [0, 0.1], "size": 3}
                },
                "seed": 1,
            },
            "set": {"simulation.plant.payload.mass": 1.0},
        }
    )
    com = sw.config(2)["simulation"]["plant"]["payload"]["com"]
    assert len(com) == 3 and all(0 <= c <= 0.1 for c in com)
    assert json.loads(sw.values(2)["simulation.plant.payload.com"]) == com
    Config.from_dict(sw.config(2))


@pytest.mark.parametrize(
    "law",
    [
        {
            "type": "piecewise_polynomial",
            "pieces": [
                {"until": 2.0, "coeffs": [0, 0, "pi/12"]},
                {"until": 6.0, "coeffs": ["-pi/3", "pi/3"]},
                {"until": 8.0, "coeffs": ["2*pi/3", "pi/6"]},
            ],
        },
        {"type": "trapezoidal", "x_final": 0.7, "v_max": 3.0, "a_max": 20.0},
        {"type": "linear", "rate": 2.0, "x_final": "2*pi"},
    ],
    ids=lambda law: law["type"],
)
@pytest.mark.parametrize("speed", [0.5, 3.0, 7.25])
def test_speed_runs_the_time_law_s_times_faster(law, speed):
    def numbers(v):
        if isinstance(v, list):
            return [numbers(x) for x in v]
        if isinstance(v, dict):
            return {k: numbers(x) for k, x in v.items()}
        return parse_number(v)

    def build(spec_):
        cls = TIME_LAW_TYPES[spec_["type"]]
        params = {k: numbers(v) for k, v in spec_.items() if k != "type"}
        return getattr(cls, "from_config", cls)(**params)

    slow, fast = build(law), build(spec.scaled_time_law(law, speed))
    assert fast.duration == pytest.approx(slow.duration / speed, rel=1e-12)
    assert fast.x_final == pytest.approx(slow.x_final, rel=1e-12)
    for t in np.linspace(0.0, 1.1 * fast.duration, 57):
        r, rd, rdd = fast.evaluate(t)
        r0, rd0, rdd0 = slow.evaluate(speed * t)
        assert r == pytest.approx(r0, rel=1e-9, abs=1e-12)
        assert rd == pytest.approx(speed * rd0, rel=1e-9, abs=1e-12)
        if abs(speed * t - slow.duration) > 1e-6:  # not at the jump of rdd
            assert rdd == pytest.approx(speed**2 * rdd0, rel=1e-9, abs=1e-9)


def test_dotted_keys_create_mappings_and_index_lists(tmp_path):
    sw = load_sweep(
        {
            "base": "paper_xy",
            "set": {
                "simulation.plant.payload.mass": 0.5,
                "time_law.pieces[2].until": 9.0,
            },
            "grid": {"time_law.pieces[0].coeffs[2]": [0.2, 0.25]},
        }
    )
    data = sw.config(1)
    assert data["simulation"]["plant"] == {"payload": {"mass": 0.5}}
    assert data["time_law"]["pieces"][2]["until"] == 9.0
    assert data["time_law"]["pieces"][0]["coeffs"] == [0, 0, 0.25]
    base = yaml.safe_load((configs_dir() / "paper_xy.yaml").read_text())
    assert sw.config(0)["robot"] == base["robot"]  # the rest as in the base


def test_the_module_docstring_example_is_a_valid_sweep(tmp_path):
    text = spec.__doc__.split(".. code-block:: yaml\n")[1].split("\nThe runs are")[0]
    sw = load_sweep(write(tmp_path / "doc.yaml", yaml.safe_load(text)))
    assert len(sw) == 2 * 2 * 100
    assert sw.criteria["e_max"] == ("max", 2e-3)


def test_path_files_a_folder_of_paths_or_partial_configs(tmp_path):
    lib = tmp_path / "paths"
    lib.mkdir()
    write(
        lib / "a.yaml",
        {"type": "segment", "start": [0.1, 0.0], "end": [0.5, 0.3], "x_final": "2*pi"},
    )
    write(
        lib / "b.yaml",
        {
            "path": {
                "type": "segment",
                "start": [0.2, 0.1],
                "end": [0.4, 0.2],
                "x_final": 1.0,
            },
            "time_law": {"type": "linear", "rate": 1.0, "x_final": 1.0},
        },
    )
    (lib / "notes.txt").write_text("not a path")
    f = write(
        tmp_path / "s.yaml",
        {
            "base": str(configs_dir() / "paper_xy_guard.yaml"),
            "set": {"simulation.duration": 0.1},
            "grid": {"path": {"folder": "paths"}},
        },
    )
    sw = load_sweep(f)
    assert len(sw) == 2 and [sw.values(i)["path"] for i in range(2)] == [
        os.path.join("paths", "a.yaml"),
        os.path.join("paths", "b.yaml"),
    ]
    assert sw.config(0)["path"]["end"] == [0.5, 0.3]
    assert sw.config(0)["time_law"]["type"] == "piecewise_polynomial"  # the base's
    assert sw.config(1)["time_law"] == {"type": "linear", "rate": 1.0, "x_final": 1.0}
    same = load_sweep(
        write(
            tmp_path / "t.yaml",
            {
                **yaml.safe_load(f.read_text()),
                "grid": {"path": {"files": ["paths/*.yaml"]}},
            },
        )
    )
    assert [same.key(i) for i in range(2)] == [sw.key(i) for i in range(2)]
    result = sweep(sw, workers=1)
    assert list(result.table["status"]) == ["ok", "ok"]


def test_keys_are_stable_and_differ_for_another_run(tmp_path):
    a, b = load_sweep(TINY), load_sweep(dict(TINY))
    keys = [a.key(i) for i in range(len(a))]
    assert keys == [b.key(i) for i in range(len(b))] and len(set(keys)) == len(keys)
    assert all(len(k) == 16 and int(k, 16) >= 0 for k in keys)
    longer = load_sweep({**TINY, "set": {"simulation.duration": 0.3}})
    assert not set(keys) & {longer.key(i) for i in range(len(longer))}
    noisy = load_sweep({**TINY, "noise": True})
    assert not set(keys) & {noisy.key(i) for i in range(len(noisy))}


def test_the_same_config_twice_is_two_runs():
    draw = {"simulation.plant.payload.mass": {"uniform": [1.0, 1.5]}}
    twice = {
        **TINY,
        "grid": {"time_law.speed": [2, 2.0, 3]},
        "random": {"count": 1, "values": draw},
    }
    result = sweep(twice, workers=1)
    t = result.table
    assert len(t) == 3 and t["key"].is_unique and result.repeated == 1
    assert t.loc[0, "e_max"] == t.loc[1, "e_max"] != t.loc[2, "e_max"]


def _error(tmp_path, text, match, line=None, file=None):
    """The ConfigError of the sweep written as ``text``, checked for its place."""
    f = tmp_path / "bad.yaml"
    f.write_text(
        text if isinstance(text, str) else yaml.safe_dump(text, sort_keys=False)
    )
    with pytest.raises(ConfigError, match=match) as info:
        sweep(f, workers=1)
    exc = info.value
    assert exc.source == str(file or f.resolve())
    if line is not None:
        assert exc.line == line, str(exc)
    assert "\n" not in str(exc)
    return exc


OK = "base: paper_xy\ngrid:\n  time_law.speed: [1]\n"


@pytest.mark.parametrize(
    "text, line, match",
    [
        (
            OK + "grd: {}\n",
            4,
            r"bad\.yaml:4: grd: unknown key \(did you mean 'grid'\?\)",
        ),
        ("grid:\n  time_law.speed: [1]\n", None, r"base: missing"),
        ("base: paper_xy\n", None, r"grid: nothing varies"),
        (
            "base: no_such\ngrid: {time_law.speed: [1]}\n",
            1,
            r"base: config 'no_such' not found",
        ),
        (
            "base: paper_xy\ngrid:\n  time_law..speed: [1]\n",
            3,
            r"grid\.time_law\.\.speed: 'time_law\.\.speed' is not a dotted config key",
        ),
        ("base: paper_xy\ngrid:\n  time_law.speed: []\n", 3, r"an empty list"),
        (
            "base: paper_xy\ngrid:\n  time_law.speed:\n    - 1\n    - 0\n",
            5,
            r"grid\.time_law\.speed\[1\]: a speed must be a finite number > 0, got 0",
        ),
        (
            "base: paper_xy\ngrid:\n  time_law.speed: {linspace: [1, 2]}\n",
            3,
            r"linspace: expected \[first, last, count\], got 2 values",
        ),
        (
            "base: paper_xy\nzip:\n  controller.kp: [1, 2]\n  controller.kv: [1]\n",
            2,
            r"zip: lists of different lengths \(controller\.kp: 2, controller\.kv: 1\)",
        ),
        (
            "base: paper_xy\nrandom:\n  count: 2\n  values:\n"
            "    controller.period: {gaussian: [1, 2]}\n",
            5,
            r"random\.values\.controller\.period\.gaussian: unknown key \(valid keys: "
            "integers, log_uniform, normal, size, uniform, within",
        ),
        (
            "base: paper_xy\nrandom:\n  count: 2\n  values:\n"
            "    controller.period:\n      uniform: [2, 1]\n",
            6,
            r"random\.values\.controller\.period\.uniform: high 1 must be above low 2",
        ),
        (
            "base: paper_xy\nrandom:\n  count: 0\n  values:\n"
            "    controller.period: {uniform: [1, 2]}\n",
            3,
            r"random\.count: expected an integer from 1 to",
        ),
        (
            "base: paper_xy\nrandom:\n  count: 2\n  values:\n"
            "    simulation.noise.seed: {integers: [0, 9]}\n",
            5,
            r"varies the measurement noise, but the runs have none \(add 'noise: true'",
        ),
        (
            OK + "set:\n  time_law.pieces[7].until: 3\n",
            5,
            r"set\.time_law\.pieces\[7\]\.until: "
            r"time_law\.pieces has 3 entries, no \[7\]",
        ),
        (
            OK + "set:\n  controller.kp.x: 3\n",
            5,
            r"cannot set 'x' in controller\.kp: "
            r"it is not a mapping \(index it: \[0\]\)",
        ),
        (
            OK + "pass:\n  e_maxx: 1\n",
            5,
            r"pass\.e_maxx: not a metric of the runs \(did you mean 'e_max'\?\)",
        ),
        (OK + "noise: yes please\n", 4, r"noise: expected true or false"),
    ],
)
def test_sweep_file_errors_name_the_key_file_and_line(tmp_path, text, line, match):
    _error(tmp_path, text, match, line)


def test_a_runs_config_error_points_at_the_sweep_entry_that_set_it(tmp_path):
    text = (
        "base: paper_xy\ngrid:\n  simulation.plant.payload.mass:\n    - 1.0\n"
        "    - -2.0\n"
    )
    exc = _error(
        tmp_path,
        text,
        r"bad\.yaml:5: simulation\.plant\.payload\.mass: must be > 0, got -2\.0 "
        r"\(run 1 of 2: simulation\.plant\.payload\.mass = -2\)",
        5,
    )
    assert exc.key == "simulation.plant.payload.mass"
    # An unknown key the sweep adds, with the closest name.
    _error(
        tmp_path,
        "base: paper_xy\ngrid:\n  simulation.plant.payload.mas: [1.0]\n",
        r"simulation\.plant\.payload\.mas: unknown key \(run 0 of 1: "
        r"simulation\.plant\.payload\.mas = 1\) \(did you mean 'mass'\?\)",
        3,
    )
    # Found only by the build: a payload frame the robot does not have.
    _error(
        tmp_path,
        "base: paper_xy\nset:\n  simulation.plant.payload.mass: 1.0\ngrid:\n"
        "  simulation.plant.payload.frame: [tool, no_such_frame]\n",
        r"simulation\.plant\.payload\.frame: robot 'prismatic_xy' has no frame "
        r"'no_such_frame'.*\(run 1 of 2",
        5,
    )
    # Found by the build, caused by the base's own value: the base's file.
    paper = configs_dir() / "paper_xy.yaml"
    exc = _error(
        tmp_path,
        "base: paper_xy\ngrid:\n  path.x_final: [6.0]\n",
        r"time_law: the time-law ends at r = 6\.28318531, the path at x_final = 6",
        file=paper.resolve(),
    )
    lines = paper.read_text().splitlines()
    assert exc.line == 1 + next(
        i for i, x in enumerate(lines) if x.startswith("time_law:")
    )


def test_a_path_files_error_points_into_that_file(tmp_path):
    (tmp_path / "lib").mkdir()
    bad = tmp_path / "lib" / "p.yaml"
    bad.write_text(
        "type: segment\nstart: [0.1, 0.0]\nendd: [0.5, 0.3]\nx_final: 2*pi\n"
    )
    _error(
        tmp_path,
        "base: paper_xy\ngrid:\n  path: {folder: lib}\n",
        r"p\.yaml:3: path\.endd: unknown key \(run 0 of 1: path = lib/p\.yaml\) "
        r"\(did you mean 'end'\?\)",
        3,
        file=bad,
    )


def test_a_base_that_is_broken_is_refused_with_its_own_file_and_line(tmp_path):
    text = (configs_dir() / "paper_xy.yaml").read_text()
    broken = text.replace("  kv: [60, 60]", "  kvv: [60, 60]")
    assert broken != text
    b = tmp_path / "base.yaml"
    b.write_text(broken)
    line = (
        broken.splitlines().index(next(x for x in broken.splitlines() if "kvv" in x))
        + 1
    )
    _error(
        tmp_path,
        "base: base.yaml\ngrid: {time_law.speed: [1]}\n",
        rf"base\.yaml:{line}: controller\.kvv: unknown key \(did you mean 'kv'\?\)",
        line,
        file=b.resolve(),
    )


# --------------------------------------------------------------------------
# Running


def test_serial_rows_are_the_runs_metrics(serial_tiny, tmp_path):
    sw = load_sweep(TINY)
    t = serial_tiny.table
    assert list(t["index"]) == list(range(len(sw))) and t["key"].is_unique
    assert list(t["status"]) == ["ok"] * 4 and t["error"].isna().all()
    for i in (0, 3):
        # Independently: the run's config, parsed, built and run directly.
        cfg = Config.from_dict(sw.config(i), source=sw.base_source)
        metrics = run_config(cfg, cfg.build()).metrics
        row = t.iloc[i]
        for name, value in metrics.items():
            if name in TIMING_COLUMNS:
                continue
            if isinstance(value, list):
                assert json.loads(row[name]) == value
            elif value is None:
                assert pd.isna(row[name])
            else:
                assert row[name] == value, name
        assert row["time_law.speed"] == sw.values(i)["time_law.speed"]
        assert (
            row["simulation.plant.payload.mass"]
            == sw.values(i)["simulation.plant.payload.mass"]
        )
    assert (t["run_time"] > 0).all()
    # Without a payload in its model, the 2 kg plant is off its path more.
    assert (
        t.loc[t["simulation.plant.payload.mass"].idxmax(), "e_max"]
        > t.loc[t["simulation.plant.payload.mass"].idxmin(), "e_max"]
    )


def test_pass_and_fail_follow_the_criteria(serial_tiny):
    t = serial_tiny.table
    # 0.2 s of an 8 s time-law: never at the end, so no run passes.
    assert not t["passed"].any() and (t["failed_checks"] == "t_arrival").all()
    strict = sweep({**TINY, "pass": {"t_arrival": None, "e_max": 3e-3}}, workers=1)
    s = strict.table
    assert (s["passed"] == (s["e_max"] <= 3e-3)).all()
    assert 0 < s["passed"].sum() < len(s)
    assert set(s.loc[~s["passed"], "failed_checks"]) == {"e_max"}
    text = strict.summary()
    assert f"passed {int(s['passed'].sum())} of 4" in text and "e_max <= 0.003" in text
    assert "worst runs by e_max:" in text


@pytest.mark.slow
def test_scenarios_are_built_once_per_process(serial_panda, client):
    # The payload and the noise seed change nothing the build makes: one
    # build checks them all and is reused by every run in this process...
    assert serial_panda.builds == 1 and serial_panda.processes == 1
    # ... and on the cluster each worker builds it once at most.
    on_dask = sweep(PANDA, client=client)
    assert on_dask.processes in (1, 2)
    assert on_dask.builds <= 1 + on_dask.processes
    speeds = sweep(TINY, workers=1)  # two speeds: two time-laws
    assert speeds.builds == 2


@pytest.mark.slow
def test_worker_processes_give_the_serial_table_without_building(
    serial_tiny, serial_panda
):
    # Forked after the checks: the workers build nothing, nothing is pickled
    # but a run's values and its row.
    assert pool.start_method() == "fork"  # Linux
    said = []
    on_pool = sweep(PANDA, workers=2, log=said.append)
    assert_same_table(on_pool.table, serial_panda.table)
    assert on_pool.builds == serial_panda.builds == 1 and on_pool.processes == 2
    assert "2 worker processes on this machine (fork)" in said
    assert_same_table(sweep(TINY, workers=2).table, serial_tiny.table)


def test_a_forked_worker_leaves_this_process_objects_to_it_and_keeps_its_memory(
    monkeypatch,
):
    # Unit. A forked worker's collector does not pass over this process's
    # objects (frozen in it: its collections would copy every page they sit
    # on), this process's are collected again after the fork, and the
    # worker sets its malloc to keep what it frees (glibc, this machine).
    seen = {}

    def keep():
        seen["kept"] = pool.keep_freed_memory.__wrapped__()
        return seen["kept"]

    keep.__wrapped__ = pool.keep_freed_memory
    monkeypatch.setattr(pool, "keep_freed_memory", keep)
    monkeypatch.setattr(
        cases,
        "run_installed",
        lambda sweep_id, assignments: {
            "frozen": gc.get_freeze_count(),
            "kept": seen.get("kept"),
        },
    )
    here = gc.get_freeze_count()
    w = pool._Worker(multiprocessing.get_context("fork"), "unit", {}, None)
    try:
        assert gc.get_freeze_count() == here  # unfrozen here once forked
        w.conn.send((0, {}))
        index, result = w.conn.recv()
    finally:
        w.stop()
    assert index == 0 and result["kept"] is True
    assert result["frozen"] > here + 1000  # every object this process had
    assert w.process.exitcode == 0


@pytest.mark.slow
def test_spawned_worker_processes_give_the_serial_table(serial_tiny, monkeypatch):
    monkeypatch.setenv("TRAJSCALE_SWEEP_START", "spawn")
    said = []
    spawned = sweep(TINY, workers=2, log=said.append)
    assert "2 worker processes on this machine (spawn)" in said
    assert_same_table(spawned.table, serial_tiny.table)
    # Two time-laws, checked here, then built by each worker that runs one.
    assert 2 < spawned.builds <= 2 + 2 * 2 and spawned.processes == 2


def test_an_unknown_backend_is_refused():
    with pytest.raises(ConfigError, match="backend must be one of processes, dask"):
        sweep(TINY, workers=2, backend="threads")


@pytest.mark.slow
def test_local_cluster_gives_the_serial_table(serial_tiny, serial_panda, client):
    assert_same_table(sweep(TINY, client=client).table, serial_tiny.table)
    assert_same_table(sweep(PANDA, client=client).table, serial_panda.table)


@pytest.fixture(scope="module")
def remote(tmp_path_factory):
    """A ``dask scheduler`` and a ``dask worker``, processes on 127.0.0.1."""
    folder = tmp_path_factory.mktemp("dask")
    info = folder / "scheduler.json"
    dask_cli = [sys.executable, "-m", "dask"]
    scheduler = subprocess.Popen(
        [*dask_cli, "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(info)],
        cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip():
            assert time.monotonic() < deadline and scheduler.poll() is None
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen(
            [*dask_cli, "worker", address, "--host", "127.0.0.1", "--nworkers", "1",
             "--nthreads", "1", "--no-dashboard"],
            cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        with Client(address) as c:
            c.wait_for_workers(1, timeout=60)
        yield address
    finally:
        for p in (worker, scheduler):  # the worker first, while it can say so
            if p is not None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


@pytest.mark.slow
def test_a_dask_scheduler_and_worker_give_the_serial_table(
    remote, serial_tiny, serial_panda
):
    said = []
    result = sweep(TINY, scheduler=remote, log=said.append)
    assert_same_table(result.table, serial_tiny.table)
    assert any(line.startswith("Dask: 1 worker on tcp://127.0.0.1:") for line in said)
    assert any(line.startswith("Dask dashboard: http://127.0.0.1:") for line in said)
    assert_same_table(sweep(PANDA, scheduler=remote).table, serial_panda.table)


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line(monkeypatch):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    with pytest.raises(
        trajscale.TrajscaleError,
        match="cannot reach the Dask scheduler at tcp://127.0.0.1:9",
    ):
        sweep(TINY, scheduler="tcp://127.0.0.1:9")


# --------------------------------------------------------------------------
# Faults


class Faults(WorkerPlugin):
    """Runs of given payload masses raise, kill their worker once, or always."""

    def __init__(self, raises=(), dies_once=(), dies=(), folder=None):
        self.raises, self.dies_once, self.dies = set(raises), set(dies_once), set(dies)
        self.folder = folder

    def setup(self, worker=None):
        self.original = cases._simulate
        cases._simulate = self.simulate

    def teardown(self, worker=None):
        cases._simulate = self.original

    def simulate(self, cfg, built, options):
        mass = cfg.simulation.plant.payload.mass
        if mass in self.raises:
            raise InfeasibleError(f"no way with {mass} kg", key="simulation.plant")
        if mass in self.dies or mass in self.dies_once:
            marker = Path(self.folder) / f"died-{mass}"
            if mass in self.dies or not marker.exists():
                marker.write_text("")
                os._exit(1)
        return self.original(cfg, built, options)


FAULTY = {
    "name": "faulty",
    "base": "paper_xy",
    "set": {"simulation.duration": 0.1},
    "grid": {"simulation.plant.payload.mass": [0.5, 0.6, 0.7, 0.8, 0.9, 1.0]},
}


@pytest.mark.slow
def test_a_run_that_raises_is_a_row_with_its_message(client):
    plugin = Faults(raises={0.7})
    plugin.setup()  # in this process
    try:
        serial = sweep(FAULTY, workers=1)
    finally:
        plugin.teardown()
    t = serial.table
    bad = t[t["simulation.plant.payload.mass"] == 0.7].iloc[0]
    assert bad["status"] == "error" and not bad["passed"]
    assert bad["failed_checks"] == "error"
    assert bad["error"] == "simulation.plant: no way with 0.7 kg"
    assert pd.isna(bad["e_max"])
    assert (t.loc[t.index != bad.name, "status"] == "ok").all()
    assert "1 x (first: run 2) simulation.plant: no way with 0.7 kg" in serial.summary()
    client.register_plugin(Faults(raises={0.7}), name="faults")
    try:
        assert_same_table(sweep(FAULTY, client=client).table, t)
    finally:
        client.unregister_worker_plugin("faults")


@pytest.mark.slow
def test_killed_workers_are_replaced_and_every_run_is_in_the_table_once(
    client, tmp_path
):
    reference = sweep(FAULTY, workers=1).table
    client.register_plugin(
        Faults(dies_once={0.6}, dies={0.9}, folder=str(tmp_path)), name="faults"
    )
    said = []
    out = tmp_path / "faulty.parquet"
    try:
        result = sweep(FAULTY, client=client, out=out, log=said.append)
    finally:
        client.unregister_worker_plugin("faults")
    t = result.table
    assert len(t) == 6 and t["key"].is_unique and sorted(t["index"]) == list(range(6))
    # 0.6 kg killed one worker: given to another, it ran.
    assert t.loc[1, "status"] == "ok"
    # 0.9 kg killed both it was given: a failed row, with Dask's reason.
    assert t.loc[4, "status"] == "failed" and "KilledWorker" in t.loc[4, "error"]
    ok = t["status"] == "ok"
    pd.testing.assert_frame_equal(
        comparable(t[ok]),
        comparable(reference[ok]),
        check_exact=True,
        check_dtype=False,
    )
    deaths = [line for line in said if "died while it held" in line]
    assert len(deaths) >= 3 and result.lost_workers == deaths
    client.wait_for_workers(2, timeout=60)
    # Rerun: the failed run only, and the table has each run once.
    again = sweep(FAULTY, client=client, out=out)
    assert again.ran == 1 and again.resumed == 5
    assert_same_table(again.table, reference)


@pytest.mark.slow
def test_the_process_pool_replaces_killed_workers_and_fails_a_run_killing_all(
    tmp_path,
):
    reference = sweep(FAULTY, workers=1).table
    faults = Faults(dies_once={0.6}, dies={0.9}, folder=str(tmp_path))
    faults.setup()  # here: the forked workers have it too
    said = []
    try:
        result = sweep(FAULTY, workers=2, out=tmp_path / "f.parquet", log=said.append)
    finally:
        faults.teardown()
    t = result.table
    assert len(t) == 6 and t["key"].is_unique and sorted(t["index"]) == list(range(6))
    assert t.loc[1, "status"] == "ok"  # 0.6 kg killed one worker, then ran
    # 0.9 kg killed every worker it was given: a failed row, after the
    # allowed failures, as on Dask.
    assert t.loc[4, "status"] == "failed" and "KilledWorker" in t.loc[4, "error"]
    assert f"killed {pool.ALLOWED_FAILURES + 1} worker processes" in t.loc[4, "error"]
    ok = t["status"] == "ok"
    assert ok.sum() == 5
    pd.testing.assert_frame_equal(
        comparable(t[ok]),
        comparable(reference[ok]),
        check_exact=True,
        check_dtype=False,  # the failed row's empty metrics: floats
    )
    deaths = [line for line in said if "died (exit code 1) while it held run" in line]
    assert len(deaths) == 1 + pool.ALLOWED_FAILURES + 1
    assert result.lost_workers == deaths


@pytest.mark.slow
def test_ctrl_c_leaves_a_resumable_file(serial_tiny, client, tmp_path):
    for name, where in (
        ("serial", {"workers": 1}),
        ("processes", {"workers": 2}),
        ("dask", {"client": client}),
    ):
        out = tmp_path / f"{name}.parquet"

        def stop_after_two(p):
            if p.done == 2:
                raise KeyboardInterrupt

        with pytest.raises(SweepInterrupted) as info:
            sweep(TINY, out=out, progress=stop_after_two, **where)
        assert info.value.done == 2 and info.value.path == out
        assert not Path(f"{out}.parts").exists()  # merged into the file
        partial = read_table(out)
        assert len(partial) == 2 and partial["key"].is_unique
        rest = sweep(TINY, out=out, **where)
        assert rest.ran == 2 and rest.resumed == 2
        assert_same_table(rest.table, serial_tiny.table)


def test_a_file_of_another_sweep_is_refused(serial_tiny, tmp_path):
    out = tmp_path / "r.parquet"
    sweep(TINY, out=out, workers=1, limit=1)
    with pytest.raises(ConfigError, match=r"holds 1 runs that are not in this sweep"):
        sweep({**TINY, "set": {"simulation.duration": 0.25}}, out=out, workers=1)


@pytest.mark.slow
def test_parts_left_by_a_killed_sweep_are_read_back(serial_tiny, tmp_path):
    """A sweep killed (no Ctrl-C, no merge): its part files are kept and read."""
    out = tmp_path / "k.parquet"
    sweep(TINY, out=out, workers=1, limit=1)
    parts = Path(f"{out}.parts")
    parts.mkdir()
    # What a killed sweep leaves: a part with run 1, an unfinished temporary.
    row = read_table(out).iloc[[0]].copy()
    full = serial_tiny.table
    row.iloc[0] = full.iloc[1][row.columns]
    row.drop(columns=["passed", "failed_checks"]).to_parquet(
        parts / "part-000001.parquet"
    )
    (parts / ".part-000002.tmp").write_bytes(b"half a file")
    result = sweep(TINY, out=out, workers=1)
    assert result.resumed == 2 and result.ran == 2
    assert_same_table(result.table, full)


# --------------------------------------------------------------------------
# The command line


@pytest.mark.slow
def test_cli_sweep_prints_the_summary_and_writes_the_table(tmp_path, capsys):
    f = write(tmp_path / "tiny.yaml", TINY)
    out = tmp_path / "res.parquet"
    assert (
        main(["sweep", str(f), "--workers", "1", "--out", str(out), "--limit", "3"])
        == 0
    )
    text = capsys.readouterr().out
    assert text.startswith("sweep tiny: 3 runs (3 now), 1 process,")
    assert f"wrote {out} (3 rows, Parquet)" in text
    assert f"wrote {out.with_suffix('.png')} (summary figure)" in text
    assert "t_arrival [s]" in text and "e_max" in text
    assert len(read_table(out)) == 3
    from PIL import Image

    with Image.open(out.with_suffix(".png")) as im:
        assert im.size[0] >= 800 and len(np.unique(np.asarray(im.convert("L")))) > 10
    assert (
        main(["sweep", str(f), "--workers", "1", "--out", str(out), "--no-figure"]) == 0
    )
    text = capsys.readouterr().out
    assert (
        "3 of 4 runs already in" in text
        and "sweep tiny: 4 runs (1 now, 3 already" in text
    )


def test_cli_sweep_errors_are_one_line_with_status_2(tmp_path, capsys):
    f = write(
        tmp_path / "bad.yaml", {"base": "paper_xy", "grid": {"time_law.sped": [1]}}
    )
    assert main(["sweep", str(f), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("trajscale: error: ") and "time_law.sped: unknown key" in err
    assert main(["sweep", str(f), "--workers", "1", "--scheduler", "tcp://x:1"]) == 2
    assert "at most one of workers, scheduler and client" in capsys.readouterr().err


def test_cli_progress_on_a_terminal(tmp_path, monkeypatch, capsys):
    from trajscale.sweeps.progress import TerminalProgress
    from trajscale.sweeps.run import SweepProgress

    class Tty:
        def __init__(self):
            self.text = ""

        def isatty(self):
            return True

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    tty = Tty()
    bar = TerminalProgress(tty, "tiny")
    bar(SweepProgress(total=200, done=50, failed=3, elapsed=25.0))
    assert "[######..................] 50/200 runs, 3 failed, 1:15 left" in tty.text
    bar.say("news")
    assert tty.text.endswith("\r\x1b[Knews\n")
    plain = Tty()
    plain.isatty = lambda: False
    quiet = TerminalProgress(plain, "tiny")
    for done in range(1, 21):
        quiet(SweepProgress(total=20, done=done, failed=0, elapsed=done * 1.0))
    assert plain.text.count("\n") == 10 and "\r" not in plain.text


@pytest.mark.slow
def test_cli_sigint_then_the_same_command_goes_on(tmp_path, capsys):
    six = {
        "base": "paper_xy",
        "set": {"simulation.duration": 1.0},
        "grid": {"time_law.speed": [1, 2, 3, 4, 5, 6]},
    }
    f = write(tmp_path / "s.yaml", six)
    out = tmp_path / "r.parquet"
    cmd = [sys.executable, "-m", "trajscale", "sweep", str(f), "--workers", "1",
           "--out", str(out), "--no-figure"]  # fmt: skip
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    p = subprocess.Popen(
        cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=env,
    )  # fmt: skip
    # Without a terminal, a line of progress comes after each sixth: the
    # first run is done, the others are not (each takes a few tenths of a s).
    first = p.stderr.readline()
    assert first.startswith("s: 1/6 runs, 0 failed"), first
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "trajscale: interrupted:" in err and "the same command goes on" in err
    assert not Path(f"{out}.parts").exists()
    done = read_table(out)  # the rows held in memory were written on the way out
    assert 1 <= len(done) < 6 and done["key"].is_unique
    # The same command again (here, in this process): it goes on.
    assert main(cmd[3:]) == 0
    final = read_table(out)
    assert sorted(final["index"]) == list(range(6)) and final["key"].is_unique
    assert f"{len(done)} of 6 runs already in" in capsys.readouterr().out
    assert_same_table(final[final["index"].isin(done["index"])], done)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("backend", "said"),
    [
        ("processes", "2 worker processes on this machine (fork)"),
        ("dask", "Dask: 2 workers on a local cluster"),
    ],
)
def test_cli_sweep_on_two_local_workers(backend, said, tmp_path, capsys):
    f = write(tmp_path / "tiny.yaml", TINY)
    out = tmp_path / "d.parquet"
    cmd = ["sweep", str(f), "--workers", "2", "--out", str(out), "--no-figure"]
    assert main([*cmd, "--backend", backend]) == 0
    text = capsys.readouterr().out
    assert said in text
    assert "sweep tiny: 4 runs (4 now), 2 processes" in text


# --------------------------------------------------------------------------
# The catalogue


def test_the_catalogue_has_the_issues_sweeps(capsys):
    assert {"panda_payload.yaml", "paper_xy_speeds.yaml"} <= set(SWEEPS)
    assert main(["configs"]) == 0
    listed = capsys.readouterr().out.splitlines()[-1]
    assert listed.startswith("sweeps: ") and all(
        name.removesuffix(".yaml") in listed for name in SWEEPS
    )


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("name", SWEEPS)
def test_every_bundled_sweep_runs_by_name_at_a_small_count(name, client, tmp_path):
    stem = name.removesuffix(".yaml")
    sw = load_sweep(stem)
    assert sw.description and len(sw) >= 10
    result = sweep(stem, client=client, limit=2, out=tmp_path / "r.parquet")
    t = result.table
    assert len(t) == 2 and (t["status"] == "ok").all()
    assert list(t.columns[: 2 + len(sw.columns)]) == ["key", "index", *sw.columns]
    for i in range(2):
        assert {k: t.loc[i, k] for k in sw.columns} == sw.values(i)
    if stem == "paper_xy_speeds":
        # Run 0 is the paper's own case: its e_max, 1.824e-4 m.
        assert sw.values(0) == {"filter.guard": False, "time_law.speed": 1.0}
        assert t.loc[0, "e_max"] == pytest.approx(1.8244e-4, rel=1e-3)
    if stem == "panda_payload":
        assert 0.1 <= t.loc[0, "simulation.plant.payload.mass"] <= 3.0
        base = load_config(configs_dir() / "panda_line.yaml")
        assert t.loc[0, "t_end"] == pytest.approx(base.simulation.duration)
