"""Result folders: one run writes one folder, atomically.

Layout (a contract users rely on; see docs/results.md)::

    <run>/
      SystemStructure.ssd   the system description used (SSP 1.0)
      results.csv           time + every recorded variable, columns "instance.variable"
      metrics.json          scalar metrics of the run + provenance (format version, wall time)
      *.png                 plots (optional)

The folder is first written under a temporary name beside the target and then
renamed, so a failed or interrupted run never leaves a folder that looks complete.
"""
from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from cosim.system import System, ssp

FORMAT_VERSION = 1


@dataclass
class RunResult:
    system: System
    time: np.ndarray
    data: dict[str, np.ndarray]  #: "instance.variable" -> samples
    wall_time: float = 0.0
    log: dict[str, list[str]] = field(default_factory=dict)
    steps: int = 0  #: accepted communication steps
    rejected: int = 0  #: rejected (redone) steps of an adaptive algorithm
    startup_time: float = 0.0  #: load, extract, instantiate, initialize [s]
    note: str = ""  #: why the run ended before the stop time (an FMU asked to stop), else ""
    scheme: str = ""

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]

    def final(self, key: str) -> float:
        return float(self.data[key][-1])


def _jsonable(v):
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def write_csv(path: Path, result: RunResult) -> None:
    names = list(result.data)
    cols = np.column_stack([result.time] + [result.data[n] for n in names])
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time"] + names)
        for row in cols:
            w.writerow([repr(float(x)) for x in row])


def read_csv(path: Path | str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    path = Path(path)
    with path.open() as fh:
        header = next(csv.reader(fh))
    arr = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return arr[:, 0], {n: arr[:, i + 1] for i, n in enumerate(header[1:])}


def write_run(
    folder: Path | str,
    result: RunResult,
    metrics: dict,
    *,
    plots: Callable[[Path, RunResult], None] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write a run folder atomically. Raises FileExistsError unless ``overwrite``."""
    folder = Path(folder)
    if folder.exists() and not overwrite:
        raise FileExistsError(f"result folder {str(folder)!r} exists (use overwrite)")
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.tmp-"))
    try:
        ssp.write_ssd(result.system, tmp / "SystemStructure.ssd")
        write_csv(tmp / "results.csv", result)
        meta = {
            "format_version": FORMAT_VERSION,
            "system": result.system.name,
            "step_size": result.system.step_size,
            "stop_time": float(result.time[-1]) if len(result.time) else 0.0,
            "wall_time_s": result.wall_time,
            "metrics": metrics,
        }
        (tmp / "metrics.json").write_text(json.dumps(_jsonable(meta), indent=2, sort_keys=True) + "\n")
        if plots is not None:
            plots(tmp, result)
        if folder.exists():
            old = folder.with_name(f".{folder.name}.old-{os.getpid()}")
            os.replace(folder, old)
            os.replace(tmp, folder)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder
