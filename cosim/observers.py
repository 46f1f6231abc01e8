"""Observers of a run: recording, progress, divergence, callbacks.

An observer is told when the run starts (after initialization), after every
completed communication step and when the run ends::

    start(execution, t0)
    step_done(t, k)        t: time reached, k: number of completed steps
    finish(t)

:class:`Recorder` streams the recorded variables to a binary file as the run
goes (one preallocated block of ``flush_every`` rows, written when full: a long
run needs disk, not memory, and the data up to the last written row survive a
crash of the process); the result's arrays are a memory map of that file.
:class:`DivergenceGuard` checks every connected Real value (and the recorded
ones) for non-finite values and for the bounds the FMUs declare (``min``/``max``
in modelDescription.xml).  Both follow the stepping algorithm (``follow``, set by
the master) so that a step's values are read once (cosim.algorithms, "Speed").
:class:`PowerBondGuard` checks the energy each coupling of two FMUs that publish
their port work creates.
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

    A sample reads every recorded value into one preallocated row (``stage``: the Real
    values first, then the Integer/Boolean ones, by instance), through one compiled call
    sequence per pattern of the algorithm (:class:`cosim.execution.CallCode`).  With the
    algorithm it follows (:meth:`follow`, what the master does) a sample does not read
    again what the step has already read: a value whose route buffer holds the source's
    value of the end of the step is copied from there (``algorithm.fresh``), and an
    instance that did not step (multirate; when every step is recorded) keeps its values.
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
        self.algorithm = None
        self._fh = None
        self._last_t = math.nan

    def follow(self, algorithm) -> None:
        """Use the ``fresh``/``stepped``/``last`` of a set-up stepping algorithm (cosim.algorithms)."""
        self.algorithm = algorithm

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
        # stage positions: Real groups first (contiguous: what the divergence guard checks)
        order = sorted(groups, key=lambda g: g[1] != "Real")
        n_vals = len(self.names)
        self.stage = (ctypes.c_double * (1 + n_vals))()  # [t, values...]: one row
        self._stage_np = np.frombuffer(self.stage, dtype=np.float64)
        self._groups = []
        perm = [0] * (n_vals + 1)
        pos = 0
        for iname, fam in order:
            lst = groups[(iname, fam)]
            n = len(lst)
            vrs = (ctypes.c_uint * n)(*[a for a, _ in lst])
            if fam == "Real":
                buf = (ctypes.c_double * n).from_buffer(self.stage, 8 * (1 + pos))
            else:
                buf = (ctypes.c_int * n)()
            for j, (_, col) in enumerate(lst):
                perm[col] = 1 + pos + j
            self._groups.append((ex.slaves[iname], fam, vrs, n, buf, pos))
            pos += n
        self.n_real = sum(n for _, fam, _, n, _, _ in self._groups if fam == "Real")
        #: the recorded Real values of the last sample (a view of ``stage``) and their names
        self.real_view = self._stage_np[1:1 + self.n_real]
        self.real_names = [None] * self.n_real
        for col, name in enumerate(self.names):
            if perm[col + 1] - 1 < self.n_real:
                self.real_names[perm[col + 1] - 1] = name
        self._perm = np.array(perm, dtype=np.intp)  # requested column -> stage column (+1)
        self._full = self._compile(None)
        self._plans: list = []
        self.width = 1 + len(self.names)
        self._chunk = np.empty((self.flush_every, self.width))
        self._base = self._chunk.ctypes.data
        self._rb = 8 * self.width
        self._saddr = ctypes.addressof(self.stage)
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

    def _compile(self, m_id: int | None):
        """The reads of one sample after a step of pattern ``m_id`` (None: read everything)."""
        from cosim.execution import CallCode

        alg = self.algorithm
        fresh = alg.fresh[m_id] if m_id is not None else {}
        stepped = alg.stepped[m_id] if m_id is not None and self.every == 1 else None
        code = CallCode()
        S = code.bind(self.stage)
        code.lines.append(f"{S}[0] = t")
        for sl, fam, vrs, n, buf, pos in self._groups:
            if stepped is not None and sl.name not in stepped:
                continue  # did not step, no input set: its outputs are those of the last sample
            # a value a buffer of the step holds: Real ones keyed (instance, vr), others with the family
            src = [fresh.get((sl.name, vr) if fam == "Real" else (sl.name, vr, fam)) for vr in vrs]
            if src and all(x is not None for x in src):
                j = 0
                while j < n:  # runs of consecutive values of one buffer: one slice copy each
                    rb, i = src[j]
                    k = 1
                    while j + k < n and src[j + k][0] is rb and src[j + k][1] == i + k:
                        k += 1
                    if k >= 4 and fam == "Real":  # numpy views: a slice copy costs about five element copies
                        src_np = np.frombuffer(rb, dtype=np.float64)
                        code.lines.append(f"{code.bind(self._stage_np)}[{1 + pos + j}:{1 + pos + j + k}] = "
                                          f"{code.bind(src_np)}[{i}:{i + k}]")
                    else:
                        for q in range(k):
                            code.lines.append(f"{S}[{1 + pos + j + q}] = {code.bind(rb)}[{i + q}]")
                    j += k
                continue
            fn = "fmi2GetReal" if fam == "Real" else ("fmi2GetBoolean" if fam == "Boolean" else "fmi2GetInteger")
            B = code.bind(buf)
            code.access(sl, fn, vrs, n, buf)
            if fam != "Real":
                for j in range(n):
                    code.lines.append(f"{S}[{1 + pos + j}] = {B}[{j}]")
        return code.compile("sample" if m_id is None else f"sample_{m_id}")

    def step_done(self, t: float, k: int) -> None:
        if k % self.every:
            return
        alg = self.algorithm
        m_id = None if alg is None else alg.last
        if m_id is None:
            return self.sample(t)
        plans = self._plans
        while len(plans) <= m_id:  # one per pattern of the algorithm, compiled on first use
            plans.append(self._compile(len(plans)))
        self._row(t, plans[m_id])

    def finish(self, t: float) -> None:
        if t != self._last_t:
            self.sample(t)
        self.flush()

    # -- data
    def sample(self, t: float) -> None:
        """Read every recorded value now and append the row."""
        self._row(t, self._full)

    def _row(self, t: float, read) -> None:
        read(t, 0.0, 0)  # into the stage
        ctypes.memmove(self._base + self._i * self._rb, self._saddr, self._rb)
        self._last_t = t
        self._last = self._i
        self._i += 1
        self.rows += 1
        if self._i == self.flush_every:
            self.flush()

    @property
    def last_row(self) -> np.ndarray:
        """The last sampled row [t, values...] in the order of ``names``."""
        return self._chunk[self._last][self._perm]

    def flush(self) -> None:
        if self._fh is not None and self._i:
            self._fh.write(self._chunk[:self._i][:, self._perm].tobytes())
            self._i = 0  # the rows stay in the chunk until overwritten (last_row)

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
    outside the [min, max] its FMU declares.  ``check_every``: steps between checks.

    Fast path: one pair of comparisons per array against bounds clamped to the finite
    doubles (so NaN and +-inf fail them too).  A connected value that the recorder reads in
    every step is not checked a second time when the algorithm is ``ordered`` (Gauss-Seidel:
    a route reads its source after the source stepped, or before its inputs are set in this
    step, so the buffer holds a value the recorder checks at the same or an earlier step).
    When anything fails, the message comes from the full check in the original order
    (connected values first, then the recorded ones in their recorded order)."""

    def __init__(self, recorder: Recorder | None = None, *, check_every: int = 1,
                 bounds: dict[str, tuple[float, float]] | None = None):
        """``bounds``: physical bounds "instance.variable" -> (min, max) beyond the FMUs' declared
        ones (e.g. the piston within its stroke, from the machine file: cosim.runs)."""
        self.recorder = recorder
        self.check_every = max(1, int(check_every))
        self.extra = dict(bounds or {})
        self.algorithm = None

    def follow(self, algorithm) -> None:
        self.algorithm = algorithm

    def _bounds(self, ex, names):
        lo, hi = ex.bounds(names)
        for i, n in enumerate(names):
            if n in self.extra:
                a, b = self.extra[n]
                lo[i], hi[i] = max(lo[i], a), min(hi[i], b)
        return np.array(lo, dtype=float), np.array(hi, dtype=float)

    def start(self, ex, t0: float) -> None:
        self._names = list(ex.real_names)
        # the connected values: the routes' buffers, or where a buffered algorithm reads them
        # (cosim.algorithms.GaussSeidel.want: one read per source, shared by the routes)
        alg = self.algorithm
        buf, index = ex.real_buffer, list(range(len(self._names)))
        if getattr(alg, "buffered", False) and hasattr(alg, "value_index"):
            buf = alg.values
            for r in ex.routes:
                if r.at is not None:
                    index[r.at:r.at + r.n] = alg.value_index(r)
        self._cbuf, self._cidx = np.frombuffer(buf, dtype=np.float64), np.array(index, dtype=np.intp)
        self._lo, self._hi = self._bounds(ex, self._names)
        self._rec = None
        rec = self.recorder
        if rec is not None:
            real = [(i + 1, n) for i, n in enumerate(rec.names)
                    if ex.slaves[n.split(".", 1)[0]].var(n.split(".", 1)[1]).type == "Real"]
            if real:
                cols = np.array([c for c, _ in real], dtype=np.intp)
                rlo, rhi = self._bounds(ex, [n for _, n in real])
                self._rec = (cols, [n for _, n in real], rlo, rhi)
        self._rows_seen = 0
        self._first = True
        # fast path
        covered = set()
        alg = self.algorithm
        if rec is not None and rec.every == 1 and getattr(alg, "ordered", False):
            covered = set(rec.real_names)
        keep = [i for i, n in enumerate(self._names) if n not in covered]
        self._ok_connected = _in_range(buf, [index[i] for i in keep], self._lo[keep], self._hi[keep])
        self._ok_recorded = None
        if rec is not None and rec.n_real:
            rlo, rhi = self._bounds(ex, rec.real_names)
            self._ok_recorded = _in_range(rec.stage, range(1, 1 + rec.n_real), rlo, rhi)

    def step_done(self, t: float, k: int) -> None:
        if k % self.check_every:
            return
        if self._first:  # the initial values in the route buffers were checked by no sample
            self._first = False
            if self.recorder is not None:
                self._rows_seen = self.recorder.rows
            return self._check(t)
        if not self._ok_connected():
            return self._check(t)
        rec = self.recorder
        if self._ok_recorded is not None and rec.rows != self._rows_seen:
            self._rows_seen = rec.rows
            if not self._ok_recorded():
                return self._check(t)

    @property
    def _view(self) -> np.ndarray:
        return self._cbuf[self._cidx]

    def _check(self, t: float) -> None:
        """The full check, in the original order; raises with the first value out of range."""
        v = self._view
        if not (np.isfinite(v).all() and (v >= self._lo).all() and (v <= self._hi).all()):
            self._fail(t, v, self._names, self._lo, self._hi)
        if self._rec is not None:
            cols, names, lo, hi = self._rec
            rv = self.recorder.last_row[cols]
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


#: more values than this are checked with numpy, fewer by generated code (a slice and its sum, then
#: a comparison chain of the bounded values: ~0.5 us for 30 values, a numpy check ~3 us)
_CHAIN_MAX = 1000
#: at most this many values are compared one by one without the slice and sum
_DIRECT_MAX = 6


def _in_range(buf, index, lo, hi):
    """A function () -> bool: ``lo[j] <= buf[index[j]] <= hi[j]`` for every j, False for NaN and
    +-inf (the bounds are clamped to the finite doubles)."""
    index = list(index)
    big = np.finfo(np.float64).max
    lo = np.maximum(np.asarray(lo, dtype=float), -big)
    hi = np.minimum(np.asarray(hi, dtype=float), big)
    if not index:
        return lambda: True
    if len(index) > _CHAIN_MAX:
        view = np.frombuffer(buf, dtype=np.float64)
        idx = np.array(index, dtype=np.intp)
        if np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
            view, idx = view[idx[0]:idx[0] + len(idx)], None
        return (lambda: bool((lo <= view).all() and (view <= hi).all())) if idx is None else \
            (lambda: bool((lo <= view[idx]).all() and (view[idx] <= hi).all()))
    # one slice of the span, one sum: finite when every value in it is (one of them NaN or +-inf
    # makes it NaN or inf; finite values that overflow the sum take the full chain, as does
    # anything the sum does not settle); then the comparisons of the values with a finite bound
    a0 = 0 if len(index) <= _DIRECT_MAX else min(index)  # a few: compared where they are
    terms = [f"{float(a)!r} <= L[{i - a0}] <= {float(b)!r}" for i, a, b in zip(index, lo, hi)]
    if len(index) <= _DIRECT_MAX:
        src = f"def ok():\n    L = B\n    return {' and '.join(terms)}\n"
    else:
        bounded = [t for t, a, b in zip(terms, lo, hi) if a > -big or b < big]
        src = (f"def ok():\n    L = B[{a0}:{max(index) + 1}]\n"
               f"    if isfinite(sum(L)):\n        return {' and '.join(bounded) or 'True'}\n"
               f"    return {' and '.join(terms)}\n")
    env = {"B": buf, "isfinite": math.isfinite}
    exec(compile(src, "<cosim range check>", "exec"), env)  # noqa: S102
    return env["ok"]


