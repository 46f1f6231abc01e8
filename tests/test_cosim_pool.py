"""Reuse of extracted FMUs and instances across runs (cosim.execution.Pool): exact, and it keeps a
long sweep's memory and memory mappings flat (pythonfmu's library is never unmapped)."""
from __future__ import annotations

import gc

import numpy as np
import pytest

from cosim.errors import CoSimError
from cosim.execution import Execution, Pool, shared_pool
from cosim.master import simulate


def _crowd(fmu_dir):
    from cosim.scenarios import build_system, scenario

    return build_system(scenario("crowd_air"), fmu_dir=fmu_dir)


def _same(a, b) -> bool:
    return np.array_equal(a.time, b.time) and a.data.keys() == b.data.keys() and all(
        np.array_equal(a[k], b[k]) for k in a.data)


def test_a_reused_run_is_bit_identical_to_a_fresh_one(fmu_dir):
    system = _crowd(fmu_dir)
    kw = dict(stop_time=0.6, progress=False)
    fresh = simulate(system, None, execution=Execution, **kw)
    other = system.with_component("actuator", x0=0.2).with_component("load", x0=0.2)
    fresh_other = simulate(other, None, execution=Execution, **kw)
    with Pool() as pool:
        first = simulate(system, None, execution=pool, **kw)
        assert (pool.created, pool.reused) == (4, 0)
        again = simulate(system, None, execution=pool, **kw)
        changed = simulate(other, None, execution=pool, **kw)  # other parameters on reset instances
        back = simulate(system, None, execution=pool, **kw)
        assert (pool.created, pool.reused) == (4, 12)
    assert _same(first, fresh) and _same(again, fresh) and _same(back, fresh)
    assert _same(changed, fresh_other) and not _same(changed, fresh)
    # the default (the process's shared pool) is the same
    assert _same(simulate(system, None, **kw), fresh)
    assert isinstance(shared_pool(), Pool) and shared_pool() is shared_pool()


def test_an_instance_of_a_failed_run_is_not_reused(fmu_dir):
    system = _crowd(fmu_dir)
    with Pool() as pool:
        simulate(system, ["load.x"], stop_time=0.01, progress=False, execution=pool)
        bad = system.with_component("actuator", machine="no_such_machine")
        with pytest.raises(CoSimError, match="no_such_machine"):
            simulate(bad, ["load.x"], stop_time=0.01, progress=False, execution=pool)
        assert not pool._idle  # every instance of the failed run freed, none kept
        r = simulate(system, ["load.x"], stop_time=0.01, progress=False, execution=pool)
        assert r.log["actuator"] == []  # its own log: nothing of the failed run
        assert pool.created == 8


def _maps() -> int:
    with open("/proc/self/maps") as fh:
        return sum(1 for _ in fh)


def test_a_sweep_keeps_the_memory_mappings_flat(fmu_dir):
    system = _crowd(fmu_dir)
    with Pool() as pool:
        for _ in range(3):
            simulate(system, ["load.x"], stop_time=0.005, progress=False, execution=pool)
        gc.collect()
        m0 = _maps()
        for _ in range(20):
            simulate(system, ["load.x"], stop_time=0.005, progress=False, execution=pool)
        gc.collect()
        grown = _maps() - m0
    # fresh instances from fresh extractions map pythonfmu's library again every run (~24 per run)
    assert grown <= 4, grown


def test_a_process_with_idle_instances_exits_cleanly(fmu_dir, tmp_path):
    """The shared pool holds instances until interpreter exit; after runs, an fmpy.simulate_fmu
    that re-targets fmpy's logger proxy and a failed run, the process exits with 0 and leaves
    no extracted files behind."""
    import os
    import subprocess
    import sys
    import textwrap

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    script = textwrap.dedent(f"""
        import glob, os, sys, tempfile
        sys.path.insert(0, {root!r})
        from pathlib import Path
        import fmpy
        from cosim.errors import CoSimError
        from cosim.experiments import boom_systems
        from cosim.master import simulate
        fmu_dir = Path({str(fmu_dir)!r})
        for rep in range(2):
            for name, system in boom_systems(fmu_dir).items():
                assert len(simulate(system, stop_time=0.02, progress=False).time) == 21
            fmpy.simulate_fmu(str(fmu_dir / "Actuator.fmu"), stop_time=0.002, step_size=1e-3, debug_logging=True)
        try:
            simulate(system.with_component("actuator", machine="nope"), stop_time=0.01, progress=False)
        except CoSimError:
            pass
        print("DONE", len(glob.glob(os.path.join(tempfile.gettempdir(), f"imhyd-cosim-{{os.getpid()}}-*"))),
              os.getpid(), flush=True)
    """)
    for _ in range(3):
        p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                           cwd=tmp_path)
        assert p.returncode == 0 and "DONE 1" in p.stdout, p.stdout[-2000:] + p.stderr[-3000:]
        pid = p.stdout.split()[-1]
        import glob
        import tempfile

        assert not glob.glob(os.path.join(tempfile.gettempdir(), f"imhyd-cosim-{pid}-*"))  # removed at exit
