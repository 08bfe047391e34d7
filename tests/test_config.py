"""Config loading: valid configs parse; every error names key, file, line."""

from __future__ import annotations

import math
import textwrap

import pytest
import yaml

from trajscale import ConfigError, PathError, RobotModelError, load_config
from trajscale._resources import configs_dir
from trajscale.config import Config, parse_number

PAPER = configs_dir() / "paper_xy.yaml"


def write(tmp_path, text, name="c.yaml"):
    f = tmp_path / name
    f.write_text(textwrap.dedent(text))
    return f


def paper_dict():
    return yaml.safe_load(PAPER.read_text())


def dump(tmp_path, data):
    f = tmp_path / "c.yaml"
    f.write_text(yaml.safe_dump(data, sort_keys=False))
    return f


def test_paper_config_parses_to_the_paper_values():
    cfg = load_config(PAPER)
    assert cfg.controller.kp == (200.0, 200.0) and cfg.controller.kv == (60.0, 60.0)
    assert cfg.controller.period == 1e-3
    assert cfg.simulation.duration == 10.0 and cfg.simulation.max_step == 1e-4
    assert cfg.path["x_final"] == pytest.approx(2 * math.pi)
    assert cfg.time_law["pieces"][0]["coeffs"][2] == pytest.approx(math.pi / 12)
    sc = cfg.build()
    assert sc.robot.name == "prismatic_xy" and sc.path.n == 2
    noise = cfg.simulation.noise  # uniform, half the peak to peak
    assert (noise.distribution, noise.q, noise.q_dot) == ("uniform", 0.01, 0.04)


def test_noise_distribution_is_read_and_defaults_to_uniform(tmp_path):
    data = paper_dict()
    data["simulation"]["noise"]["distribution"] = "gaussian"
    assert load_config(dump(tmp_path, data)).simulation.noise.distribution == (
        "gaussian"
    )
    del data["simulation"]["noise"]["distribution"]
    assert load_config(dump(tmp_path, data)).simulation.noise.distribution == (
        "uniform"
    )


@pytest.mark.parametrize(
    "text, value",
    [
        ("2*pi", 2 * math.pi),
        ("pi/12", math.pi / 12),
        ("-1.5e-3", -1.5e-3),
        ("2**3", 8.0),
    ],
)
def test_numbers_may_be_arithmetic(text, value):
    assert parse_number(text) == pytest.approx(value)


@pytest.mark.parametrize(
    "text", ["__import__('os')", "pi()", "abc", "1 if 1 else 2", "9**999"]
)
def test_anything_else_is_not_a_number(text):
    with pytest.raises(ValueError):
        parse_number(text)


def test_unknown_key_suggests_the_closest(tmp_path):
    data = paper_dict()
    data["controller"]["kpp"] = data["controller"].pop("kp")
    with pytest.raises(
        ConfigError, match=r"controller\.kpp: unknown key.*did you mean 'kp'"
    ):
        load_config(dump(tmp_path, data))


