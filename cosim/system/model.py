"""System description: FMU instances, their parameters and the connections between them.

A :class:`System` is what a co-simulation run needs to know about the plant and
controller: which FMU each box is, with which parameter values, and which output
feeds which input.  It is written to and read from SSP 1.0 ``SystemStructure.ssd``
files by :mod:`cosim.system.ssp`, so that another SSP-capable tool (e.g. the native
``ecos`` engine) can run the same system.

The order of ``components`` is the order in which the fixed-step master steps
them (Gauss-Seidel): a component sees the outputs of the components before it
at the end of the current step and those after it at the start of the step.

``init_bindings`` are initial value bindings: a :class:`Connection` from a
value of one component (typically an output that its initialization computes,
e.g. the FlexibleBeam's holding force ``F_hold``) to a *parameter* of another
(the Actuator's ``F_hold``), applied once during initialization.  The master
(:class:`cosim.execution.Execution`) leaves initialization mode component by
component in an order in which every binding's source has left it (so its
value is computed) before the value is set on the destination's parameter -
which is still in initialization mode, where FMI 2.0 allows setting fixed
parameters - and the destination leaves it.  A cycle of bindings has no such
order (:func:`cosim.execution.initialization_order` raises).  In the SSD they are
connections with an ``org.imhydraulics.initialization`` annotation
(:mod:`cosim.system.ssp`).

Multirate: a component's own communication step (``Component.step``) is a
positive multiple of the system step (the master then steps it only at every
m-th communication point, from there to its next one: :mod:`cosim.algorithms`),
or the name of one of its parameters (``"sample_time"``: the step is that
parameter's value in the run, as set or as the FMU declares it; when that value
is not a multiple of the run's step the component runs at the system step).
``None`` (default): the system step.  In the SSD it is our annotation
``org.imhydraulics.rate`` on the component; SSP has no field for it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Union

ParamValue = Union[float, int, bool, str]


from cosim.errors import InputError


class SystemDescriptionError(InputError):
    """A system description is inconsistent (unknown component, variable, cycle...)."""


@dataclass(frozen=True)
class Component:
    name: str
    fmu: Path
    parameters: dict[str, ParamValue] = field(default_factory=dict)
    #: own communication step [s] (a multiple of the system step), the name of the parameter that
    #: holds it (e.g. "sample_time"), or None: the system step (module docstring)
    step: float | str | None = None

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum():
            raise SystemDescriptionError(f"component name must be alphanumeric/underscore, got {self.name!r}")
        object.__setattr__(self, "fmu", Path(self.fmu))
        st = self.step
        if st is None:
            return
        if isinstance(st, str):
            if not st.isidentifier():
                raise SystemDescriptionError(f"component {self.name!r}: step must be a number of seconds or the name "
                                             f"of a parameter, got {st!r}")
            return
        if isinstance(st, bool) or not isinstance(st, (int, float)) or not (math.isfinite(st) and st > 0):
            raise SystemDescriptionError(f"component {self.name!r}: step must be a finite number of seconds > 0 "
                                         f"(a multiple of the system step), got {st!r}")
        object.__setattr__(self, "step", float(st))


def rate_of(step: float, system_step: float) -> int | None:
    """m when ``step`` is m >= 1 times ``system_step`` (within 1e-9 relative), else None."""
    m = round(step / system_step)
    if m >= 1 and abs(step - m * system_step) <= 1e-9 * step:
        return int(m)
    return None


@dataclass(frozen=True)
class Connection:
    """``dst = factor * src + offset`` (SSP's linear transformation / unit conversion; Real only)."""

    src: str  #: "component.variable"
    dst: str  #: "component.variable"
    factor: float = 1.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        for end in (self.src, self.dst):
            if end.count(".") < 1:
                raise SystemDescriptionError(f"connection end must be 'component.variable', got {end!r}")
        for name in ("factor", "offset"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or v != v or v in (float("inf"), float("-inf")):
                raise SystemDescriptionError(f"connection {self.src} -> {self.dst}: {name} must be a finite "
                                             f"number, got {v!r}")
        if self.factor == 0:
            raise SystemDescriptionError(f"connection {self.src} -> {self.dst}: factor must not be 0")

    @property
    def identity(self) -> bool:
        return self.factor == 1.0 and self.offset == 0.0

    @property
    def src_component(self) -> str:
        return self.src.split(".", 1)[0]

    @property
    def src_variable(self) -> str:
        return self.src.split(".", 1)[1]

    @property
    def dst_component(self) -> str:
        return self.dst.split(".", 1)[0]

    @property
    def dst_variable(self) -> str:
        return self.dst.split(".", 1)[1]


@dataclass(frozen=True)
class System:
    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    step_size: float = 1.0e-3
    stop_time: float = 1.0
    init_bindings: tuple[Connection, ...] = ()  #: output -> parameter, applied at initialization

    def __post_init__(self) -> None:
        names = [c.name for c in self.components]
        if len(set(names)) != len(names):
            raise SystemDescriptionError(f"duplicate component names in {names}")
        if not (self.step_size > 0.0):
            raise SystemDescriptionError(f"step_size must be > 0, got {self.step_size!r}")
        if not (self.stop_time > 0.0):
            raise SystemDescriptionError(f"stop_time must be > 0, got {self.stop_time!r}")
        dsts = set()
        for c in self.connections:
            for comp in (c.src_component, c.dst_component):
                if comp not in names:
                    raise SystemDescriptionError(f"connection {c.src} -> {c.dst}: unknown component {comp!r}")
            if c.dst in dsts:
                raise SystemDescriptionError(f"input {c.dst} is connected twice")
            dsts.add(c.dst)
        object.__setattr__(self, "init_bindings", tuple(self.init_bindings))
        bound = set()
        for b in self.init_bindings:
            if not isinstance(b, Connection):
                raise SystemDescriptionError(f"init_bindings entries must be Connection, got {b!r}")
            for comp in (b.src_component, b.dst_component):
                if comp not in names:
                    raise SystemDescriptionError(f"init binding {b.src} -> {b.dst}: unknown component {comp!r}")
            if b.dst in bound:
                raise SystemDescriptionError(f"parameter {b.dst} is bound twice")
            if b.dst in dsts:
                raise SystemDescriptionError(f"{b.dst} is both a connection input and an init-binding parameter")
            if b.dst_variable in next(c for c in self.components if c.name == b.dst_component).parameters:
                raise SystemDescriptionError(f"parameter {b.dst} has a value in the component's parameters and an "
                                   f"init binding; give it one or the other")
            bound.add(b.dst)
        for c in self.components:
            if isinstance(c.step, float) and rate_of(c.step, self.step_size) is None:
                raise SystemDescriptionError(f"component {c.name!r}: step {c.step!r} s is not a positive multiple of "
                                             f"the system step {self.step_size!r} s")

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise SystemDescriptionError(f"no component {name!r} in system {self.name!r}")

    def with_component(self, name: str, fmu: Path | str | None = None, **parameters: ParamValue) -> "System":
        """A copy with one component's FMU replaced and/or parameters updated (vendor swap)."""
        comps = []
        found = False
        for c in self.components:
            if c.name == name:
                found = True
                params = dict(c.parameters)
                params.update(parameters)
                c = Component(c.name, Path(fmu) if fmu is not None else c.fmu, params, c.step)
            comps.append(c)
        if not found:
            raise SystemDescriptionError(f"no component {name!r} in system {self.name!r}")
        return System(self.name, tuple(comps), self.connections, self.step_size, self.stop_time,
                      self.init_bindings)

    def with_steps(self, **steps: float | str | None) -> "System":
        """A copy with the given components' own steps (``Component.step``; None: the system step)."""
        for n in steps:
            self.component(n)
        comps = tuple(replace(c, step=steps[c.name]) if c.name in steps else c for c in self.components)
        return replace(self, components=comps)

    def single_rate(self) -> "System":
        """A copy in which every component steps at the system step."""
        return replace(self, components=tuple(replace(c, step=None) for c in self.components))
