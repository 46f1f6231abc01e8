"""The master's cost per FMU step against the fmpy call floor, measured in the same run.

A trivial FMU (one input, one output, doStep copies the input: built here from a
ten-line module with ``build_fmu.py --source``, the way every FMU of the project is
built) isolates what the master adds to the FMI calls themselves.

  floor   a chain of N instances driven by the lowest-level fmpy loop there is: per
          instance and step fmi2SetReal, fmi2DoStep, fmi2GetReal called directly on the
          FMU2Slave's ctypes functions with preallocated arrays (no master, no recording,
          no checks);
  master  the same N instances as a System (c0.y -> c1.u -> ...), run by
          cosim.master.simulate with its defaults: Gauss-Seidel, every output recorded at
          every step (streamed to a file), the divergence guard on; stepping time only
          (RunResult.wall_time - startup_time).

Rounds alternate floor and master; each figure is the minimum over the rounds (the
machine is shared: the minimum is the least disturbed measurement), the median beside
it.  Target (the speed issue): master <= 1.3 x floor per FMU step.  Then it runs
benchmarks/bench_cosim.py (the project's FMUs: master vs a plain FMU2Slave loop) and times
crowd_air with the controller at its own 10 ms step (multirate, the default) and at 1 ms.

Usage: python benchmarks/bench_master.py [--fmus 4] [--steps 2000] [--rounds 7] [--no-cosim]
"""
from __future__ import annotations

import argparse
import ctypes
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

#: the trivial FMU's module (fmu_src.fmubase: the base every FMU of the project uses)
TRIVIAL_SOURCE = '''"""Benchmark FMU: y = u, copied at every doStep."""
from fmu_src.fmubase import ModelFmu, Var


class BenchCopy(ModelFmu):
    description = "benchmark: one input, one output; doStep copies the input to the output"
    variables = (
        Var("u", "input", "continuous", 0.0, "1", "input"),
        Var("y", "output", "continuous", None, "1", "output: u at the last doStep"),
    )

    def build(self):
        self.y = self.u

    def step(self, t, dt):
        self.y = self.u
'''
DT = 1e-3


def build_trivial(folder: Path) -> Path:
    """BenchCopy.fmu in ``folder`` (build_fmu.py --source; about a second)."""
    src = folder / "imhyd_bench_copy.py"
    src.write_text(TRIVIAL_SOURCE)
    out = folder / "fmu"
    p = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--source", str(src), "--out", str(out)],
                       capture_output=True, text=True)
    fmu = out / "BenchCopy.fmu"
    if p.returncode != 0 or not fmu.is_file():
        raise SystemExit(f"building the trivial FMU failed:\n{p.stdout}{p.stderr}")
    return fmu


def chain(fmu: Path, n: int, stop_time: float):
    from cosim.system import Component, Connection, System

    comps = tuple(Component(f"c{i}", fmu) for i in range(n))
    conns = tuple(Connection(f"c{i}.y", f"c{i + 1}.u") for i in range(n - 1))
    return System(f"chain{n}", comps, conns, DT, stop_time)


class Floor:
    """N instances of the FMU stepped by the bare ctypes loop (created once, stepped per round)."""

    def __init__(self, fmu: Path, n: int, folder: Path):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        d = extract(str(fmu), unzipdir=str(folder / "floor"))
        self.slaves = []
        for i in range(n):
            s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=f"floor{i}")
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            self.slaves.append(s)
        self.u = (ctypes.c_uint * 1)(vr["u"])
        self.y = (ctypes.c_uint * 1)(vr["y"])
        self.buf = (ctypes.c_double * 1)(1.0)
        self.calls = [(s._functions["fmi2SetReal"], s._functions["fmi2DoStep"], s._functions["fmi2GetReal"],
                       s.component) for s in self.slaves]
        self.t = 0.0

    def run(self, steps: int) -> float:
        """Seconds per FMU step."""
        u, y, buf, calls = self.u, self.y, self.buf, self.calls
        t = self.t
        t0 = time.perf_counter()
        for _ in range(steps):
            for set_real, do_step, get_real, c in calls:
                set_real(c, u, 1, buf)
                do_step(c, t, DT, 1)
                get_real(c, y, 1, buf)
            t += DT
        wall = time.perf_counter() - t0
        self.t = t
        return wall / (steps * len(calls))

    def close(self) -> None:
        for s in self.slaves:
            s.terminate()
            s.freeInstance()


