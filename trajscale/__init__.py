"""trajscale: online trajectory scaling for robot manipulators.

The automatic time-law scaler (:class:`VSFilter`) tracks a reference time-law
``r(t)`` at best within the path-acceleration and path-velocity bounds that
the kinematic bounds estimator derives, once per control period, from the
robot's joint torque and velocity limits.
"""

from .filter import Bounds, FilterStatus, FilterTrace, VSFilter, filter_reference

__version__ = "0.1.0"

__all__ = [
    "Bounds",
    "FilterStatus",
    "FilterTrace",
    "VSFilter",
    "__version__",
    "filter_reference",
]
