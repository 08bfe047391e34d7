"""The command line: runs, outputs, and one-line errors with status 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from trajscale._resources import configs_dir
from trajscale.cli import main

PAPER = configs_dir() / "paper_xy.yaml"


@pytest.fixture()
def short_paper(tmp_path):
    data = yaml.safe_load(PAPER.read_text())
    data["simulation"]["duration"] = 1.0
    data["time_law"] = {"type": "linear", "rate": 2.0, "x_final": "2*pi"}
    f = tmp_path / "short.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


def test_run_writes_metrics_and_series(short_paper, tmp_path, capsys):
    out = tmp_path / "out"
    js = tmp_path / "m.json"
    assert main(["run", str(short_paper), "--json", str(js), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "max path error" in text and "with the filter" in text
    metrics = json.loads(js.read_text())
    assert metrics["e_max"] > 0 and metrics["t_end"] == pytest.approx(1.0)
    # Noiseless: the errors against the measured q are those against the true q.
    assert metrics["e_max_measured"] == metrics["e_max"]
    assert metrics["e_max_measured_component"] == metrics["e_max_component"]
    series = np.load(out / "series.npz")
    assert series["q"].shape == (1000, 2)
    np.testing.assert_array_equal(series["q_meas"], series["q"])
    header = (out / "series.csv").read_text().splitlines()[0]
    assert header.startswith("t,r,x,x_dot")


def test_noisy_run_reports_the_errors_against_true_and_measured_q(
    short_paper, tmp_path, capsys
):
    js = tmp_path / "m.json"
    out = tmp_path / "out"
    args = ["run", str(short_paper), "--noise", "--json", str(js), "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    metrics = json.loads(js.read_text())
    rows = {
        "e_max": "max path error ||Gamma(x) - q||",
        "e_max_component": "max path error |Gamma(x) - q|_inf",
        "e_max_measured": "max path error ||Gamma(x) - q_meas||",
        "e_max_measured_component": "max path error |Gamma(x) - q_meas|_inf",
    }
    for key, label in rows.items():
        (line,) = [row for row in text.splitlines() if row.strip().startswith(label)]
        assert float(line.split()[-2]) == pytest.approx(metrics[key], rel=1e-3)
    assert metrics["e_max_measured"] > 3 * metrics["e_max"]
    series = np.load(out / "series.npz")
    gamma_minus = series["q_d"] - series["q_meas"]
    assert np.abs(gamma_minus).max() == metrics["e_max_measured_component"]
    header = (out / "series.csv").read_text().splitlines()[0].split(",")
    assert {"q_meas_0", "q_meas_1", "q_dot_meas_1"} <= set(header)


def test_no_filter_follows_r(short_paper, tmp_path):
    js = tmp_path / "m.json"
    assert main(["run", str(short_paper), "--no-filter", "--json", str(js)]) == 0
    assert json.loads(js.read_text())["tracking_lost_at"] == []


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, match",
    [
        (["run", "missing.yaml"], "config file 'missing.yaml' not found"),
        (["run"], "required: config"),
        (["fly"], "invalid choice"),
    ],
)
def test_errors_are_one_line_with_status_2(args, match):
    proc = subprocess.run(
        [sys.executable, "-m", "trajscale", *args], capture_output=True, text=True
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_config_error_exits_2_naming_the_key(tmp_path):
    data = yaml.safe_load(PAPER.read_text())
    data["controller"]["kp"] = "strong"
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data))
    proc = subprocess.run(
        [sys.executable, "-m", "trajscale", "run", str(f)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "controller.kp" in proc.stderr


def test_a_bundled_config_runs_by_name_from_anywhere(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # no configs/ folder here
    js = tmp_path / "m.json"
    assert main(["run", "paper_xy_fast", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("paper_xy_fast: prismatic_xy, with the filter")
    assert f"wrote {js} (metrics, JSON)" in out.splitlines()
    assert json.loads(js.read_text())["t_end"] > 0
    # The same config given as a file gives the same metrics.
    js2 = tmp_path / "m2.json"
    f = configs_dir() / "paper_xy_fast.yaml"
    assert main(["run", str(f), "--json", str(js2)]) == 0
    first, second = json.loads(js.read_text()), json.loads(js2.read_text())
    assert first["e_max"] == second["e_max"] and first["t_end"] == second["t_end"]


@pytest.mark.slow
def test_an_unknown_name_says_where_to_look():
    proc = subprocess.run(
        [sys.executable, "-m", "trajscale", "run", "paper_yx"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert "config file 'paper_yx' not found" in line
    assert "trajscale configs" in line


def test_configs_lists_every_bundled_config_with_its_description(capsys):
    assert main(["configs"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for path in sorted(configs_dir().glob("*.yaml")):
        description = yaml.safe_load(path.read_text())["description"]
        assert any(
            line.split()[0] == path.stem and description in line for line in lines
        ), path.stem


def test_version(capsys):
    import trajscale

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"trajscale {trajscale.__version__}"


def test_each_file_written_gets_a_line(short_paper, tmp_path, capsys):
    out = tmp_path / "series"
    assert main(["run", str(short_paper), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    for name in ("series.npz", "series.csv"):
        assert f"wrote {out / name} (time series)" in lines
        assert (out / name).is_file()


class _Terminal:
    """A stderr that says it is a terminal, and keeps what it is sent."""

    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, text):
        self.text += text

    def flush(self):
        pass


def test_progress_bar_on_a_terminal_only(short_paper, monkeypatch):
    from trajscale import cli

    monkeypatch.setattr(cli, "PROGRESS_AFTER", 0.0)
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert main(["run", str(short_paper)]) == 0
    assert "loading the robot, the path and the time-law" in terminal.text
    assert "100.0 %" in terminal.text and "[" + "#" * 30 + "]" in terminal.text
    assert terminal.text.endswith("\r\x1b[K")  # the line is cleared at the end


@pytest.mark.slow
def test_no_progress_when_stderr_is_not_a_terminal(tmp_path):
    data = yaml.safe_load(PAPER.read_text())
    data["simulation"]["duration"] = 3.0  # more than a second of wall time
    f = tmp_path / "slow.yaml"
    f.write_text(yaml.safe_dump(data))
    proc = subprocess.run(
        [sys.executable, "-m", "trajscale", "run", str(f)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0 and proc.stderr == ""
