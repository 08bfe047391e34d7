"""Build steps pyproject.toml cannot say: the C kernel and the data folders.

* ``trajscale._vsf`` (``trajscale/_vsf.c``), the paper's filter compiled. It
  is optional: without a C compiler or the Python headers the build goes on
  and trajscale runs the pure-Python law (``trajscale.filter.IMPLEMENTATION``
  tells which). It is built without floating-point contraction (no fused
  multiply-add), so that it is bit-for-bit the Python reference.
* ``trajscale._period`` (``trajscale/_period_c/``), the rest of the online
  period compiled (the measurement screen, the torque residual, the bounds
  estimator's arithmetic, the jerk filter's local bounds, spline and
  ellipse evaluation, the tracking period's common case; see
  ``trajscale/_compiled.py``), optional in the same way; it includes
  NumPy's C headers (a build requirement).
* ``trajscale._plant`` (``trajscale/_plant_c/``), the plant's periods
  compiled (exact, Dormand-Prince and RK4), and simulate's recording and
  tool-error loop, optional in the same way
  (``trajscale.plant.IMPLEMENTATION``).
* ``trajscale._jerk`` (``trajscale/_jerk_c/``), the third-order filter's
  step compiled, optional in the same way
  (``trajscale.jerkfilter.IMPLEMENTATION``).
* A wheel carries ``robots/`` and ``configs/`` as ``trajscale/_data/``; an
  editable install reads them from the checkout (``trajscale/_resources.py``).
"""

import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


def _sources(folder: str) -> list[str]:
    """The C files of an extension built from a folder of trajscale/."""
    return sorted(
        str(p.relative_to(HERE)) for p in (HERE / "trajscale" / folder).glob("*.c")
    )


def _numpy_include() -> list[str]:
    """NumPy's C headers (a build requirement), for trajscale._period."""
    try:
        import numpy
    except ImportError:  # the optional extension then fails to build, alone
        return []
    return [numpy.get_include()]


class BuildExt(build_ext):
    """``-ffp-contract=off`` (and optimisation) for GCC and Clang.

    ``-fvisibility=hidden`` too: the functions the files of one kernel share
    stay inside its library (``PyInit_*`` is exported by ``PyMODINIT_FUNC``).
    """

    def build_extensions(self):
        if self.compiler.compiler_type != "msvc":
            for ext in self.extensions:
                ext.extra_compile_args = [
                    "-O2",
                    "-ffp-contract=off",
                    "-fvisibility=hidden",
                ]
        super().build_extensions()


class BuildPy(build_py):
    """Copy the robots and configs folders into the wheel's package."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # the checkout's own folders are used
        for name in ("robots", "configs"):
            target = Path(self.build_lib) / "trajscale" / "_data" / name
            if target.exists():
                shutil.rmtree(target)
            shutil.copytree(HERE / name, target)


setup(
    ext_modules=[
        Extension("trajscale._vsf", ["trajscale/_vsf.c"], optional=True),
        Extension("trajscale._plant", _sources("_plant_c"), optional=True),
        Extension("trajscale._jerk", _sources("_jerk_c"), optional=True),
        Extension(
            "trajscale._period",
            _sources("_period_c"),
            include_dirs=_numpy_include(),
            optional=True,
        ),
    ],
    cmdclass={"build_ext": BuildExt, "build_py": BuildPy},
)
