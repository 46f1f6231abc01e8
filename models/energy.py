"""Power and energy accounting of the four-valve actuator.

Power balance (derived from the node equations of
:mod:`models.hydraulics.actuator`, all pressures gauge, tank at p_t):
multiply each node's continuity equation by its pressure and add,

    p_s Q_pump = sum_valves dp_j Q_j                       (throttling, eq. 5.12 flows)
               + (p_r - p_t) Q_check + (p_t - p_r) Q_makeup + (p_s - p_t) Q_relief
               + (p_s - p_r) Q_reducer                    (makeup reducing valve, p_r_cmd)
               + p_t (Q_check + Q_relief - Q_makeup)      (delivered to the tank; 0 if vented)
               + F_hyd v                                  (F_hyd = p_a A_a - p_b A_b)
               + sum_nodes p_i (Q_net,i - dV_i/dt)        (compression power)

and, for the rigid load, F_hyd v = d/dt(M v^2/2) + F_ext v + F_f v - F_stop v.
Integrated over a run:

    E_pump = E_throttle + E_check + E_makeup + E_reducer + E_relief + E_tank
             + W_useful + dE_kin + W_friction + W_stop + E_compression.

All terms are accumulator states integrated with the same TR-BDF2 tableau as
the physics, so the balance closes to the integration error; the test checks
it against < 0.5 % of E_pump.

Stored compression energy.  For a closed volume V of liquid with bulk modulus
B(p), the work done compressing it from 0 to p is
``E = int_0^p p' dV_c = V int_0^p p'/B(p') dp'`` (dV_c = V dp / B), which is
``V p^2 / (2 B)`` for constant B (:func:`stored_compression_energy`).  In the
thesis' linearised continuity equation (eq. 5.16-5.17) the chamber volume
changes while pressurised, and ``d/dt (V p^2/2B) = p V/B dp/dt + p^2/(2B)
dV/dt``: the state function misses the second term (of relative size
p/(2B), about 1.4 % of the piston work at 20 MPa and B = 700 MPa).  The balance
therefore uses the path integral ``E_compression = int p (Q_net - dV/dt) dt``
(the compression work actually done in the model); the state-function estimate
is reported beside it (``stored_state_function``) for information.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import quad

from models.hydraulics import chamber as ch
from models.hydraulics.actuator import IDX, U_M, FourValveActuator
from models.machines import Fluid, VALVE_NAMES

__all__ = ["stored_compression_energy", "energy_balance"]


def stored_compression_energy(fluid: Fluid, V: float, p: float) -> float:
    """Elastic energy [J] of liquid volume V compressed from 0 to gauge p (see module doc)."""
    if fluid.air_fraction <= 0.0:
        return V * p * p / (2.0 * fluid.bulk_modulus)
    val, _ = quad(lambda pp: pp / ch.bulk_modulus(fluid, pp), 0.0, p)
    return V * val


def _stored_all(act: FourValveActuator, y: np.ndarray) -> dict[str, float]:
    m = act.m
    Va, Vb, _, _ = ch.chamber_volumes(m.cylinder, y[0], 0.0)
    fl = m.fluid
    p = [ch.pressure_from_state(fl, float(y[k]))[0] for k in (2, 3, 4, 5)]
    return {
        "a": stored_compression_energy(fl, Va, p[0]),
        "b": stored_compression_energy(fl, Vb, p[1]),
        "s": stored_compression_energy(fl, m.pump.V_supply, p[2]),
        "r": stored_compression_energy(fl, m.return_line.V_return, p[3]),
    }


def energy_balance(act: FourValveActuator, y0, y1) -> dict[str, float]:
    """Energy terms [J] between two states of ``act`` (from ``get_state``) and the residual.

    Returns a dict with E_pump, E_throttle_<valve>, E_throttle, E_check,
    E_makeup, E_reducer, E_relief, E_tank, W_useful, dE_kin, W_friction, W_stop,
    E_compression (path integral, per node too), stored_state_function (change
    of sum V p^2/2B), residual and rel_residual (residual / E_pump).
    """
    y0 = np.asarray(y0, dtype=float)
    y1 = np.asarray(y1, dtype=float)
    d = y1 - y0
    out: dict[str, float] = {}
    out["E_pump"] = float(d[IDX["E_pump"]])
    thr = 0.0
    for n in VALVE_NAMES:
        e = float(d[IDX[f"E_thr_{n}"]])
        out[f"E_throttle_{n}"] = e
        thr += e
    out["E_throttle"] = thr
    for k in ("E_check", "E_makeup", "E_reducer", "E_relief", "E_tank"):
        out[k] = float(d[IDX[k]])
    out["W_useful"] = float(d[IDX["W_load"]])
    out["W_friction"] = float(d[IDX["W_fric"]])
    out["W_stop"] = float(d[IDX["W_stop"]])
    if act.mechanics:
        M = float(act.u[U_M])  # the held moving mass (default machine.load.mass)
        out["dE_kin"] = 0.5 * M * (y1[1] ** 2 - y0[1] ** 2)
    else:
        out["dE_kin"] = 0.0
    comp = 0.0
    for n in ("a", "b", "s", "r"):
        e = float(d[IDX[f"E_comp_{n}"]])
        out[f"E_compression_{n}"] = e
        comp += e
    out["E_compression"] = comp
    s0, s1 = _stored_all(act, y0), _stored_all(act, y1)
    out["stored_state_function"] = sum(s1.values()) - sum(s0.values())
    losses = thr + out["E_check"] + out["E_makeup"] + out["E_reducer"] + out["E_relief"] + out["E_tank"]
    out["losses"] = losses
    rhs = losses + out["W_useful"] + out["dE_kin"] + out["W_friction"] + out["W_stop"] + comp
    out["residual"] = out["E_pump"] - rhs
    out["rel_residual"] = out["residual"] / out["E_pump"] if out["E_pump"] != 0.0 else math.inf
    return out
