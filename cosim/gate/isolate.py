"""Each co-simulation of the gate in its own process.

:func:`run_isolated` starts ``python -m cosim.gate.isolate SPEC.json`` in a new
process group with its own temporary folder, waits for it with a wall-clock
limit and answers a :class:`RunOutcome` whatever happened:

========== ===========================================================================
status     meaning
========== ===========================================================================
ok         the run finished (an FMU's request to stop early is ok, with a note)
failed     an FMU returned Discard/Error/Fatal, or could not be instantiated
diverged   a value became non-finite or left the FMU's declared range
crashed    the process died (a signal, e.g. SIGSEGV inside the FMU, or an abort)
timeout    no answer within the wall-clock limit (the process group is killed)
contract   the controller FMU violates the controller contract
missing    an FMU file is missing or unreadable
input      the scenario/system/parameters are bad
========== ===========================================================================

The worker streams every completed communication step to ``stream.bin``
(:class:`cosim.observers.Recorder`, one row at a time), so the data up to the
last completed step survive a crash; the time of that row is the "at t = ..."
of the report.  The worker's temporary files (extracted FMUs) live in a folder
that the parent removes afterwards: nothing survives a crash or a kill.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time as _time
from dataclasses import asdict, dataclass, field
from pathlib import Path

STATUS_OK = "ok"
UNUSABLE = ("failed", "diverged", "crashed", "timeout", "contract", "missing", "input")


@dataclass
class RunSpec:
    label: str  #: e.g. "crowd_air / vendor.fmu"
    source: str  #: scenario name or .ssp/.ssd path
    controller: str | None
    folder: str  #: the run's result folder (written by the parent)
    params: dict = field(default_factory=dict)
    stop_time: float | None = None
    fmu_dir: str | None = None


@dataclass
class RunOutcome:
    spec: RunSpec
    status: str
    message: str = ""
    metrics: dict = field(default_factory=dict)
    time: object = None  #: np.ndarray of the recorded times (possibly partial)
    data: dict = field(default_factory=dict)  #: recorded signals (possibly partial)
    wall_time: float = 0.0
    t_reached: float = math.nan  #: time of the last completed step
    note: str = ""
    notes: list = field(default_factory=list)  #: worker's notes (e.g. absent contract parameters)

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK


def _kind_of(exc: BaseException) -> str:
    from cosim.errors import ContractError, DivergenceError, FMIError, InputError, MissingFMUError, ParameterRefused

    if isinstance(exc, ContractError):
        return "contract"
    if isinstance(exc, DivergenceError):
        return "diverged"
    if isinstance(exc, ParameterRefused):  # an FMU refused the run's parameters: bad input
        return "input"
    if isinstance(exc, FMIError):
        return "failed"
    if isinstance(exc, MissingFMUError):
        return "missing"
    if isinstance(exc, InputError):
        return "input"
    return "failed"


# ----------------------------------------------------------------------------- worker side
def worker(spec_path: str) -> int:
    """The child process: run the spec, stream the data, write status.json."""
    work = Path(spec_path).parent
    spec = RunSpec(**json.loads(Path(spec_path).read_text()))
    status = {"status": "failed", "message": "", "metrics": {}, "note": "", "notes": []}
    t0 = _time.perf_counter()
    try:
        from cosim.runs import run
        from cosim.execution import DEFAULT_FMU_DIR

        r = run(spec.source, controller=spec.controller, params=spec.params or None, stop_time=spec.stop_time,
                progress=False, fmu_dir=Path(spec.fmu_dir) if spec.fmu_dir else DEFAULT_FMU_DIR,
                stream=work / "stream.bin", stream_flush_every=1)
        status.update(status="ok", metrics=r.metrics, note=r.result.note,
                      notes=list(getattr(r, "notes", []) or []))
    except Exception as exc:  # noqa: BLE001 - reported, never raised
        status.update(status=_kind_of(exc), message=str(exc))
        t = getattr(exc, "time", None)
        if t is not None:
            status["time"] = t
    status["wall_time"] = _time.perf_counter() - t0
    _write_json(work / "status.json", status)
    return 0


def _write_json(path: Path, obj) -> None:
    from cosim.results import _jsonable

    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_jsonable(obj), indent=1, sort_keys=True, default=str))
    os.replace(tmp, path)


# ----------------------------------------------------------------------------- parent side
def run_isolated(spec: RunSpec, *, timeout: float = 600.0, scratch: Path | None = None) -> RunOutcome:
    """Run ``spec`` in its own process; never raises for what happens inside the run."""
    from cosim.observers import read_stream

    base = Path(tempfile.mkdtemp(prefix="imhyd-gate-", dir=scratch))
    work = base / "work"
    tmp = base / "tmp"
    work.mkdir()
    tmp.mkdir()
    spec_path = work / "spec.json"
    spec_path.write_text(json.dumps(asdict(spec)))
    t0 = _time.perf_counter()
    try:
        rc, timed_out = run_child("cosim.gate.isolate", spec_path, tmp, work / "worker.log", timeout)
        wall = _time.perf_counter() - t0
        times, data = None, {}
        if (work / "stream.bin").is_file():
            try:
                times, data = read_stream(work / "stream.bin")
                times = times.copy()
                data = {k: v.copy() for k, v in data.items()}
            except Exception:  # noqa: BLE001 - an unreadable stream is "no data"
                times, data = None, {}
        t_reached = float(times[-1]) if times is not None and len(times) else math.nan
        at = f" at t = {t_reached:.4g} s" if math.isfinite(t_reached) else " before the first step"
        status_file = work / "status.json"
        if timed_out:
            out = RunOutcome(spec, "timeout", f"no answer for {timeout:g} s (last completed step{at})")
        elif rc < 0:
            out = RunOutcome(spec, "crashed", f"crashed with {signal_name(rc)}{at}")
        elif not status_file.is_file():
            tail = (work / "worker.log").read_bytes()[-600:].decode("utf-8", "replace").strip()
            out = RunOutcome(spec, "crashed", f"the run ended with exit code {rc}{at} without a result"
                             + (f": {tail.splitlines()[-1]}" if tail else ""))
        else:
            st = json.loads(status_file.read_text())
            msg = st.get("message", "")
            out = RunOutcome(spec, st["status"], msg, st.get("metrics", {}), note=st.get("note", ""),
                             notes=st.get("notes", []))
        out.time, out.data, out.wall_time, out.t_reached = times, data, wall, t_reached
        return out
    finally:
        shutil.rmtree(base, ignore_errors=True)


def run_child(module: str, spec_path: Path, tmpdir: Path, log_path: Path, timeout: float) -> tuple[int, bool]:
    """``python -m module spec_path`` in a new process group with TMPDIR=tmpdir and this project on
    its path, output to ``log_path``; killed (the whole group) after ``timeout`` [s].
    Returns (exit code, negative for a signal; timed out).  Shared by the gate's runs and the
    smoke runs of check-controller."""
    env = dict(os.environ, TMPDIR=str(tmpdir), PYTHONUNBUFFERED="1")
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([sys.executable, "-m", module, str(spec_path)], stdin=subprocess.DEVNULL,
                                stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        try:
            return proc.wait(timeout=timeout), False
        except subprocess.TimeoutExpired:
            _kill_group(proc)
            return proc.wait(), True


def signal_name(rc: int) -> str:
    """"SIGSEGV" for an exit code -11 (a process killed by a signal)."""
    try:
        return signal.Signals(-rc).name
    except ValueError:
        return f"signal {-rc}"


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        try:
            proc.kill()
        except ProcessLookupError:
            pass


if __name__ == "__main__":
    raise SystemExit(worker(sys.argv[1]))