def test_error_gives_file_and_line(tmp_path):
    f = write(
        tmp_path,
        """\
        robot: {urdf: prismatic_xy}
        path: {type: ellipse, center: [0.4, 0], axis_a: [-0.4, 0], axis_b: [0, 0.8]}
        time_law: {type: linear, rate: 1.0, x_final: 2*pi}
        controller:
          kp: 200
          kv: 60
          period: -1.0e-3
        """,
    )
    with pytest.raises(ConfigError) as info:
        load_config(f)
    err = info.value
    assert err.key == "controller.period" and err.line == 7
    assert str(err).startswith(f"{f}:7: controller.period: must be > 0")


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d.pop("robot"), "robot: give either .robot."),
        (lambda d: d["path"].pop("type"), "path.type: missing"),
        (lambda d: d["path"].update(type="elipse"), "did you mean 'ellipse'"),
        (
            lambda d: d["path"].update(center="middle"),
            r"path\.center: expected a number",
        ),
        (lambda d: d["path"].pop("axis_b"), "path.axis_b: missing"),
        (lambda d: d["controller"].update(kp=[200, "x"]), r"controller\.kp\[1\]"),
        (lambda d: d["controller"].update(kv=-1), "controller.kv: must be >= 0"),
        (lambda d: d["simulation"].update(duration=float("nan")), "must be finite"),
        (lambda d: d["simulation"].update(max_step=0), "must be > 0"),
        (lambda d: d["simulation"]["noise"].update(seed=-3), "integer >= 0"),
        (
            lambda d: d["simulation"]["noise"].update(distribution="white"),
            "simulation.noise.distribution: unknown distribution 'white'.*"
            "one of uniform, gaussian",
        ),
        (
            lambda d: d["simulation"]["noise"].update(distribution="gausian"),
            r"simulation\.noise\.distribution: unknown distribution 'gausian'.*"
            "did you mean 'gaussian'",
        ),
        (
            lambda d: d["simulation"]["noise"].update(distribution=["uniform"]),
            "simulation.noise.distribution: expected uniform or gaussian, got a list",
        ),
        (lambda d: d["simulation"].update(velocity_saturation="yes"), "true or false"),
        (lambda d: d["robot"].update(limits={"torque_limit": -15}), "must be > 0"),
        (lambda d: d.update(robot=[1, 2]), "robot: expected a mapping"),
        (lambda d: d["time_law"]["pieces"][1].update(until=1.0), "not after"),
        (lambda d: d["time_law"]["pieces"][0].update(coeffs=[0.1, 0, 1]), "start at 0"),
        (
            lambda d: d.update(filter={"third_order": {"lead": 0}}),
            r"filter\.third_order\.lead: must be > 0",
        ),
        (
            lambda d: d.update(filter={"third_order": {"lead_time": "fast"}}),
            r"filter\.third_order\.lead_time",
        ),
    ],
)
def test_schema_errors_name_the_key(tmp_path, mutate, match):
    data = paper_dict()
    mutate(data)
    with pytest.raises((ConfigError, PathError), match=match):
        load_config(dump(tmp_path, data)).build()


@pytest.mark.parametrize(
    "mutate, error, match",
    [
        (
            lambda d: d["controller"].update(kp=[1, 2, 3]),
            ConfigError,
            "3 gains.*2 joints",
        ),
        (
            lambda d: d["path"].update(
                center=[0.4, 0, 0], axis_a=[1, 0, 0], axis_b=[0, 1, 0]
            ),
            ConfigError,
            "the path has 3 joints",
        ),
        (
            lambda d: d["path"].update(center=[0.4, 0, 0]),
            PathError,
            "axis_a.*3 numbers",
        ),
        (
            lambda d: d["path"].update(center=[0.9, 0.0]),
            PathError,
            "upper position limit",
        ),
        (lambda d: d["time_law"]["pieces"].pop(), ConfigError, "time-law ends at"),
        (lambda d: d["robot"].update(urdf="pnda"), RobotModelError, "unknown robot"),
    ],
)
def test_build_errors_are_located(tmp_path, mutate, error, match):
    data = paper_dict()
    mutate(data)
    cfg = load_config(dump(tmp_path, data))
    with pytest.raises(error, match=match) as info:
        cfg.build()
    assert info.value.source == str(tmp_path / "c.yaml") and info.value.line


