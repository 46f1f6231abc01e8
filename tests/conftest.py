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
def fmu_build():
    """The one FMU build of the session: every FMU of the registry plus the test fixture FMU
    (tests/imhyd_test_accumulator.py), from the working tree; {name: (path, validation problems)}.

    Every test that needs FMUs gets them from here (or from ``built_fmus`` / ``fmu_dir``), and
    is marked ``fmu`` by :func:`pytest_collection_modifyitems` (``make test-fast`` leaves it out).
    """
    from pathlib import Path

    import build_fmu

    fixture = Path(__file__).resolve().parent / "imhyd_test_accumulator.py"
    return build_fmu.build_cached(extra=[fixture])


@pytest.fixture(scope="session")
def built_fmus(fmu_build):
    """{name: path} of the session's FMU build (:func:`fmu_build`)."""
    from pathlib import Path

    return {name: Path(path) for name, (path, _) in fmu_build.items()}


@pytest.fixture(scope="session")
def fmu_dir(built_fmus):
    """The folder of the session's built FMUs (built from the working tree, so the runs use the
    repository's current models and machine files)."""
    d = {p.parent for p in built_fmus.values()}
    assert len(d) == 1, d
    return d.pop()


# ------------------------------------------------------------------ test tiers
#: modules whose import would make a run no longer "models only" (the fast tier's promise)
_NOT_FAST = ("fmpy", "build_fmu", "pythonfmu", "cosim")


def pytest_configure(config):
    config.addinivalue_line("markers", "fmu: needs the built FMUs (fixture fmu_build, built_fmus or fmu_dir); "
                                       "set automatically; `make test-fast` deselects it")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if "fmu_build" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.fmu)


def pytest_sessionfinish(session, exitstatus):
    """Fast tier (IMHYD_TEST_TIER=fast, `make test-fast`): fail if anything built FMUs or
    imported fmpy / the co-simulation, so that the tier stays models-only."""
    import sys

    if os.environ.get("IMHYD_TEST_TIER") != "fast":
        return
    bad = sorted(m for m in sys.modules if m.split(".")[0] in _NOT_FAST)
    if bad:
        roots = sorted({m.split(".")[0] for m in bad})
        tw = session.config.get_terminal_writer()
        tw.line()
        tw.line(
            f"test-fast: the fast tier imported {', '.join(roots)} (it must be models-only; "
            f"mark the test 'fmu' or move it out of the tier's file list in the Makefile)", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
