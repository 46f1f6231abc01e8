"""The sweep driver: a folder, a Dask cluster, one task per missing point, one row per point.

    from cosim.sweep import load_sweep, run_sweep
    res = run_sweep(load_sweep("table61"), Path("results/t61"), workers=2)
    res.exit_code, res.counts        # 0 when every point is ok, 4 when any is not

The cluster: a ``dask.distributed.LocalCluster`` of ``workers`` processes with one thread
each (no set-up), or the scheduler at ``scheduler`` (``tcp://host:8786``: any Dask cluster,
dask-jobqueue, Kubernetes; docs/sweeps.md), or a ``client`` of one's own.  A worker that
dies (killed, out of memory, a crash inside an FMU) takes its running point with it; the
scheduler runs that point again on another worker, up to :data:`ALLOWED_FAILURES` deaths
of the point (then it is recorded ``crashed``, or ``timeout`` when the point's watchdog
ended the worker).  The driver alone writes the table (cosim.sweep.table), one row per
point when its future finishes: every point is in it exactly once.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import shutil
import signal
import sys
import threading
import time as _time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import EXIT_OK, EXIT_UNUSABLE, InputError, Interrupted
from cosim.sweep.spec import Point, Sweep
from cosim.sweep.table import Table, atomic_write, write_csv

__all__ = ["run_sweep", "SweepResult", "require_dask", "ALLOWED_FAILURES", "FORMAT", "tasks"]

FORMAT = "imhyd-sweep-1"
#: deaths of a worker while running one point before the point is recorded as crashed
#: (dask's distributed.scheduler.allowed-failures; one death is re-run: a killed worker)
ALLOWED_FAILURES = 1
MANIFEST = "manifest.json"


def require_dask():
    """dask.distributed, or an InputError (exit 2) naming the missing package and the install line."""
    try:
        import dask  # noqa: F401
        import distributed
    except ImportError as exc:
        raise InputError(f"the sweep command needs the package {exc.name or 'distributed'!r} (dask.distributed), "
                         f"which is not installed: pip install 'imhydraulics[sweep]'  "
                         f"(or pip install \"dask[distributed]\")") from None
    return distributed


@dataclass
class SweepResult:
    folder: Path
    total: int
    ran: int  #: points run by this call
    skipped: int  #: points already in the table (--resume)
    counts: dict = field(default_factory=dict)  #: status -> number of rows
    wall_time: float = 0.0
    dashboard: str = ""
    workers: int = 0
    point_time: float = math.nan  #: mean wall time of the points of this call [s]

    @property
    def exit_code(self) -> int:
        return EXIT_OK if set(self.counts) <= {"ok"} else EXIT_UNUSABLE


# ----------------------------------------------------------------------------- folder
def _prepare(sw: Sweep, out: Path, resume: bool, force: bool) -> None:
    digest = sw.digest()
    manifest = out / MANIFEST
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {str(out)!r} is a file, not a folder")
    if resume and manifest.is_file():
        try:
            old = json.loads(manifest.read_text())
        except ValueError:
            raise InputError(f"--resume: {str(manifest)!r} is not readable; start over with --force") from None
        if old.get("format") != FORMAT or old.get("digest") != digest:
            raise InputError(f"--resume: the sweep in {str(out)!r} ({old.get('name')!r}, {old.get('points')} points) "
                             f"is not this sweep file's ({sw.name!r}, {len(sw.points())} points): the base, the "
                             f"settings or the points changed; give a new --out, or --force to start over")
        return
    if out.is_dir() and any(out.iterdir()):
        if resume:
            raise InputError(f"--resume: {str(out)!r} holds no sweep ({MANIFEST} missing); give --force to "
                             f"start over there")
        if not force:
            raise InputError(f"--out {str(out)!r} exists and is not empty: give --resume to run the points that "
                             f"are missing there, or --force to start over")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    pts = sw.points()
    if sw.path is not None:
        shutil.copyfile(sw.path, out / "sweep.toml")
    atomic_write(out / "plan.json", json.dumps([{"point": p.index, "id": p.id, "params": p.params} for p in pts],
                                               indent=0) + "\n")
    atomic_write(manifest, json.dumps({"format": FORMAT, "name": sw.name, "base": sw.base, "digest": digest,
                                       "points": len(pts), "parameters": sw.varied,
                                       "created": _now()}, indent=1) + "\n")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def tasks(sw: Sweep, points: list[Point], attempts_dir: Path | None = None) -> list[dict]:
    """The task dicts of ``points`` (what :func:`cosim.sweep.point.execute` takes)."""
    fixed = dict(sw.fixed)
    for k in ("stop_time", "step_size"):
        if getattr(sw, k) is not None and k not in sw.varied and k not in fixed:
            fixed[k] = getattr(sw, k)
    units = {k: (p.unit, p.scale) for k, p in sw.params.items() if p.target == "machine"}
    return [{"index": p.index, "id": p.id, "params": p.params, "fixed": fixed, "units": units,
             "base": sw.base, "controller": sw.controller, "fmu_dir": str(Path(sw.fmu_dir).resolve()),
             "timeout": sw.timeout, "isolation": sw.isolation, "machine_scope": sw.machine_scope, "metrics": list(sw.metrics) if sw.metrics else None,
             "attempts_dir": str(attempts_dir) if attempts_dir else None, "step_size": sw.step_size}
            for p in points]


# ----------------------------------------------------------------------------- progress
class _Bar:
    def __init__(self, total: int, enabled: bool | None, stream=None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.enabled = self.tty if enabled is None else enabled
        self.total, self.t0, self._last = total, _time.perf_counter(), -1.0

    def update(self, done: int, counts: dict, final: bool = False) -> None:
        if not self.enabled or self.total == 0:
            return
        el = _time.perf_counter() - self.t0
        frac = done / self.total
        if not self.tty and not final and frac - self._last < 0.1:
            return
        self._last = frac
        n = int(30 * frac)
        eta = el / frac - el if frac > 0 else math.nan
        bad = sum(v for k, v in counts.items() if k != "ok")
        line = (f"[{'#' * n}{'.' * (30 - n)}] {done}/{self.total} points, {bad} not ok, {el:6.1f} s"
                + (f", eta {eta:5.0f} s" if math.isfinite(eta) and not final else ""))
        self.stream.write(("\r" if self.tty else "") + line + ("\n" if final or not self.tty else ""))
        self.stream.flush()


# ----------------------------------------------------------------------------- the run
def _cluster(distributed, workers: int | None, scheduler: str | None):
    import logging

    import dask

    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout="20s")
        except Exception as exc:  # noqa: BLE001 - an unreachable address is bad input
            raise InputError(f"--scheduler {scheduler!r}: cannot connect ({type(exc).__name__}: {exc})") from None
        return client, None
    n = workers or os.cpu_count() or 1
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                          "distributed.worker.daemon": False}):
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           silence_logs=logging.ERROR, dashboard_address=":8787")
        return distributed.Client(cluster), cluster


def _dashboard(client) -> str:
    import importlib.util

    if importlib.util.find_spec("bokeh") is None:
        return ""
    try:
        return client.dashboard_link or ""
    except Exception:  # noqa: BLE001
        return ""


def _row_of(point: Point, raw: dict | None, status: str = "", reason: str = "", attempts: int | None = None) -> dict:
    row = {"point": point.index, "id": point.id, "params": point.params, "status": status or "failed",
           "reason": reason, "metrics": {}, "wall_time": None, "sim_wall_time": None, "attempts": attempts}
    if raw:
        row.update({k: raw.get(k) for k in ("status", "reason", "metrics", "wall_time", "sim_wall_time", "host",
                                            "pid")})
    row["finished"] = _now()
    return row


def _attempts(d: Path | None, pid: str, kind: str = "start") -> int | None:
    if d is None or not d.is_dir():
        return None
    return sum(1 for _ in d.glob(f"{pid}.*.{kind}"))


def run_sweep(sw: Sweep, out: Path | str, *, workers: int | None = None, scheduler: str | None = None,
              client=None, resume: bool = False, force: bool = False, progress: bool | None = None,
              warm: bool = True, log=None, on_row=None) -> SweepResult:
    """Run the points of ``sw`` that ``out`` has no row for; the folder holds the table
    (results.jsonl, results.csv), the plan, the manifest and the plots.  ``on_row(row, result)``
    is called after each row is written (tests, progress of one's own).  Ctrl-C / SIGTERM:
    :class:`cosim.errors.Interrupted` after the rows so far are written (``--resume`` goes on)."""
    distributed = require_dask()
    log = log or (lambda s: print(s, file=sys.stderr))
    out = Path(out)
    _prepare(sw, out, resume, force)
    attempts_dir = out / ".attempts"
    attempts_dir.mkdir(exist_ok=True)
    points = sw.points()
    t_start = _time.perf_counter()
    with Table(out) as table:
        todo = [p for p in points if p.id not in table.rows]
        res = SweepResult(out, len(points), 0, len(points) - len(todo))
        if res.skipped:
            log(f"resume: {res.skipped} of {len(points)} points already in {out / 'results.jsonl'}; "
                f"running the other {len(todo)}")
        if todo:
            _run(distributed, sw, todo, table, res, attempts_dir, workers, scheduler, client, progress, warm, log,
                 on_row)
        rows = [table.rows[p.id] for p in points if p.id in table.rows]
    write_csv(out / "results.csv", rows, sw.varied)
    for r in rows:
        res.counts[r["status"]] = res.counts.get(r["status"], 0) + 1
    if sw.plots and rows:
        from cosim.sweep.plots import write_plots

        write_plots(out, sw, rows)
    res.wall_time = _time.perf_counter() - t_start
    atomic_write(out / "summary.json", json.dumps({"format": FORMAT, "name": sw.name, "points": len(points),
                                                   "counts": res.counts, "ran": res.ran, "skipped": res.skipped,
                                                   "wall_time_s": res.wall_time, "workers": res.workers,
                                                   "point_time_s": None if math.isnan(res.point_time)
                                                   else res.point_time}, indent=1) + "\n")
    return res


def _run(distributed, sw, todo, table, res, attempts_dir, workers, scheduler, client, progress, warm, log,
         on_row) -> None:
    own = client is None
    cluster = None
    if own:
        client, cluster = _cluster(distributed, workers, scheduler)
    futures: dict = {}
    old_term = None
    if threading.current_thread() is threading.main_thread():
        def _term(signum, frame):
            raise KeyboardInterrupt

        old_term = signal.signal(signal.SIGTERM, _term)
    try:
        info = client.scheduler_info()
        res.workers = len(info.get("workers", {}))
        res.dashboard = _dashboard(client)
        log(f"sweep {sw.name!r}: {len(todo)} points on {res.workers} Dask worker(s) "
            f"({'scheduler ' + scheduler if scheduler else 'LocalCluster' if cluster else 'client'}); dashboard: "
            + (res.dashboard or "not available (pip install bokeh to get it)"))
        all_tasks = tasks(sw, todo, attempts_dir)
        from cosim.sweep import point as point_mod

        if warm:
            t0 = _time.perf_counter()
            try:
                client.run(point_mod.warm, all_tasks[0])
            except Exception:  # noqa: BLE001 - warming is an optimisation
                pass
            log(f"workers ready in {_time.perf_counter() - t0:.1f} s (modules, kernels, FMUs loaded)")
        token = uuid.uuid4().hex[:8]
        by_key = {}
        for p, task in zip(todo, all_tasks):
            f = client.submit(point_mod.execute, task, key=f"sweep-{token}-{p.index}-{p.id}", pure=False)
            futures[f.key] = f
            by_key[f.key] = p
        bar = _Bar(len(todo), progress)
        counts: dict = {}
        last_csv, csv_every = _time.perf_counter(), 2.0
        times = []
        for f in distributed.as_completed(list(futures.values())):
            p = by_key[f.key]
            try:
                raw = f.result()
                row = _row_of(p, raw, attempts=_attempts(attempts_dir, p.id))
            except distributed.KilledWorker:
                n = _attempts(attempts_dir, p.id)
                if _attempts(attempts_dir, p.id, "hung"):
                    row = _row_of(p, None, "timeout", f"stuck inside an FMU call past the timeout of {sw.timeout:g} s "
                                  f"+ grace: the worker process was ended", n)
                else:
                    row = _row_of(p, None, "crashed", f"the worker process died {ALLOWED_FAILURES + 1} times "
                                  f"running this point (a crash inside an FMU, or a kill)", n)
            except Exception as exc:  # noqa: BLE001 - a task error is the point's failure
                row = _row_of(p, None, "failed", f"{type(exc).__name__}: {exc}", _attempts(attempts_dir, p.id))
            futures.pop(f.key, None)
            f.release()
            if table.add(row):
                res.ran += 1
                counts[row["status"]] = counts.get(row["status"], 0) + 1
                if row.get("wall_time") is not None:
                    times.append(row["wall_time"])
                if on_row is not None:
                    on_row(row, res)
            bar.update(res.ran, counts)
            if _time.perf_counter() - last_csv > csv_every:  # a checkpoint: <= 10 % of the driver's time
                t_csv = _time.perf_counter()
                write_csv(table.csv, list(table.rows.values()), sw.varied)
                last_csv = _time.perf_counter()
                csv_every = max(2.0, 10.0 * (last_csv - t_csv))
        bar.update(res.ran, counts, final=True)
        res.point_time = sum(times) / len(times) if times else math.nan
    except KeyboardInterrupt:
        done = len(table.rows)
        write_csv(table.csv, list(table.rows.values()), sw.varied)
        raise Interrupted(f"interrupted: {done} of {res.total} points are in {table.jsonl}; run the same command "
                          f"with --resume for the other {res.total - done}") from None
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if futures:
            try:
                client.cancel(list(futures.values()))
            except Exception:  # noqa: BLE001
                pass
        if own:
            try:
                client.close()
            finally:
                if cluster is not None:
                    cluster.close()
