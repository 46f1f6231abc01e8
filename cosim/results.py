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

from cosim.errors import InputError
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
    write_csv_columns(path, result.time, result.data)


def write_csv_columns(path: Path, time, data: dict) -> None:
    """results.csv: ``time`` then one column per name, full double precision."""
    names = list(data)
    cols = np.column_stack([time] + [data[n] for n in names])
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


#: a file in every result folder this project writes: only such a folder is ever replaced
MARKER = ".imhyd-result"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _pid_of(name: str, kind: str) -> int | None:
    try:
        return int(name.split(f".{kind}-", 1)[1].split("-", 1)[0])
    except (IndexError, ValueError):
        return None


def recover(folder: Path | str) -> None:
    """Undo what a killed writer left beside ``folder``: a kill between the two renames of a
    replace leaves ``folder`` absent and the previous result in ``.NAME.old-PID`` (restored); a
    kill while writing leaves ``.NAME.tmp-PID-*`` (removed).  Leftovers of live processes stay."""
    folder = Path(folder)
    parent = folder.parent
    if not parent.is_dir():
        return
    for kind in ("old", "tmp"):
        for p in parent.glob(f".{folder.name}.{kind}-*"):
            pid = _pid_of(p.name, kind)
            if pid is None or pid == os.getpid() or _alive(pid):
                continue
            if kind == "old" and not folder.exists() and not folder.is_symlink():
                os.replace(p, folder)
            elif p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)


def check_target(folder: Path | str, *, force: bool = False, what: str = "--out") -> bool:
    """May a result be written to ``folder``?  True when an earlier result will be replaced.

    Refuses (InputError, exit 2) a folder that is not one of this project's results (no
    :data:`MARKER`) and not empty, and a file, unless ``force``; and a place that cannot be
    written (checked before a run, not after it).
    """
    folder = Path(folder)
    recover(folder)
    exists = folder.exists() or folder.is_symlink()
    if exists and not force:
        if folder.is_symlink() or not folder.is_dir():
            raise InputError(f"{what} {str(folder)!r} is a file, not a result folder; not replaced "
                             f"(--force replaces it)")
        if not (folder / MARKER).is_file() and any(folder.iterdir()):
            raise InputError(f"{what} {str(folder)!r} exists and is not a result folder of this project; not "
                             f"replaced (--force replaces it)")
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        probe = tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.probe-")
        os.rmdir(probe)
    except OSError as exc:
        raise InputError(f"{what} {str(folder)!r}: cannot write there ({exc.strerror or exc})") from None
    return exists


def new_folder(folder: Path | str) -> Path:
    """A hidden temporary folder beside ``folder`` to assemble a result in (see :func:`replace_folder`)."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.tmp-{os.getpid()}-"))


def replace_folder(tmp: Path, folder: Path | str, *, force: bool = False) -> bool:
    """Move the assembled ``tmp`` to ``folder`` (marking it as ours); an earlier result is replaced
    only after the new one is complete.  Returns True when an earlier result was replaced."""
    folder = Path(folder)
    (Path(tmp) / MARKER).write_text("imhydraulics result folder: may be replaced by a newer run\n")
    os.chmod(tmp, 0o777 & ~_umask())
    replaced = check_target(folder, force=force)
    if replaced:
        old = folder.with_name(f".{folder.name}.old-{os.getpid()}")
        os.replace(folder, old)
        os.replace(tmp, folder)
        if old.is_dir() and not old.is_symlink():
            shutil.rmtree(old, ignore_errors=True)
        else:
            old.unlink(missing_ok=True)
    else:
        os.replace(tmp, folder)
    return replaced


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def write_run(
    folder: Path | str,
    result: RunResult,
    metrics: dict,
    *,
    plots: Callable[[Path, RunResult], None] | None = None,
    overwrite: bool = False,
    force: bool = False,
) -> Path:
    """Write a run folder atomically.

    An existing ``folder`` is replaced only with ``overwrite`` and only when it is one of this
    project's result folders (or empty); ``force`` replaces anything.  FileExistsError when it
    exists and neither is given.
    """
    folder = Path(folder)
    if (folder.exists() or folder.is_symlink()) and not (overwrite or force):
        raise FileExistsError(f"result folder {str(folder)!r} exists (use overwrite)")
    check_target(folder, force=force)
    tmp = new_folder(folder)
    try:
        ssp.write_ssd(result.system, tmp / "SystemStructure.ssd")
        write_csv(tmp / "results.csv", result)
        meta = {
            "format_version": FORMAT_VERSION,
            "system": result.system.name,
            "step_size": result.system.step_size,
            "stop_time": float(result.time[-1]) if len(result.time) else 0.0,
            "wall_time_s": result.wall_time,
            "startup_time_s": result.startup_time,
            "scheme": result.scheme,
            "steps": {"accepted": result.steps, "rejected": result.rejected},
            "metrics": metrics,
        }
        if result.note:
            meta["note"] = result.note
        (tmp / "metrics.json").write_text(json.dumps(_jsonable(meta), indent=2, sort_keys=True) + "\n")
        if plots is not None:
            plots(tmp, result)
        replace_folder(tmp, folder, force=force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder
