"""The compiled kernels, where the install built them (see ``setup.py``).

Four optional C extensions, each transcribing a pure-Python reference
that stays the definition: ``trajscale._vsf`` (the paper's filter,
:mod:`trajscale.filter`), ``trajscale._plant`` (the simulated plant's
integrators, :mod:`trajscale.plant`, and the simulation's recording,
:mod:`trajscale.scaling`), ``trajscale._jerk`` (the third-order filter's
step, :mod:`trajscale.jerkfilter`) and ``trajscale._period`` (the rest of
the online period: :class:`~trajscale.screen.MeasurementScreen`,
:class:`~trajscale.monitor.TorqueResidual`, the arithmetic of
:class:`~trajscale.bounds.BoundsEstimator`, the jerk filter's local bounds,
the evaluation of splines and ellipses, the second-order period's common
case). Without a compiler at install, or with :data:`PURE_PYTHON_ENV` set,
the references run.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

#: Environment variable that, set to anything but ``""`` or ``"0"`` before
#: trajscale is imported, makes trajscale run its pure-Python references
#: even where the compiled kernels are built.
PURE_PYTHON_ENV = "TRAJSCALE_PURE_PYTHON"


def kernel(name: str) -> ModuleType | None:
    """The extension ``trajscale.<name>``, or ``None`` (not built, or off)."""
    if os.environ.get(PURE_PYTHON_ENV, "") not in ("", "0"):
        return None
    try:
        return importlib.import_module(f"trajscale.{name}")
    except ImportError:  # not built (no compiler at install): pure Python
        return None


#: The online period's kernels (``trajscale/_period_c/``), or ``None``.
period = kernel("_period")
