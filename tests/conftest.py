"""Shared pytest configuration."""
import os

from hypothesis import HealthCheck, settings

# CI machines are shared and have two cores: no per-example deadline, a
# moderate number of examples, derandomised so that CI is reproducible.
settings.register_profile(
    "ci",
    deadline=None,
    max_examples=int(os.environ.get("HYPOTHESIS_MAX_EXAMPLES", "60")),
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
