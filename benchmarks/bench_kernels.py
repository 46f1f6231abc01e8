"""Physics kernels: compiled (numba, models.compiled) against the same functions as plain Python.

Prints, all measured in this run:
  * median wall of one call: FourValveActuator.step(1 ms), FlexibleBeamLoad.step(1 ms, 2 modes),
    PumpStation.advance(1 ms, two actuators on one pump),
    RigidMass.step, one controller sample per kind family; compiled and plain Python side by side
    (the plain path is the baseline: the same source run by the interpreter);
  * start-up of a fresh process (import, build, first step of an actuator and a beam) with an
    empty kernel cache (cold: compiles) and again with that cache (warm: loads);
  * with --cython: the alternative issue 12 names, Cython in pure-Python mode (the same .py files
    compiled unannotated by cythonize into a temporary copy of models/), the actuator step.
Run: .venv/bin/python benchmarks/bench_kernels.py [--cython] [--n 2000]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from models import compiled  # noqa: E402
from models.beam.loads import FlexibleBeamLoad, RigidMass  # noqa: E402
from models.control import make_controller  # noqa: E402
from models.control.base import Measurement  # noqa: E402
from models.hydraulics import FourValveActuator, current_for_conductance  # noqa: E402
from models.hydraulics.multi import PumpStation  # noqa: E402
from models.machines import load_machine  # noqa: E402


def median_us(fn, n: int) -> float:
    fn()
    ts = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        fn()
        ts[k] = time.perf_counter() - t0
    return float(np.median(ts) * 1e6)


def actuator_step(compiled_: bool):
    m = load_machine("backhoe_crowd")
    V = m.valves
    on = dict(i_sa=current_for_conductance(V.sa, 0.6 * V.sa.K_max), i_bt=current_for_conductance(V.bt, 0.6 * V.bt.K_max),
              i_sb=0.0, i_at=0.0, p_s_cmd=12e6, F_ext=5e3)
    a = FourValveActuator(m, x0=0.1 * m.cylinder.stroke, compiled=compiled_)
    return lambda: a.step(1e-3, on)


def beam_step(compiled_: bool):
    b = FlexibleBeamLoad.from_machine(load_machine("telehandler_boom"), x0=0.3, n_modes=2, compiled=compiled_)
    F = b.reset_hold(0.3)
    return lambda: b.step(1e-3, 1.01 * F)


def pump_step(compiled_: bool):
    """PumpStation.advance(1 ms), two actuators, a new drawn flow every step (as in the Pump FMU:
    the context is evaluated again every step)."""
    s = PumpStation.from_machine(load_machine("telehandler_extender"), names=("ext", "boom"), compiled=compiled_)
    k = [0]

    def step():
        k[0] += 1
        s.advance(1e-3, (6e6, 15e6), (2e-4, 5e-4 + 1e-12 * (k[0] % 1000)))
    return step


def rigid_step():
    r = RigidMass.from_machine(load_machine("backhoe_crowd"), x0=0.1)
    return lambda: r.step(1e-3, 1000.0, 0.0, -1e6, -1e3)


def controller_sample(kind: str):
    c = make_controller(kind, load_machine("backhoe_crowd"))
    k = [0]

    def sample():
        k[0] += 1
        c.step(k[0] * c.params.sample_time,
               Measurement(0.1, 5e6, 3e6, 12e6, 0.7e6, 0.3 + 1e-5 * k[0], 0.05 + 1e-4 * np.sin(k[0])))
    return sample


_START = textwrap.dedent("""
    import sys, time
    t0 = time.perf_counter()
    sys.path.insert(0, sys.argv[1])
    from models.hydraulics import FourValveActuator
    from models.beam.loads import FlexibleBeamLoad
    from models.machines import load_machine
    a = FourValveActuator(load_machine("backhoe_crowd"))
    a.step(1e-3, dict(i_sa=0.6, i_bt=0.6, p_s_cmd=12e6))
    b = FlexibleBeamLoad.from_machine(load_machine("telehandler_boom"), x0=0.3)
    b.step(1e-3, 1e4)
    print(time.perf_counter() - t0)
