"""The co-simulation master: an execution, a stepping algorithm and observers, composed.

:func:`simulate` runs a :class:`~cosim.system.System`:

1. :class:`cosim.execution.Execution` loads and instantiates the FMUs, sets the
   parameters, builds the routes and initializes (init bindings included);
2. :mod:`cosim.algorithms` steps the stages (Gauss-Seidel or Jacobi) with the
   communication step;
3. :mod:`cosim.observers` record (streamed to disk), check for divergence,
   draw the progress bar and call back.

Failures: an FMU status of Discard/Error/Fatal, a diverging value, a bad
description all raise a subclass of :class:`cosim.errors.CoSimError` /
:class:`cosim.errors.InputError`; a run error carries the data recorded up to
the last completed step (``exc.partial``).  An FMU that answers fmi2DoStep with
Discard and reports fmi2Terminated ends the run cleanly at that time: the
result has a ``note``.  SIGINT/SIGTERM during the stepping end the run with
:class:`cosim.errors.Interrupted` (exit 130) and its partial data, after the
FMUs are freed and their extracted files removed.
"""
from __future__ import annotations

import math
import signal
import threading
import time as _time
from pathlib import Path
from typing import Callable, Iterable, Sequence

from cosim.algorithms import Algorithm, Schedule, make_algorithm
from cosim.errors import CoSimError, InputError, Interrupted
from cosim.execution import DEFAULT_FMU_DIR, Execution, StopRequested, initialization_order, shared_pool  # noqa: F401
from cosim.observers import Callback, DivergenceGuard, Observer, PowerBondGuard, Progress, Recorder, default_names
from cosim.results import RunResult
from cosim.system import System

# Import the project's own packages before any FMU is loaded: an FMU puts its
# resources folder (with its copy of ``models``) on sys.path, and a package
# first imported from there would vanish with that folder when the FMU is freed.
import fmu_src.fmubase  # noqa: E402,F401  (imports every models/ and fmu_src/ module)

__all__ = ["simulate", "RunResult", "CoSimError", "initialization_order"]


class _Signals:
    """SIGINT/SIGTERM set a flag during the stepping instead of raising inside an FMU's code."""

    def __init__(self):
        self.hit: int = 0
        self._old: dict[int, object] = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    self._old[sig] = signal.signal(sig, self._handler)
                except (ValueError, OSError):  # pragma: no cover
                    pass
        return self

    def _handler(self, signum, frame) -> None:
        self.hit = signum

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _fixed_steps(t_end: float, dt: float) -> int:
    return max(1, math.ceil(t_end / dt - 1e-9))


