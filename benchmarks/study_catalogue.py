"""Every catalogue config's run: its path error, noiseless and with noise, and arrival.

Prints the table of ``docs/configs.md`` ("Measured on the final defaults"):
for each ``configs/*.yaml`` the path error ``e_max`` of the closed loop
without and with the config's measurement noise (``run_config(...,
noise=True)``), its arrival (``t_arrival``, the first instant ``x`` reaches
the path's end) and the filter's infeasible steps in the noisy run.

Run with ``python benchmarks/study_catalogue.py`` (about a minute here);
``--only NAME ...`` runs some configs only.
"""

from __future__ import annotations

import argparse
import os
import time

from trajscale import load_config
from trajscale._resources import configs_dir
from trajscale.exceptions import TrajscaleError
from trajscale.scaling import run_config


def _e(value: float) -> str:
    """A figure to three digits, as the docs write them (``1.38e-4``)."""
    mantissa, exponent = f"{value:.2e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def row(path) -> str:
    """The table's row of one config (the reason if it cannot run here)."""
    name = path.name
    try:
        cfg = load_config(path)
        sc = cfg.build()
    except (TrajscaleError, ImportError) as exc:  # e.g. fr3 without franky-sim
        return f"| `{name}` | not run here: {str(exc).splitlines()[0]} | | | |"
    clean = run_config(cfg, sc).metrics
    noisy = run_config(cfg, sc, noise=True).metrics
    unit = "m" if name.startswith("paper_xy") else "rad"
    arrival = clean.get("t_arrival")
    arrival = "-" if arrival is None else f"{arrival:.3f} s"
    return (
        f"| `{name}` | {_e(clean['e_max'])} {unit} | {_e(noisy['e_max'])} {unit} "
        f"| {arrival} | {noisy['infeasible_steps']} |"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", nargs="+", help="config names (without .yaml)")
    args = parser.parse_args(argv)
    paths = sorted(configs_dir().glob("*.yaml"))
    if args.only:
        paths = [p for p in paths if p.stem in args.only]
    print(f"load average {os.getloadavg()[0]:.2f}")
    print("| config | noiseless | with noise | arrival | infeasible steps with noise |")
    print("|---|---:|---:|---:|---:|")
    t0 = time.perf_counter()
    for path in paths:
        print(row(path), flush=True)
    print(f"{time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
