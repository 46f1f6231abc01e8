"""Four-valve independent-metering actuator: the whole plant of eq. 5.22.

Plant: pump -> supply node p_s -> K_sa / K_sb -> head chamber a / rod chamber b
-> K_at / K_bt -> return node p_r -> back-pressure check -> tank (fig. 5.1,
5.9), with the makeup check tank -> return node, the relief supply -> tank,
the chamber port reliefs (chamber -> return node, cracking 1 MPa below the
cylinder's rated pressure ``control.p_chamber_max`` and fully open at it: the
relief cartridges an IM valve block carries; setting assumed, the shipped
machine files rate the cylinders at 30 MPa), the return pressure set point
(contract v2: the back-pressure valve cracks at
max(p_crack, p_r_cmd), a reducing valve feeds makeup from the supply node
into the return node below p_r_cmd; :mod:`models.hydraulics.return_line`),
the four EHPV second-order conductance models (eq. 5.11), the cylinder with
friction (eq. 5.20) and end stops and, with ``mechanics=True``, a rigid load.

Conventions
-----------
* Pressures gauge [Pa].  Flows positive in the direction of eq. 5.12 / fig.
  5.2: Q_sa = supply -> a, Q_sb = supply -> b, Q_at = a -> return,
  Q_bt = b -> return, Q_check = return -> tank, Q_makeup = tank -> return,
  Q_reducer = supply -> return (makeup reducing valve), Q_relief = supply -> tank.  x = 0 fully retracted, v > 0 extending.
* Valve flow direction (forward = normal flow) per valve: see
  :mod:`models.hydraulics.valve`.
* Force: ``F_hyd = p_a A_a - p_b A_b``; the load sees
  ``F_cyl = F_hyd - F_friction + F_stop`` (friction inside the cylinder and the
  end-cap contact are part of the cylinder).  Rigid load (eq. 5.18):
  ``M dv/dt = F_cyl - F_ext`` with F_ext > 0 opposing extension.
* Without mechanics (``mechanics=False``, coupling to a beam model) x and v are
  inputs: within a step v is held and x advances as x0 + v t.

Equations (eq. 5.16-5.17, 5.22 with the pump and return nodes):

    dp_a/dt = B_a/V_a (Q_sa - Q_at - Q_pra - dV_a/dt)
    dp_b/dt = B_b/V_b (Q_sb - Q_bt - Q_prb - dV_b/dt)       (dV_b/dt = -A_b v)
    dp_s/dt = B_s/V_s (Q_pump - Q_sa - Q_sb - Q_relief - Q_reducer)
    dp_r/dt = B_r/V_r (Q_at + Q_bt + Q_pra + Q_prb + Q_makeup + Q_reducer - Q_check)
    K'' + 2 zeta omega K' + omega^2 K = omega^2 f(i, Phi)   (each valve)

State vector layout (flat numpy array, ``get_state``/``set_state``)
-------------------------------------------------------------------
====  ==========  ==========================================================
idx   name        meaning
====  ==========  ==========================================================
0     x           piston position [m]
1     v           piston velocity [m/s]
2-5   w_a..w_r    pressure states of a, b, s, r [Pa]: equal to the pressure
                  above the cavitation band; p = P(w) > p_vapour, below the
                  floor w holds the void volume (models.hydraulics.chamber)
6-9   K_*         valve conductance states sa, sb, at, bt [m^3/(s sqrt Pa)]
10-13 Kd_*        their rates
14    E_pump      int p_s Q_pump dt [J]
15-18 E_thr_*     throttling loss per valve int dp Q dt [J]
19    E_check     loss in the back-pressure check
20    E_makeup    loss in the makeup check
21    E_reducer   loss in the makeup reducing valve int (p_s - p_r) Q_reducer dt
22    E_relief    loss in the relief valves: supply -> tank, and the two chamber port
                  reliefs -> return line (open at the rated pressure control.p_chamber_max)
23    E_tank      int p_tank (net flow to tank) dt (0 for a vented tank)
24    W_hyd       int F_hyd v dt (hydraulic work on the piston)
25    W_fric      int F_friction v dt (>= 0)
26    W_stop      int -F_stop v dt (work into the end stops)
27    W_load      useful work: int F_ext v dt (rigid load) / int F_cyl v dt
28-31 E_comp_*    compression work int p (Q_net - dV/dt) dt of a, b, s, r
32-33 Vin_a,b     int net flow into chamber a, b [m^3] (port relief flows included)
34-35 t_cav_a,b   time at the cavitation floor [s]
36    t           time [s]
====  ==========  ==========================================================

Inputs ``u`` (array of 10, see :data:`INPUT_NAMES`): i_sa, i_sb, i_at, i_bt [A],
p_s_cmd [Pa], p_r_cmd [Pa] (return pressure request; default 0 = the plain
check valve), F_ext [N] (mechanics), x_in [m], v_in [m/s] (no mechanics),
m_load [kg] (mechanics: the moving mass of eq. 5.18, default ``machine.load.mass``; the
impedance coupling of a co-simulation sets it to the load's effective mass at the piston).

Full saved state (``get_state()``, length :data:`N_STATE`, names
:data:`FULL_STATE_NAMES`): the 37 physical entries above, then the held
inputs ``u_*`` (10) and the TR-BDF2 memory (:mod:`models.hydraulics.integrator`):
``h_next`` (next internal step size [s]), ``jac_valid`` (0/1), ``zJ_*`` (the 14
dynamic states where the reused Jacobian was evaluated) and ``uJ_*`` (the 10
inputs in force then).  ``set_state`` re-evaluates the Jacobian there, so a
run continued from a restored state - in this or a fresh instance - is
identical bit for bit to the original continuation.  ``set_state`` also
accepts the 37 physical entries alone (e.g. a hand-made initial state); the
stepper then restarts from its initial memory (as after :meth:`reset`).
"""
from __future__ import annotations

import collections
import math
from dataclasses import replace
from typing import Mapping

import numpy as np

from models.compiled import COMPILED, entry, jitable, pure, record, specialize
from models.hydraulics import chamber as ch
from models.hydraulics.integrator import (OK, S_JAC, IntegrationError, KernelStepper, make_integrator, memory_layout,
                                          pack_memory, reset_memory, unpack_memory)
from models.hydraulics.orifice import orifice_flow_scalar
from models.hydraulics.pump import RELIEF_DP_FULL, RELIEF_K_FACTOR, pressure_setpoint, pump_flow, relief_flow, relief_law
from models.hydraulics.return_line import (MakeupCheck, MakeupReducer, back_pressure_setting, check_flow,
                                           default_makeup, default_reducer, makeup_flow, reducer_flow)
from models.hydraulics.valve import check_current, direction_weight, table_interp
from models.machines import VALVE_NAMES, Machine, ParameterError, require_finite, require_positive

__all__ = [
    "FourValveActuator",
    "state_for_pressure",
    "step_force_moments",
    "STATE_NAMES",
    "FULL_STATE_NAMES",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "ENERGY_OUTPUTS",
    "N_PHYS",
    "N_DYN",
    "N_STATE",
    "IDX",
    "IntegrationError",
]

STATE_NAMES = (
    "x", "v", "w_a", "w_b", "w_s", "w_r",
    "K_sa", "K_sb", "K_at", "K_bt", "Kd_sa", "Kd_sb", "Kd_at", "Kd_bt",
    "E_pump", "E_thr_sa", "E_thr_sb", "E_thr_at", "E_thr_bt",
    "E_check", "E_makeup", "E_reducer", "E_relief", "E_tank",
    "W_hyd", "W_fric", "W_stop", "W_load",
    "E_comp_a", "E_comp_b", "E_comp_s", "E_comp_r",
    "Vin_a", "Vin_b", "t_cav_a", "t_cav_b", "t",
)
IDX = {n: i for i, n in enumerate(STATE_NAMES)}
N_DYN = 14  #: dynamic states (feed back into the right-hand side)
N_ODE = len(STATE_NAMES) - 1  #: ODE states (without time)
N_PHYS = len(STATE_NAMES)  #: physical state entries (time last)
N_Q = N_ODE - N_DYN  #: quadrature states (accumulators)
INPUT_NAMES = ("i_sa", "i_sb", "i_at", "i_bt", "p_s_cmd", "p_r_cmd", "F_ext", "x_in", "v_in", "m_load")
_IU = {n: i for i, n in enumerate(INPUT_NAMES)}
#: indices of p_s_cmd, p_r_cmd, F_ext, x_in, v_in, m_load in the inputs
U_PS, U_PR, U_F, U_X, U_V, U_M = 4, 5, 6, 7, 8, 9
N_INPUT = len(INPUT_NAMES)
#: the per-step context (see :func:`context`): valve targets forward (4) and reverse (4), the
#: pump's set point, then p_r_cmd, F_ext, x_in, v_in, m_load as given
C_FF, C_FR, C_PSET, C_PR, C_F, C_X, C_V, C_M = 0, 4, 8, 9, 10, 11, 12, 13
N_CTX = 14
#: names of the full saved state: physical state, held inputs, stepper memory
FULL_STATE_NAMES = (STATE_NAMES + tuple(f"u_{n}" for n in INPUT_NAMES) + ("h_next", "jac_valid")
                    + tuple(f"zJ_{n}" for n in STATE_NAMES[:N_DYN]) + tuple(f"uJ_{n}" for n in INPUT_NAMES))
N_STATE = len(FULL_STATE_NAMES)  #: length of get_state()
#: algebraic outputs of the right-hand side at a state (:meth:`FourValveActuator.outputs`), in the
#: order of the output array of :func:`rhs`; "over_rated" and "cavitation" are 0/1 there
OUTPUT_NAMES = (
    "Q_sa", "Q_sb", "Q_at", "Q_bt", "K_sa", "K_sb", "K_at", "K_bt",
    "Q_pump", "Q_s", "Q_r", "Q_check", "Q_makeup", "Q_reducer", "p_r_set",
    "Q_relief", "Q_port_relief_a", "Q_port_relief_b", "over_rated",
    "F_hyd", "F_friction", "F_stop", "F_cyl", "P_pump", "V_a", "V_b", "p_set",
    "dF_dx", "dF_dv", "B_a", "B_b", "p_a", "p_b", "p_s", "p_r",
    "V_void_a", "V_void_b", "cavitation",
    # from the state
    "t", "x", "v", "E_pump", "E_thr_sa", "E_thr_sb", "E_thr_at", "E_thr_bt", "E_throttle", "t_cav_a", "t_cav_b",
    # the energy accumulators that close the balance with E_pump and E_throttle (models.energy):
    # E_pump = E_throttle + E_check + E_makeup + E_reducer + E_relief + E_tank + W_hyd + E_compression
    "E_check", "E_makeup", "E_reducer", "E_relief", "E_tank", "W_hyd", "E_compression",
    # the work through the rod, int F_cyl v dt = W_hyd - W_fric - W_stop (F_cyl = F_hyd - F_friction
    # + F_stop): the actuator's end of the power bond with its load (PistonLoad.W_port)
    "W_port",
)
#: the energy accumulators published after t_cav_b, in OUTPUT_NAMES order (state names; E_compression
#: is the sum of E_comp_a, E_comp_b, E_comp_s, E_comp_r)
ENERGY_OUTPUTS = ("E_check", "E_makeup", "E_reducer", "E_relief", "E_tank", "W_hyd", "E_compression")
N_OUT = len(OUTPUT_NAMES)
_BOOL_OUTPUTS = ("over_rated", "cavitation")
O_FCYL = OUTPUT_NAMES.index("F_cyl")
O_STATE = OUTPUT_NAMES.index("t")  #: first of the outputs read from the state
I_EPUMP, I_ETHR, I_TCAV = IDX["E_pump"], IDX["E_thr_sa"], IDX["t_cav_a"]
I_ECHECK, I_WHYD, I_ECOMP = IDX["E_check"], IDX["W_hyd"], IDX["E_comp_a"]
I_WFRIC, I_WSTOP = IDX["W_fric"], IDX["W_stop"]
assert STATE_NAMES[I_ECHECK:I_ECHECK + 5] == ENERGY_OUTPUTS[:5]

