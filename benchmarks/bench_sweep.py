"""Sweeps on Dask (issue 15, item 4): scaling from 1 to N workers, and memory over 1000 points.

scale   the shipped Table 6.1 sweep (cosim/sweeps/table61.toml: 21 extender strokes, 8 s simulated
        each) on a LocalCluster of 1 worker, then of ``--workers`` (default 2), in the same run;
        prints the cluster start, the warm-up (modules, kernels, FMUs loaded in each worker) and
        the sweep's wall time for each, and the ratio of the sweep times (target >= 1.8 on 2
        cores), and the per-point cost (the figure docs/sweeps.md plans a 10,000-point sweep with).
memory  ``--points`` (default 1000) cheap points (crowd_air, 10 ms simulated, a Latin hypercube
        over load_scale) in ONE worker process: prints the worker's RSS after the first 50 points
        and after the last, and the growth (target <= 20 MB).

Usage: python benchmarks/bench_sweep.py [--only scale|memory] [--workers 2] [--points 1000]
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

from cosim.sweep import load_sweep, parse_sweep, run_sweep  # noqa: E402
from cosim.sweep.runner import _cluster, require_dask, tasks  # noqa: E402


def _rss_kb() -> int:
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS"))


def _quiet(_s: str) -> None:
    pass


def scale(workers: int, fmu_dir: Path) -> None:
    distributed = require_dask()
    sw = load_sweep("table61", fmu_dir)
    n = len(sw.points())
    walls = {}
    for w in (1, workers):
        t0 = time.perf_counter()
        client, cluster = _cluster(distributed, w, None)
        t1 = time.perf_counter()
        from cosim.sweep.point import warm

        client.run(warm, tasks(sw, sw.points()[:1])[0])
        t2 = time.perf_counter()
        try:
            with tempfile.TemporaryDirectory() as d:
                res = run_sweep(sw, Path(d) / "s", client=client, progress=False, warm=False, log=_quiet)
            walls[w] = res.wall_time
        finally:
            client.close()
            cluster.close()
        print(f"workers={w}: cluster {t1 - t0:5.1f} s, warm-up {t2 - t1:5.1f} s, sweep {res.wall_time:6.1f} s "
              f"for {n} points ({res.counts}); per point {res.point_time:.2f} s in a worker, "
              f"{res.wall_time / n:.2f} s of sweep wall time")
    print(f"sweep wall time 1 worker / {workers} workers = {walls[1] / walls[workers]:.2f}  "
          f"(target >= 1.8 on 2 cores; cores here: {os.cpu_count()}; load average now "
          f"{os.getloadavg()[0]:.1f})")


def memory(points: int, fmu_dir: Path) -> None:
    distributed = require_dask()
    data = {"sweep": {"name": "cheap", "base": "crowd_air", "stop_time": 0.01},
            "lhs": {"samples": points, "seed": 1, "load_scale": [0.5, 1.5]}}
    sw = parse_sweep(data, None, fmu_dir)
    client, cluster = _cluster(distributed, 1, None)
    marks = {}

    def on_row(row, res):
        if res.ran in (50, points):
            marks[res.ran] = next(iter(client.run(_rss_kb).values()))

    try:
        with tempfile.TemporaryDirectory() as d:
            res = run_sweep(sw, Path(d) / "m", client=client, progress=False, log=_quiet, on_row=on_row)
    finally:
        client.close()
        cluster.close()
    grow = (marks[points] - marks[50]) / 1024
    print(f"{points} points in one worker process ({res.counts}), {res.wall_time:.1f} s "
          f"({1e3 * res.wall_time / points:.1f} ms per point incl. scheduling): worker RSS {marks[50] / 1024:.1f} MB "
          f"after 50 points, {marks[points] / 1024:.1f} MB after {points}: growth {grow:+.1f} MB (target <= 20 MB)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=("scale", "memory"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmu"))
    a = ap.parse_args(argv)
    fmu_dir = Path(a.fmu_dir)
    if not (fmu_dir / "Actuator.fmu").is_file():
        print(f"no FMUs in {fmu_dir}: run `python build_fmu.py` first", file=sys.stderr)
        return 3
    if a.only in (None, "scale"):
        scale(a.workers, fmu_dir)
    if a.only in (None, "memory"):
        memory(a.points, fmu_dir)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
