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

Kernels (docs/kernels.md): the right-hand side, the context (the clipped requests, the system
request, the total flow) and the outputs are :func:`~models.compiled.jitable` functions over a
parameter record (:class:`PumpParams`) and flat arrays; one step (context, TR-BDF2 integration
by :func:`~models.hydraulics.integrator.make_integrator`, outputs) is one compiled entry.
``compiled=False`` (or ``IMHYD_KERNELS=python``) runs the same functions as plain Python: the
results are bit-identical (tests/test_pump_kernel.py).  Array layouts for n actuators::

    u   = [p_s_cmd_k (n), Q_s_k (n)]                                    held inputs
    ctx = [p_set, Q_total, p_set_k (n), Q_s_k (n)]                      per-step context
    y   = [p_sys, E_pump, E_relief, E_compression, E_delivered_k (n), E_prv_k (n), t]
    out = [t, p_sys, p_set, Q_total, Q_pump, Q_relief, P_pump, P_prv_total, E_prv_total,
           p_s_k (n), P_prv_k (n), the accumulators of y (3 + 2n)]      (:attr:`output_names`)
"""
from __future__ import annotations

import collections
import math
from typing import Sequence

import numpy as np

from models.compiled import COMPILED, entry, jitable, pure, record, specialize
from models.hydraulics.chamber import bulk_modulus
from models.hydraulics.integrator import (OK, S_JAC, KernelStepper, make_integrator, memory_layout, pack_memory,
                                          reset_memory, unpack_memory)
from models.hydraulics.pump import pressure_setpoint, pump_flow, relief_flow
from models.machines import Fluid, Machine, ParameterError, Pump, require_finite, require_positive

__all__ = ["PumpStation", "PumpParams", "reducing_valve_outlet", "exact_sum"]

#: the station's parameters as the kernels see them (:func:`models.compiled.record`)
PumpParams = collections.namedtuple("PumpParams", "pump fl V K_relief p_laminar")

C_PSET, C_QTOT, C_K = 0, 1, 2  #: ctx: system request, total flow, first per-actuator entry
O_T, O_PSYS, O_PSET, O_QTOT, O_QPUMP, O_QREL, O_PPUMP, O_PPRV, O_EPRV, O_K = range(10)  #: out layout
_SEQ = (list, tuple)
_O_SCALARS = ("t", "p_sys", "p_set", "Q_total", "Q_pump", "Q_relief", "P_pump", "P_prv_total", "E_prv_total")


@jitable
def reducing_valve_outlet(p_sys: float, p_set: float, Q: float, p_set_system: float | None = None) -> float:
    """Ideal pressure-reducing valve (thesis 5.4.x): outlet min(p_sys, p_set); p_sys for reverse
    flow, and for the actuator whose request is the system request (``p_set >= p_set_system``)."""
    if Q < 0.0 or (p_set_system is not None and p_set >= p_set_system):
        return p_sys
    return min(p_sys, p_set)


@jitable
def exact_sum(a, i0, n, partials):
    """``math.fsum(a[i0:i0 + n])``: the correctly rounded sum (Shewchuk's partials with CPython's
    final rounding, the same floating-point operations as CPython's fsum for finite values whose
    partial sums do not overflow);
    ``partials``: scratch of at least n floats."""
    m = 0
    for k in range(i0, i0 + n):
        x = a[k]
        i = 0
        for j in range(m):
            y = partials[j]
            if abs(x) < abs(y):
                x, y = y, x
            hi = x + y
            lo = y - (hi - x)
            if lo != 0.0:
                partials[i] = lo
                i += 1
            x = hi
        partials[i] = x
        m = i + 1
    hi = 0.0
    if m > 0:
        m -= 1
        hi = partials[m]
        lo = 0.0
        while m > 0:
            x = hi
            m -= 1
            y = partials[m]
            hi = x + y
            lo = y - (hi - x)
            if lo != 0.0:
                break
        # half-even rounding of hi + lo + the partials below (what CPython's fsum does)
        if m > 0 and ((lo < 0.0 and partials[m - 1] < 0.0) or (lo > 0.0 and partials[m - 1] > 0.0)):
            y = lo * 2.0
            x = hi + y
            if y == x - hi:
                hi = x
    return hi


# ------------------------------------------------------------------ kernels
@jitable
def context(P, u, ctx):
    """Per-step constants of inputs u into ctx (module docstring): the clipped requests
    (:func:`~models.hydraulics.pump.pressure_setpoint`), the largest of them, the flows and their
    exact sum.  The inputs are validated before (:meth:`PumpStation.set_inputs`)."""
    n = u.shape[0] // 2
    p_set = -math.inf
    for k in range(n):
        ps = pressure_setpoint(P.pump, u[k])
        ctx[C_K + k] = ps
        if ps > p_set:
            p_set = ps
        ctx[C_K + n + k] = u[n + k]
    ctx[C_PSET] = p_set
    ctx[C_QTOT] = exact_sum(u, n, n, np.empty(n))


@jitable
def _flows(P, ctx, p_sys):
    """(B_eff, Q_pump, Q_relief) at system pressure p_sys."""
    B = bulk_modulus(P.fl, p_sys)
    Q_pump = pump_flow(P.pump, ctx[C_PSET], p_sys, ctx[C_QTOT], P.V / B)
    Q_rel = relief_flow(P.pump, P.K_relief, p_sys, 0.0, P.p_laminar)
    return B, Q_pump, Q_rel


@jitable
def rhs(P, ctx, z, f, g):
    """dp_sys/dt into f[0], the accumulators' rates (y's order) into g (module docstring)."""
    n = (ctx.shape[0] - C_K) // 2
    p_sys = z[0]
    B, Q_pump, Q_rel = _flows(P, ctx, p_sys)
    net = Q_pump - ctx[C_QTOT] - Q_rel
    f[0] = B / P.V * net
    g[0] = p_sys * Q_pump
    g[1] = p_sys * Q_rel
    g[2] = p_sys * net
    for k in range(n):
        q = ctx[C_K + n + k]
        pk = reducing_valve_outlet(p_sys, ctx[C_K + k], q, ctx[C_PSET])
        g[3 + k] = pk * q
        g[3 + n + k] = (p_sys - pk) * q


@jitable
def _no_projection(P, ctx, z):
    return False


_integrate, _integrate_jacobian = make_integrator(rhs, _no_projection)


@jitable
def _update_context(P, u, ctx, uc):
    for i in range(u.shape[0]):
        if u[i] != uc[i] or not math.isfinite(uc[i]):
            context(P, u, ctx)
            for k in range(u.shape[0]):
                uc[k] = u[k]
            return


@jitable
def _outputs_at(P, y, ctx, out):
    n = (ctx.shape[0] - C_K) // 2
    p_sys = y[0]
    B, Q_pump, Q_rel = _flows(P, ctx, p_sys)
    out[O_T] = y[y.shape[0] - 1]
    out[O_PSYS] = p_sys
    out[O_PSET] = ctx[C_PSET]
    out[O_QTOT] = ctx[C_QTOT]
    out[O_QPUMP] = Q_pump
    out[O_QREL] = Q_rel
    out[O_PPUMP] = p_sys * Q_pump
    P_prv = 0.0
    E_prv = 0.0
    for k in range(n):
        q = ctx[C_K + n + k]
        pk = reducing_valve_outlet(p_sys, ctx[C_K + k], q, ctx[C_PSET])
        out[O_K + k] = pk
        out[O_K + n + k] = (p_sys - pk) * q
        P_prv += out[O_K + n + k]
        E_prv += y[4 + n + k]
    out[O_PPRV] = P_prv
    out[O_EPRV] = E_prv
    for j in range(3 + 2 * n):
        out[O_K + 2 * n + j] = y[1 + j]


def _step(P, u, y, ynew, dt, atol, rtol, fd, h_init, h_min, max_newton, S, J, LU, piv, zJ, ctx, uc, out):
    """One station step of dt with inputs u held: y -> ynew, outputs at ynew into out; returns the
    integrator's status (OK, or an underflow code), or -1 - j for a non-finite state j.
    ctx is re-evaluated only if u differs from uc, the inputs it was evaluated for (then uc = u)."""
    _update_context(P, u, ctx, uc)
    ny = y.shape[0]
    z = np.empty(1)
    z[0] = y[0]
    q = y[1:ny - 1].copy()
    status = _integrate(P, ctx, z, q, dt, atol, rtol, fd, h_init, h_min, max_newton, S, J, LU, piv, zJ)
    if status != OK:
        return status
    ynew[0] = z[0]
    for i in range(ny - 2):
        ynew[1 + i] = q[i]
    ynew[ny - 1] = y[ny - 1] + dt
    for i in range(ny):
        if not math.isfinite(ynew[i]):
            return -1 - i
    _outputs_at(P, ynew, ctx, out)
    return OK


def _outputs(P, u, y, ctx, uc, out):
    """The outputs (out layout) at state y with inputs u (ctx, uc as in _step)."""
    _update_context(P, u, ctx, uc)
    _outputs_at(P, y, ctx, out)


def _jacobian(P, u, z, fd, S, J):
    """Re-evaluate the stepper's Jacobian at (z, u) (a restored state, see set_state)."""
    n = u.shape[0] // 2
    ctx = np.empty(C_K + 2 * n)
    context(P, u, ctx)
    f0 = np.empty(1)
    g = np.empty(3 + 2 * n)
    rhs(P, ctx, z, f0, g)
    _integrate_jacobian(P, ctx, z, f0, fd, S, J, g)


