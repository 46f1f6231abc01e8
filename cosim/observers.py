"""Observers of a run: recording, progress, divergence, callbacks.

An observer is told when the run starts (after initialization), after every
completed communication step and when the run ends::

    start(execution, t0)
    step_done(t, k)        t: time reached, k: number of completed steps
    finish(t)

:class:`Recorder` streams the recorded variables to a binary file as the run
goes (nothing is preallocated: a long run needs disk, not memory, and the data
up to the last completed step survive a crash of the process); the result's
arrays are a memory map of that file.  :class:`DivergenceGuard` checks every
connected Real value (and the recorded ones) for non-finite values and for the
bounds the FMUs declare (``min``/``max`` in modelDescription.xml).
"""
from __future__ import annotations

import ctypes
import json
import math
import os
import sys
import tempfile
import time as _time
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from cosim.errors import DivergenceError, InputError

#: stream file format: raw native float64 rows [t, values...]; columns in "<file>.json"
STREAM_FORMAT = "imhyd-stream-1"


class Observer:
    def start(self, ex, t0: float) -> None:
        pass

    def step_done(self, t: float, k: int) -> None:
        pass

    def finish(self, t: float) -> None:
        pass


# ----------------------------------------------------------------------------- recording
def default_names(ex) -> list[str]:
    """Every Real/Integer/Boolean output of every instance, in component order."""
    return [f"{c.name}.{v}" for c in ex.system.components for v, var in ex.slaves[c.name].vars.items()
            if var.causality == "output" and var.type in ("Real", "Integer", "Enumeration", "Boolean")]


