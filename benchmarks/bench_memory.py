"""Memory of a long sweep: RSS growth and new memory mappings over back-to-back simulate() calls.

Each variant runs in a fresh process: a few warm-up calls, then ``--calls`` calls of a short
crowd_air run (the four FMUs of the scenario, ``--stop-time`` simulated); it prints the growth of
VmRSS (/proc/self/status) and of the number of lines of /proc/self/maps across those calls.

  fresh      execution=cosim.execution.Execution: every call extracts the FMUs into a new folder
             and instantiates them (what simulate() did before the pool): pythonfmu's library,
             loaded with RTLD_NODELETE by the FMUs' loader, is mapped again from every new folder
             and never unmapped (docs/fmu.md), so a long sweep ends at the mapping limit;
  extracted  a cosim.execution.Pool(instances=False): the FMUs extracted once, fresh instances;
  reused     simulate() as it is by default (the process's shared Pool): extracted FMUs and the
             instances reused (fmi2Reset, parameters set again; bit-identical results,
             tests/test_cosim_pool.py).

Target (the speed issue, item 5): 200 calls grow RSS by <= 10 MB.

Usage: python benchmarks/bench_memory.py [--calls 200] [--stop-time 0.01] [--only fresh|extracted|reused]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VARIANTS = ("fresh", "extracted", "reused")

CHILD = r'''
import gc, json, sys, time
sys.path.insert(0, {root!r})
from cosim.execution import Execution, Pool
from cosim.master import simulate
from cosim.scenarios import build_system, scenario

variant, calls, stop = {variant!r}, {calls!r}, {stop!r}
execution = {{"fresh": Execution, "extracted": Pool(instances=False), "reused": None}}[variant]
kw = {{}} if execution is None else {{"execution": execution}}
system = build_system(scenario("crowd_air"))

def rss_kb():
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS"))

def maps():
    with open("/proc/self/maps") as fh:
        return sum(1 for _ in fh)

for _ in range(5):  # warm-up: imports, first extraction, first instances
    simulate(system, ["load.x"], stop_time=stop, progress=False, **kw)
gc.collect()
r0, m0, t0 = rss_kb(), maps(), time.perf_counter()
for _ in range(calls):
    simulate(system, ["load.x"], stop_time=stop, progress=False, **kw)
wall = time.perf_counter() - t0
gc.collect()
print(json.dumps({{"rss_kb": rss_kb() - r0, "maps": maps() - m0, "wall": wall, "rss0_kb": r0, "maps0": m0}}))
'''


def measure(variant: str, calls: int, stop: float) -> dict:
    code = CHILD.format(root=str(ROOT), variant=variant, calls=calls, stop=stop)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{variant}: the child process failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--stop-time", type=float, default=0.01, help="simulated seconds per call")
    ap.add_argument("--only", choices=VARIANTS, action="append")
    a = ap.parse_args()
    if not (ROOT / "build" / "fmu" / "Actuator.fmu").is_file():
        print("no FMUs in build/fmu: run `python build_fmu.py` first", file=sys.stderr)
        return 3
    print(f"{a.calls} back-to-back simulate() calls of crowd_air (4 FMUs, {a.stop_time:g} s simulated each), "
          f"after 5 warm-up calls")
    print(f"{'variant':10s} {'RSS growth':>11s} {'per call':>10s} {'new mappings':>13s} {'per call':>9s} "
          f"{'wall per call':>14s}")
    for v in a.only or VARIANTS:
        r = measure(v, a.calls, a.stop_time)
        print(f"{v:10s} {r['rss_kb'] / 1024:8.1f} MB {r['rss_kb'] / a.calls:7.1f} kB {r['maps']:13d} "
              f"{r['maps'] / a.calls:9.1f} {1e3 * r['wall'] / a.calls:11.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
