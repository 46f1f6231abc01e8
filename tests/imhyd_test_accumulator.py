"""Test fixture FMU (not part of the product): a stateful slave for the FMU infrastructure tests.

Its model keeps memory outside the registered FMI variables (a numpy state
array with get_state()/set_state(), like the project's integrators, valves and
controllers), so the FMU-state and reset tests can see whether the base class
saves and restores it.  y = gain * (running integral of u) + (number of steps)
* 1e-3, with the step count and the integral held only in the model's state.
"""
import numpy as np

from fmu_src.fmubase import ModelFmu, Var
from models.machines import require_positive


class _Memory:
    """Toy model: forward-Euler integral of u and a step counter."""

    def __init__(self, gain):
        self.gain = require_positive("gain", gain)
        self.state = np.zeros(2)

    def advance(self, u, dt):
        self.state[0] += u * dt
        self.state[1] += 1.0
        return self.gain * self.state[0] + 1e-3 * self.state[1]

    def get_state(self):
        return self.state.copy()

    def set_state(self, s):
        self.state = np.array(s, dtype=float)


class Accumulator(ModelFmu):
    description = "test fixture: integral of the input with hidden model memory"
    variables = (
        Var("gain", "parameter", "fixed", 2.0, "1", "output gain (must be > 0)"),
        Var("u", "input", "continuous", 1.0, "m/s", "integrated input"),
        Var("y", "output", "continuous", None, "m", "gain * integral of u + 1e-3 * steps"),
        Var("n_steps", "output", "discrete", 0, None, "steps taken (Integer)"),
    )

    def build(self):
        self.model = _Memory(self.gain)
        self.y = 0.0

    def step(self, t, dt):
        self.y = self.model.advance(self.u, dt)
        self.n_steps = int(self.model.state[1])
