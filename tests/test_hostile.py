"""Hostile and broken files: one escaped line, status 2, within 1 GB and 5 s.

Integration tests of issue 10's loaders. Every file of the issue's repros
(and their neighbours) goes through ``trajscale run`` in a child process
limited to 1 GiB of address space and 4 s of CPU time after the imports
(``tests/hostile_runner.py``; the imports take about 1 s more), and must end
with exit status 2 and a single printable line on stderr. Before these
loaders the alias bomb grew past 3 GB, the nested powers and ``/dev/zero``
never ended, the long sums and deep lists ended in tracebacks (status 1),
the FIFO blocked, and the NaN masses loaded as mass 0.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml

from trajscale._resources import configs_dir, robots_dir

RUNNER = Path(__file__).with_name("hostile_runner.py")
PAPER = configs_dir() / "paper_xy.yaml"
XY_URDF = (robots_dir() / "prismatic_xy.urdf").read_text()


def paper(**changes) -> dict:
    """The paper config, 50 ms long, with top-level sections updated."""
    data = yaml.safe_load(PAPER.read_text())
    data["simulation"]["duration"] = 0.05
    for key, value in changes.items():
        data[key] = value
    return data


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """The billion laughs: ``width**levels`` strings in about 850 bytes."""
    lines = [f"a0: &a0 [{', '.join(['lol'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


def chain_urdf(n: int, mass: str = "1.0") -> str:
    """A serial chain of ``n`` revolute joints, each link 1 kg, 0.1 m apart."""
    parts = ['<robot name="chain">', '<link name="l0"/>']
    for i in range(1, n + 1):
        axis = "0 0 1" if i % 2 else "0 1 0"
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
            f'<child link="l{i}"/><origin xyz="0 0 0.1"/><axis xyz="{axis}"/>'
            '<limit lower="-3" upper="3" effort="1000" velocity="2"/></joint>'
            f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/>'
            f'<mass value="{mass}"/><inertia ixx="0.01" ixy="0" ixz="0" '
            'iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
        )
    return "\n".join([*parts, "</robot>"])


def _xy(old: str, new: str) -> str:
    assert old in XY_URDF, old
    return XY_URDF.replace(old, new, 1)


#: The paper robot's URDF broken as the issue found accepted, and worse.
BAD_URDFS = {
    "mass nan": _xy('<mass value="23.90"/>', '<mass value="nan"/>'),
    "mass inf": _xy('<mass value="23.90"/>', '<mass value="inf"/>'),
    "mass negative": _xy('<mass value="23.90"/>', '<mass value="-20"/>'),
    "inertia nan": _xy('ixx="0.5"', 'ixx="nan"'),
    "inertia indefinite": _xy('ixx="0.5" ixy="0"', 'ixx="0.5" ixy="5"'),
    "inertia triangle": _xy('iyy="0.05"', 'iyy="0.001"').replace(
        'ixx="0.5"', 'ixx="0.1"', 1
    ),
    "every mass zero": XY_URDF.replace('<mass value="23.90"/>', '<mass value="0"/>')
    .replace('<mass value="3.88"/>', '<mass value="0"/>')
    .replace('"0.5"', '"0"')
    .replace('"0.05"', '"0"')
    .replace('"0.01"', '"0"'),
    "effort nan": _xy('effort="15.0"', 'effort="nan"'),
    "upper inf": _xy('upper="1.0"', 'upper="inf"'),
    "link name with a newline": _xy(
        '<link name="link1">', '<link name="link1&#10;[31mred">'
    )
    .replace('<child link="link1"/>', '<child link="link1&#10;[31mred"/>')
    .replace('<parent link="link1"/>', '<parent link="link1&#10;[31mred"/>')
    .replace('<mass value="23.90"/>', '<mass value="nan"/>'),
    "entity bomb": _xy(
        '<robot name="prismatic_xy">',
        '<!DOCTYPE robot [<!ENTITY a0 "lollollollol">'
        + "".join(f'<!ENTITY a{i} "{f"&a{i - 1};" * 10}">' for i in range(1, 10))
        + ']>\n<robot name="&a9;">',
    ),
}


def _cases(tmp_path: Path) -> list[tuple[str, list[str]]]:
    """``(what, argv)`` for every hostile file."""
    cases: list[tuple[str, list[str]]] = []

    def config(name: str, text: str | dict, *extra: str) -> None:
        f = tmp_path / f"{len(cases)}.yaml"
        f.write_text(text if isinstance(text, str) else yaml.safe_dump(text))
        cases.append((name, ["run", str(f), *extra]))

    base = yaml.safe_dump(paper())
    law = paper()["time_law"]
    config("alias bomb", alias_bomb() + base)
    config(
        "alias bomb in a value",
        yaml.safe_dump({k: v for k, v in paper().items() if k != "description"})
        + "description:\n"
        + "".join(f"  {line}\n" for line in alias_bomb().splitlines()),
    )
    config("recursive alias", base + "description: &r [1, *r]\n")
    config(
        "nested powers",
        paper(path={**paper()["path"], "x_final": "(((((9**64)**64)**64)**64)**64)"}),
    )
    config(
        "1e5-term sum", paper(path={**paper()["path"], "x_final": "1+" * 99999 + "1"})
    )
    config(
        "1e5-deep list string", paper(path={**paper()["path"], "x_final": "[" * 100000})
    )
    config("1e5-deep YAML list", base + "description: " + "[" * 100000 + "\n")
    config(
        "5000-digit integer", base.replace("x_final: 2*pi", "x_final: " + "7" * 5000)
    )
    config(
        "5000-digit integer string",
        base.replace("x_final: 2*pi", 'x_final: "' + "7" * 5000 + '"'),
    )
    config(
        "long sexagesimal",
        base.replace("x_final: 2*pi", "x_final: " + ":".join(["1"] * 5000)),
    )
    config("key with a newline and ESC", base + '"bad\\n\\e[2J\\e[31mkey": 1\n')
    config("big file", base + "#" * (600 * 2**10) + "\n")
    raw = PAPER.read_text()  # flow lists, as written
    config(
        "99 000 numbers, within the bounds",
        raw.replace("center: [0.4, 0.0]", f"center: [{','.join(['0'] * 99_000)}]"),
    )
    config("100 001 values", raw + f"unknown: [{','.join(['0'] * 100_001)}]\n")
    config(
        "1e6 periods of 1e4 plant steps",
        paper(
            simulation={"duration": 1000.0, "max_step": 1.00001e-7},
            time_law=law,
        ),
    )
    config(
        "default duration of 6e8 plant steps",
        paper(
            simulation={"max_step": 1e-6},
            time_law={"type": "linear", "rate": 0.01, "x_final": "2*pi"},
        ),
    )
    cases.append(("/dev/zero", ["run", "/dev/zero"]))
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    cases.append(("a FIFO", ["run", str(fifo)]))
    cases.append(("a directory", ["run", str(tmp_path)]))

    for name, urdf in BAD_URDFS.items():
        f = tmp_path / f"u{len(cases)}.urdf"
        f.write_text(urdf)
        config(f"URDF: {name}", paper(robot={"urdf": str(f)}))
    config("URDF: /dev/zero", paper(robot={"urdf": "/dev/zero"}))
    urdf_fifo = tmp_path / "fifo.urdf"
    os.mkfifo(urdf_fifo)
    config("URDF: a FIFO", paper(robot={"urdf": str(urdf_fifo)}))

    chain = tmp_path / "chain500.urdf"
    chain.write_text(chain_urdf(500))
    segment = {"type": "segment", "start": [0.0] * 500, "end": [0.5] * 500}
    config(
        "500-joint chain",  # its guard once took 15.7 GB
        paper(
            robot={"urdf": str(chain)},
            path=segment,
            time_law={"type": "linear", "rate": 1.0, "x_final": 1.0},
            controller={"kp": 100, "kv": 10},
            filter={"guard": True},
        ),
    )
    chain = tmp_path / "chain60.urdf"
    chain.write_text(chain_urdf(60))
    segment = {"type": "segment", "start": [0.0] * 60, "end": [0.01] * 60}
    config(
        "guard grid of 1e6 on 60 joints",
        paper(
            robot={"urdf": str(chain)},
            path=segment,
            time_law={"type": "linear", "rate": 1.0, "x_final": 1.0},
            controller={"kp": 100, "kv": 10},
            filter={"guard": {"grid": 10**6}},
        ),
    )
    return cases


def _run_all(cases: list[tuple[str, list[str]]]) -> tuple[list[dict], float]:
    """The cases in two runner processes (two cores), in order."""
    halves = [cases[0::2], cases[1::2]]

    def run(half):
        proc = subprocess.run(
            [sys.executable, str(RUNNER)],
            input=json.dumps([{"argv": argv} for _, argv in half]),
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout)

    with ThreadPoolExecutor(max_workers=2) as pool:
        outs = list(pool.map(run, halves))
    results: list[dict] = [None] * len(cases)  # type: ignore[list-item]
    results[0::2] = outs[0]["results"]
    results[1::2] = outs[1]["results"]
    return results, max(out["import_s"] for out in outs)


#: The key or words each case's line must hold.
EXPECTED = {
    "alias bomb": "aliases expanded",
    "alias bomb in a value": "aliases expanded",
    "recursive alias": "inside its own anchor",
    "nested powers": "path.x_final: expected a number",
    "1e5-term sum": "path.x_final: expected a number",
    "1e5-deep list string": "path.x_final: expected a number",
    "1e5-deep YAML list": "nest",  # ours at 32 levels, or libyaml's at 1000
    "5000-digit integer": "path.x_final: expected a number",
    "5000-digit integer string": "path.x_final: expected a number",
    "long sexagesimal": "path.x_final: expected a number",
    "key with a newline and ESC": "bad\\n\\x1b[2J\\x1b[31mkey: unknown key",
    "big file": "more than the 256 KiB allowed",
    "99 000 numbers, within the bounds": "path.axis_a: expected a list of 99000",
    "100 001 values": "more than 100000 values",
    "1e6 periods of 1e4 plant steps": "simulation.duration: 1000 s in plant steps",
    "default duration of 6e8 plant steps": "Runge-Kutta steps, more than the 2e+07",
    "/dev/zero": "a character device, not a regular file",
    "a FIFO": "a pipe (FIFO), not a regular file",
    "a directory": "a directory, not a regular file",
    "URDF: mass nan": "link 'link1': <mass value='nan'> is not a finite number",
    "URDF: mass inf": "link 'link1': <mass value='inf'> is not a finite number",
    "URDF: mass negative": "link 'link1': negative mass",
    "URDF: inertia nan": "link 'link1': <inertia ixx='nan'>",
    "URDF: inertia indefinite": "link 'link1': the inertia matrix is not positive",
    "URDF: inertia triangle": "link 'link1': the inertia breaks the triangle",
    "URDF: every mass zero": "joints joint_x, joint_y move no mass",
    "URDF: effort nan": "joint 'joint_x': <limit effort='nan'>",
    "URDF: upper inf": "joint 'joint_x': <limit upper='inf'>",
    "URDF: link name with a newline": "link 'link1\\n[31mred': <mass value='nan'>",
    "URDF: entity bomb": "a DOCTYPE declaration",
    "URDF: /dev/zero": "a character device, not a regular file",
    "URDF: a FIFO": "a pipe (FIFO), not a regular file",
    "500-joint chain": "500 moving joints, more than the 100",
    "guard grid of 1e6 on 60 joints": "filter.guard.grid",
}


@pytest.mark.slow
@pytest.mark.integration
def test_every_hostile_file_ends_in_one_escaped_line_within_limits(tmp_path):
    cases = _cases(tmp_path)
    assert {name for name, _ in cases} == set(EXPECTED)
    results, import_s = _run_all(cases)
    problems = []
    for (name, _argv), res in zip(cases, results, strict=True):
        lines = res["stderr"].splitlines()
        ok = (
            res["status"] == 2
            and len(lines) == 1
            and lines[0].startswith("trajscale: error: ")
            and lines[0].isprintable()
            and EXPECTED[name] in lines[0]
        )
        if not ok:
            problems.append(f"{name}: status {res['status']}, stderr {res['stderr']!r}")
    assert not problems, "\n".join(problems)
    worst_cpu = max(r["cpu_s"] for r in results)
    worst_rss = max(r["max_rss_mib"] for r in results)
    # The limits did the bounding; these say how far from them the cases are
    # (CPU times: wall times on this shared machine vary by a factor of 3).
    assert worst_cpu + import_s < 5.0, (worst_cpu, import_s)
    assert worst_rss < 1024, worst_rss


def _limited():  # in the child of subprocess.run
    resource.setrlimit(resource.RLIMIT_AS, (2**30, 2**30))
    resource.setrlimit(resource.RLIMIT_CPU, (5, 6))


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("what", ["alias bomb", "/dev/zero"])
def test_the_command_itself_refuses_within_1_gb_and_5_s(tmp_path, what):
    """The real ``python -m trajscale``, imports included, on two repros."""
    if what == "/dev/zero":
        target = "/dev/zero"
    else:
        target = str(tmp_path / "bomb.yaml")
        Path(target).write_text(alias_bomb() + yaml.safe_dump(paper()))
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "trajscale", "run", target],
        capture_output=True,
        text=True,
        timeout=60,
        preexec_fn=_limited,
    )
    assert time.perf_counter() - start < 60
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.splitlines()) == 1, proc.stderr
    assert proc.stderr.startswith("trajscale: error: ")
    assert proc.stderr.rstrip("\n").isprintable()


# --------------------------------------------------------------------------
# In-process checks of the same loaders


@pytest.mark.parametrize("name", sorted(BAD_URDFS))
def test_bad_urdfs_are_refused_naming_the_link_or_joint(tmp_path, name):
    from trajscale import RobotModelError, load_robot

    f = tmp_path / "bad.urdf"
    f.write_text(BAD_URDFS[name])
    with pytest.raises(RobotModelError) as info:
        load_robot(f)
    text = str(info.value)
    assert text.isprintable() and info.value.key == "robot.urdf", text
    assert EXPECTED[f"URDF: {name}"] in text
    if "move no mass" not in text:  # the file checks know the line
        assert info.value.source == str(f) and info.value.line


def _mesh_urdf(tmp_path: Path, mesh: str) -> Path:
    f = tmp_path / "meshy.urdf"
    f.write_text(
        _xy(
            '<geometry><box size="0.16 2.2 0.04"/></geometry>',
            f'<geometry><mesh filename="{mesh}"/></geometry>',
        )
    )
    return f


@pytest.mark.parametrize(
    "mesh, match",
    [
        ("package://nope/x.stl", "could not be found"),
        ("garbage.stl", "Could not load resource"),
        ("fifo.stl", "a pipe (FIFO), not a regular file"),
    ],
)
def test_mesh_problems_are_one_line_before_any_simulation(
    tmp_path, monkeypatch, capsys, mesh, match
):
    import trajscale.scaling
    from trajscale.cli import main

    (tmp_path / "garbage.stl").write_bytes(bytes(range(256)) * 12)
    os.mkfifo(tmp_path / "fifo.stl")
    data = paper(robot={"urdf": str(_mesh_urdf(tmp_path, mesh))})
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump(data))

    def no_simulation(*args, **kwargs):
        raise AssertionError("a simulation ran before the meshes were checked")

    monkeypatch.setattr(trajscale.scaling, "run_config", no_simulation)
    assert main(["run", str(cfg), "--html", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and match in err, err
    assert err.rstrip("\n").isprintable()
    assert not (tmp_path / "r.html").exists()


GUARD_SCRIPT = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (2**30, 2**30))
import numpy as np
from trajscale import load_robot
from trajscale.guard import VelocityGuard
from trajscale.path import Segment
robot = load_robot(sys.argv[1])
n = robot.n
guard = VelocityGuard(robot, Segment(np.zeros(n), np.full(n, 0.01)), grid=3000)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(n, float(guard.profile()[1][0]), peak)
"""


@pytest.mark.slow
@pytest.mark.integration
def test_the_guard_of_a_100_joint_chain_fits_in_1_gb(tmp_path):
    """3001 x 100^2 pairs: 2.4 GB an array unchunked, as before this issue."""
    f = tmp_path / "chain100.urdf"
    f.write_text(chain_urdf(100).replace('effort="1000"', 'effort="100000"'))
    proc = subprocess.run(
        [sys.executable, "-c", GUARD_SCRIPT, str(f)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    n, xdot0, rss_kib = proc.stdout.split()
    assert int(n) == 100 and float(xdot0) > 0.0
    assert int(rss_kib) < 2**20
