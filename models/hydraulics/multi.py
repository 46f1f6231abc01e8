"""Several actuators on one pump: system pressure, pressure-reducing valves, pump power.

Thesis 5.4.x "Model for a two-actuator system" (fig. 5.10, near eq. 5.22): one
pressure-controlled pump feeds the four-valve assemblies of several functions
(telehandler extender and boom).  Each actuator computes its own supply
pressure request; the pump must deliver the *largest* one, and the thesis
inserts a valve in each actuator's supply path (K_Ext, K_Boom in fig. 5.10)
that "drops the pressure to the required pressure set by the actuator", so
that every actuator runs as if it had its own pump at its own request.

Model (:class:`PumpStation`):

* requests ``p_set_k = clip(p_s_cmd_k, p_min, p_max)`` (as the single pump,
  :func:`models.hydraulics.pump.pressure_setpoint`); system request
  ``p_set = max_k p_set_k`` (constant within a step, inputs are held);
* system node (the pump outlet, volume ``V_system``, default the machine's
  ``pump.V_supply``): the single-pump equation of
  :mod:`models.hydraulics.pump` with the total draw as the outflow,

      dp_sys/dt = B_eff(p_sys)/V_system (Q_pump - Q_total - Q_relief),
      Q_pump = pump_flow(p_set, p_sys, Q_total),  Q_total = sum_k Q_s_k;

* ideal pressure-reducing valve per actuator (thesis: it drops the pressure to
  the actuator's request; no pressure drop when fully open):
  ``p_s_k = min(p_sys, p_set_k)`` for forward flow of an actuator whose
  request is below the system request.  The actuator(s) that set the system
  request are connected straight to the system node, ``p_s_k = p_sys`` (their
  valve is the wide-open K of fig. 5.10; while p_sys decays after a request
  drop the pump compensator, not a reducing valve, brings it down - exactly
  as for a single actuator, so one actuator reduces to the single-pump model).  A reverse flow
  (Q_s_k < 0, an actuator pushing oil back, e.g. an HSRE transient) passes the
  valve's reverse check: ``p_s_k = p_sys`` (assumed: reducing valves in mobile
  circuits carry a reverse-flow check);
* power: pump ``P_pump = p_sys Q_pump`` (p_sys x total flow in steady state,
  eq. of fig. 5.10), delivered to actuator k ``p_s_k Q_s_k``, throttled in its
  reducing valve ``(p_sys - p_s_k) Q_s_k`` (>= 0), relief ``p_sys Q_relief``,
  compression of the system node ``p_sys (Q_pump - Q_total - Q_relief)``.  They
  add up identically (multiply the node equation by p_sys), and the integrals
  are accumulator states of the same TR-BDF2 tableau, so

      E_pump = sum_k (E_delivered_k + E_prv_k) + E_relief + E_compression.

Co-simulation split (what a Pump FMU wraps; chosen because it keeps every
Actuator FMU unchanged and makes the station a small model with scalar
signals): **inputs** ``p_s_cmd_k`` (each controller's request) and ``Q_s_k``
(the flow actuator k draws from the system node, i.e. the Actuator FMU's
``Q_pump`` output: the delivery into its supply node); **outputs** ``p_sys``,
``p_s_k`` (pressure after the reducing valve, which is fed to actuator k's
``p_s_cmd``), ``Q_total``, ``P_pump``, ``E_pump``, ``P_prv_k``/``E_prv_k`` (reducing
valve losses).  The Actuator FMU's own pump model then stands for the supply
downstream of the reducing valve (it follows p_s_k with its lag ``tau`` and its
q_max) - an approximation: the pump lag acts twice on the highest request.
For one actuator with ``Q_s`` = the actuator's valve flow the station *is*
the single-actuator supply node (test: tests/test_hyd_multi.py).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from models.hydraulics.chamber import bulk_modulus
from models.hydraulics.integrator import IntegrationError, TRBDF2
from models.hydraulics.pump import pressure_setpoint, pump_flow, relief_flow
from models.machines import Fluid, Machine, ParameterError, Pump, require_finite, require_positive

__all__ = ["PumpStation", "reducing_valve_outlet"]


def reducing_valve_outlet(p_sys: float, p_set: float, Q: float, p_set_system: float | None = None) -> float:
    """Ideal pressure-reducing valve (thesis 5.4.x): outlet min(p_sys, p_set); p_sys for reverse
    flow, and for the actuator whose request is the system request (``p_set >= p_set_system``)."""
    if Q < 0.0 or (p_set_system is not None and p_set >= p_set_system):
        return p_sys
    return min(p_sys, p_set)


class PumpStation:
    """One pressure-controlled pump, a system node and one reducing valve per actuator.

    Parameters
    ----------
    pump: pump parameters (``machine.pump``); fluid: for the bulk modulus.
    names: one name per actuator (e.g. ``("ext", "boom")``), used in outputs.
    V_system: system node volume [m^3] (default ``pump.V_supply``).
    K_relief: relief conductance (default: that of the actuator model, the
        return check K_check of ``machine.return_line`` must then be given).
    p_sys0: initial system pressure (default p_min).
    """

    def __init__(self, pump: Pump, fluid: Fluid, names: Sequence[str], K_relief: float,
                 V_system: float | None = None, p_sys0: float | None = None, rtol: float = 1e-5,
                 p_laminar: float = 0.1e6):
        if not isinstance(pump, Pump):
            raise ParameterError(f"pump must be a models.machines.Pump, got {pump!r}")
        if not isinstance(fluid, Fluid):
            raise ParameterError(f"fluid must be a models.machines.Fluid, got {fluid!r}")
        names = tuple(str(n) for n in names)
        if len(names) < 1:
            raise ParameterError(f"names must name at least one actuator, got {names!r}")
        if len(set(names)) != len(names):
            raise ParameterError(f"names must be unique, got {names!r}")
        self.pump, self.fluid, self.names = pump, fluid, names
        self.n = len(names)
        self.V = require_positive("V_system", pump.V_supply if V_system is None else V_system)
        self.K_relief = require_positive("K_relief", K_relief)
        self.p_laminar = require_positive("p_laminar", p_laminar)
        self._stepper = TRBDF2(self._fun, np.array([2e3]), require_positive("rtol", rtol), np.array([1e5]),
                               n_tag=2 * self.n)
        #: accumulators: E_pump, E_relief, E_compression, E_delivered_k (n), E_prv_k (n)
        self.acc_names = (("E_pump", "E_relief", "E_compression") + tuple(f"E_delivered_{k}" for k in names)
                          + tuple(f"E_prv_{k}" for k in names))
        self.state_names = ("p_sys",) + self.acc_names + ("t",)
        self.full_state_names = (self.state_names + tuple(f"u_p_s_cmd_{k}" for k in names)
                                 + tuple(f"u_Q_s_{k}" for k in names) + ("h_next", "jac_valid", "zJ_p_sys")
                                 + tuple(f"uJ_p_s_cmd_{k}" for k in names) + tuple(f"uJ_Q_s_{k}" for k in names))
        self.u = np.concatenate([np.full(self.n, pump.p_min), np.zeros(self.n)])
        self._set_context(self.u)
        self.reset(pump.p_min if p_sys0 is None else p_sys0)

    @classmethod
    def from_machine(cls, machine: Machine, names: Sequence[str] = ("a1", "a2"), **kw) -> "PumpStation":
        """Station with the pump, fluid and relief of a machine file (e.g. telehandler_extender)."""
        if not isinstance(machine, Machine):
            raise ParameterError(f"machine must be a models.machines.Machine, got {machine!r}")
        kw.setdefault("p_laminar", machine.valves.sa.p_laminar)
        return cls(machine.pump, machine.fluid, names, K_relief=machine.return_line.K_check, **kw)

    # ----------------------------------------------------------------- state
    def reset(self, p_sys0: float) -> None:
        self.y = np.zeros(len(self.state_names))
        self.y[0] = require_finite("p_sys0", p_sys0)
        self._stepper.reset_memory()

    @property
    def t(self) -> float:
        return float(self.y[-1])

    def get_state(self) -> np.ndarray:
        """Physical state, held inputs and stepper memory (names: :attr:`full_state_names`)."""
        return np.concatenate([self.y, self.u, self._stepper.memory()])

    def set_state(self, arr) -> None:
        """Restore :meth:`get_state`; the continuation is bit-identical."""
        a = np.array(arr, dtype=float)
        if a.shape != (len(self.full_state_names),):
            raise ParameterError(f"pump station state must have shape ({len(self.full_state_names)},), "
                                 f"got {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            j = int(np.nonzero(bad)[0][0])
            raise ParameterError(f"state[{j}] ({self.full_state_names[j]}) must be finite, got {a[j]!r}")
        ny = len(self.state_names)
        try:
            self._stepper.set_memory(a[ny + 2 * self.n:], self._set_context)
        except ValueError as exc:
            raise ParameterError(f"pump station state: {exc}") from None
        self.y = a[:ny].copy()
        self.u = a[ny:ny + 2 * self.n].copy()
        self._set_context(self.u)

    # --------------------------------------------------------------- physics
    def _set_context(self, u) -> None:
        u = np.asarray(u, dtype=float)
        p_set_k = tuple(pressure_setpoint(self.pump, float(p)) for p in u[:self.n])
        Q_k = tuple(float(q) for q in u[self.n:])
        self._ctx = (p_set_k, max(p_set_k), Q_k, math.fsum(Q_k))

    def _flows(self, p_sys: float, ctx) -> dict:
        p_set_k, p_set, Q_k, Q_tot = ctx
        B = bulk_modulus(self.fluid, p_sys)
        Q_pump = pump_flow(self.pump, p_set, p_sys, Q_tot, self.V / B)
        Q_rel = relief_flow(self.pump, self.K_relief, p_sys, 0.0, self.p_laminar)
        p_k = tuple(reducing_valve_outlet(p_sys, ps, q, p_set) for ps, q in zip(p_set_k, Q_k))
        return dict(B=B, Q_pump=Q_pump, Q_relief=Q_rel, p_k=p_k)

    def _fun(self, z):
        p_sys = float(z[0])
        p_set_k, p_set, Q_k, Q_tot = self._ctx
        fl = self._flows(p_sys, self._ctx)
        net = fl["Q_pump"] - Q_tot - fl["Q_relief"]
        f = np.array([fl["B"] / self.V * net])
        g = ([p_sys * fl["Q_pump"], p_sys * fl["Q_relief"], p_sys * net]
             + [pk * q for pk, q in zip(fl["p_k"], Q_k)]
             + [(p_sys - pk) * q for pk, q in zip(fl["p_k"], Q_k)])
        return f, np.array(g)

    # ------------------------------------------------------------------ step
    def set_inputs(self, p_s_cmd: Sequence[float] | None = None, Q_s: Sequence[float] | None = None) -> None:
        """Pressure requests [Pa] and drawn flows [m^3/s], one per actuator (None keeps)."""
        u = self.u.copy()
        for j, (vals, what) in enumerate(((p_s_cmd, "p_s_cmd"), (Q_s, "Q_s"))):
            if vals is None:
                continue
            vals = np.atleast_1d(np.asarray(vals, dtype=float))
            if vals.shape != (self.n,):
                raise ParameterError(f"{what} needs {self.n} values (one per actuator {self.names}), "
                                     f"got {vals.shape}")
            for k, v in enumerate(vals):
                require_finite(f"{what}_{self.names[k]}", v)
            u[j * self.n:(j + 1) * self.n] = vals
        self.u = u

    def step(self, dt: float, p_s_cmd: Sequence[float] | None = None,
             Q_s: Sequence[float] | None = None) -> dict:
        """Advance by dt [s] with requests and flows held; returns :meth:`outputs`."""
        dt = require_finite("dt", dt)
        if dt <= 0.0:
            raise ParameterError(f"dt must be > 0, got {dt!r}")
        self.set_inputs(p_s_cmd, Q_s)
        self._set_context(self.u)
        self._stepper.tag = self.u
        z1, q1 = self._stepper.integrate(self.y[:1], self.y[1:-1], dt)
        ynew = np.concatenate([z1, q1, [self.y[-1] + dt]])
        if not np.all(np.isfinite(ynew)):
            raise IntegrationError(f"non-finite pump station state at t = {ynew[-1]:.6g} s")
        self.y = ynew
        return self.outputs()

    def outputs(self) -> dict:
        """p_sys, p_set, p_s_<name>, Q_total, Q_pump, Q_relief, P_pump, P_prv_<name>, energies."""
        p_sys = float(self.y[0])
        p_set_k, p_set, Q_k, Q_tot = self._ctx
        fl = self._flows(p_sys, self._ctx)
        o = {"t": self.t, "p_sys": p_sys, "p_set": p_set, "Q_total": Q_tot, "Q_pump": fl["Q_pump"],
             "Q_relief": fl["Q_relief"], "P_pump": p_sys * fl["Q_pump"],
             "p_s": fl["p_k"], "P_prv_total": 0.0}
        for k, name in enumerate(self.names):
            o[f"p_s_{name}"] = fl["p_k"][k]
            o[f"P_prv_{name}"] = (p_sys - fl["p_k"][k]) * Q_k[k]
            o["P_prv_total"] += o[f"P_prv_{name}"]
        for j, n in enumerate(self.acc_names):
            o[n] = float(self.y[1 + j])
        o["E_prv_total"] = float(sum(o[f"E_prv_{k}"] for k in self.names))
        return o

    def power_balance(self, s0, s1) -> dict:
        """Energy terms between two states and residual = E_pump - (delivered + prv + relief + compression)."""
        s0 = np.asarray(s0, dtype=float)
        s1 = np.asarray(s1, dtype=float)
        d = {n: float(s1[1 + j] - s0[1 + j]) for j, n in enumerate(self.acc_names)}
        rhs = d["E_relief"] + d["E_compression"] + sum(d[f"E_delivered_{k}"] + d[f"E_prv_{k}"]
                                                       for k in self.names)
        d["residual"] = d["E_pump"] - rhs
        d["rel_residual"] = d["residual"] / d["E_pump"] if d["E_pump"] else math.inf
        return d
