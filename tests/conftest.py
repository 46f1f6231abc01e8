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


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def built_fmus():
    """Every FMU of the registry (plus the test fixture FMU), built once per session.

    Returns {name: path}.  Shares build_fmu's per-process cache with the
    compliance tests, so the FMUs are built only once.
    """
    from pathlib import Path

    import build_fmu

    fixture = Path(__file__).resolve().parent / "imhyd_test_accumulator.py"
    res = build_fmu.build_cached(extra=[fixture])
    return {name: Path(path) for name, (path, _) in res.items()}


@pytest.fixture(scope="session")
def fmu_dir(built_fmus):
    """The folder of the session's built FMUs (built from the working tree, so the runs use the
    repository's current models and machine files)."""
    d = {p.parent for p in built_fmus.values()}
    assert len(d) == 1, d
    return d.pop()