#: the actuator's parameters as the kernels see them (records of the machine's dataclasses,
#: :func:`models.compiled.record`)
ActuatorParams = collections.namedtuple(
    "ActuatorParams", "cyl fl fr stop pump ret control valves makeup reducer mechanics")


def actuator_params(machine: Machine, makeup: MakeupCheck, reducer: MakeupReducer,
                    mechanics: bool) -> ActuatorParams:
    """The kernels' parameter record of a machine (:func:`models.compiled.record`)."""
    m = machine
    return ActuatorParams(record(m.cylinder), record(m.fluid), record(m.friction), record(m.end_stop),
                          record(m.pump), record(m.return_line), record(m.control),
                          tuple(record(v) for v in m.valves.as_tuple()), record(makeup), record(reducer),
                          bool(mechanics))


# ------------------------------------------------------------------ kernels
@jitable
def context(P, u, ctx):
    """Per-step constants into ctx (layout C_*): the valves' steady targets f(i, forward/reverse)
    K_max (fig. 5.6, eq. 5.11), the pump's clamped set point, and the other inputs as given.
    The currents are validated before (:meth:`FourValveActuator.set_inputs`)."""
    # (constant tuple indices: a tuple indexed by a variable costs ~0.15 us in numba)
    _valve_targets(P.valves[0], u, ctx, 0)
    _valve_targets(P.valves[1], u, ctx, 1)
    _valve_targets(P.valves[2], u, ctx, 2)
    _valve_targets(P.valves[3], u, ctx, 3)
    ctx[C_PSET] = pressure_setpoint(P.pump, u[U_PS])
    ctx[C_PR] = u[U_PR]
    ctx[C_F] = u[U_F]
    ctx[C_X] = u[U_X]
    ctx[C_V] = u[U_V]
    ctx[C_M] = u[U_M]


@jitable
def _valve_targets(vp, u, ctx, k):
    ctx[C_FF + k] = vp.K_max * table_interp(u[k], vp.map.current, vp.map.forward)
    ctx[C_FR + k] = vp.K_max * table_interp(u[k], vp.map.current, vp.map.reverse)


@jitable
def _valve(vp, ctx, z, f, j, dp, full, out):
    """Valve j (sa, sb, at, bt): its conductance dynamics (eq. 5.11) into f, its flow at the
    pressure drop dp (eq. 5.12) returned."""
    K = z[6 + j]
    Kd = z[10 + j]
    w = direction_weight(dp, vp.p_laminar)
    tgt = w * ctx[C_FF + j] + (1.0 - w) * ctx[C_FR + j]
    f[6 + j] = Kd
    f[10 + j] = vp.omega_n * vp.omega_n * (tgt - K) - 2.0 * vp.zeta * vp.omega_n * Kd
    Kc = min(max(K, 0.0), vp.K_max)
    if full:
        out[4 + j] = Kc
    return orifice_flow_scalar(Kc, dp, vp.p_laminar)


