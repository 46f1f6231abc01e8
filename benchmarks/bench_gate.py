"""Controller-comparison gate: the default matrix on one candidate, serial against a process pool.

Runs ``cosim.gate.compare`` on the shipped default matrix (every single-actuator scenario,
each against its own baseline controller) with one candidate controller FMU, first with
one worker (the serial baseline, measured in the same run), then with ``--workers``
(default: the machine's cores), and prints both wall times and their ratio.  The target
of issue 10: <= 0.6 on 2 cores.

Usage: python benchmarks/bench_gate.py [--candidate build/fmu/ControllerPE.fmu] [--workers 2]
                                       [--stop-time T] [--fmu-dir build/fmu]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.gate.compare import compare  # noqa: E402
from cosim.gate.rules import Matrix, load_matrix  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmu"))
    ap.add_argument("--candidate", help="candidate controller FMU (default: the PE controller FMU, as a file)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--stop-time", type=float, help="shorter runs for a quick look")
    args = ap.parse_args(argv)
    fmu_dir = Path(args.fmu_dir)
    cand = args.candidate or str(fmu_dir / "ControllerPE.fmu")
    m = load_matrix("default")
    if args.stop_time:
        m = Matrix(tuple(type(e)(e.name, e.source, e.baseline, e.rules, args.stop_time, e.params)
                         for e in m.entries), m.timeout, m.path)
    walls = {}
    for workers in (1, args.workers):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            gate = compare(m, [cand], out=Path(d) / "g", workers=workers, fmu_dir=fmu_dir)
            walls[workers] = time.perf_counter() - t0
            runs = len(gate.judged) + len(gate.baselines)
            print(f"workers={workers}: {walls[workers]:6.1f} s wall for {runs} runs "
                  f"(exit code {gate.exit_code}; per run {walls[workers] / runs:.1f} s)")
    ratio = walls[args.workers] / walls[1]
    print(f"pool of {args.workers} / serial = {ratio:.2f}  (target <= 0.6 on 2 cores; cores here: {os.cpu_count()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