# ----------------------------------------------------------------------------- power bonds
#: the output in which an FMU publishes the cumulative work through its mechanical port [J]
PORT_WORK = "W_port"


class PowerBondGuard(Observer):
    """The energy a coupling creates, from both ends of each power bond.

    A *power bond* is a pair of instances connected to each other that both publish
    :data:`PORT_WORK`, the cumulative work through their port with their own effort and flow
    (the Actuator: int F_cyl v dt with the v it was given or integrated; RigidMass and
    FlexibleBeam: int F_cyl v dt with their own v; docs/interfaces.md).  Coupled exactly, the two
    are equal at every communication point; a zero-order hold or an extrapolation makes them
    differ by the energy the coupling created (Sadjina et al., "Energy conservation and power
    bonds in co-simulations", Engineering with Computers 33, 2017).  Every ``check_every``
    steps (and at the end) the residual r = (W_b - W_b0) - (W_a - W_a0), the energy the coupling
    created (a: the delivering end, the one that takes the other's velocity; b: the receiving
    one), is compared with the
    work through the bond, S = the sum of |dW| between checks (both ends' mean): a run with
    |r| > ``rel_max`` S + ``abs_floor`` fails as diverged (the coupling, not the physics, drives
    it: a coarse step on a stiff contact, an unstable hold).  :meth:`summary` gives, per bond,
    the residual at the end, S and the largest |r| / S seen (the run's ``coupling_energy``
    metrics)."""

    #: |r| / S beyond which the run fails: a guard against a coupling that drives the result, not
    #: an accuracy bound (the metrics report that).  Measured (docs/architecture.md, "Coupling
    #: energy"): crowd_air at the end 5e-5 (1 ms), 5e-4 (5 ms, interface Jacobian), 0.088 (5 ms
    #: hold: the end-cap impact); the largest passing run's peak, the extender's end-cap impact at
    #: 1 ms, 0.085 (13 J of 154 J); failing: crowd_air at 10 ms 0.40 at its impact (a bounce at
    #: -8 m/s otherwise), at 15 ms 0.38 in the start-up, the family's pcls runaway into the end
    #: cap with the interface-Jacobian coupling 49 kJ
    REL_MAX = 0.2
    #: residuals below this [J] never fail (start-up transients while little work has flowed:
    #: crowd_air at 5 ms with the interface Jacobian, 1.9 J of 20 J at 0.05 s, measured before the
    #: follow-up change of 2026-12-24)
    ABS_FLOOR = 10.0

    def __init__(self, *, check_every: int = 10, rel_max: float = REL_MAX, abs_floor: float = ABS_FLOOR):
        self.check_every = max(1, int(check_every))
        self.rel_max, self.abs_floor = float(rel_max), float(abs_floor)
        self.bonds: list[dict] = []

    def start(self, ex, t0: float) -> None:
        has = {c.name for c in ex.system.components
               if (v := ex.slaves[c.name].vars.get(PORT_WORK)) is not None and v.causality == "output"
               and v.type == "Real"}
        pairs: list[tuple[str, str]] = []
        for c in ex.system.connections:
            a, b = c.src.split(".", 1)[0], c.dst.split(".", 1)[0]
            if a != b and a in has and b in has:
                pair = tuple(x.name for x in ex.system.components if x.name in (a, b))
                if pair not in pairs and pair[::-1] not in pairs:
                    pairs.append(self._oriented(ex, pair))
        self.bonds = []
        self._reads: dict[str, tuple] = {}  # instance -> (slave, vr array, value buffer): one fmi2GetReal
        for name in {n for p in pairs for n in p}:
            sl = ex.slaves[name]
            self._reads[name] = (sl, (ctypes.c_uint * 1)(sl.vars[PORT_WORK].vr), (ctypes.c_double * 1)())
        for a, b in pairs:
            wa, wb = self._read(a), self._read(b)
            self.bonds.append({"between": f"{a}/{b}", "a": a, "b": b, "w0": (wa, wb), "w": (wa, wb), "work": 0.0,
                               "residual": 0.0, "rel_max": 0.0, "t_rel_max": t0})

    @staticmethod
    def _oriented(ex, pair: tuple[str, str]) -> tuple[str, str]:
        """(delivering end, receiving end): the end that takes the other's velocity (an m/s output
        connected into it, e.g. the Actuator's v from its load) is the effort source, whose
        W_port is the work it delivers; else the system's order."""
        def takes_velocity(dst: str, src: str) -> bool:
            for c in ex.system.connections:
                s, d = c.src.split(".", 1), c.dst.split(".", 1)
                if s[0] == src and d[0] == dst:
                    v = ex.slaves[src].vars.get(s[1])
                    if v is not None and v.unit == "m/s":
                        return True
            return False
        a, b = pair
        return (b, a) if takes_velocity(b, a) and not takes_velocity(a, b) else (a, b)

    def _read(self, name: str) -> float:
        sl, vr, buf = self._reads[name]
        sl.get_real(vr, 1, buf)
        return buf[0]

    def step_done(self, t: float, k: int) -> None:
        if self.bonds and k % self.check_every == 0:
            self._check(t)

    def finish(self, t: float) -> None:
        if self.bonds:
            self._check(t)

    def _check(self, t: float) -> None:
        for bd in self.bonds:
            wa, wb = self._read(bd["a"]), self._read(bd["b"])
            pa, pb = bd["w"]
            bd["w"] = (wa, wb)
            bd["work"] += 0.5 * (abs(wa - pa) + abs(wb - pb))
            r = (wb - bd["w0"][1]) - (wa - bd["w0"][0])  # received - delivered: the energy created
            if not math.isfinite(r):
                raise DivergenceError(f"diverged at t = {t:.6g} s: {bd['a']}.{PORT_WORK} = {wa:.6g} J, "
                                      f"{bd['b']}.{PORT_WORK} = {wb:.6g} J: not finite", time=t,
                                      variable=f"{bd['a']}.{PORT_WORK}", value=r)
            bd["residual"] = r
            rel = abs(r) / bd["work"] if bd["work"] > 0.0 else 0.0
            if abs(r) > self.abs_floor and rel > bd["rel_max"]:
                bd["rel_max"], bd["t_rel_max"] = rel, t
            if abs(r) > self.rel_max * bd["work"] + self.abs_floor:
                raise DivergenceError(
                    f"diverged at t = {t:.6g} s: the coupling {bd['a']} <-> {bd['b']} created {r:.6g} J, "
                    f"{100 * rel:.3g} % of the {bd['work']:.6g} J through it (limit {100 * self.rel_max:g} %; "
                    f"{bd['a']}.{PORT_WORK} = {wa:.6g} J, {bd['b']}.{PORT_WORK} = {wb:.6g} J): the communication "
                    f"step is too coarse for this coupling (docs/architecture.md, 'Coupling energy')",
                    time=t, variable=f"{bd['a']}.{PORT_WORK}", value=r)

    def summary(self) -> list[dict]:
        """Per bond: ``between`` ("a/b"), ``residual`` [J] at the last check, ``work`` S [J],
        ``rel_max`` (largest |r| / S at a check where |r| > abs_floor) and its time ``t_rel_max``."""
        return [{k: bd[k] for k in ("between", "residual", "work", "rel_max", "t_rel_max")} for bd in self.bonds]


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
