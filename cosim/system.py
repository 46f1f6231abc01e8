"""System description: FMU instances, their parameters and the connections between them.

A :class:`System` is what a co-simulation run needs to know about the plant and
controller: which FMU each box is, with which parameter values, and which output
feeds which input.  It is written to and read from SSP 1.0 ``SystemStructure.ssd``
files by :mod:`cosim.ssp`, so that another SSP-capable tool (e.g. the native
``ecos`` engine) can run the same system.

The order of ``components`` is the order in which the fixed-step master steps
them (Gauss-Seidel): a component sees the outputs of the components before it
at the end of the current step and those after it at the start of the step.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Union

ParamValue = Union[float, int, bool, str]


class SystemError_(ValueError):
    """A system description is inconsistent (unknown component, variable, cycle...)."""


@dataclass(frozen=True)
class Component:
    name: str
    fmu: Path
    parameters: dict[str, ParamValue] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum():
            raise SystemError_(f"component name must be alphanumeric/underscore, got {self.name!r}")
        object.__setattr__(self, "fmu", Path(self.fmu))


@dataclass(frozen=True)
class Connection:
    src: str  #: "component.variable"
    dst: str  #: "component.variable"

    def __post_init__(self) -> None:
        for end in (self.src, self.dst):
            if end.count(".") < 1:
                raise SystemError_(f"connection end must be 'component.variable', got {end!r}")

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

    def __post_init__(self) -> None:
        names = [c.name for c in self.components]
        if len(set(names)) != len(names):
            raise SystemError_(f"duplicate component names in {names}")
        if not (self.step_size > 0.0):
            raise SystemError_(f"step_size must be > 0, got {self.step_size!r}")
        if not (self.stop_time > 0.0):
            raise SystemError_(f"stop_time must be > 0, got {self.stop_time!r}")
        dsts = set()
        for c in self.connections:
            for comp in (c.src_component, c.dst_component):
                if comp not in names:
                    raise SystemError_(f"connection {c.src} -> {c.dst}: unknown component {comp!r}")
            if c.dst in dsts:
                raise SystemError_(f"input {c.dst} is connected twice")
            dsts.add(c.dst)

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise SystemError_(f"no component {name!r} in system {self.name!r}")

    def with_component(self, name: str, fmu: Path | str | None = None, **parameters: ParamValue) -> "System":
        """A copy with one component's FMU replaced and/or parameters updated (vendor swap)."""
        comps = []
        found = False
        for c in self.components:
            if c.name == name:
                found = True
                params = dict(c.parameters)
                params.update(parameters)
                c = Component(c.name, Path(fmu) if fmu is not None else c.fmu, params)
            comps.append(c)
        if not found:
            raise SystemError_(f"no component {name!r} in system {self.name!r}")
        return System(self.name, tuple(comps), self.connections, self.step_size, self.stop_time)