""")


def start_up(root: Path, env: dict) -> float:
    r = subprocess.run([sys.executable, "-c", _START, str(root)], capture_output=True, text=True, env=env, timeout=900)
    if r.returncode:
        raise SystemExit(f"start-up run failed:\n{r.stderr}")
    return float(r.stdout.split()[-1])


def cython_step() -> tuple[float, float] | str:
    """(build seconds, actuator step median us) of the Cython pure-Python-mode copy, or why not."""
    try:
        import Cython  # noqa: F401
    except ImportError:
        return "not measured: Cython is not installed (.venv/bin/pip install cython)"
    with tempfile.TemporaryDirectory() as td:
        dst = Path(td) / "models"
        shutil.copytree(ROOT / "models", dst, ignore=shutil.ignore_patterns("__pycache__"))
        mods = [str(dst / "hydraulics" / f"{n}.py")
                for n in ("actuator", "integrator", "chamber", "orifice", "pump", "return_line", "valve")]
        t0 = time.perf_counter()
        r = subprocess.run([str(Path(sys.executable).parent / "cythonize"), "-i", "-q", "-3", *mods],
                           capture_output=True, text=True, cwd=td)
        build = time.perf_counter() - t0
        if r.returncode:
            return f"not measured: cythonize failed: {r.stderr[-300:]}"
        code = textwrap.dedent("""
            import sys, time, numpy as np
            sys.path.insert(0, sys.argv[1])
            import models.hydraulics.actuator as A
            assert A.__file__.endswith(".so"), A.__file__
            from models.machines import load_machine
            a = A.FourValveActuator(load_machine("backhoe_crowd"))
            on = dict(i_sa=0.6, i_bt=0.6, p_s_cmd=12e6, F_ext=5e3)
            ts = []
            for k in range(300):
                t0 = time.perf_counter(); a.step(1e-3, on); ts.append(time.perf_counter() - t0)
            print(np.median(ts) * 1e6)
        """)
        env = dict(os.environ, IMHYD_KERNELS="python")
        r = subprocess.run([sys.executable, "-c", code, td], capture_output=True, text=True, env=env, timeout=600)
        if r.returncode:
            return f"not measured: {r.stderr[-300:]}"
        return build, float(r.stdout.split()[-1])


def _controllers_plain(n: int) -> dict:
    """Controller sample medians of the plain-Python path (a child process, IMHYD_KERNELS=python)."""
    env = dict(os.environ, IMHYD_KERNELS="python")
    r = subprocess.run([sys.executable, __file__, "--controllers-only", "--n", str(4 * n)], capture_output=True,
                       text=True, env=env, timeout=900)
    return json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else {}


def _controller_rows(args) -> int:
    n = max(200, args.n // 4)
    print(json.dumps({k: median_us(controller_sample(k), n) for k in ("pe", "pcls", "plsrr", "plsre", "phsre")}))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=2000, help="calls per median (default 2000)")
    ap.add_argument("--cython", action="store_true", help="also build and time the Cython alternative")
    ap.add_argument("--controllers-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.controllers_only:
        return _controller_rows(args)
    print(f"kernels: {compiled.backend()}; cache {compiled.cache_dir()}")
    if not compiled.COMPILED:
        print("the compiled path is not in force: only plain-Python figures below")
    print(f"\n{'call':44s} {'compiled us':>12s} {'python us':>10s} {'speed-up':>9s} {'target us':>10s}")
    rows = [("FourValveActuator.step(1 ms)", actuator_step, 15.0),
            ("FlexibleBeamLoad.step(1 ms, 2 modes)", beam_step, 10.0),
            ("PumpStation.advance(1 ms, 2 actuators)", pump_step, None)]
    for name, make, target in rows:
        fast = median_us(make(True), args.n) if compiled.COMPILED else float("nan")
        slow = median_us(make(False), max(200, args.n // 10))
        print(f"{name:44s} {fast:12.1f} {slow:10.1f} {slow / fast:8.1f}x "
              + (f"{target:10.1f}" if target is not None else f"{'-':>10s}"))
    print(f"{'RigidMass.step (plain Python; no kernel)':44s} {median_us(rigid_step(), args.n):12.1f}")
    kinds = ("pe", "pcls", "plsrr", "plsre", "phsre")
    n_ctrl = max(200, args.n // 4)
    plain = _controllers_plain(n_ctrl) if compiled.COMPILED else {}
    for kind in kinds:
        fast = median_us(controller_sample(kind), n_ctrl)
        slow = plain.get(kind, float("nan"))
        print(f"{'controller sample ' + kind:44s} {fast:12.1f} {slow:10.1f} {slow / fast:8.1f}x {10.0:10.1f}")
    if compiled.COMPILED:
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, IMHYD_CACHE_DIR=cache)
            cold = start_up(ROOT, env)
            warm = start_up(ROOT, env)
        print(f"\nfresh process to the first actuator and beam step: cold (empty cache, compiles) {cold:.2f} s, "
              f"warm (cache) {warm:.2f} s")
    if args.cython:
        res = cython_step()
        if isinstance(res, str):
            print(f"\nCython pure-Python mode: {res}")
        else:
            print(f"\nCython pure-Python mode (the same .py unannotated): build {res[0]:.1f} s, actuator step "
                  f"{res[1]:.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
