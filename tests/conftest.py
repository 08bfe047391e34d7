"""Shared test settings: hypothesis runs derandomised, so CI is repeatable."""

import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

# Test helpers (independent reference implementations) live beside the tests.
sys.path.insert(0, str(Path(__file__).parent))

settings.register_profile(
    "trajscale",
    derandomize=True,
    deadline=None,
    max_examples=150,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("trajscale")
