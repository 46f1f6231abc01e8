"""Plain-Python slaves with the interface of cosim.execution.FmuSlave, and an Execution of them.

They let the stepping algorithms, the observers and the master's loop be tested
fast and exactly, without FMUs.  A MockSlave holds named values; ``step(slave,
t, h)`` advances them (inputs are what the routes set before the step).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

from cosim.errors import FMIError
from cosim.execution import Execution, Var
from cosim.system import Component, Connection, System


class MockSlave:
    def __init__(self, name: str, variables: dict[str, tuple[str, float]], step: Callable,
                 bounds: dict[str, tuple[float, float]] | None = None):
        """``variables``: name -> (causality, initial value); ``bounds``: name -> (min, max)."""
        self.name = name
        self.can_rollback = True
        self.vars: dict[str, Var] = {}
        self.values: list[float] = []
        for i, (n, (caus, v0)) in enumerate(variables.items()):
            lo, hi = (bounds or {}).get(n, (None, None))
            self.vars[n] = Var(n, i, "Real", caus, "continuous" if caus != "parameter" else "fixed",
                               None, lo, hi)
            self.values.append(float(v0))
        self._step = step
        self.log: list[str] = []
        self.calls: list[tuple[str, float, float]] = []  # ("step", t, h), ("set_state", ...)
        self.freed = False

    # values by name, for the step functions
    def __getitem__(self, name: str) -> float:
        return self.values[self.vars[name].vr]

    def __setitem__(self, name: str, value: float) -> None:
        self.values[self.vars[name].vr] = float(value)

    def var(self, name: str) -> Var:
        return self.vars[name]

    # the slave interface
    def setup(self, t0, t1):
        pass

    def enter_initialization(self):
        pass

    def exit_initialization(self):
        pass

    def terminate(self):
        pass

    def free(self):
        self.freed = True

    def set_value(self, name, value):
        self[name] = value

    def get_value(self, name, t=0.0):
        return self[name]

    def do_step(self, t: float, h: float) -> None:
        self.calls.append(("step", t, h))
        self._step(self, t, h)

    def get_real(self, vrs, n, buf, t=0.0):
        for i in range(n):
            buf[i] = self.values[vrs[i]]

    def set_real(self, vrs, n, buf, t=0.0):
        for i in range(n):
            self.values[vrs[i]] = buf[i]

    get_integer = get_real
    set_integer = set_real
    get_boolean = get_real
    set_boolean = set_real

    def get_state(self):
        return list(self.values), getattr(self, "memory", None)

    def set_state(self, state):
        self.calls.append(("set_state", math.nan, math.nan))
        self.values = list(state[0])
        if state[1] is not None:
            self.memory = state[1]

    def free_state(self, state):
        pass


def mock_execution(slaves: dict[str, MockSlave]):
    """An Execution class (as cosim.master.simulate's ``execution``) over the given mock slaves."""

    class MockExecution(Execution):
        def load(self):
            self.slaves = {c.name: slaves[c.name] for c in self.system.components}
            self.configure()

        def close(self):
            for sl in self.slaves.values():
                sl.free()

    return MockExecution


def mock_system(names, connections, step_size=1e-3, stop_time=1.0) -> System:
    comps = tuple(Component(n, Path(f"/mock/{n}.fmu")) for n in names)
    return System("mock", comps, tuple(Connection(a, b) for a, b in connections), step_size, stop_time)


# ----------------------------------------------------------------------------- a test system
def feedback_loop(lam: float, x0: float = 1.0, bound: float | None = None):
    """plant: x' = -lam * u (input held over the step: x += -lam h u), output x;
    sensor: y = u (feedthrough sampled at its step).  Closed loop x' = -lam x.

    Gauss-Seidel (plant, sensor) and Jacobi both give x_{k+1} = (1 - lam h) x_k:
    stable for lam h < 2, diverging (|1 - lam h| > 1) beyond.
    """
    def plant_step(s, t, h):
        s["x"] = s["x"] - lam * h * s["u"]

    def sensor_step(s, t, h):
        s["y"] = s["u"]

    plant = MockSlave("plant", {"x": ("output", x0), "u": ("input", x0)}, plant_step,
                      bounds=None if bound is None else {"x": (-bound, bound)})
    sensor = MockSlave("sensor", {"y": ("output", x0), "u": ("input", x0)}, sensor_step)
    return {"plant": plant, "sensor": sensor}, [("sensor.y", "plant.u"), ("plant.x", "sensor.u")]


def failing(kind: str, at: float):
    """A slave whose step fails at t >= ``at``: 'fmi' (FMIError), 'stop' (asks to end the run)."""
    from cosim.execution import StopRequested

    def step(s, t, h):
        if t + h > at + 1e-12:
            if kind == "fmi":
                raise FMIError(f"{s.name}: fmi2DoStep returned Error at t = {t:.6g} s (mock)", time=t)
            raise StopRequested(s.name, t)
        s["z"] = s["z"] + h

    return MockSlave("box", {"z": ("output", 0.0)}, step)
