"""Every config in ``configs/`` runs and does what it says (integration).

Generated from the folder, so a new config is tested by adding it. Each run
must be finite, keep the commanded path acceleration inside ``[U-, U+]``
wherever the bounds are inside the paper's domain, have no infeasible step
and no torque excess when the guard is on, report no model mismatch and no
fault and finish at rest, stop at the path end, and follow
its path far better than the same reference unscaled, and give an offline
replay.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import yaml

from trajscale import FilterStatus, ScalerStatus, scale_trajectory
from trajscale._resources import configs_dir
from trajscale.config import Config
from trajscale.viz.replay import write_replay

pytestmark = pytest.mark.integration

CONFIGS = sorted(p.name for p in configs_dir().glob("*.yaml"))


def load(name: str) -> Config:
    path = configs_dir() / name
    return Config.from_dict(yaml.safe_load(path.read_text()), source=str(path))


def test_the_catalogue_has_what_issue_4_asks_for():
    assert {
        "paper_xy.yaml",
        "panda_line.yaml",
        "ur5_line.yaml",
        "double_pendulum.yaml",
    } <= set(CONFIGS)
    assert any(load(c).path is None for c in CONFIGS), "a multi-robot config"


@pytest.mark.slow
@pytest.mark.parametrize("name", CONFIGS)
def test_config_runs_within_its_bounds_and_follows_its_path(name, tmp_path):
    cfg = load(name)
    res = scale_trajectory(cfg)
    m = res.metrics
    for arr in (res.q, res.x, res.x_dot, res.x_ddot, res.tau_cmd):
        assert np.all(np.isfinite(arr)), name
    inside = (
        res.status & int(FilterStatus.INFEASIBLE | FilterStatus.INFINITE_BOUND)
    ) == 0
    assert np.all(res.x_ddot[inside] >= res.acc_min[inside])
    assert np.all(res.x_ddot[inside] <= res.acc_max[inside])
    assert np.all(res.x_dot >= 0.0)
    # Where the model is the plant: no mismatch. A config whose true arm
    # differs (simulation.plant) must reach the path's end all the same.
    if cfg.simulation.plant is None:
        assert m["mismatch_steps"] == 0 and m["residual_max"] < 0.05
    else:
        assert m["e_max"] < 1e-2, "the true arm unlike the model: tracked all the same"
    # No fault, and it ends at rest.
    assert not np.any(res.scaler_status & int(ScalerStatus.FAULT_STOP))
    assert res.scaler_status[-1] & int(ScalerStatus.FINISHED)
    guarded = cfg.filter.guard is not None
    if guarded:
        assert m["infeasible_steps"] == 0
        assert m["torque_excess"] == 0.0
        assert res.x.max() <= res.path.x_final
        assert res.x[-1] == pytest.approx(res.path.x_final, abs=1e-9)
    # Scaling is active (the reference is too fast) and it pays off.
    assert m["tracking_lost_at"], "the reference should be too fast somewhere"
    unscaled = scale_trajectory(cfg, use_filter=False)
    assert m["e_max"] < 0.05 * unscaled.metrics["e_max"]
    # The replay of both runs, as `trajscale run --html` writes it: more
    # than 100 kB, and nothing fetched from the network.
    page = write_replay([res, unscaled], tmp_path / "replay.html")
    text = page.read_text()
    assert page.stat().st_size > 100_000
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text)
