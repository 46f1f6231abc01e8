"""Stepping algorithms: how the stages of an execution advance one communication step.

One small interface (:class:`Algorithm`)::

    algorithm.setup(stages, schedule)  once, after initialization (schedule: Schedule or None)
    taken = algorithm.step(t, h)       advance every stage from t by h (an adaptive one may
                                       take less and says how much); raises on failure

``stages`` are :class:`cosim.execution.Stage` objects (a slave and the routes
into it) in ``system.components`` order.  The algorithms never touch FMI
directly, so the tests drive them with plain-Python mock slaves.

- :class:`GaussSeidel`: each stage, in order, first reads its inputs, then
  steps; a stage sees the outputs its predecessors produced in this step.
  A *source* (a stage nothing is connected into: a duty cycle, a load profile)
  steps after all others, so that every stage reads a source's value at the
  step's start t, whatever the source's place in the system description: a
  sampled controller samples its command at t_k with its measurements, as on the
  machine and in Jacobi (:attr:`GaussSeidel.order`).
- :class:`Jacobi`: every stage's inputs are read from the outputs at t, then
  every stage steps; what most native engines (ecos, libcosim) do.
- :class:`Adaptive`: Gauss-Seidel with an adaptive communication step and
  rollback: every step starts from saved FMU states (fmi2GetFMUstate), the
  coupling error is estimated from the connected outputs (the new value
  against its linear extrapolation from the two previous communication
  points), a step whose error is too large is rejected, the states restored
  (fmi2SetFMUstate) and the step redone smaller; a small error grows the step.

Multirate (:class:`Schedule`, one implementation for all three): a stage of rate
m steps only at every m-th communication point, from there to its next one
(m steps later, or the stop time); its inputs are moved only then.  Where it
steps, it takes its place in the order as always, so the stages after it in a
Gauss-Seidel step see its new outputs at once, as when it is stepped every step.
A sampled controller (it samples at the beginning of the doStep that contains
t_k = k sample_time and holds its outputs in between, fmu_src/ctrlfmu.py) gives
the same outputs at every communication point either way: tests/test_cosim_multirate.py.
The adaptive algorithm never steps across a slower stage's next communication point.

Speed: each set of stages that step together (a *pattern*: one for a single-rate
system) is compiled once, at setup, into a straight-line Python function that
calls the FMI functions through their ctypes handles with preallocated arrays
(:class:`cosim.execution.CallCode`): no per-step lookups, objects or loops over routes.
Gauss-Seidel reads each stage's outputs once per step, right after its doStep, with one
fmi2Get* per type (what the routes out of it and the recorder need: :meth:`GaussSeidel.want`),
and sets each stage's inputs with one fmi2Set* per type from those buffers (exact, see
``want``; ``buffered=False``: each route reads and sets its own values, the earlier way).
The observers learn from :attr:`GaussSeidel.fresh` which buffers hold a source's
value of the end of the step (so the recorder need not read it again) and from
:attr:`GaussSeidel.stepped` which stages did not step (their outputs did not change).
"""
from __future__ import annotations

import ctypes
import math
from typing import Sequence

from cosim.errors import InputError
from cosim.execution import CallCode as _Code

#: largest number of communication steps after which the multirate pattern repeats
MAX_PERIOD = 100_000