@jitable
def rhs(P, ctx, z, f, g, full, out):
    """The plant of eq. 5.22 (module docstring): dz/dt of the 14 dynamic states into f, the 22
    accumulator rates into g and, with ``full``, the algebraic outputs (OUTPUT_NAMES) into out.
    Returns F_cyl, the force on the load.  Without mechanics the velocity is the input v_in."""
    cyl, fl, pump, ret = P.cyl, P.fl, P.pump, P.ret
    x = z[0]
    v = z[1] if P.mechanics else ctx[C_V]
    pv = fl.p_vapour
    pa_, pb_, ps_, pr_ = z[2], z[3], z[4], z[5]  # node states w (below the floor: void)
    pa, ga = ch.pressure_from_state(fl, pa_)
    pb, gb = ch.pressure_from_state(fl, pb_)
    ps, _ = ch.pressure_from_state(fl, ps_)
    pr, _ = ch.pressure_from_state(fl, pr_)
    p_r_cmd = ctx[C_PR]
    F_ext = ctx[C_F]
    Qsa = _valve(P.valves[0], ctx, z, f, 0, ps - pa, full, out)
    Qsb = _valve(P.valves[1], ctx, z, f, 1, ps - pb, full, out)
    Qat = _valve(P.valves[2], ctx, z, f, 2, pa - pr, full, out)
    Qbt = _valve(P.valves[3], ctx, z, f, 3, pb - pr, full, out)
    Va, Vb, dVa, dVb = ch.chamber_volumes(cyl, x, v)
    Ba = ch.bulk_modulus(fl, pa)
    Bb = ch.bulk_modulus(fl, pb)
    Bs = ch.bulk_modulus(fl, ps)
    Br = ch.bulk_modulus(fl, pr)
    Qout = Qsa + Qsb
    p_lam = P.valves[0].p_laminar
    Qrel = relief_flow(pump, ret.K_check, ps, ret.p_tank, p_lam)
    # port reliefs of the chambers into the return line, fully open at the rated pressure
    p_port = P.control.p_chamber_max - RELIEF_DP_FULL
    Kport = RELIEF_K_FACTOR * ret.K_check
    Qpa = relief_law(pa, p_port, Kport, pr, p_lam)
    Qpb = relief_law(pb, p_port, Kport, pr, p_lam)
    p_r_set = back_pressure_setting(ret, p_r_cmd)
    Qchk = check_flow(ret, pr, p_r_set)
    Qmk = makeup_flow(P.makeup, ret.p_tank, pr)
    Qred = reducer_flow(P.reducer, ret, p_r_cmd, ps, pr)
    # the compensator sees everything drawn from the supply node: valves and makeup reducer
    Qpump = pump_flow(pump, ctx[C_PSET], ps, Qout + Qred, pump.V_supply / Bs)
    na = Qsa - Qat - Qpa - dVa
    nb = Qsb - Qbt - Qpb - dVb
    ns = Qpump - Qout - Qrel - Qred
    nr = Qat + Qbt + Qpa + Qpb + Qmk + Qred - Qchk
    # mechanics
    Fhyd = pa * cyl.A_a - pb * cyl.A_b
    Ff = ch.friction_force(P.fr, pa, pb, v)
    Fst = ch.end_stop_force(P.stop, cyl.stroke, x, v)
    Fcyl = Fhyd - Ff + Fst
    if P.mechanics:  # eq. 5.18, the moving mass an input (m_load)
        acc = (Fcyl - F_ext) / ctx[C_M]
        Pload = F_ext * v
    else:
        acc = 0.0
        Pload = Fcyl * v
    pt = ret.p_tank
    f[0] = v
    f[1] = acc
    f[2] = Ba / Va * na
    f[3] = Bb / Vb * nb
    f[4] = Bs / pump.V_supply * ns
    f[5] = Br / ret.V_return * nr
    g[0] = ps * Qpump
    g[1] = (ps - pa) * Qsa
    g[2] = (ps - pb) * Qsb
    g[3] = (pa - pr) * Qat
    g[4] = (pb - pr) * Qbt
    g[5] = (pr - pt) * Qchk
    g[6] = (pt - pr) * Qmk
    g[7] = (ps - pr) * Qred
    g[8] = (ps - pt) * Qrel + (pa - pr) * Qpa + (pb - pr) * Qpb
    g[9] = pt * (Qchk + Qrel - Qmk)
    g[10] = Fhyd * v
    g[11] = Ff * v
    g[12] = -Fst * v
    g[13] = Pload
    g[14] = pa * na
    g[15] = pb * nb
    g[16] = ps * ns
    g[17] = pr * nr
    g[18] = Qsa - Qat - Qpa
    g[19] = Qsb - Qbt - Qpb
    g[20] = 1.0 - ga
    g[21] = 1.0 - gb
    if full:
        kx, kv = ch.end_stop_slopes(P.stop, cyl.stroke, x, v)
        out[0] = Qsa
        out[1] = Qsb
        out[2] = Qat
        out[3] = Qbt
        out[8] = Qpump
        out[9] = Qout
        out[10] = Qchk - Qmk
        out[11] = Qchk
        out[12] = Qmk
        out[13] = Qred
        out[14] = p_r_set
        out[15] = Qrel
        out[16] = Qpa
        out[17] = Qpb
        out[18] = 1.0 if (pa > P.control.p_chamber_max or pb > P.control.p_chamber_max) else 0.0
        out[19] = Fhyd
        out[20] = Ff
        out[21] = Fst
        out[22] = Fcyl
        out[23] = ps * Qpump
        out[24] = Va
        out[25] = Vb
        out[26] = ctx[C_PSET]
        # interface sensitivities of F_cyl to the piston motion (co-simulation coupling: the load
        # uses them within its step; cosim interface-Jacobian coupling)
        out[27] = -ch.hydraulic_stiffness(cyl, Ba, Bb, Va, Vb, ga, gb) + kx
        out[28] = -ch.friction_slope(P.fr, pa, pb, v) + kv
        out[29] = Ba
        out[30] = Bb
        out[31] = pa
        out[32] = pb
        out[33] = ps
        out[34] = pr
        out[35] = Va * (pv - pa_) / Ba if pa_ < pv else 0.0
        out[36] = Vb * (pv - pb_) / Bb if pb_ < pv else 0.0
        out[37] = 1.0 if (pa_ < pv or pb_ < pv) else 0.0
    return Fcyl


@jitable
def _fun(P, ctx, z, f, g):
    rhs(P, ctx, z, f, g, False, f)


@jitable
def project(P, ctx, z):
    """Valve anti-windup on z[:14] (in place): K held in [0, K_max], its rate not pushing out.
    Returns True if z changed."""
    c0 = _clamp_valve(z, 0, P.valves[0].K_max)
    c1 = _clamp_valve(z, 1, P.valves[1].K_max)
    c2 = _clamp_valve(z, 2, P.valves[2].K_max)
    c3 = _clamp_valve(z, 3, P.valves[3].K_max)
    return c0 or c1 or c2 or c3


@jitable
def _clamp_valve(z, j, kmax):
    if z[6 + j] < 0.0:
        z[6 + j] = 0.0
        if z[10 + j] < 0.0:
            z[10 + j] = 0.0
        return True
    if z[6 + j] > kmax:
        z[6 + j] = kmax
        if z[10 + j] > 0.0:
            z[10 + j] = 0.0
        return True
    return False


_integrate, _integrate_jacobian = make_integrator(_fun, project)


@jitable
def _motion(P, u, y, z):
    for i in range(N_DYN):
        z[i] = y[i]
    if not P.mechanics:
        z[0] = u[U_X]
        z[1] = u[U_V]


def _step(P, u, y, ynew, dt, atol, rtol, fd, h_init, h_min, max_newton, S, J, LU, piv, zJ, ctx, uc, out):
    """One actuator step of dt with inputs u held: y -> ynew, outputs at ynew into out; returns
    the integrator's status (OK, or an underflow code), or -1 - j for a non-finite state j.
    ctx is re-evaluated only if u differs from uc, the inputs it was evaluated for (then uc = u)."""
    _update_context(P, u, ctx, uc)
    z = np.empty(N_DYN)
    _motion(P, u, y, z)
    q = y[N_DYN:N_ODE].copy()
    status = _integrate(P, ctx, z, q, dt, atol, rtol, fd, h_init, h_min, max_newton, S, J, LU, piv, zJ)
    if status != OK:
        return status
    for i in range(N_DYN):
        ynew[i] = z[i]
    for i in range(N_Q):
        ynew[N_DYN + i] = q[i]
    ynew[N_ODE] = y[N_ODE] + dt
    for i in range(N_PHYS):
        if not math.isfinite(ynew[i]):
            return -1 - i
    _outputs_at(P, u, ynew, ctx, out)
    return OK


@jitable
def _update_context(P, u, ctx, uc):
    for i in range(N_INPUT):
        if u[i] != uc[i] or not math.isfinite(uc[i]):
            context(P, u, ctx)
            for k in range(N_INPUT):
                uc[k] = u[k]
            return