def simulate(
    system: System,
    record: Iterable[str] | None = None,
    *,
    stop_time: float | None = None,
    step_size: float | None = None,
    record_every: int = 1,
    progress: bool | None = None,
    on_step: Callable[[float], None] | None = None,
    scheme: "str | Algorithm" = "gauss-seidel",
    observers: Sequence[Observer] = (),
    stream: Path | str | None = None,
    stream_flush_every: int = 512,
    divergence: bool = True,
    bounds: dict | None = None,
    fmu_dir: Path | None = DEFAULT_FMU_DIR,
    execution: Callable[..., Execution] | None = None,
    multirate: bool = True,
) -> RunResult:
    """Run ``system`` and return the recorded signals.

    ``scheme``: "gauss-seidel" (default: each component, in the order of
    ``system.components``, sees the outputs its predecessors produced in this
    step; a source, a component nothing is connected into, steps last, so every
    component sees its value at the step's start: cosim.algorithms), "jacobi"
    (every component sees the outputs of the previous communication point, as
    native engines such as ecos do) or an
    :class:`cosim.algorithms.Algorithm`.

    ``record``: "instance.variable" names; default every output of every
    instance.  ``record_every``: record every n-th step (and the last).
    ``stream``: keep the recorded data in this file (see
    :func:`cosim.observers.read_stream`); default a temporary file;
    ``stream_flush_every``: rows between writes (1: each completed step reaches the
    file at once, what an isolated run needs to keep its data through a crash).
    ``progress``: a progress bar on stderr (default: when stderr is a
    terminal).  ``divergence``: check connected and recorded values for
    non-finite values, the FMUs' declared bounds and ``bounds`` ("instance.variable" ->
    (min, max), physical limits of the system: DivergenceError).
    ``execution``: what owns the instances: default the process's
    :func:`cosim.execution.shared_pool` (extracted FMUs and reset instances reused across
    runs, bit-identical to fresh ones); :class:`cosim.execution.Execution` for fresh
    extraction and instances; a :class:`cosim.execution.Pool` of one's own; tests pass a
    class of mock slaves.  ``multirate``: step each component at its own step
    (``Component.step``, e.g. a controller at its ``sample_time``: same results, fewer
    steps; cosim.algorithms); False: every component at the system step.
    """
    import sys

    dt = _positive("step_size", step_size if step_size is not None else system.step_size)
    t_end = _positive("stop_time", stop_time if stop_time is not None else system.stop_time)
    alg = make_algorithm(scheme)
    recorder = Recorder(record, every=record_every, path=stream, flush_every=stream_flush_every)
    obs: list[Observer] = [recorder]
    bonds = PowerBondGuard()
    if divergence:
        obs += [DivergenceGuard(recorder, bounds=bounds), bonds]
    if progress is None:
        progress = sys.stderr.isatty()
    if progress:
        obs.append(Progress(t_end))
    if on_step is not None:
        obs.append(Callback(on_step))
    obs += list(observers)

    wall0 = _time.perf_counter()
    note = ""
    started = False
    k = 0
    t = 0.0
    if execution is None:
        execution = shared_pool()
    with execution(system, stop_time=t_end, fmu_dir=fmu_dir) as ex, _Signals() as sig:
        try:
            rates, rate_notes = ex.rates(dt, multirate)
            ex.initialize()
            if hasattr(alg, "want"):  # the step's reads serve the recorder too when it samples every step
                alg.want((recorder.requested if recorder.requested is not None else default_names(ex))
                         if record_every == 1 else ())
            if _takes_schedule(alg):
                alg.setup(ex.stages, Schedule(rates, dt, t_end))
            else:  # an algorithm of one's own with the earlier setup(stages): single-rate
                alg.setup(ex.stages)
                if any(m > 1 for m in rates):
                    rate_notes.append(f"{alg.name}: takes no schedule (setup(stages)): every component "
                                      f"stepped at the system step")
            for o in obs:
                if hasattr(alg, "fresh") and isinstance(o, (Recorder, DivergenceGuard)):
                    o.follow(alg)
                o.start(ex, 0.0)
            started = True
            startup = _time.perf_counter() - wall0
            if alg.adaptive:  # the algorithm chooses its steps (at most up to the stop time)
                while t < t_end * (1 - 1e-12):
                    t += alg.step(t, t_end - t)
                    k += 1
                    for o in obs:
                        o.step_done(t, k)
                    if sig.hit:
                        raise Interrupted(f"interrupted by signal {signal.Signals(sig.hit).name} at t = {t:.6g} s",
                                          time=t)
            else:
                n = _fixed_steps(t_end, dt)
                last = t_end - (n - 1) * dt
                h_last = dt if abs(last - dt) <= 1e-9 * dt else last
                step = alg.step
                for k in range(1, n + 1):
                    step(t, dt if k < n else h_last)
                    t = k * dt if k < n else t_end
                    for o in obs:
                        o.step_done(t, k)
                    if sig.hit:
                        raise Interrupted(f"interrupted by signal {signal.Signals(sig.hit).name} at t = {t:.6g} s",
                                          time=t)
        except StopRequested as sr:
            note = str(sr)
        except (CoSimError, Interrupted) as exc:
            if started:
                exc.partial = _result(system, recorder, ex, wall0, startup, alg, k, t, "", bonds)
            else:
                recorder.discard()
            raise
        except BaseException:
            recorder.discard()
            raise
        note = "; ".join(n for n in (getattr(alg, "note", ""), *rate_notes, note) if n)
        failed = None
        for o in obs:  # every observer finishes; a check failing at the end (the power bonds') then raises
            try:
                o.finish(t)
            except CoSimError as exc:
                failed = failed or exc
        if failed is not None:
            failed.partial = _result(system, recorder, ex, wall0, startup, alg, k, t, "", bonds)
            raise failed
        res = _result(system, recorder, ex, wall0, startup, alg, k, t, note, bonds)
        ex.terminate()
    return res


def _result(system, recorder, ex, wall0, startup, alg, k, t, note, bonds) -> RunResult:
    recorder.flush()
    times, data = recorder.result()
    return RunResult(system, times, data, _time.perf_counter() - wall0, ex.logs, steps=k,
                     rejected=getattr(alg, "rejected", 0), startup_time=startup, note=note, scheme=alg.name,
                     bonds=bonds.summary())


def _takes_schedule(alg: Algorithm) -> bool:
    import inspect

    try:
        params = inspect.signature(alg.setup).parameters
    except (TypeError, ValueError):  # pragma: no cover
        return True
    return len(params) >= 2 or any(p.kind == p.VAR_POSITIONAL for p in params.values())


def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number > 0, got {value!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise InputError(f"{name} must be finite and > 0, got {value!r}")
    return v