class Schedule:
    """Which stages step at which communication step.

    ``rates[i] = m``: stage i steps at every m-th communication point of the system step
    ``dt`` (1: every step), each time from there to its next one, ``min((k + m) dt, t_end)``.
    ``masks``: the distinct sets of stages that step together (tuples of bools, one per
    stage); ``pattern[k % period]``: the index into ``masks`` of fixed step k.
    """

    def __init__(self, rates: Sequence[int] = (), dt: float | None = None, t_end: float = math.inf):
        self.rates = tuple(int(m) for m in rates)
        if any(m < 1 for m in self.rates):
            raise InputError(f"stage rates must be integers >= 1, got {self.rates}")
        self.dt, self.t_end = dt, t_end
        self.multirate = any(m > 1 for m in self.rates)
        if self.multirate and not (dt is not None and dt > 0):
            raise InputError("a multirate schedule needs the system step dt > 0")
        self.period = math.lcm(*self.rates) if self.rates else 1
        if self.period > MAX_PERIOD:
            raise InputError(f"the stages' rates {self.rates} repeat only every {self.period} steps (at most "
                             f"{MAX_PERIOD}); choose component steps with a smaller common multiple")
        ids: dict[tuple, int] = {}
        self.pattern = [ids.setdefault(tuple(j % m == 0 for m in self.rates), len(ids)) for j in range(self.period)]
        self.masks: list[tuple] = list(ids)
        self.ids = ids

    def of(self, n: int) -> "Schedule":
        """This schedule, or a single-rate one of ``n`` stages when it has none."""
        if not self.rates:
            return Schedule((1,) * n, self.dt, self.t_end)
        if len(self.rates) != n:
            raise InputError(f"schedule of {len(self.rates)} stages for {n} stages")
        return self

    # -- adaptive steps: the slow stages' communication points in seconds
    def period_of(self, i: int) -> float:
        return self.rates[i] * self.dt

    def mask_at(self, t: float) -> tuple:
        """The stages whose communication grid contains t (every stage of rate 1)."""
        out = []
        for i, m in enumerate(self.rates):
            if m == 1:
                out.append(True)
            else:
                x = t / self.period_of(i)
                out.append(abs(x - round(x)) <= 1e-9 * max(1.0, abs(x)))
        return tuple(out)

    def next_point(self, i: int, t: float) -> float:
        """Stage i's next communication point after t (or the stop time)."""
        T = self.period_of(i)
        return min((math.floor(t / T + 1e-9) + 1) * T, self.t_end)