def _outputs(P, u, y, ctx, uc, out):
    """Algebraic outputs (OUTPUT_NAMES) at state y with inputs u into out (ctx, uc as in _step)."""
    _update_context(P, u, ctx, uc)
    _outputs_at(P, u, y, ctx, out)


@jitable
def _outputs_at(P, u, y, ctx, out):
    """Without mechanics x is the state's (the input x_in advanced by v_in over the step) and v
    the input v_in (rhs reads it from ctx)."""
    f = np.empty(N_DYN)
    g = np.empty(N_Q)
    rhs(P, ctx, y, f, g, True, out)
    o = O_STATE
    out[o] = y[N_ODE]
    out[o + 1] = y[0]
    out[o + 2] = y[1] if P.mechanics else u[U_V]
    out[o + 3] = y[I_EPUMP]
    e = 0.0
    for k in range(4):
        out[o + 4 + k] = y[I_ETHR + k]
        e += y[I_ETHR + k]
    out[o + 8] = e
    out[o + 9] = y[I_TCAV]
    out[o + 10] = y[I_TCAV + 1]
    for k in range(5):  # E_check, E_makeup, E_reducer, E_relief, E_tank
        out[o + 11 + k] = y[I_ECHECK + k]
    out[o + 16] = y[I_WHYD]
    out[o + 17] = y[I_ECOMP] + y[I_ECOMP + 1] + y[I_ECOMP + 2] + y[I_ECOMP + 3]
    out[o + 18] = y[I_WHYD] - y[I_WFRIC] - y[I_WSTOP]


def _derivatives(P, u, y, dy):
    """dy/dt of the 36 ODE states (time excluded) at y with inputs u (Radau reference)."""
    ctx = np.empty(N_CTX)
    context(P, u, ctx)
    f = np.empty(N_DYN)
    g = np.empty(N_Q)
    rhs(P, ctx, y, f, g, False, f)  # (reads y[:14]; without mechanics v comes from ctx)
    for i in range(N_DYN):
        dy[i] = f[i]
    for i in range(N_Q):
        dy[N_DYN + i] = g[i]


def _jacobian(P, u, z, fd, S, J):
    """Re-evaluate the stepper's Jacobian at (z, u) (a restored state, see set_state)."""
    ctx = np.empty(N_CTX)
    context(P, u, ctx)
    f0 = np.empty(N_DYN)
    g = np.empty(N_Q)
    _fun(P, ctx, z, f0, g)
    _integrate_jacobian(P, ctx, z, f0, fd, S, J, g)

#: the compiled entries (numba) and the same functions run by the interpreter
def _rhs_entry(P, ctx, z, f, g, full, out):
    return rhs(P, ctx, z, f, g, full, out)


_COMPILED_ENTRIES = (entry(_step), entry(_outputs), entry(_derivatives), entry(_jacobian), entry(_rhs_entry))
_PURE_ENTRIES = tuple(pure(e) for e in _COMPILED_ENTRIES)


def step_force_moments(M: float, F_load: float, x0: float, v0: float, x1: float, v1: float,
                       dt: float) -> tuple[float, float]:
    """(F_mean, dF_dt) of the force F(s) = F_mean + dF_dt (s - dt/2), 0 <= s <= dt, that moves a
    mass M against a held F_load (eq. 5.18: M dv/dt = F - F_load) from (x0, v0) to (x1, v1).

    Impulse and first moment: M (v1 - v0) + F_load dt = int F ds = F_mean dt, and
    M (x1 - x0 - v0 dt) + F_load dt^2 / 2 = int (dt - s) F ds = F_mean dt^2 / 2 - dF_dt dt^3 / 12."""
    F_mean = M * (v1 - v0) / dt + F_load
    F_x = 2.0 * M * (x1 - x0 - v0 * dt) / (dt * dt) + F_load  # the same from the displacement
    return F_mean, 6.0 * (F_mean - F_x) / dt


def state_for_pressure(fluid, p: float, name: str = "p") -> float:
    """Inverse of :func:`models.hydraulics.chamber.pressure_from_state`: the node state w with P(w) = p.

    Above the cavitation band P(w) = w; inside it P(w) = p_v + b ln(1 + e^((w - p_v)/b))
    (b = CAV_BAND), so w = p_v + b ln(e^((p - p_v)/b) - 1) for p > p_v.  A few
    Newton steps on P(w) = p (with the derivative P returns) make the inverse
    exact to rounding whatever the branch.
    """
    p = require_finite(name, p)
    z = (p - fluid.p_vapour) / ch.CAV_BAND
    if z <= 0.0:
        raise ParameterError(f"{name}: hold pressure {p!r} Pa is not above the vapour pressure "
                             f"{fluid.p_vapour!r} Pa")
    w = p if z > 35.0 else fluid.p_vapour + ch.CAV_BAND * math.log(math.expm1(z))
    for _ in range(3):
        P, dP = ch.pressure_from_state(fluid, w)
        if P == p or dP <= 0.0:
            break
        w += (p - P) / dP
    return w


