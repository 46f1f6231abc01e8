"""Stepping algorithms: how the stages of an execution advance one communication step.

One small interface (:class:`Algorithm`)::

    algorithm.setup(stages)            once, after initialization
    taken = algorithm.step(t, h)       advance every stage from t by h (an adaptive one may
                                       take less and says how much); raises on failure

``stages`` are :class:`cosim.execution.Stage` objects (a slave and the routes
into it) in ``system.components`` order.  The algorithms never touch FMI
directly, so the tests drive them with plain-Python mock slaves.

- :class:`GaussSeidel`: each stage, in order, first reads its inputs, then
  steps; a stage sees the outputs its predecessors produced in this step.
- :class:`Jacobi`: every stage's inputs are read from the outputs at t, then
  every stage steps; what most native engines (ecos, libcosim) do.
- :class:`Adaptive`: Gauss-Seidel with an adaptive communication step and
  rollback: every step starts from saved FMU states (fmi2GetFMUstate), the
  coupling error is estimated from the connected outputs (the new value
  against its linear extrapolation from the two previous communication
  points), a step whose error is too large is rejected, the states restored
  (fmi2SetFMUstate) and the step redone smaller; a small error grows the step.
"""
from __future__ import annotations

import ctypes
import math
from typing import Sequence

from cosim.errors import InputError


class Algorithm:
    """Base class: a fixed-step algorithm (``adaptive`` False: step() always takes h)."""

    name = "algorithm"
    adaptive = False

    def setup(self, stages: Sequence) -> None:
        self.stages = list(stages)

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

    def move(self, t: float, h: float) -> None:
        r = self.r
        r._get(r.src_vr, r.n, r.buf, t)
        tv = t + h if self.fresh else t
        y = list(r.buf)
        if self.hist and abs(self.hist[-1][0] - tv) < 1e-12 * max(1.0, abs(tv)):
            self.hist[-1] = (tv, y)  # a redone step (rollback) or a repeated read
        else:
            self.hist.append((tv, y))
            del self.hist[:-(self.order + 1)]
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


class GaussSeidel(Algorithm):
    """``extrapolation``: 0 holds every input over the step (zero-order hold, the default);
    1 or 2 give each continuous Real input the average over the step of the polynomial of
    that order through its last values (:class:`_Predictor`)."""

    name = "gauss-seidel"

    def __init__(self, extrapolation: int = 0):
        if extrapolation not in (0, 1, 2):
            raise InputError(f"extrapolation must be 0, 1 or 2, got {extrapolation!r}")
        self.extrapolation = extrapolation
        if extrapolation:
            self.name = f"{type(self).name}+x{extrapolation}"

    def _movers(self, st, stepped: set):
        moves = []
        for r in st.inputs:
            if self.extrapolation and _predictable(r):
                p = _Predictor(r, r.src.name in stepped, self.extrapolation)
                moves.append(p.move)
            else:
                moves.append(lambda t, h, mv=r.move: mv(t))
        return moves

    def setup(self, stages: Sequence) -> None:
        super().setup(stages)
        if not self.extrapolation:
            self._plan = [(st.slave.do_step, [r.move for r in st.inputs]) for st in self.stages]
            return
        stepped: set = set()
        plan = []
        for st in self.stages:
            plan.append((st.slave.do_step, self._movers(st, stepped)))
            stepped.add(st.name)
        self._plan_x = plan

    def step(self, t: float, h: float) -> float:
        if self.extrapolation:
            for do_step, moves in self._plan_x:
                for mv in moves:
                    mv(t, h)
                do_step(t, h)
            return h
        for do_step, moves in self._plan:
            for mv in moves:
                mv(t)
            do_step(t, h)
        return h


class Jacobi(GaussSeidel):
    """Every input from the outputs at t, then every stage steps (``extrapolation`` as GaussSeidel)."""

    name = "jacobi"

    def setup(self, stages: Sequence) -> None:
        Algorithm.setup(self, stages)
        movers = [mv for st in self.stages for mv in self._movers(st, set())]
        self._steps = [st.slave.do_step for st in self.stages]
        if self.extrapolation:
            self._moves_x = movers
        else:
            self._moves = [r.move for st in self.stages for r in st.inputs]

    def step(self, t: float, h: float) -> float:
        if self.extrapolation:
            for mv in self._moves_x:
                mv(t, h)
        else:
            for mv in self._moves:
                mv(t)
        for do_step in self._steps:
            do_step(t, h)
        return h


class Adaptive(GaussSeidel):
    """Gauss-Seidel with step-size control and rollback.

    Error of a step from t to t + h: for every connected Real output y,
    ``e = |y(t+h) - y_lin(t+h)| / (atol_y + rtol |y(t+h)|)`` where y_lin is the
    linear extrapolation through y(t - h_prev) and y(t); the step is accepted
    when max(e) <= 1.  ``atol``: absolute tolerance per value (default ``rtol``
    times the largest |y| seen so far, at least ``atol_floor``).  Next step:
    h * clamp(SAFETY * e^(-1/2), MIN_FACTOR, MAX_FACTOR), within [h_min, h_max].
    ``sync``: steps never cross a multiple of it (e.g. the controllers' sample
    time, so a sampled component samples on time).  The first step has no
    history and is taken at ``h0``.  Slaves that cannot roll back (FMI
    canGetAndSetFMUstate false) make it a fixed-step Gauss-Seidel with a note.
    """

    name = "adaptive"
    adaptive = True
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

    def setup(self, stages: Sequence) -> None:
        super().setup(stages)
        self.slaves = [st.slave for st in self.stages]
        self.rollback = all(getattr(s, "can_rollback", False) for s in self.slaves)
        if not self.rollback:
            lacking = [s.name for s in self.slaves if not getattr(s, "can_rollback", False)]
            self.note = (f"fixed step: {', '.join(lacking)} cannot roll back (canGetAndSetFMUstate false); "
                         f"adaptive stepping needs every FMU to")
            self.adaptive = False
        # the error is estimated on continuous outputs only: a sampled (discrete) output, e.g. a
        # controller's currents, jumps at its samples by design, which no step size makes smaller
        self._probes = [(r, (ctypes.c_double * r.n)()) for st in self.stages for r in st.inputs
                        if r.typ == "Real" and all(_continuous(r.src, n) for n in r.names)]
        self._n = sum(r.n for r, _ in self._probes)
        self._y_prev = None  # outputs at t - h_prev
        self._y = self._read(0.0)
        self._scale = [abs(v) for v in self._y]
        self._h_prev = None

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

    def step(self, t: float, h_max: float) -> float:
        if not self.rollback:
            return super().step(t, h_max)
        h = min(self.h, self.h_max, h_max)
        if self.sync:
            nxt = (math.floor(t / self.sync + 1e-9) + 1) * self.sync
            h = min(h, nxt - t)
        while True:
            states = [s.get_state() for s in self.slaves]
            try:
                super().step(t, h)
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