class Algorithm:
    """Base class: a fixed-step algorithm (``adaptive`` False: step() always takes h)."""

    name = "algorithm"
    adaptive = False

    def setup(self, stages: Sequence, schedule: Schedule | None = None) -> None:
        self.stages = list(stages)
        self.schedule = (schedule or Schedule()).of(len(self.stages))

    def step(self, t: float, h: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError


class _Predictor:
    """Moves a Real route's values as their average over the destination's step [t, t + h],
    from the polynomial (order 1 or 2) through the last source values at their times.

    ``fresh``: the source has already stepped to t + h when the value is read (a predecessor
    in Gauss-Seidel order), so the polynomial interpolates; otherwise it extrapolates from t.
    Order 1 averages with the midpoint value, order 2 with Simpson's rule (exact for the
    quadratic).  The first steps, without enough history, hold the value (order 0).
    """

    def __init__(self, route, fresh: bool, order: int):
        self.r, self.fresh, self.order = route, fresh, order
        self.hist: list[tuple[float, list[float]]] = []
        self.out = (ctypes.c_double * route.n)()

    def observe(self, t: float, h: float) -> None:
        """Read the source value into the history (what every step does, also one in which
        the destination does not step: multirate)."""
        r = self.r
        r._get(r.src_vr, r.n, r.buf, t)
        tv = t + h if self.fresh else t
        y = list(r.buf)
        if self.hist and abs(self.hist[-1][0] - tv) < 1e-12 * max(1.0, abs(tv)):
            self.hist[-1] = (tv, y)  # a redone step (rollback) or a repeated read
        else:
            self.hist.append((tv, y))
            del self.hist[:-(self.order + 1)]

    def move(self, t: float, h: float) -> None:
        self.observe(t, h)
        r = self.r
        pts = self.hist
        k = len(pts) - 1
        if k == 0:
            r._set(r.dst_vr, r.n, r.buf, t)
            return
        if k == 1:
            xs = (t + 0.5 * h,)
            ws = (1.0,)
        else:
            xs = (t, t + 0.5 * h, t + h)
            ws = (1 / 6, 4 / 6, 1 / 6)
        ts = [p[0] for p in pts]
        coef = [0.0] * len(ts)  # weights of each history point in the average
        for x, w in zip(xs, ws):
            for i, ti in enumerate(ts):
                li = 1.0
                for j, tj in enumerate(ts):
                    if j != i:
                        li *= (x - tj) / (ti - tj)
                coef[i] += w * li
        out = self.out
        for m in range(r.n):
            out[m] = sum(c * p[1][m] for c, p in zip(coef, pts))
        r._set(r.dst_vr, r.n, out, t)


def _predictable(route) -> bool:
    return route.typ == "Real" and type(route).__name__ == "Route" and all(_continuous(route.src, n)
                                                                            for n in route.names)


def stepping_order(connected_into: Sequence[bool]) -> list[int]:
    """Gauss-Seidel's stepping order of stages given, in system order, whether anything is
    connected into each: the connected ones in their order, then the sources (:attr:`GaussSeidel.order`)."""
    return ([i for i, c in enumerate(connected_into) if c]
            + [i for i, c in enumerate(connected_into) if not c])


class GaussSeidel(Algorithm):
    """``extrapolation``: 0 holds every input over the step (zero-order hold, the default);
    1 or 2 give each continuous Real input the average over the step of the polynomial of
    that order through its last values (:class:`_Predictor`)."""

    name = "gauss-seidel"
    #: a route reads its source either after the source stepped in this step or before the
    #: source's inputs are set in it (what lets the divergence guard trust the recorder's values)
    ordered = True
    #: read each source once, right after it steps (see :meth:`want`); False: each route reads and
    #: sets its own values (Jacobi, the adaptive step, input extrapolation)
    buffered = True

    def __init__(self, extrapolation: int = 0, *, buffered: bool = True):
        """``buffered`` False: every route reads its source itself (the earlier way; the same
        results, more FMI calls: benchmarks and tests compare the two)."""
        if extrapolation not in (0, 1, 2):
            raise InputError(f"extrapolation must be 0, 1 or 2, got {extrapolation!r}")
        self.extrapolation = extrapolation
        if extrapolation:
            self.name = f"{type(self).name}+x{extrapolation}"
        self.buffered = type(self).buffered and buffered and not extrapolation
        self._wanted: list[str] = []

    def want(self, names: Sequence[str]) -> None:
        """Read also these "instance.variable" outputs after each step of their instance (what the
        recorder records at every step: it then copies them instead of reading them again).
        Call before :meth:`setup`.

        Buffered stepping (``buffered``): each stage, right after its doStep, reads every output
        that anyone needs (the routes out of it and these) with one fmi2Get* per type into its
        read buffer; the routes into a stage copy from the read buffers of their sources into
        one input buffer per type, set with one fmi2Set* per type right before the stage steps.
        Exact: in the Gauss-Seidel order nothing sets a stage's inputs between its doStep and any
        later read of its outputs before its next doStep (its own inputs are set only right before
        that), so a value read at any time in between equals the value read right after the step;
        a slower stage that does not step keeps the values of its last step in its buffer."""
        self._wanted = list(names)

    def setup(self, stages: Sequence, schedule: Schedule | None = None) -> None:
        super().setup(stages, schedule)
        sch = self.schedule
        self._index = {st.name: i for i, st in enumerate(self.stages)}
        #: the stepping order (stage indices): the stages in their system order, the sources
        #: (no route into them) last.  A source's output does not depend on the others, so its
        #: place changes only which of its values they read: stepped first, its value of the end
        #: of the step (t + h) would reach them as their input over [t, t + h] (a one-step
        #: preview of a command); stepped last, its value at t, as Jacobi gives it.
        self.order = stepping_order([bool(st.inputs) for st in self.stages])
        self._pos = {self.stages[i].name: p for p, i in enumerate(self.order)}
        if self.buffered:
            return self._setup_buffered(sch)
        self._predictors(sch)
        #: per mask id: the compiled step; the route buffers holding their source's value of the
        #: end of the step ((slave name, value reference) -> (buffer, index)); the stages stepped
        self._fns, self.fresh, self.stepped = [], [], []
        self._ids: dict[tuple, int] = {}
        for mask in sch.masks:
            self._mask_id(mask)
        self.last: int | None = None  #: mask id of the last step taken
        self._single = sch.period == 1
        self._inv_dt = 1.0 / sch.dt if sch.dt else 0.0

    def _predictors(self, sch: Schedule) -> None:
        """Extrapolating movers of the continuous inputs (one per route: their history lasts the
        run; fed at every step, whatever the rates of source and destination, as single-rate)."""
        for st in self.stages:
            for r in st.inputs:
                r.predictor = None
                if not self.extrapolation or not _predictable(r):
                    continue
                fresh = self.ordered and self._pos[r.src.name] < self._pos[st.name]
                r.predictor = _Predictor(r, fresh, self.extrapolation)

    def _hc(self, i: int):
        """The step of slow stage i from t (fixed steps: to its next communication point)."""
        m, dt, t_end = self.schedule.rates[i], self.schedule.dt, self.schedule.t_end
        return lambda t, k: min((k + m) * dt, t_end) - t

    def _hvar(self, i: int) -> str:
        return "h" if self.schedule.rates[i] == 1 else f"h{i}"

    def _moves(self, code: _Code, i: int, st, due: bool) -> None:
        """The moves into stage i.  An extrapolated input moves with the history and the average of
        the system step, whether its destination steps now or not, so that a slower destination
        gets the value it would get stepping every step (multirate changes no result)."""
        for r in st.inputs:
            if r.predictor is not None:
                code.lines.append(f"{code.bind(r.predictor.move if due else r.predictor.observe)}(t, h)")
            elif due:
                code.move(r)

    def _build(self, mask, m_id: int):
        """The straight-line code of one set of stages stepping together: Gauss-Seidel steps each
        stage right after its inputs moved, Jacobi (``ordered`` False) moves every input first."""
        code = _Code()
        for i in self.order:
            st, due = self.stages[i], mask[i]
            if due and self.schedule.rates[i] != 1:
                code.lines.append(f"h{i} = {code.bind(self._hc(i))}(t, k)")
            self._moves(code, i, st, due)
            if due and self.ordered:
                code.step(st.slave, self._hvar(i))
        if not self.ordered:
            for i, (st, due) in enumerate(zip(self.stages, mask)):
                if due:
                    code.step(st.slave, self._hvar(i))
        return code.compile(f"{self.name.replace('-', '_').replace('+', '_')}_{m_id}")

    def _mask_id(self, mask: tuple) -> int:
        """The id of a set of stages stepping together; compiled on first use."""
        m_id = self._ids.get(mask)
        if m_id is None:
            m_id = self._ids[mask] = len(self._fns)
            if self.buffered:  # every read buffer holds its source's value of the end of any step
                self._fns.append(self._build_buffered(mask, m_id))
                self.fresh.append(self._fresh_all)
            else:
                self._fns.append(self._build(mask, m_id))
                self.fresh.append(self._fresh(mask))
            self.stepped.append(frozenset(st.name for st, due in zip(self.stages, mask) if due))
        return m_id

    def _fresh(self, mask) -> dict:
        out = {}
        for st, due in zip(self.stages, mask):
            for r in st.inputs:
                if r.typ != "Real" or not (due or r.predictor is not None):
                    continue  # not read in this step
                s = self._index[r.src.name]
                if (not mask[s]) or (self.ordered and self._pos[r.src.name] < self._pos[st.name]):
                    for j, vr in enumerate(r.src_vr):
                        out.setdefault((r.src.name, vr), (r.buf, j))
        return out

    # -- buffered stepping (want(): one read per source and type, one set per destination and type)
    def _setup_buffered(self, sch: Schedule) -> None:
        for st in self.stages:
            for r in st.inputs:
                r.predictor = None
        # what each stage's reads hold: family -> {value reference: position}, the wanted values first
        reads: list[dict[str, dict[int, int]]] = [{"Real": {}, "Integer": {}, "Boolean": {}} for _ in self.stages]
        by_name = {st.name: i for i, st in enumerate(self.stages)}
        for name in self._wanted:
            inst, _, vname = str(name).partition(".")
            i = by_name.get(inst)
            if i is None:
                continue
            try:
                v = self.stages[i].slave.var(vname)
            except Exception:  # noqa: BLE001 - the recorder reports a bad name
                continue
            fam = _family(v.type)
            if fam is not None:
                reads[i][fam].setdefault(v.vr, len(reads[i][fam]))
        for st in self.stages:
            for r in st.inputs:
                d = reads[self._index[r.src.name]][_route_family(r)]
                for vr in r.src_vr:
                    d.setdefault(vr, len(d))
        # read buffers: every Real value of every stage in one array (the divergence guard checks it)
        n_real = sum(len(rd["Real"]) for rd in reads)
        self.values = (ctypes.c_double * max(n_real, 1))()
        self._reads: list[list[tuple]] = []  # per stage: (family, vrs array, n, buffer)
        self._where: dict[tuple, tuple] = {}  # (stage index, family, vr) -> (buffer, position)
        off = 0
        for i, (st, rd) in enumerate(zip(self.stages, reads)):
            lst = []
            for fam in ("Real", "Integer", "Boolean"):
                vrs = list(rd[fam])
                if not vrs:
                    continue
                n = len(vrs)
                if fam == "Real":
                    buf = (ctypes.c_double * n).from_buffer(self.values, 8 * off)
                    off += n
                else:
                    buf = (ctypes.c_int * n)()
                for j, vr in enumerate(vrs):
                    self._where[(i, fam, vr)] = (buf, j)
                lst.append((fam, (ctypes.c_uint * n)(*vrs), n, buf))
            self._reads.append(lst)
        # input buffers: per stage and family the routes' destination values, in route order
        self._sets: list[list[tuple]] = []  # per stage: (family, vrs array, n, buffer, [(j, src buf, pos, a, b)])
        for i, st in enumerate(self.stages):
            fams: dict[str, list] = {}
            for r in st.inputs:
                fam = _route_family(r)
                s = self._index[r.src.name]
                scaled = getattr(r, "factor", None)
                for j, (svr, dvr) in enumerate(zip(r.src_vr, r.dst_vr)):
                    buf, pos = self._where[(s, fam, svr)]
                    ab = None if scaled is None else (r.factor[j], r.offset[j])
                    fams.setdefault(fam, []).append((dvr, buf, pos, ab))
            lst = []
            for fam, items in fams.items():
                n = len(items)
                dbuf = (ctypes.c_double * n)() if fam == "Real" else (ctypes.c_int * n)()
                lst.append((fam, (ctypes.c_uint * n)(*[x[0] for x in items]), n, dbuf,
                            [(j, b, pos, ab) for j, (_, b, pos, ab) in enumerate(items)]))
            self._sets.append(lst)
        self._fns, self.fresh, self.stepped = [], [], []
        self._ids = {}
        fresh = {}
        for (i, fam, vr), bp in self._where.items():
            fresh[(self.stages[i].name, vr) if fam == "Real" else (self.stages[i].name, vr, fam)] = bp
        self._fresh_all = fresh
        for mask in sch.masks:
            self._mask_id(mask)
        self.last = None
        self._single = sch.period == 1
        self._inv_dt = 1.0 / sch.dt if sch.dt else 0.0
        self._prime = self._build_reads()
        self._primed = False

    def value_index(self, route) -> list[int]:
        """Buffered: the positions in :attr:`values` of a Real route's source values."""
        s = self._index[route.src.name]
        base = ctypes.addressof(self.values)
        out = []
        for vr in route.src_vr:
            buf, pos = self._where[(s, "Real", vr)]
            out.append((ctypes.addressof(buf) - base) // 8 + pos)
        return out

    def _read_lines(self, code: _Code, i: int) -> None:
        sl = self.stages[i].slave
        for fam, vrs, n, buf in self._reads[i]:
            code.access(sl, _GET[fam], vrs, n, buf)

    def _build_reads(self):
        """Every stage's reads (the values at the start, before the first step)."""
        code = _Code()
        for i in range(len(self.stages)):
            self._read_lines(code, i)
        return code.compile("prime")

    def _build_buffered(self, mask, m_id: int):
        code = _Code()
        for i in self.order:
            st, due = self.stages[i], mask[i]
            if not due:
                continue
            if self.schedule.rates[i] != 1:
                code.lines.append(f"h{i} = {code.bind(self._hc(i))}(t, k)")
            for fam, vrs, n, dbuf, items in self._sets[i]:
                D = code.bind(dbuf)
                for j, b, pos, ab in items:
                    src = f"{code.bind(b)}[{pos}]"
                    if ab is not None:  # as _ScaledRoute.move: factor * value + offset
                        src = f"{code.bind(ab[0])} * {src} + {code.bind(ab[1])}"
                    code.lines.append(f"{D}[{j}] = {src}")
                code.access(st.slave, _SET[fam], vrs, n, dbuf)
            code.step(st.slave, self._hvar(i))
            self._read_lines(code, i)
        return code.compile(f"{self.name.replace('-', '_').replace('+', '_')}_b{m_id}")

    def step(self, t: float, h: float) -> float:
        if self.buffered and not self._primed:
            self._prime(t, h, 0)
            self._primed = True
        if self._single:
            self.last = 0
            self._fns[0](t, h, 0)
            return h
        k = round(t * self._inv_dt)
        m_id = self.schedule.pattern[k % self.schedule.period]
        self.last = m_id
        self._fns[m_id](t, h, k)
        return h


class Jacobi(GaussSeidel):
    """Every input from the outputs at t, then every stage steps (``extrapolation`` as GaussSeidel)."""

    name = "jacobi"
    ordered = False
    buffered = False  # a move reads its source after the sets of earlier moves in the same step


class Adaptive(GaussSeidel):
    """Gauss-Seidel with step-size control and rollback.

    Error of a step from t to t + h: for every connected Real output y,
    ``e = |y(t+h) - y_lin(t+h)| / (atol_y + rtol |y(t+h)|)`` where y_lin is the
    linear extrapolation through y(t - h_prev) and y(t); the step is accepted
    when max(e) <= 1.  ``atol``: absolute tolerance per value (default ``rtol``
    times the largest |y| seen so far, at least ``atol_floor``).  Next step:
    h * clamp(SAFETY * e^(-1/2), MIN_FACTOR, MAX_FACTOR), within [h_min, h_max].
    ``sync``: steps never cross a multiple of it (e.g. the controllers' sample
    time, so a sampled component samples on time); nor do they cross the next
    communication point of a slower stage (multirate).  The first step has no
    history and is taken at ``h0``.  Slaves that cannot roll back (FMI
    canGetAndSetFMUstate false) make it a fixed-step Gauss-Seidel with a note.
    """

    name = "adaptive"
    adaptive = True
    buffered = False  # a rejected step is redone from restored FMU states: each move reads again
    #: step-size controller constants, as scipy's rk.py names them
    SAFETY = 0.9  #: margin on the optimal factor
    MIN_FACTOR = 0.2  #: largest shrink per rejection
    MAX_FACTOR = 2.0  #: largest growth per accepted step
    ORDER = 1.0  #: the coupling error of a zero-order hold grows like h^(ORDER+1)

    def __init__(self, rtol: float = 1e-3, h0: float = 1e-3, h_min: float = 1e-5, h_max: float = 0.05,
                 sync: float | None = None, atol_floor: float = 1e-9):
        for k, v in (("rtol", rtol), ("h0", h0), ("h_min", h_min), ("h_max", h_max), ("atol_floor", atol_floor)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"adaptive step: {k} must be finite and > 0, got {v!r}")
        if h_min > h_max or h0 < h_min:
            raise InputError(f"adaptive step: need h_min <= h0 and h_min <= h_max, got h_min={h_min}, h0={h0}, "
                             f"h_max={h_max}")
        if sync is not None and not (math.isfinite(sync) and sync > 0):
            raise InputError(f"adaptive step: sync must be > 0, got {sync!r}")
        super().__init__(0)
        self.rtol, self.h, self.h_min, self.h_max, self.sync = rtol, h0, h_min, h_max, sync
        self.atol_floor = atol_floor
        self.rejected = 0
        self.note = ""

    def setup(self, stages: Sequence, schedule: Schedule | None = None) -> None:
        self.slaves = [st.slave for st in stages]
        self.rollback = all(getattr(s, "can_rollback", False) for s in self.slaves)
        if not self.rollback:
            lacking = [s.name for s in self.slaves if not getattr(s, "can_rollback", False)]
            self.note = (f"fixed step: {', '.join(lacking)} cannot roll back (canGetAndSetFMUstate false); "
                         f"adaptive stepping needs every FMU to")
            self.adaptive = False
        super().setup(stages, schedule)
        self._slow = [i for i, m in enumerate(self.schedule.rates) if m > 1]
        # the error is estimated on continuous outputs only: a sampled (discrete) output, e.g. a
        # controller's currents, jumps at its samples by design, which no step size makes smaller
        self._probes = [(r, (ctypes.c_double * r.n)()) for st in self.stages for r in st.inputs
                        if r.typ == "Real" and all(_continuous(r.src, n) for n in r.names)]
        self._n = sum(r.n for r, _ in self._probes)
        self._y_prev = None  # outputs at t - h_prev
        self._y = self._read(0.0)
        self._scale = [abs(v) for v in self._y]
        self._h_prev = None

    def _hc(self, i: int):
        """Slow stage i steps from t (on its grid) to its next communication point."""
        if not self.adaptive:  # no rollback: fixed steps
            return super()._hc(i)
        nxt = self.schedule.next_point
        return lambda t, k: nxt(i, t) - t

    def _read(self, t: float) -> list[float]:
        out: list[float] = []
        for r, buf in self._probes:
            r._get(r.src_vr, r.n, buf, t)
            out.extend(buf)
        return out

    def _error(self, y_new: list[float], h: float) -> float:
        if self._y_prev is None or not self._n:
            return 0.0
        k = h / self._h_prev
        e = 0.0
        for i, yn in enumerate(y_new):
            y0, ym = self._y[i], self._y_prev[i]
            pred = y0 + (y0 - ym) * k
            sc = max(self._scale[i], abs(yn))
            tol = max(self.atol_floor, self.rtol * sc)
            d = abs(yn - pred)
            if d != d:  # NaN: reject
                return math.inf
            e = max(e, d / tol)
        return e

    def _one(self, t: float, h: float) -> None:
        """One Gauss-Seidel step from t by h with the stages whose grid contains t."""
        m_id = 0 if not self._slow else self._mask_id(self.schedule.mask_at(t))
        self.last = m_id
        self._fns[m_id](t, h, 0)

    def step(self, t: float, h_max: float) -> float:
        if not self.rollback:
            return super().step(t, h_max)
        h = min(self.h, self.h_max, h_max)
        if self.sync:
            nxt = (math.floor(t / self.sync + 1e-9) + 1) * self.sync
            h = min(h, nxt - t)
        for i in self._slow:
            h = min(h, self.schedule.next_point(i, t) - t)
        while True:
            states = [s.get_state() for s in self.slaves]
            try:
                self._one(t, h)
                y_new = self._read(t + h)
                err = self._error(y_new, h)
            except BaseException:
                for s, st in zip(self.slaves, states):
                    s.free_state(st)
                raise
            if err <= 1.0 or h <= self.h_min * (1 + 1e-12):
                for s, st in zip(self.slaves, states):
                    s.free_state(st)
                break
            self.rejected += 1
            for s, st in zip(self.slaves, states):
                s.set_state(st)
                s.free_state(st)
            h = max(self.h_min, h * max(self.MIN_FACTOR, self.SAFETY * err ** (-1.0 / (self.ORDER + 1))))
        retried = self._h_prev is not None and h < min(self.h, h_max) * (1 - 1e-12)
        self._y_prev, self._y, self._h_prev = self._y, y_new, h
        self._scale = [max(a, abs(b)) for a, b in zip(self._scale, y_new)]
        fac = self.MAX_FACTOR if err == 0 else min(self.MAX_FACTOR, max(self.MIN_FACTOR,
                                                                       self.SAFETY * err ** (-1.0 / (self.ORDER + 1))))
        if retried:  # no growth right after a rejection (it would likely be rejected again)
            fac = min(fac, 1.0)
        self.h = min(self.h_max, max(self.h_min, h * fac))
        return h


_GET = {"Real": "fmi2GetReal", "Integer": "fmi2GetInteger", "Boolean": "fmi2GetBoolean"}
_SET = {"Real": "fmi2SetReal", "Integer": "fmi2SetInteger", "Boolean": "fmi2SetBoolean"}


def _family(typ: str) -> str | None:
    """The get/set family of an FMI variable type (None: String, not moved)."""
    if typ == "Real":
        return "Real"
    if typ in ("Integer", "Enumeration"):
        return "Integer"
    return "Boolean" if typ == "Boolean" else None


def _route_family(route) -> str:
    return "Real" if route.typ == "Real" else ("Boolean" if route.typ == "Boolean" else "Integer")


def _continuous(slave, name: str) -> bool:
    try:
        return slave.var(name.split(".", 1)[1]).variability == "continuous"
    except Exception:  # noqa: BLE001 - unknown: treat as continuous
        return True


ALGORITHMS = {GaussSeidel.name: GaussSeidel, Jacobi.name: Jacobi, Adaptive.name: Adaptive}


def make_algorithm(scheme: "str | Algorithm") -> Algorithm:
    """An algorithm by name ("gauss-seidel", "jacobi", "adaptive"; "gauss-seidel+x1",
    "jacobi+x2": with input extrapolation of that order) or the given instance."""
    if isinstance(scheme, Algorithm):
        return scheme
    name, _, x = str(scheme).partition("+x")
    try:
        cls = ALGORITHMS[name]
        if x:
            if cls is Adaptive:
                raise KeyError(name)
            return cls(extrapolation=int(x))
        return cls()
    except (KeyError, TypeError, ValueError):
        raise InputError(f"scheme must be one of {sorted(ALGORITHMS)} (gauss-seidel and jacobi also with "
                         f"+x1 or +x2: input extrapolation), got {scheme!r}") from None