class Recorder(Observer):
    """Records "instance.variable" values every ``every`` steps (and at the last step).

    ``path``: the stream file to keep (its column header goes to ``path + '.json'``);
    default: a temporary file, unlinked once mapped.  ``flush_every``: rows held
    in memory before they are written (1: every row reaches the file at once).
    """

    def __init__(self, names: Iterable[str] | None = None, *, every: int = 1, path: Path | str | None = None,
                 flush_every: int = 512):
        if int(every) != every or every < 1:
            raise InputError(f"record_every must be an integer >= 1, got {every!r}")
        self.requested = None if names is None else list(names)
        self.every = int(every)
        self.path = None if path is None else Path(path)
        self.flush_every = max(1, int(flush_every))
        self.names: list[str] = []
        self.rows = 0
        self._fh = None
        self._last_t = math.nan

    # -- observer
    def start(self, ex, t0: float) -> None:
        names = default_names(ex) if self.requested is None else self.requested
        groups: dict[tuple[str, str], list[tuple[int, int]]] = {}
        for col, name in enumerate(names):
            if not isinstance(name, str) or "." not in name:
                raise InputError(f"record name must be 'instance.variable', got {name!r}")
            iname, vname = name.split(".", 1)
            if iname not in ex.slaves:
                raise InputError(f"record {name!r}: unknown instance {iname!r}; known: {sorted(ex.slaves)}")
            var = ex.slaves[iname].var(vname)
            if var.type == "String":
                raise InputError(f"record {name!r}: a String cannot be recorded")
            fam = "Real" if var.type == "Real" else ("Boolean" if var.type == "Boolean" else "Integer")
            groups.setdefault((iname, fam), []).append((var.vr, col + 1))
        self.names = list(names)
        self._reads = []
        for (iname, fam), lst in groups.items():
            n = len(lst)
            sl = ex.slaves[iname]
            vrs = (ctypes.c_uint * n)(*[a for a, _ in lst])
            if fam == "Real":
                buf, get = (ctypes.c_double * n)(), sl.get_real
                view = np.frombuffer(buf, dtype=np.float64)
            else:
                buf, get = (ctypes.c_int * n)(), (sl.get_boolean if fam == "Boolean" else sl.get_integer)
                view = np.frombuffer(buf, dtype=np.intc)
            self._reads.append((get, vrs, n, buf, view, np.array([c for _, c in lst], dtype=np.intp)))
        self.width = 1 + len(self.names)
        self._chunk = np.empty((self.flush_every, self.width))
        self._i = 0
        if self.path is None:
            fd, tmp = tempfile.mkstemp(prefix=f"imhyd-stream-{os.getpid()}-", suffix=".bin")
            self._file = Path(tmp)
            self._temporary = True
            self._fh = os.fdopen(fd, "wb", buffering=0)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            Path(str(self.path) + ".json").write_text(json.dumps(
                {"format": STREAM_FORMAT, "columns": ["time"] + self.names}) + "\n")
            self._file = self.path
            self._temporary = False
            self._fh = open(self.path, "wb", buffering=0)
        self.sample(t0)

    def step_done(self, t: float, k: int) -> None:
        if k % self.every == 0:
            self.sample(t)

    def finish(self, t: float) -> None:
        if t != self._last_t:
            self.sample(t)
        self.flush()

    # -- data
    def sample(self, t: float) -> None:
        row = self._chunk[self._i]
        row[0] = t
        for get, vrs, n, buf, view, cols in self._reads:
            get(vrs, n, buf, t)
            row[cols] = view
        self.last_row = row
        self._last_t = t
        self._i += 1
        self.rows += 1
        if self._i == self.flush_every:
            self.flush()

    def flush(self) -> None:
        if self._fh is not None and self._i:
            self._fh.write(self._chunk[:self._i].tobytes())
            self._i = 0

    def close(self) -> None:
        self.flush()
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def result(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(time, {name: column}) of everything recorded so far; closes the stream."""
        self.close()
        t, data = _map(self._file, ["time"] + self.names)
        if self._temporary:
            try:
                os.unlink(self._file)  # the mapping stays valid
            except OSError:
                pass
        return t, data

    def discard(self) -> None:
        """Close and remove a temporary stream (a run that failed before it started)."""
        self.close()
        if getattr(self, "_temporary", False):
            try:
                os.unlink(self._file)
            except OSError:
                pass


def _map(path: Path, columns: Sequence[str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    width = len(columns)
    size = os.path.getsize(path)
    rows = size // (8 * width)
    if rows == 0:
        arr = np.empty((0, width))
    else:
        arr = np.memmap(path, dtype=np.float64, mode="r", shape=(rows, width))
    return arr[:, 0], {n: arr[:, i] for i, n in enumerate(columns) if i > 0}


def read_stream(path: Path | str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The (time, data) of a stream file written by a :class:`Recorder` with a ``path``
    (complete rows only: what a crashed run had written)."""
    path = Path(path)
    try:
        head = json.loads(Path(str(path) + ".json").read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a result stream ({exc})") from None
    if head.get("format") != STREAM_FORMAT:
        raise InputError(f"{path}: unknown stream format {head.get('format')!r}")
    return _map(path, head["columns"])


# ----------------------------------------------------------------------------- divergence
class DivergenceGuard(Observer):
    """Fails the run when a connected Real value (or a recorded one) is non-finite or
    outside the [min, max] its FMU declares.  ``check_every``: steps between checks."""

    def __init__(self, recorder: Recorder | None = None, *, check_every: int = 1,
                 bounds: dict[str, tuple[float, float]] | None = None):
        """``bounds``: physical bounds "instance.variable" -> (min, max) beyond the FMUs' declared
        ones (e.g. the piston within its stroke, from the machine file: cosim.runs)."""
        self.recorder = recorder
        self.check_every = max(1, int(check_every))
        self.extra = dict(bounds or {})

    def _bounds(self, ex, names):
        lo, hi = ex.bounds(names)
        for i, n in enumerate(names):
            if n in self.extra:
                a, b = self.extra[n]
                lo[i], hi[i] = max(lo[i], a), min(hi[i], b)
        return np.array(lo), np.array(hi)

    def start(self, ex, t0: float) -> None:
        self._view = np.frombuffer(ex.real_buffer, dtype=np.float64)[:len(ex.real_names)]
        self._names = list(ex.real_names)
        self._lo, self._hi = self._bounds(ex, self._names)
        self._rec = None
        if self.recorder is not None:
            real = [(i + 1, n) for i, n in enumerate(self.recorder.names)
                    if ex.slaves[n.split(".", 1)[0]].var(n.split(".", 1)[1]).type == "Real"]
            if real:
                cols = np.array([c for c, _ in real], dtype=np.intp)
                rlo, rhi = self._bounds(ex, [n for _, n in real])
                self._rec = (cols, [n for _, n in real], rlo, rhi)
        self._rows_seen = 0

    def step_done(self, t: float, k: int) -> None:
        if k % self.check_every:
            return
        v = self._view
        if not (np.isfinite(v).all() and (v >= self._lo).all() and (v <= self._hi).all()):
            self._fail(t, v, self._names, self._lo, self._hi)
        rec = self.recorder
        if self._rec is not None and rec.rows != self._rows_seen:
            self._rows_seen = rec.rows
            cols, names, lo, hi = self._rec
            rv = rec.last_row[cols]
            if not (np.isfinite(rv).all() and (rv >= lo).all() and (rv <= hi).all()):
                self._fail(t, rv, names, lo, hi)

    @staticmethod
    def _fail(t: float, v: np.ndarray, names: Sequence[str], lo: np.ndarray, hi: np.ndarray) -> None:
        bad = ~np.isfinite(v) | (v < lo) | (v > hi)
        i = int(np.nonzero(bad)[0][0])
        val = float(v[i])
        if not math.isfinite(val):
            why = "is not finite"
        else:
            why = f"is outside its physical or declared range [{lo[i]:.6g}, {hi[i]:.6g}]"
        more = int(np.count_nonzero(bad)) - 1
        extra = f" (and {more} more value(s))" if more > 0 else ""
        raise DivergenceError(f"diverged at t = {t:.6g} s: {names[i]} = {val:.6g} {why}{extra}",
                              time=t, variable=names[i], value=val)


# ----------------------------------------------------------------------------- progress, callbacks
class Progress(Observer):
    """A progress bar on stderr (2 % resolution) with elapsed time and an estimate of the rest."""

    def __init__(self, stop_time: float, width: int = 30, stream=None):
        self.stop_time = stop_time
        self.width = width
        self.stream = stream if stream is not None else sys.stderr

    def start(self, ex, t0: float) -> None:
        self._t0 = _time.perf_counter()
        self._next = 0.0

    def step_done(self, t: float, k: int) -> None:
        frac = min(1.0, t / self.stop_time)
        if frac >= self._next:
            self._draw(frac)
            self._next = frac + 0.02

    def finish(self, t: float) -> None:
        if self._next <= 1.0:
            self._draw(min(1.0, t / self.stop_time), end=True)

    def _draw(self, frac: float, end: bool = False) -> None:
        done = int(frac * self.width)
        el = _time.perf_counter() - self._t0
        eta = el / frac - el if frac > 0 else 0.0
        self.stream.write(f"\r[{'#' * done}{'.' * (self.width - done)}] {100 * frac:5.1f}%  {el:6.1f} s, "
                          f"eta {eta:5.1f} s")
        if frac >= 1.0 or end:
            self.stream.write("\n")
            self._next = 2.0
        self.stream.flush()


class Callback(Observer):
    """Calls ``fn(t)`` after every step."""

    def __init__(self, fn: Callable[[float], None]):
        self.fn = fn

    def step_done(self, t: float, k: int) -> None:
        self.fn(t)