#: the compiled entries (numba) and the same functions run by the interpreter
_COMPILED_ENTRIES = (entry(_step), entry(_outputs), entry(_jacobian))
_PURE_ENTRIES = tuple(pure(e) for e in _COMPILED_ENTRIES)


class PumpStation(KernelStepper):
    """One pressure-controlled pump, a system node and one reducing valve per actuator.

    Parameters
    ----------
    pump: pump parameters (``machine.pump``); fluid: for the bulk modulus.
    names: one name per actuator (e.g. ``("ext", "boom")``), used in outputs.
    V_system: system node volume [m^3] (default ``pump.V_supply``).
    K_relief: relief conductance (default: that of the actuator model, the
        return check K_check of ``machine.return_line`` must then be given).
    p_sys0: initial system pressure (default p_min).
    compiled: run the compiled kernels (default :data:`models.compiled.COMPILED`); False runs
        the same functions as plain Python (equivalence tests, benchmarks).
    """

    #: the integrator's settings (:func:`models.hydraulics.integrator.make_integrator`)
    H_INIT = 1e-4  #: first internal step-size proposal [s]
    H_MIN = 1e-10  #: smallest internal step [s] before IntegrationError
    MAX_NEWTON = 6  #: Newton iterations per implicit stage
    ATOL = 2e3  #: absolute tolerance of p_sys [Pa]
    FD_SCALE = 1e5  #: finite-difference scale of p_sys [Pa]

    def __init__(self, pump: Pump, fluid: Fluid, names: Sequence[str], K_relief: float,
                 V_system: float | None = None, p_sys0: float | None = None, rtol: float = 1e-5,
                 p_laminar: float = 0.1e6, compiled: bool | None = None):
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
        self.n = n = len(names)
        self.V = require_positive("V_system", pump.V_supply if V_system is None else V_system)
        self.K_relief = require_positive("K_relief", K_relief)
        self.p_laminar = require_positive("p_laminar", p_laminar)
        self.rtol = require_positive("rtol", rtol)
        self.compiled = COMPILED if compiled is None else bool(compiled)
        self.P = PumpParams(record(pump), record(fluid), self.V, self.K_relief, self.p_laminar)
        #: accumulators: E_pump, E_relief, E_compression, E_delivered_k (n), E_prv_k (n)
        self.acc_names = (("E_pump", "E_relief", "E_compression") + tuple(f"E_delivered_{k}" for k in names)
                          + tuple(f"E_prv_{k}" for k in names))
        self.state_names = ("p_sys",) + self.acc_names + ("t",)
        self.full_state_names = (self.state_names + tuple(f"u_p_s_cmd_{k}" for k in names)
                                 + tuple(f"u_Q_s_{k}" for k in names) + ("h_next", "jac_valid", "zJ_p_sys")
                                 + tuple(f"uJ_p_s_cmd_{k}" for k in names) + tuple(f"uJ_Q_s_{k}" for k in names))
        #: names of :meth:`output_array`'s entries
        self.output_names = (_O_SCALARS + tuple(f"p_s_{k}" for k in names) + tuple(f"P_prv_{k}" for k in names)
                             + self.acc_names)
        self._atol = np.array([self.ATOL])
        self._fd = np.array([self.FD_SCALE])
        lay = memory_layout(1)
        self._S = np.zeros(lay["S"])
        self._J = np.zeros(lay["J"])
        self._LU = np.zeros(lay["LU"])
        self._piv = np.zeros(lay["piv"], dtype=np.int64)
        self._zJ = np.zeros(lay["zJ"])
        self._uJ = np.zeros(2 * n)
        self._ctx = np.zeros(C_K + 2 * n)
        self._uc = np.full(2 * n, np.nan)  # the inputs self._ctx belongs to (NaN: none yet)
        self._out = np.zeros(len(self.output_names))
        self._out_valid = False
        self._u = np.concatenate([np.full(n, float(pump.p_min)), np.zeros(n)])
        self._y = np.zeros(len(self.state_names))
        self._ynew = np.zeros(len(self.state_names))
        self._bind_kernels()
        self.reset(pump.p_min if p_sys0 is None else p_sys0)

    def _bind_kernels(self) -> None:
        step, outputs, jacobian = _COMPILED_ENTRIES if self.compiled else _PURE_ENTRIES
        P, S, J, u, y, ctx = self.P, self._S, self._J, self._u, self._y, self._ctx
        self._step_k = specialize(step, P, u, y, y, 1e-3, self._atol, self.rtol, self._fd, self.H_INIT,
                                  self.H_MIN, self.MAX_NEWTON, S, J, self._LU, self._piv, self._zJ, ctx, self._uc,
                                  self._out)
        self._outputs_k = specialize(outputs, P, u, y, ctx, self._uc, self._out)
        self._jacobian_k = specialize(jacobian, P, u, self._zJ, self._fd, S, J)

    @classmethod
    def from_machine(cls, machine: Machine, names: Sequence[str] = ("a1", "a2"), **kw) -> "PumpStation":
        """Station with the pump, fluid and relief of a machine file (e.g. telehandler_extender)."""
        if not isinstance(machine, Machine):
            raise ParameterError(f"machine must be a models.machines.Machine, got {machine!r}")
        kw.setdefault("p_laminar", machine.valves.sa.p_laminar)
        return cls(machine.pump, machine.fluid, names, K_relief=machine.return_line.K_check, **kw)

    # ----------------------------------------------------------------- state
    def reset(self, p_sys0: float) -> None:
        y = np.zeros(len(self.state_names))
        y[0] = require_finite("p_sys0", p_sys0)
        self._y = y
        reset_memory(self._S, self.H_INIT)
        self._out_valid = False

    # t, u (``[p_s_cmd_k, Q_s_k]``), y (:attr:`state_names`): KernelStepper's properties

    def get_state(self) -> np.ndarray:
        """Physical state, held inputs and stepper memory (names: :attr:`full_state_names`)."""
        return np.concatenate([self._y, self._u, pack_memory(self._S, self._zJ, self._uJ)])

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
            zJ, uJ = unpack_memory(a[ny + 2 * self.n:], 1, 2 * self.n, self._S, self.H_INIT)
        except ValueError as exc:
            raise ParameterError(f"pump station state: {exc}") from None
        if zJ is not None:
            self._jacobian_k(self.P, uJ, zJ, self._fd, self._S, self._J)
            self._S[S_JAC] = 1.0
            self._zJ[:], self._uJ[:] = zJ, uJ
        self._y = a[:ny].copy()
        self._u = a[ny:ny + 2 * self.n].copy()
        self._out_valid = False

    # ------------------------------------------------------------------ step
    def set_inputs(self, p_s_cmd: Sequence[float] | None = None, Q_s: Sequence[float] | None = None) -> None:
        """Pressure requests [Pa] and drawn flows [m^3/s], one per actuator (None keeps)."""
        n = self.n
        if p_s_cmd.__class__ in _SEQ and Q_s.__class__ in _SEQ and len(p_s_cmd) == n == len(Q_s):
            # the common case (the Pump FMU's step): both given as lists of numbers, all finite
            try:
                u = np.array((*p_s_cmd, *Q_s), dtype=float)
            except (TypeError, ValueError):
                u = None
            if u is not None and u.shape == (2 * n,) and math.isfinite(sum(u.tolist())):
                self._u = u
                self._out_valid = False
                return
        u = self._u.copy()  # all or nothing: a bad value leaves the held inputs as they were
        for j, (vals, what) in enumerate(((p_s_cmd, "p_s_cmd"), (Q_s, "Q_s"))):
            if vals is None:
                continue
            try:
                vals = np.atleast_1d(np.asarray(vals, dtype=float))
            except (TypeError, ValueError):
                vals = np.atleast_1d(np.asarray(vals, dtype=object))  # require_finite names the bad one
            if vals.shape != (self.n,):
                raise ParameterError(f"{what} needs {self.n} values (one per actuator {self.names}), "
                                     f"got {vals.shape}")
            if vals.dtype != float or not math.isfinite(vals.sum()):  # one sum: finite when every value is
                for k, v in enumerate(vals):
                    require_finite(f"{what}_{self.names[k]}", v)
            u[j * self.n:(j + 1) * self.n] = vals
        self._u = u
        self._out_valid = False

    def step(self, dt: float, p_s_cmd: Sequence[float] | None = None,
             Q_s: Sequence[float] | None = None) -> dict:
        """Advance by dt [s] with requests and flows held; returns :meth:`outputs`."""
        self.advance(dt, p_s_cmd, Q_s)
        return self.outputs()

    def advance(self, dt: float, p_s_cmd: Sequence[float] | None = None,
                Q_s: Sequence[float] | None = None) -> None:
        """:meth:`step` without building the outputs dict (:meth:`output_array` has them)."""
        dt = require_finite("dt", dt)
        if dt <= 0.0:
            raise ParameterError(f"dt must be > 0, got {dt!r}")
        if p_s_cmd is not None or Q_s is not None:
            self.set_inputs(p_s_cmd, Q_s)
        self._kernel_step(dt)

    def _nonfinite_message(self, j: int) -> str:
        return f"non-finite pump station state at t = {self._ynew[-1]:.6g} s"

    # output_array(): KernelStepper's, in the order of output_names

    def outputs(self) -> dict:
        """p_sys, p_set, p_s_<name>, Q_total, Q_pump, Q_relief, P_pump, P_prv_<name>, energies;
        ``p_s``: the tuple of the p_s_<name>."""
        o = dict(zip(self.output_names, self.output_array().tolist()))
        o["p_s"] = tuple(o[f"p_s_{k}"] for k in self.names)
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