class FourValveActuator(KernelStepper):
    """Four-valve actuator plant (eq. 5.22) with an implicit TR-BDF2 stepper.

    Parameters
    ----------
    machine: machine parameters (:func:`models.machines.load_machine`).
    mechanics: True: rigid load (mass: the input ``m_load``, initially ``machine.load.mass``)
        integrated here; False: x, v are inputs (beam coupling), F_cyl is the output.
    x0: initial position [m] (default 0: fully retracted, as the Actuator FMU's ``x0`` and the
        loads' default).
    rtol: relative tolerance of the internal error control.
    clip_currents: clip out-of-range currents instead of raising.
    makeup: makeup-check parameters (default :func:`default_makeup`).
    reducer: makeup reducing valve supply -> return (default :func:`default_reducer`).
    compiled: run the compiled kernels (default: :data:`models.compiled.COMPILED`, i.e. unless
        ``IMHYD_KERNELS=python`` or numba is missing); False runs the same functions as plain
        Python (equivalence tests, benchmarks).
    """

    #: the integrator's settings (:func:`models.hydraulics.integrator.make_integrator`)
    H_INIT = 1e-4  #: first internal step-size proposal [s]
    H_MIN = 1e-10  #: smallest internal step [s] before IntegrationError
    MAX_NEWTON = 6  #: Newton iterations per implicit stage

    def __init__(self, machine: Machine, mechanics: bool = True, x0: float | None = None,
                 rtol: float = 1e-5, clip_currents: bool = False,
                 makeup: MakeupCheck | None = None, reducer: MakeupReducer | None = None,
                 compiled: bool | None = None):
        if not isinstance(machine, Machine):
            raise ParameterError(f"machine must be a models.machines.Machine, got {machine!r}")
        self.m = machine
        self.mechanics = bool(mechanics)
        self.clip_currents = bool(clip_currents)
        self.makeup = makeup if makeup is not None else default_makeup(machine.return_line)
        self.reducer = reducer if reducer is not None else default_reducer(machine.return_line)
        self.rtol = require_finite("rtol", rtol)
        if not 0.0 < self.rtol < 0.1:
            raise ParameterError(f"rtol must be in (0, 0.1), got {rtol!r}")
        cyl = machine.cylinder
        Kmax = max(v.K_max for v in machine.valves.as_tuple())
        # absolute tolerances / typical magnitudes of the dynamic states
        self._atol = np.array([1e-6, 1e-5, 2e3, 2e3, 2e3, 2e3] + [1e-4 * Kmax] * 4
                              + [1e-2 * Kmax] * 4)
        self._fd = np.array([1e-3, 1e-3, 1e5, 1e5, 1e5, 1e5] + [1e-2 * Kmax] * 4 + [1e-1 * Kmax] * 4)
        #: absolute tolerances and finite-difference scales of the 14 dynamic states (a model that
        #: integrates these states itself, models.plant, uses the same)
        self.atol, self.fd_scale = self._atol, self._fd
        self.compiled = COMPILED if compiled is None else bool(compiled)
        self.P = actuator_params(machine, self.makeup, self.reducer, self.mechanics)
        lay = memory_layout(N_DYN)
        self._S = np.zeros(lay["S"])
        self._J = np.zeros(lay["J"])
        self._LU = np.zeros(lay["LU"])
        self._piv = np.zeros(lay["piv"], dtype=np.int64)
        self._zJ = np.zeros(lay["zJ"])
        self._uJ = np.zeros(N_INPUT)
        self._ctx = np.zeros(N_CTX)
        self._uc = np.full(N_INPUT, np.nan)  # the inputs self._ctx belongs to (NaN: none yet)
        self._out = np.zeros(N_OUT)
        self._ynew = np.zeros(N_PHYS)
        self._out_valid = False
        self._u = np.zeros(len(INPUT_NAMES))
        self._u[4] = machine.pump.p_min
        self._u[_IU["F_ext"]] = machine.load.F_ext if self.mechanics else 0.0
        self._u[U_M] = machine.load.mass
        self._y = np.zeros(N_PHYS)
        self._bind_kernels()
        self.reset(x0=0.0 if x0 is None else x0)

    def _bind_kernels(self) -> None:
        step, outputs, derivatives, jacobian, rhs_ = _COMPILED_ENTRIES if self.compiled else _PURE_ENTRIES
        P, S, J, u, y, ctx = self.P, self._S, self._J, self._u, self._y, self._ctx
        self._step_k = specialize(step, P, u, y, y, 1e-3, self._atol, self.rtol, self._fd, self.H_INIT,
                                  self.H_MIN, self.MAX_NEWTON, S, J, self._LU, self._piv, self._zJ, ctx, self._uc,
                                  self._out)
        self._outputs_k = specialize(outputs, P, u, y, ctx, self._uc, self._out)
        self._derivatives_k = specialize(derivatives, P, u, y[:N_ODE], y[:N_ODE])
        self._jacobian_k = specialize(jacobian, P, u, self._zJ, self._fd, S, J)
        self._rhs_k = specialize(rhs_, P, ctx, self._zJ, self._zJ, np.zeros(N_Q), True, self._out)

    # ------------------------------------------------------------------ state
    def reset(self, x0: float, v0: float = 0.0, p_a: float = 0.0, p_b: float = 0.0,
              p_s: float | None = None, p_r: float = 0.0) -> None:
        """Initial state: valves closed at rest, accumulators zero, stepper memory cleared.

        ``p_a``..``p_r`` are the node states w_a..w_r (module docstring): the pressure wherever it
        is above the cavitation band (p = P(w) = w there to within 1 Pa), the void volume below
        it; :func:`state_for_pressure` gives the exact state of a pressure near the floor."""
        y = np.zeros(N_PHYS)
        y[0] = require_finite("x0", x0)
        y[1] = require_finite("v0", v0)
        y[2] = require_finite("p_a", p_a)
        y[3] = require_finite("p_b", p_b)
        y[4] = require_finite("p_s", self.m.pump.p_min if p_s is None else p_s)
        y[5] = require_finite("p_r", p_r)
        self._y = y
        self._u[_IU["x_in"]], self._u[_IU["v_in"]] = y[0], y[1]
        reset_memory(self._S, self.H_INIT)
        self._out_valid = False

    def hold_pressure_states(self, x0: float, F_hold: float) -> tuple[float, float]:
        """Chamber pressure states (w_a, w_b) that give F_cyl = F_hold exactly at rest at x0.

        At rest (v = 0) the friction of eq. 5.20 vanishes (tanh(0) = 0, C v = 0),
        so F_cyl = P(w_a) A_a - P(w_b) A_b + F_stop(x0).  The loaded chamber
        carries the force, the other one stays at state 0 (gauge pressure
        P(0), the small positive offset of the smooth cavitation floor,
        :func:`models.hydraulics.chamber.pressure_from_state`):

            F_hyd = F_hold - F_stop(x0) >= 0:  P(w_a) = (F_hyd + P(0) A_b) / A_a,  w_b = 0
            F_hyd < 0:                         P(w_b) = (P(0) A_a - F_hyd) / A_b,  w_a = 0

        and w = P^-1(p) (:func:`state_for_pressure`).
        """
        x0 = require_finite("x0", x0)
        F_hold = require_finite("F_hold", F_hold)
        m = self.m
        cyl, fl = m.cylinder, m.fluid
        F_hyd = F_hold - ch.end_stop_force(m.end_stop, cyl.stroke, x0, 0.0)
        p0 = ch.pressure_from_state(fl, 0.0)[0]
        if F_hyd >= 0.0:
            return state_for_pressure(fl, (F_hyd + p0 * cyl.A_b) / cyl.A_a, "F_hold"), 0.0
        return 0.0, state_for_pressure(fl, (p0 * cyl.A_a - F_hyd) / cyl.A_b, "F_hold")

    def reset_hold(self, x0: float, F_hold: float, p_s: float | None = None, p_r: float = 0.0) -> None:
        """:meth:`reset` at rest at x0 with closed valves and the chamber pressures
        that hold the load: F_cyl = F_hold exactly (:meth:`hold_pressure_states`).

        The initial state of a load started with ``static_hold`` (models.beam.loads):
        nothing moves until a valve opens.  Raises ParameterError if F_hold
        would need a pressure at or below the vapour pressure (cannot happen
        for a finite force: the loaded chamber's pressure is above P(0)).
        """
        w_a, w_b = self.hold_pressure_states(x0, F_hold)
        self.reset(x0=x0, v0=0.0, p_a=w_a, p_b=w_b, p_s=p_s, p_r=p_r)

    def get_state(self) -> np.ndarray:
        """Copy of the full flat state: physics, held inputs, stepper memory (module docstring)."""
        return np.concatenate([self._y, self._u, pack_memory(self._S, self._zJ, self._uJ)])

    def set_state(self, arr) -> None:
        """Restore a state from :meth:`get_state` (e.g. fmi2SetFMUstate).

        The continuation is then bit-identical to the one after the
        ``get_state`` call.  A length-37 array (physical state only) keeps the
        held inputs and restarts the stepper memory.
        """
        a = np.array(arr, dtype=float)
        if a.shape not in ((N_STATE,), (N_PHYS,)):
            raise ParameterError(f"state must have shape ({N_STATE},) or ({N_PHYS},), got {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            j = int(np.nonzero(bad)[0][0])
            raise ParameterError(f"state[{j}] ({FULL_STATE_NAMES[j]}) must be finite, got {a[j]!r}")
        if a.size == N_PHYS:
            self._y = self.project(a)
            reset_memory(self._S, self.H_INIT)
            self._out_valid = False
            return
        y = a[:N_PHYS]
        u = a[N_PHYS:N_PHYS + N_INPUT]
        mem = a[N_PHYS + N_INPUT:]
        for k in range(4):  # validates the held currents (names the valve on error)
            check_current(self.m.valves.as_tuple()[k], u[k], f"valve {VALVE_NAMES[k]}: state u_{INPUT_NAMES[k]}",
                          clip=self.clip_currents)
        if not u[U_M] > 0.0:
            raise ParameterError(f"state u_m_load must be > 0, got {u[U_M]!r}")
        if mem[1] != 0.0:
            for k in range(4):
                check_current(self.m.valves.as_tuple()[k], mem[2 + N_DYN + k],
                              f"valve {VALVE_NAMES[k]}: state uJ_{INPUT_NAMES[k]}", clip=self.clip_currents)

        try:
            zJ, uJ = unpack_memory(mem, N_DYN, N_INPUT, self._S, self.H_INIT)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        if zJ is not None:
            self._jacobian_k(self.P, uJ, zJ, self._fd, self._S, self._J)
            self._S[S_JAC] = 1.0
            self._zJ[:], self._uJ[:] = zJ, uJ
        self._y = self.project(y.copy())
        self._u = u.copy()
        self._out_valid = False

    # t, u (INPUT_NAMES), y (STATE_NAMES): KernelStepper's properties

    # ----------------------------------------------------------------- inputs
    def set_inputs(self, i_sa: float | None = None, i_sb: float | None = None,
                   i_at: float | None = None, i_bt: float | None = None,
                   p_s_cmd: float | None = None, F_ext: float | None = None,
                   x: float | None = None, v: float | None = None,
                   p_r_cmd: float | None = None, m_load: float | None = None) -> None:
        """Set some or all inputs (None keeps the previous value). Validates each."""
        vals = (i_sa, i_sb, i_at, i_bt, p_s_cmd, p_r_cmd, F_ext, x, v, m_load)
        u = self._u.copy()  # all or nothing: a bad value leaves the held inputs as they were
        for k, val in enumerate(vals):
            if val is not None:
                u[k] = self._checked(k, val)
        self._u = u
        self._out_valid = False

    def set_motion(self, x: float, v: float, conserve: bool = False) -> None:
        """Restart the piston motion from (x, v) [m, m/s], the valves kept.

        With mechanics, the co-simulation's impedance coupling calls it at the start of every
        step with the load's piston position and velocity (the load integrates the true motion,
        this actuator its own prediction of it with the load's effective mass ``m_load`` and
        force ``F_ext``); without mechanics x, v are inputs and this only moves the state's
        copy of them.  ``conserve``: the chambers keep their fluid through the jump of the piston
        from the state's x to x: each chamber's node state is compressed as eq. 5.16-5.17 with no
        flow, dw = -B dV / V, integrated over the jump, w -= B ln(V(x) / V(x_state)) (B at the
        chamber's pressure; exact for a constant bulk modulus, the node state's equation below the
        cavitation floor too); else the pressures are kept (the chambers gain or lose the swept
        volume)."""
        x, v = require_finite("x", x), require_finite("v", v)
        y = self._y
        if conserve and x != y[0]:
            cyl, fl = self.m.cylinder, self.m.fluid
            Va0, Vb0, _, _ = ch.chamber_volumes(cyl, float(y[0]), 0.0)
            Va1, Vb1, _, _ = ch.chamber_volumes(cyl, x, 0.0)
            for k, V0, V1 in ((2, Va0, Va1), (3, Vb0, Vb1)):
                B = ch.bulk_modulus(fl, ch.pressure_from_state(fl, float(y[k]))[0])
                y[k] -= B * math.log(V1 / V0)
        y[0], y[1] = x, v
        self._out_valid = False

    def _checked(self, k: int, val) -> float:
        """Input k validated: a current within its valve's range (or clipped), a mass > 0, else finite."""
        if k < 4:
            return check_current(self.m.valves.as_tuple()[k], val, f"valve {VALVE_NAMES[k]}: {INPUT_NAMES[k]}",
                                 clip=self.clip_currents)
        if k == U_M:
            return require_positive(INPUT_NAMES[k], val)
        return require_finite(INPUT_NAMES[k], val)

    # ------------------------------------------------------------ physics RHS
    def context(self, u=None) -> np.ndarray:
        """The kernels' per-step context (layout ``C_*``) for inputs u (default: the held ones)."""
        ctx = np.empty(N_CTX)
        context(self.P, self._u if u is None else np.asarray(u, dtype=float), ctx)
        return ctx

    def hydraulic_rhs(self, z, ctx, full: bool = False):
        """The right-hand side at dynamic state z (14) and context ctx (:meth:`context`).

        Returns (f, g, F_cyl): dz/dt, the accumulator rates and the force on the load; with
        ``full`` (f, g, outputs dict).  The public face of :func:`rhs` for models that integrate
        the load themselves (:mod:`models.plant`)."""
        f = np.empty(N_DYN)
        g = np.empty(N_Q)
        out = np.empty(N_OUT)
        F = self._rhs_k(self.P, np.ascontiguousarray(ctx, dtype=float), np.ascontiguousarray(z, dtype=float), f, g,
                        bool(full), out)
        if full:
            return f, g, _output_dict(out[:O_STATE], OUTPUT_NAMES[:O_STATE])
        return f, g, F

    def derivatives(self, t: float, y, u) -> np.ndarray:
        """Pure dy/dt of the ODE states y[:36] (time excluded) for inputs u.

        The same right-hand side as the TR-BDF2 stepper's; used by the Radau reference
        (:mod:`models.hydraulics.reference`).
        """
        dy = np.empty(N_ODE)
        # contiguous copies where needed: the specialized kernels read arrays as C-contiguous
        self._derivatives_k(self.P, np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(y, dtype=float), dy)
        return dy

    # ------------------------------------------------------------------- step
    def project(self, y: np.ndarray) -> np.ndarray:
        """Valve anti-windup on the dynamic states y[:14] (in place, returns y; :func:`project`)."""
        project(self.P, self._ctx, y)
        return y

    def step(self, dt: float, inputs: Mapping[str, float] | None = None) -> dict:
        """Advance the plant by ``dt`` [s] with inputs held constant; returns :meth:`outputs`.

        ``inputs`` may name any of :data:`INPUT_NAMES` (``x_in``/``v_in`` also
        as ``x``/``v``).  Raises :class:`IntegrationError` rather than ever
        returning a non-finite state.
        """
        self.advance(dt, inputs)
        return self.outputs()

    def advance(self, dt: float, inputs: Mapping[str, float] | None = None) -> None:
        """:meth:`step` without building the outputs dict (:meth:`output_array` has them)."""
        dt = require_finite("dt", dt)
        if dt <= 0.0:
            raise ParameterError(f"dt must be > 0, got {dt!r}")
        if inputs:
            u = self._u
            new = None
            for k, val in inputs.items():
                j = _INPUT_INDEX.get(k)
                if j is None:
                    raise ParameterError(f"unknown actuator input {k!r}")
                if val.__class__ is float and val == u.item(j):
                    continue  # unchanged: validated when it was set
                if new is None:
                    new = u.copy()
                new[j] = self._checked(j, val)
            if new is not None:
                self._u = new
        self._kernel_step(dt)

    def impedance_step(self, dt: float, inputs: Mapping[str, float], x: float, v: float, M_eff: float,
                       F_load: float) -> tuple[float, float]:
        """One co-simulation step of the impedance coupling (mechanics only).

        The piston restarts from the load's (x, v) (:meth:`set_motion`, the chambers' fluid
        conserved through the jump from where this actuator's own prediction of the last step
        ended: the load's motion is the true one) and moves with the
        hydraulics for dt as M_eff dv/dt = F_cyl - F_load (eq. 5.18 with the load's interface
        impedance at the start of the step, ``pin_impedance`` of models.beam, held), in the one
        implicit integrator: the stiff loop of chamber compressibility, friction and end stops
        and the load's inertia is resolved within the step, whatever the communication step.
        Returns (F_mean, dF_dt), the linear-in-time force with the impulse and the first moment
        of F_cyl over the step (:func:`step_force_moments`): driven by it, the impedance moves
        exactly as the piston moved here; the load integrates its own motion with it."""
        if not self.mechanics:
            raise ParameterError("impedance_step needs an actuator with mechanics=True")
        self.set_motion(x, v, conserve=True)
        self.advance(dt, {**inputs, "F_ext": F_load, "m_load": M_eff})
        return step_force_moments(M_eff, F_load, x, v, float(self._y[0]), float(self._y[1]), dt)

    def _nonfinite_message(self, j: int) -> str:
        return f"non-finite state {STATE_NAMES[j]} = {self._ynew[j]!r} at t = {self._ynew[-1]:.6g} s"

    # ---------------------------------------------------------------- outputs
    # output_array(): KernelStepper's, in the order of OUTPUT_NAMES

    def outputs(self) -> dict:
        """Named outputs at the current state (SI), :data:`OUTPUT_NAMES`."""
        return _output_dict(self.output_array())

    def with_machine(self, **changes) -> Machine:
        """Convenience: a copy of the machine with replaced sub-dataclasses."""
        return replace(self.m, **changes)


#: input names step() accepts (x_in, v_in also as x, v) -> index in the inputs
_INPUT_INDEX = dict(_IU, x=U_X, v=U_V)


def _output_dict(out, names=OUTPUT_NAMES) -> dict:
    d = dict(zip(names, out.tolist()))
    for k in _BOOL_OUTPUTS:
        d[k] = bool(d[k])
    return d


