"""franka-sim for the Franka client's tests: started, checked, always stopped.

franka-sim (PyPI) serves libfranka's protocol on 127.0.0.1:1337 with a
MuJoCo FR3 behind it. It pins MuJoCo 3.2 and NumPy 1.26, which trajscale's
environment does not have (MuJoCo 4.2 for the MuJoCo plant, NumPy 2), so it
runs in an interpreter of its own: ``$FRANKA_SIM_PYTHON`` (``.ci/run``
makes that environment), else this one if franka-sim imports here, else one
made in trajscale's cache folder (:func:`server_python`). The
model it serves is the very file trajscale loads as robot ``fr3``
(``$FR3_MJCF``). The client only speaks to port 1337: one server at a time.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HOST = "127.0.0.1"
PORT = 1337
STARTUP_TIMEOUT = 60.0  # [s]
#: How long a stopped server (SIGINT) may take before it is killed [s]: at
#: its real-time priority, after a motion, it did not exit on SIGINT within
#: 20 s at four of the suite's teardowns.
STOP_TIMEOUT = 3.0


#: franka-sim's real-time priority (``SCHED_FIFO``), below the loop's
#: (trajscale.clients.loop.LOOP_PRIORITY): the robot's controller is a
#: real-time system. At the ordinary priority, on this 2-core machine under
#: the other work's load (7 to 12), its physics and state threads starved:
#: 85 of 475 states repeated the one before, and fr3_line's approach rode
#: the torque-rate stage into tau_J_range_violation.
SERVER_PRIORITY = 70


def _real_time() -> None:
    """In the server's process before exec: its priority, where permitted."""
    # Not permitted (or no such scheduler): the ordinary priority.
    with contextlib.suppress(AttributeError, OSError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(SERVER_PRIORITY))


#: What the environment of its own installs (the version tested).
FRANKA_SIM = "franka-sim>=1.1.7,<2"


def _runs_franka_sim(python: str) -> bool:
    probe = subprocess.run(
        [python, "-c", "import franka_sim.run_server"], capture_output=True, timeout=120
    )
    return probe.returncode == 0


def server_python() -> str | None:
    """The interpreter that runs franka-sim, made if need be; ``None`` if none.

    ``$FRANKA_SIM_PYTHON`` (``.ci/run`` sets it), else this interpreter if
    franka-sim imports here, else a virtual environment of its own in
    trajscale's cache folder, made (``pip install franka-sim``) the first time.
    """
    given = os.environ.get("FRANKA_SIM_PYTHON")
    if given:
        return given
    if _runs_franka_sim(sys.executable):
        return sys.executable
    from trajscale._packaged import cache_dir

    venv = cache_dir() / "franka-sim-venv"
    python = venv / "bin" / "python"
    if python.is_file() and _runs_franka_sim(str(python)):
        return str(python)
    made = subprocess.run(
        [sys.executable, "-m", "venv", "--clear", str(venv)], capture_output=True
    )
    if made.returncode == 0:
        made = subprocess.run(
            [str(python), "-m", "pip", "install", "--quiet", FRANKA_SIM],
            capture_output=True,
            timeout=900,
        )
    return (
        str(python) if made.returncode == 0 and _runs_franka_sim(str(python)) else None
    )


def port_free(port: int = PORT) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((HOST, port))
        except OSError:
            return False
    return True


class FrankaSim:
    """One franka-sim server process with both ``--enforce-*`` flags.

    Args:
        python: The interpreter with franka-sim.
        mjcf: The FR3 model it simulates (``$FR3_MJCF``).
    """

    def __init__(self, python: str, mjcf: Path) -> None:
        self.python = python
        self.mjcf = Path(mjcf)
        self.process: subprocess.Popen | None = None
        self.log = tempfile.NamedTemporaryFile(  # noqa: SIM115 - the server's log
            mode="w+", prefix="franka-sim-", suffix=".log", delete=False
        )

    def start(self) -> FrankaSim:
        deadline = time.monotonic() + 10.0
        while not port_free() and time.monotonic() < deadline:
            time.sleep(0.1)
        if not port_free():
            raise RuntimeError(f"port {PORT} is in use: another franka-sim runs")
        env = dict(os.environ, FR3_MJCF=str(self.mjcf))
        self.process = subprocess.Popen(
            [self.python, "-m", "franka_sim.run_server", "--no-gripper",
             "--enforce-comm-constraints", "--enforce-motion-limits"],
            stdout=self.log, stderr=subprocess.STDOUT, env=env,
            start_new_session=True, preexec_fn=_real_time,
        )  # fmt: skip
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"franka-sim exited at start:\n{self.tail()}")
            check = subprocess.run(
                [self.python, "-m", "franka_sim.health_check", "--timeout", "5"],
                capture_output=True,
                text=True,
            )
            if check.returncode == 0:
                return self
        self.stop()
        raise RuntimeError(
            f"franka-sim not ready in {STARTUP_TIMEOUT} s:\n{self.tail()}"
        )

    def kill(self) -> None:
        """Kill the server at once (SIGKILL), as a crash or a cut cable."""
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(10)

    def stop(self) -> None:
        """Stop the server and wait until port 1337 is free."""
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGINT)
            try:
                self.process.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(10)
        deadline = time.monotonic() + 10.0
        while not port_free() and time.monotonic() < deadline:
            time.sleep(0.1)

    def tail(self, lines: int = 20) -> str:
        self.log.flush()
        text = Path(self.log.name).read_text(errors="replace")
        return "\n".join(text.splitlines()[-lines:])
