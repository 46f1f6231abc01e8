"""Result folders: one run writes one folder, atomically.

Layout (a contract users rely on; see docs/results.md)::

    <run>/
      SystemStructure.ssd   the system description used (SSP 1.0)
      results.csv           time + every recorded variable, columns "instance.variable"
      metrics.json          scalar metrics, their units and the run's provenance (format version 2)
      *.png                 plots (optional)

The folder is first written under a temporary name beside the target and then
renamed, so a failed or interrupted run never leaves a folder that looks complete.
"""
from __future__ import annotations

import csv
import functools
import hashlib
import json
import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from cosim.fileio import apply_umask, umask as _umask  # noqa: F401  (re-exported: cosim.results.apply_umask)

import numpy as np

from cosim.errors import InputError
from cosim.system import System, ssp

#: metrics.json: 2 adds "units" and "provenance" (docs/results.md); :func:`read_metrics` reads 1 and 2
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)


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
    #: where the run came from (:func:`provenance`), taken while its FMU files exist; None: at write time
    provenance: dict | None = None
    #: the energy each power bond's coupling created (cosim.observers.PowerBondGuard.summary)
    bonds: list = field(default_factory=list)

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


# ----------------------------------------------------------------------------- provenance
#: file digests by (resolved path, size, mtime in ns): a sweep or the family test records the same
#: FMU files in every one of thousands of runs
_DIGESTS: dict[tuple[str, int, int], str] = {}


def sha256_of(path: Path | str) -> str | None:
    """Hex SHA-256 of a file's bytes; None when it cannot be read (the record says so, the run stands).
    Kept per process for a file whose size and modification time have not changed."""
    try:
        st = os.stat(path)
        key = (str(Path(path).resolve()), st.st_size, st.st_mtime_ns)
        if key in _DIGESTS:
            return _DIGESTS[key]
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    if len(_DIGESTS) >= 256:
        _DIGESTS.clear()
    _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def machine_file(name: str) -> Path | None:
    """The file a component's ``machine`` parameter names, found as :func:`models.machines.load_machine`
    finds it (a bare name in the package's machine folder, else a path); None when there is none."""
    from models.machines import machine_path

    p = machine_path(name)
    return p.resolve() if p is not None and p.is_file() else None


def project_version() -> dict:
    """{"name", "version"} of the installed project and, in a git checkout, "git" (`git describe
    --always --dirty`; absent elsewhere or when git is not there).  Taken once per process (a git
    subprocess costs ~6 ms, every run records it): the code a process runs is the code it imported."""
    return dict(_project_version())


@functools.lru_cache(maxsize=1)
def _project_version() -> dict:
    from importlib import metadata

    out = {"name": "imhydraulics"}
    try:
        out["version"] = metadata.version("imhydraulics")
    except metadata.PackageNotFoundError:
        out["version"] = None
    root = Path(__file__).resolve().parents[1]
    if (root / ".git").exists():
        try:  # --no-optional-locks: reading the state must not take the index lock of a working checkout
            r = subprocess.run(["git", "--no-optional-locks", "-C", str(root), "describe", "--always", "--dirty"],
                               capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.SubprocessError):
            r = None
        if r is not None and r.returncode == 0 and r.stdout.strip():
            out["git"] = r.stdout.strip()
    return out


def provenance(system: System, *, scheme: str | None = None, step_size: float | None = None,
               stop_time: float | None = None, multirate: bool | None = None, controller: str | None = None,
               source: dict | None = None) -> dict:
    """What a run is made of, for metrics.json (docs/results.md): every FMU by instance (file name,
    sha256), the controller(s) (kind or FMU path, sha256), the machine files the components'
    ``machine`` parameters name (each hashed once), the project version and how the run was
    stepped.  Called while the FMU files exist (an .ssp's are extracted only for the run).
    ``controller``: the kind asked for (else found from the FMU's file name)."""
    from cosim.scenarios import CONTROLLER_FMUS, PRIMARY_KIND as kinds

    hashes: dict[Path, str | None] = {}

    def digest(p: Path) -> str | None:
        p = Path(p).resolve()
        if p not in hashes:
            hashes[p] = sha256_of(p)
        return hashes[p]

    fmus, controllers, machines = {}, {}, {}
    for c in system.components:
        fmu = Path(c.fmu)
        fmus[c.name] = {"file": fmu.name, "sha256": digest(fmu)}
        if c.name == "controller" or fmu.stem in kinds:
            asked = controller if c.name == "controller" and controller in CONTROLLER_FMUS else None
            kind = asked or (kinds.get(fmu.stem) if fmu.stem in kinds else None)
            controllers[c.name] = {"kind": kind, "fmu": str(fmu), "sha256": fmus[c.name]["sha256"]}
        name = c.parameters.get("machine")
        if isinstance(name, str) and name.strip():
            path = machine_file(name)
            key = str(path) if path is not None else name
            entry = machines.setdefault(key, {"name": name, "file": None if path is None else str(path),
                                              "sha256": None if path is None else digest(path), "used_by": []})
            entry["used_by"].append(c.name)
    out = {
        "project": project_version(),
        "fmus": fmus,
        "controllers": controllers,
        "machines": list(machines.values()),
        "run": {"scheme": scheme, "step_size": system.step_size if step_size is None else step_size,
                "stop_time": system.stop_time if stop_time is None else stop_time, "multirate": multirate},
    }
    if source:
        out["source"] = source
    return out


def metric_units(metrics: dict) -> dict[str, str | None]:
    """metrics.json's "units": each metric's unit (:data:`cosim.metrics.UNITS`); None for a metric of
    one's own that the table does not know."""
    from cosim.metrics import unit_of

    return {k: unit_of(k) for k in metrics}


def read_metrics(path: Path | str) -> dict:
    """A metrics.json of format 1 or 2 as format 2: "units" and "provenance" are ``{}`` in a format-1
    file (it had neither).  InputError for a file that is not one, or of a newer format."""
    path = Path(path)
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{str(path)!r}: not a readable metrics.json ({exc})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("metrics"), dict):
        raise InputError(f"{str(path)!r}: not a metrics.json (no \"metrics\" object)")
    version = meta.get("format_version")
    if version not in READABLE_VERSIONS:
        raise InputError(f"{str(path)!r}: metrics.json format_version {version!r}; this version reads "
                         f"{list(READABLE_VERSIONS)}")
    meta = dict(meta)
    meta.setdefault("units", {})
    meta.setdefault("provenance", {})
    return meta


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
    apply_umask(tmp)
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
            "units": metric_units(metrics),
            "provenance": result.provenance if result.provenance is not None
            else provenance(result.system, scheme=result.scheme),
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