def test_file_problems(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.yaml")
    bad = write(tmp_path, "robot: {urdf: x\npath: [\n")
    with pytest.raises(ConfigError, match="not valid YAML") as info:
        load_config(bad)
    assert info.value.line is not None
    empty = write(tmp_path, "")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_config(empty)


def test_relative_urdf_resolves_next_to_the_config(tmp_path):
    from trajscale._resources import robots_dir

    (tmp_path / "my.urdf").write_text((robots_dir() / "prismatic_xy.urdf").read_text())
    data = paper_dict()
    data["robot"]["urdf"] = "my.urdf"
    assert load_config(dump(tmp_path, data)).build().robot.name == "my"


def test_plant_and_margin_sections_parse(tmp_path):
    data = paper_dict()
    data["simulation"]["plant"] = {
        "payload": {"mass": 1.5, "com": [0, 0, "0.1"], "inertia": [1e-3, 1e-3, 1e-3]},
        "mass_scale": [1.3, 1.2],
        "friction_scale": 2,
    }
    data["filter"]["margin"] = {"torque": 0.3, "velocity": 0.04, "observer": "4e2"}
    cfg = load_config(dump(tmp_path, data))
    plant = cfg.simulation.plant
    assert plant.payload.mass == 1.5 and plant.payload.com == (0.0, 0.0, 0.1)
    assert plant.payload.inertia == (1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0)
    assert plant.mass_scale == (1.3, 1.2) and plant.friction_scale == 2.0
    assert cfg.filter.margin == {"torque": 0.3, "velocity": 0.04, "observer": 400.0}
    cfg.build()  # fits the robot


@pytest.mark.parametrize(
    "section, value, key, match",
    [
        ("plant", {"mass_scale": 0}, "simulation.plant.mass_scale", "must be > 0"),
        ("plant", {"mass_scal": 1}, "simulation.plant.mass_scal", "mass_scale"),
        (
            "plant",
            {"payload": {"com": [0, 0, 0]}},
            "simulation.plant.payload.mass",
            "missing",
        ),
        (
            "plant",
            {"payload": {"mass": 1, "inertia": [1, 1, 3]}},
            "simulation.plant.payload.inertia",
            "not a physical inertia",
        ),
        (
            "plant",
            {"payload": {"mass": 1, "inertia": [1, 1, 1, 2, 0, 0]}},
            "simulation.plant.payload.inertia",
            "not a physical inertia",
        ),
        (
            "plant",
            {"payload": {"mass": 1, "com": [0, 0]}},
            "simulation.plant.payload.com",
            "list of 3 numbers",
        ),
        ("margin", {"velocity": 1.0}, "filter.margin.velocity", "below 1"),
        ("margin", {"torque": -0.1}, "filter.margin.torque", ">= 0"),
        (
            "margin",
            {"observer": 1000},
            "filter.margin.observer",
            "not below 1 / controller",
        ),
        ("margin", {"speed": 0.1}, "filter.margin.speed", "unknown key"),
    ],
)
def test_plant_and_margin_errors_name_the_key(tmp_path, section, value, key, match):
    data = paper_dict()
    if section == "plant":
        data["simulation"]["plant"] = value
    else:
        data["filter"]["margin"] = value
    with pytest.raises(ConfigError, match=match) as info:
        load_config(dump(tmp_path, data))
    assert info.value.key == key and info.value.line


@pytest.mark.parametrize(
    "plant, key, match",
    [
        (
            {"mass_scale": [1, 1, 1]},
            "simulation.plant.mass_scale",
            "3 values for the 2",
        ),
        (
            {"friction_scale": [2]},
            "simulation.plant.friction_scale",
            "1 values for the 2",
        ),
        (
            {"payload": {"mass": 1, "frame": "tol"}},
            "simulation.plant.payload.frame",
            "tool",
        ),
    ],
)
def test_plant_that_does_not_fit_the_robot_is_a_build_error(
    tmp_path, plant, key, match
):
    data = paper_dict()
    data["simulation"]["plant"] = plant
    cfg = load_config(dump(tmp_path, data))
    with pytest.raises(ConfigError, match=match) as info:
        cfg.build()
    assert info.value.key == key and info.value.line


@pytest.mark.slow
def test_the_json_schema_validates_the_catalogue_and_refuses_what_we_refuse(
    tmp_path,
):
    """``trajscale schema FILE``: what an editor checks a config against."""
    import json

    import jsonschema

    from trajscale.cli import main

    assert main(["schema", str(tmp_path / "s.json")]) == 0
    schema = json.loads((tmp_path / "s.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    check = jsonschema.Draft202012Validator(schema)
    for f in sorted(configs_dir().glob("*.yaml")):
        data = yaml.safe_load(f.read_text())
        assert not list(check.iter_errors(data)), f.name
        load_config(f)  # and so do we
    for mutate in (
        lambda d: d["controller"].update(kpp=1),
        lambda d: d["path"].update(type="elipse"),
        lambda d: d["path"].update(axis_c=[1, 2]),
        lambda d: d["simulation"].update(max_step=-1),
        lambda d: d["filter"].update(guard="yes"),
        lambda d: d["robot"].update(limits={"acceleration": 0}),
    ):
        data = paper_dict()
        mutate(data)
        assert list(check.iter_errors(data)), "the schema lets it through"
        with pytest.raises(ConfigError):
            Config.from_dict(data)
    described = schema["$defs"]["ControllerConfig"]["properties"]["bandwidth"]
    assert "natural frequency" in described["description"]
