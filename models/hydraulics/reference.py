"""Reference solution of the actuator ODE with scipy's Radau (rtol 1e-9), for tests.

Uses :meth:`FourValveActuator.derivatives` (the same physics the TR-BDF2
stepper integrates) with inputs held piecewise constant on the same sample
grid as the stepper, integrating interval by interval only where the inputs
change (each change restarts Radau, as a zero-order hold requires).
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from models.hydraulics.actuator import IDX, INPUT_NAMES, N_DYN, N_ODE, FourValveActuator

__all__ = ["reference_atol", "simulate_reference", "simulate_stepper", "inputs_vector", "radau_zero_order_hold"]


def inputs_vector(act: FourValveActuator, inputs: dict) -> np.ndarray:
    """Input array (INPUT_NAMES order) from a dict, defaults from the actuator's current inputs."""
    u = act.u.copy()
    for k, v in inputs.items():
        key = {"x": "x_in", "v": "v_in"}.get(k, k)
        u[INPUT_NAMES.index(key)] = float(v)
    return u


def reference_atol(act: FourValveActuator) -> np.ndarray:
    """Absolute tolerances per ODE state (tuned to the magnitudes of each state)."""
    atol = np.empty(N_ODE)
    atol[:N_DYN] = act.atol * 1e-3
    atol[N_DYN:] = 1e-4  # energies [J]
    atol[IDX["Vin_a"]] = atol[IDX["Vin_b"]] = 1e-10
    atol[IDX["t_cav_a"]] = atol[IDX["t_cav_b"]] = 1e-8
    return atol


def simulate_reference(act: FourValveActuator, schedule: Callable[[float], dict], t_end: float,
                       dt: float, rtol: float = 1e-9, atol: np.ndarray | None = None):
    """Integrate from the actuator's current state with inputs ``schedule(t_k)`` held over [t_k, t_k+dt).

    Returns (t_grid, Y) with Y[k] the ODE state (len 35) at t_grid[k].  The
    actuator object itself is not advanced.
    """
    n = int(round(t_end / dt))
    t_grid = np.arange(n + 1) * dt + act.t
    y = act.get_state()[:N_ODE].copy()
    Y = np.empty((n + 1, N_ODE))
    Y[0] = y
    atol = reference_atol(act) if atol is None else atol
    radau_zero_order_hold(act.derivatives, lambda k: inputs_vector(act, schedule(t_grid[k] - act.t)),
                          t_grid, Y, rtol, atol, "Radau reference")
    return t_grid, Y


def radau_zero_order_hold(derivatives, inputs_at: Callable[[int], np.ndarray], t_grid: np.ndarray,
                          Y: np.ndarray, rtol: float, atol: np.ndarray, label: str) -> None:
    """Fill Y[1:] by Radau from Y[0], inputs ``inputs_at(k)`` held over [t_k, t_k+1).

    Integrates in one piece over every run of samples with equal inputs and
    restarts where the inputs change (a zero-order hold).  Shared by the
    actuator and the monolithic plant references.
    """
    n = len(t_grid) - 1
    y = Y[0].copy()
    k = 0
    while k < n:
        u = inputs_at(k)
        k2 = k + 1
        while k2 < n and np.array_equal(inputs_at(k2), u):
            k2 += 1
        sol = solve_ivp(lambda t, yy: derivatives(t, yy, u), (t_grid[k], t_grid[k2]), y,
                        method="Radau", rtol=rtol, atol=atol, t_eval=t_grid[k + 1:k2 + 1])
        if not sol.success:
            raise RuntimeError(f"{label} failed: {sol.message}")
        Y[k + 1:k2 + 1] = sol.y.T
        y = sol.y[:, -1].copy()
        k = k2


def simulate_stepper(act: FourValveActuator, schedule: Callable[[float], dict], t_end: float,
                     dt: float, record: Sequence[str] = ()):
    """Advance ``act`` with ``step(dt)``; returns (t_grid, Y states, dict of recorded outputs)."""
    n = int(round(t_end / dt))
    t0 = act.t
    Y = np.empty((n + 1, N_ODE))
    Y[0] = act.get_state()[:N_ODE]
    rec = {k: np.empty(n + 1) for k in record}
    if record:
        o = act.outputs()
        for kk in record:
            rec[kk][0] = o[kk]
    for k in range(n):
        o = act.step(dt, schedule(k * dt))
        Y[k + 1] = act.get_state()[:N_ODE]
        for kk in record:
            rec[kk][k + 1] = o[kk]
    return t0 + np.arange(n + 1) * dt, Y, rec
