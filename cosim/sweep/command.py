"""``python -m cosim sweep SWEEP.toml|NAME --out DIR [--workers N | --scheduler ADDRESS] [--resume]``.

Exit codes (cosim/errors.py): 0 every point ok; 4 some point is not ok (failed, diverged,
crashed, timeout: the table lists each with its reason); 2 bad input (the sweep file, the
command line, dask not installed); 3 an FMU is missing; 130 interrupted (the rows so far are
in the table: ``--resume`` runs the rest).
"""
from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["add_parser", "cmd_sweep"]


def cmd_sweep(args) -> int:
    from cosim.errors import InputError
    from cosim.sweep.runner import require_dask

    require_dask()  # before anything else: exit 2 naming the package when it is absent
    if args.workers is not None and args.scheduler:
        raise InputError("give --workers N (a LocalCluster) or --scheduler ADDRESS (an existing cluster), not both")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.resume and args.force:
        raise InputError("give --resume (continue the sweep in --out) or --force (start over), not both")
    from cosim.sweep import load_sweep, run_sweep

    sw = load_sweep(args.sweep, Path(args.fmu_dir))
    if args.timeout is not None:
        if not args.timeout > 0:
            raise InputError(f"--timeout must be > 0, got {args.timeout}")
        sw.timeout = float(args.timeout)
    if args.dry_run:
        for p in sw.points():
            print(p.index, p.id, " ".join(f"{k}={v!r}" for k, v in p.params.items()))
        print(f"{len(sw.points())} points; nothing run (--dry-run)")
        return 0
    res = run_sweep(sw, Path(args.out), workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                    force=args.force, progress=False if args.quiet else None)
    counts = ", ".join(f"{k} {v}" for k, v in sorted(res.counts.items()))
    print(f"{res.total} points ({counts}); {res.ran} run now, {res.skipped} from before; wall {res.wall_time:.1f} s"
          + (f", {res.point_time:.2f} s per point per worker" if res.ran else ""))
    if res.exit_code:
        print(f"some points are not ok: their status and reason are in {res.folder / 'results.csv'}", file=sys.stderr)
    plots = [p["file"] for p in sw.plots]
    print(f"table in {res.folder / 'results.csv'} (and results.jsonl)" + (f"; plots: {', '.join(plots)}" if plots
                                                                           else ""))
    return res.exit_code


def add_parser(sub, common) -> None:
    s = sub.add_parser("sweep", parents=[common],
                       help="a parameter sweep on Dask: grid / list / Latin hypercube over any parameter "
                            "(docs/sweeps.md)")
    s.add_argument("sweep", help="sweep file (.toml) or a shipped sweep's name (cosim/sweeps/: table61, robust_ch9)")
    s.add_argument("--out", required=True, help="sweep folder: results.csv, results.jsonl, plots")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, help="LocalCluster worker processes (default: the machine's cores)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786")
    s.add_argument("--resume", action="store_true", help="run only the points --out has no row for")
    s.add_argument("--force", action="store_true", help="start over: replace whatever --out holds")
    s.add_argument("--timeout", type=float, help="wall-clock limit per point [s] (default: the sweep file's)")
    s.add_argument("--dry-run", action="store_true", help="list the points and stop")
    s.set_defaults(fn=cmd_sweep)