def master(system, steps: int, **kw) -> float:
    from cosim.master import simulate

    r = simulate(system, progress=False, **kw)
    assert r.steps == steps
    return (r.wall_time - r.startup_time) / (steps * len(system.components))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fmus", type=int, default=4, help="instances in the chain")
    ap.add_argument("--steps", type=int, default=2000, help="communication steps per round")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--no-cosim", action="store_true", help="skip benchmarks/bench_cosim.py")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="imhyd-bench-") as tmp:
        tmp = Path(tmp)
        fmu = build_trivial(tmp)
        system = chain(fmu, a.fmus, a.steps * DT)
        floor = Floor(fmu, a.fmus, tmp)
        variants = {
            "floor: bare ctypes set/doStep/get per FMU": lambda: floor.run(a.steps),
            "master: simulate() defaults (Gauss-Seidel)": lambda: master(system, a.steps),
            "master: scheme='jacobi'": lambda: master(system, a.steps, scheme="jacobi"),
            "master: divergence=False": lambda: master(system, a.steps, divergence=False),
        }
        times: dict[str, list[float]] = {k: [] for k in variants}
        master(system, a.steps)  # warm-up: extraction, first instantiation, imports
        for _ in range(a.rounds):
            for k, fn in variants.items():
                times[k].append(fn())
        floor.close()
    f_min = min(times[next(iter(times))])
    f_med = statistics.median(times[next(iter(times))])
    print(f"trivial FMU chain of {a.fmus}, {a.steps} steps x {a.rounds} rounds; microseconds per FMU step")
    print(f"{'variant':46s} {'min':>7s} {'median':>7s} {'min/floor':>10s} {'median/floor':>13s}")
    for k, v in times.items():
        print(f"{k:46s} {1e6 * min(v):7.2f} {1e6 * statistics.median(v):7.2f} {min(v) / f_min:10.3f} "
              f"{statistics.median(v) / f_med:13.3f}")
    ratio = min(times["master: simulate() defaults (Gauss-Seidel)"]) / f_min
    print(f"master / floor per FMU step: {ratio:.3f} (target <= 1.3: {'met' if ratio <= 1.3 else 'NOT met'})")
    if not a.no_cosim:
        print("\nbenchmarks/bench_cosim.py (the project's FMUs):", flush=True)
        subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_cosim.py")])
        multirate(a.rounds)
    return 0


def multirate(rounds: int, stop_time: float = 2.0) -> None:
    """crowd_air with the controller at its 10 ms sample time (the default) and at 1 ms:
    the same results (tests/test_cosim_multirate.py), the wall time of each."""
    from cosim.master import simulate
    from cosim.scenarios import build_system, default_record, scenario

    if not (ROOT / "build" / "fmu" / "Actuator.fmu").is_file():
        return
    sc = scenario("crowd_air")
    system, rec = build_system(sc), default_record(sc)
    walls: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(max(1, rounds // 2)):
        for mr in (True, False):
            r = simulate(system, rec, stop_time=stop_time, progress=False, multirate=mr)
            walls[mr].append((r.wall_time - r.startup_time) / r.steps)
    m, s1 = min(walls[True]), min(walls[False])
    print(f"\ncrowd_air, {stop_time:g} s, stepping only: controller at 10 ms (multirate, default) "
          f"{1e6 * m:.1f} us per step, at 1 ms (multirate=False) {1e6 * s1:.1f} us per step: "
          f"{100 * (1 - m / s1):.1f} % less")


if __name__ == "__main__":
    raise SystemExit(main())
