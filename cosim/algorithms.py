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
"""
from __future__ import annotations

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


class GaussSeidel(Algorithm):
    name = "gauss-seidel"

    def setup(self, stages: Sequence) -> None:
        super().setup(stages)
        self._plan = [(st.slave.do_step, [r.move for r in st.inputs]) for st in self.stages]

    def step(self, t: float, h: float) -> float:
        for do_step, moves in self._plan:
            for mv in moves:
                mv(t)
            do_step(t, h)
        return h


class Jacobi(Algorithm):
    name = "jacobi"

    def setup(self, stages: Sequence) -> None:
        super().setup(stages)
        self._moves = [r.move for st in self.stages for r in st.inputs]
        self._steps = [st.slave.do_step for st in self.stages]

    def step(self, t: float, h: float) -> float:
        for mv in self._moves:
            mv(t)
        for do_step in self._steps:
            do_step(t, h)
        return h


ALGORITHMS = {GaussSeidel.name: GaussSeidel, Jacobi.name: Jacobi}


def make_algorithm(scheme: "str | Algorithm") -> Algorithm:
    """An algorithm by name ("gauss-seidel", "jacobi") or the given instance."""
    if isinstance(scheme, Algorithm):
        return scheme
    try:
        return ALGORITHMS[scheme]()
    except (KeyError, TypeError):
        raise InputError(f"scheme must be one of {sorted(ALGORITHMS)}, got {scheme!r}") from None
