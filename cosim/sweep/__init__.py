"""Parameter sweeps on Dask: ``python -m cosim sweep SWEEP.toml --out DIR [--workers N | --scheduler ADDRESS]
[--resume]`` (docs/sweeps.md).

    cosim.sweep.spec     the sweep file: base system, fixed values, grid / list / Latin hypercube; validation
    cosim.sweep.point    one point: its system, its run, its row (the Dask task; worker or child process)
    cosim.sweep.table    results.jsonl (appended, fsync'd, one row per point) and results.csv (atomic)
    cosim.sweep.runner   the driver: folder, resume, LocalCluster or a scheduler, progress, interrupt
    cosim.sweep.plots    Pareto front / scatter plots of the table
    cosim.sweep.machines machine-file variants (machine.SECTION.KEY values)
"""
from cosim.sweep.runner import SweepResult, require_dask, run_sweep
from cosim.sweep.spec import Point, Sweep, expand, load_sweep, parse_sweep

__all__ = ["Sweep", "Point", "SweepResult", "load_sweep", "parse_sweep", "expand", "run_sweep", "require_dask"]
