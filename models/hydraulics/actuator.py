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

Inputs ``u`` (array of 9, see :data:`INPUT_NAMES`): i_sa, i_sb, i_at, i_bt [A],
p_s_cmd [Pa], p_r_cmd [Pa] (return pressure request; default 0 = the plain
check valve), F_ext [N] (mechanics), x_in [m], v_in [m/s] (no mechanics).

Full saved state (``get_state()``, length :data:`N_STATE`, names
:data:`FULL_STATE_NAMES`): the 37 physical entries above, then the held
inputs ``u_*`` (9) and the TR-BDF2 memory (:mod:`models.hydraulics.integrator`):
``h_next`` (next internal step size [s]), ``jac_valid`` (0/1), ``zJ_*`` (the 14
dynamic states where the reused Jacobian was evaluated) and ``uJ_*`` (the 9
inputs in force then).  ``set_state`` re-evaluates the Jacobian there, so a
run continued from a restored state - in this or a fresh instance - is
identical bit for bit to the original continuation.  ``set_state`` also
accepts the 37 physical entries alone (e.g. a hand-made initial state); the
stepper then restarts from its initial memory (as after :meth:`reset`).
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Mapping

import numpy as np

from models.hydraulics import chamber as ch
from models.hydraulics.integrator import IntegrationError, TRBDF2
from models.hydraulics.orifice import orifice_flow_scalar
from models.hydraulics.pump import RELIEF_DP_FULL, RELIEF_K_FACTOR, pressure_setpoint, pump_flow, relief_flow, relief_law
from models.hydraulics.return_line import (MakeupCheck, MakeupReducer, back_pressure_setting, check_flow,
                                           default_makeup, default_reducer, makeup_flow, reducer_flow)
from models.hydraulics.valve import check_current, direction_weight
from models.machines import VALVE_NAMES, Machine, ParameterError, require_finite

__all__ = [
    "FourValveActuator",
    "state_for_pressure",
    "STATE_NAMES",
    "FULL_STATE_NAMES",
    "INPUT_NAMES",
    "N_PHYS",
    "N_DYN",
    "N_STATE",
    "IDX",
    "IntegrationError",
]

STATE_NAMES = (
    "x", "v", "p_a", "p_b", "p_s", "p_r",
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
INPUT_NAMES = ("i_sa", "i_sb", "i_at", "i_bt", "p_s_cmd", "p_r_cmd", "F_ext", "x_in", "v_in")
_IU = {n: i for i, n in enumerate(INPUT_NAMES)}
#: context tuple (see FourValveActuator._context): (f_fwd, f_rev, p_set, p_r_cmd, F_ext, x_in, v_in)
CTX_XV = 5  #: index of x_in in the context; ctx[:CTX_XV] + (x, v) replaces the motion
N_INPUT = len(INPUT_NAMES)
#: names of the full saved state: physical state, held inputs, stepper memory
FULL_STATE_NAMES = (STATE_NAMES + tuple(f"u_{n}" for n in INPUT_NAMES) + ("h_next", "jac_valid")
                    + tuple(f"zJ_{n}" for n in STATE_NAMES[:N_DYN]) + tuple(f"uJ_{n}" for n in INPUT_NAMES))
N_STATE = len(FULL_STATE_NAMES)  #: length of get_state()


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


class FourValveActuator:
    """Four-valve actuator plant (eq. 5.22) with an implicit TR-BDF2 stepper.

    Parameters
    ----------
    machine: machine parameters (:func:`models.machines.load_machine`).
    mechanics: True: rigid load (mass ``machine.load.mass``) integrated here;
        False: x, v are inputs (beam coupling), F_cyl is the output.
    x0: initial position [m] (default 10 % of the stroke).
    rtol: relative tolerance of the internal error control.
    clip_currents: clip out-of-range currents instead of raising.
    makeup: makeup-check parameters (default :func:`default_makeup`).
    reducer: makeup reducing valve supply -> return (default :func:`default_reducer`).
    """

    def __init__(self, machine: Machine, mechanics: bool = True, x0: float | None = None,
                 rtol: float = 1e-5, clip_currents: bool = False,
                 makeup: MakeupCheck | None = None, reducer: MakeupReducer | None = None):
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
        self._stepper = TRBDF2(self._fun, self._atol, self.rtol, self._fd, n_tag=N_INPUT)
        self.u = np.zeros(len(INPUT_NAMES))
        self.u[4] = machine.pump.p_min
        self.u[_IU["F_ext"]] = machine.load.F_ext if self.mechanics else 0.0
        self._ctx = None
        self.y = np.zeros(N_PHYS)
        self.reset(x0=0.1 * cyl.stroke if x0 is None else x0)

    # ------------------------------------------------------------------ state
    def reset(self, x0: float, v0: float = 0.0, p_a: float = 0.0, p_b: float = 0.0,
              p_s: float | None = None, p_r: float = 0.0) -> None:
        """Initial state: valves closed at rest, accumulators zero, stepper memory cleared."""
        y = np.zeros(N_PHYS)
        y[0] = require_finite("x0", x0)
        y[1] = require_finite("v0", v0)
        y[2] = require_finite("p_a", p_a)
        y[3] = require_finite("p_b", p_b)
        y[4] = require_finite("p_s", self.m.pump.p_min if p_s is None else p_s)
        y[5] = require_finite("p_r", p_r)
        self.y = y
        self.u[_IU["x_in"]], self.u[_IU["v_in"]] = y[0], y[1]
        self._stepper.reset_memory()
        self._ctx = None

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
        return np.concatenate([self.y, self.u, self._stepper.memory()])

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
            self.y = self._project(a)
            self._stepper.reset_memory()
            self._ctx = None
            return
        y = a[:N_PHYS]
        u = a[N_PHYS:N_PHYS + N_INPUT]
        mem = a[N_PHYS + N_INPUT:]
        for k in range(4):  # validates the held currents (names the valve on error)
            check_current(self.m.valves.as_tuple()[k], u[k], f"valve {VALVE_NAMES[k]}: state u_{INPUT_NAMES[k]}",
                          clip=self.clip_currents)
        if mem[1] != 0.0:
            for k in range(4):
                check_current(self.m.valves.as_tuple()[k], mem[2 + N_DYN + k],
                              f"valve {VALVE_NAMES[k]}: state uJ_{INPUT_NAMES[k]}", clip=self.clip_currents)

        def set_context(tag):
            self._ctx = self._context(tag)

        try:
            self._stepper.set_memory(mem, set_context)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.y = self._project(y.copy())
        self.u = u.copy()
        self._ctx = self._context(self.u)

    @property
    def t(self) -> float:
        return float(self.y[-1])

    # ----------------------------------------------------------------- inputs
    def set_inputs(self, i_sa: float | None = None, i_sb: float | None = None,
                   i_at: float | None = None, i_bt: float | None = None,
                   p_s_cmd: float | None = None, F_ext: float | None = None,
                   x: float | None = None, v: float | None = None,
                   p_r_cmd: float | None = None) -> None:
        """Set some or all inputs (None keeps the previous value). Validates each."""
        vals = (i_sa, i_sb, i_at, i_bt, p_s_cmd, p_r_cmd, F_ext, x, v)
        u = self.u.copy()
        for k, val in enumerate(vals):
            if val is None:
                continue
            name = INPUT_NAMES[k]
            if k < 4:
                u[k] = check_current(self.m.valves.as_tuple()[k], val, f"valve {VALVE_NAMES[k]}: {name}",
                                     clip=self.clip_currents)
            else:
                u[k] = require_finite(name, val)
        self.u = u

    def _context(self, u: np.ndarray) -> tuple:
        """Pre-computed per-step constants: valve targets, set point, load."""
        valves = self.m.valves.as_tuple()
        ff, fr = [], []
        for k, vp in enumerate(valves):
            i = check_current(vp, u[k], f"valve {VALVE_NAMES[k]}: {INPUT_NAMES[k]}", clip=self.clip_currents)
            ff.append(vp.K_max * float(np.interp(i, vp.map.current, vp.map.forward)))
            fr.append(vp.K_max * float(np.interp(i, vp.map.current, vp.map.reverse)))
        p_cmd = require_finite("p_s_cmd", u[4])
        return (tuple(ff), tuple(fr), pressure_setpoint(self.m.pump, p_cmd), require_finite("p_r_cmd", u[5]),
                require_finite("F_ext", u[6]), require_finite("x_in", u[7]), require_finite("v_in", u[8]))

    # ------------------------------------------------------------ physics RHS
    def _rhs(self, z, ctx, full: bool = False, force: bool = False):
        """Right-hand side for dynamic states z (len >= 14); returns (f_dyn, g_acc) lists.

        With ``full`` also returns a dict of algebraic outputs; with ``force``
        (and not ``full``) returns (f_dyn, g_acc, F_cyl) - used by
        :mod:`models.plant`, which integrates the load itself.
        """
        m = self.m
        cyl, fl, pump, ret = m.cylinder, m.fluid, m.pump, m.return_line
        ff, fr, p_set, p_r_cmd, F_ext, _x_in, v_in = ctx
        x, v = z[0], z[1]
        pv = fl.p_vapour
        pa_, pb_, ps_, pr_ = z[2], z[3], z[4], z[5]  # node states w (below the floor: void)
        pa, ga = ch.pressure_from_state(fl, pa_)
        pb, gb = ch.pressure_from_state(fl, pb_)
        ps, _ = ch.pressure_from_state(fl, ps_)
        pr, _ = ch.pressure_from_state(fl, pr_)
        if not self.mechanics:
            v = v_in
        valves = m.valves.as_tuple()
        dps = (ps - pa, ps - pb, pa - pr, pb - pr)
        Q = [0.0] * 4
        Kout = [0.0] * 4
        dK = [0.0] * 4
        dKd = [0.0] * 4
        for j in range(4):
            vp = valves[j]
            K = z[6 + j]
            Kd = z[10 + j]
            w = direction_weight(dps[j], vp.p_laminar)
            tgt = w * ff[j] + (1.0 - w) * fr[j]
            dK[j] = Kd
            dKd[j] = vp.omega_n * vp.omega_n * (tgt - K) - 2.0 * vp.zeta * vp.omega_n * Kd
            Kc = min(max(K, 0.0), vp.K_max)
            Kout[j] = Kc
            Q[j] = orifice_flow_scalar(Kc, dps[j], vp.p_laminar)
        Qsa, Qsb, Qat, Qbt = Q
        Va, Vb, dVa, dVb = ch.chamber_volumes(cyl, x, v)
        Ba = ch.bulk_modulus(fl, pa)
        Bb = ch.bulk_modulus(fl, pb)
        Bs0 = Bs = ch.bulk_modulus(fl, ps)
        Br = ch.bulk_modulus(fl, pr)
        Qout = Qsa + Qsb
        Qrel = relief_flow(pump, ret.K_check, ps, ret.p_tank, valves[0].p_laminar)
        # port reliefs of the chambers into the return line, fully open at the rated pressure
        p_port = m.control.p_chamber_max - RELIEF_DP_FULL
        Kport = RELIEF_K_FACTOR * ret.K_check
        Qpa = relief_law(pa, p_port, Kport, pr, valves[0].p_laminar)
        Qpb = relief_law(pb, p_port, Kport, pr, valves[0].p_laminar)
        Qchk = check_flow(ret, pr, back_pressure_setting(ret, p_r_cmd))
        Qmk = makeup_flow(self.makeup, ret.p_tank, pr)
        Qred = reducer_flow(self.reducer, ret, p_r_cmd, ps, pr)
        # the compensator sees everything drawn from the supply node: valves and makeup reducer
        Qpump = pump_flow(pump, p_set, ps, Qout + Qred, pump.V_supply / Bs0)
        na = Qsa - Qat - Qpa - dVa
        nb = Qsb - Qbt - Qpb - dVb
        ns = Qpump - Qout - Qrel - Qred
        nr = Qat + Qbt + Qpa + Qpb + Qmk + Qred - Qchk
        dpa = Ba / Va * na
        dpb = Bb / Vb * nb
        dps_ = Bs / pump.V_supply * ns
        dpr = Br / ret.V_return * nr
        # mechanics
        Fhyd = pa * cyl.A_a - pb * cyl.A_b
        Ff = ch.friction_force(m.friction, pa, pb, v)
        Fst = ch.end_stop_force(m.end_stop, cyl.stroke, x, v)
        Fcyl = Fhyd - Ff + Fst
        if self.mechanics:
            acc = (Fcyl - F_ext) / m.load.mass
            Pload = F_ext * v
        else:
            acc = 0.0
            Pload = Fcyl * v
        pt = ret.p_tank
        f = [v, acc, dpa, dpb, dps_, dpr] + dK + dKd
        g = [
            ps * Qpump,
            dps[0] * Qsa, dps[1] * Qsb, dps[2] * Qat, dps[3] * Qbt,
            (pr - pt) * Qchk, (pt - pr) * Qmk, (ps - pr) * Qred, (ps - pt) * Qrel + (pa - pr) * Qpa + (pb - pr) * Qpb,
            pt * (Qchk + Qrel - Qmk),
            Fhyd * v, Ff * v, -Fst * v, Pload,
            pa * na, pb * nb, ps * ns, pr * nr,
            Qsa - Qat - Qpa, Qsb - Qbt - Qpb,
            1.0 - ga, 1.0 - gb,
        ]
        if not full:
            return (f, g, Fcyl) if force else (f, g)
        out = {
            "Q_sa": Qsa, "Q_sb": Qsb, "Q_at": Qat, "Q_bt": Qbt,
            "K_sa": Kout[0], "K_sb": Kout[1], "K_at": Kout[2], "K_bt": Kout[3],
            "Q_pump": Qpump, "Q_s": Qout, "Q_r": Qchk - Qmk, "Q_check": Qchk, "Q_makeup": Qmk,
            "Q_reducer": Qred, "p_r_set": back_pressure_setting(ret, p_r_cmd),
            "Q_relief": Qrel, "Q_port_relief_a": Qpa, "Q_port_relief_b": Qpb,
            "over_rated": bool(pa > m.control.p_chamber_max or pb > m.control.p_chamber_max),
            "F_hyd": Fhyd, "F_friction": Ff, "F_stop": Fst, "F_cyl": Fcyl,
            "P_pump": ps * Qpump, "V_a": Va, "V_b": Vb, "p_set": p_set,
            # interface sensitivities of F_cyl to the piston motion (co-simulation coupling: the load
            # uses them within its step; cosim interface-Jacobian coupling)
            "dF_dx": -ch.hydraulic_stiffness(cyl, Ba, Bb, Va, Vb, ga, gb) + ch.end_stop_slopes(m.end_stop, cyl.stroke,
                                                                                               x, v)[0],
            "dF_dv": -ch.friction_slope(m.friction, pa, pb, v) + ch.end_stop_slopes(m.end_stop, cyl.stroke, x, v)[1],
            "B_a": Ba, "B_b": Bb, "p_a": pa, "p_b": pb, "p_s": ps, "p_r": pr,
            "V_void_a": Va * (pv - pa_) / Ba if pa_ < pv else 0.0,
            "V_void_b": Vb * (pv - pb_) / Bb if pb_ < pv else 0.0,
            "cavitation": bool(pa_ < pv or pb_ < pv),
        }
        return f, g, out

    def derivatives(self, t: float, y, u) -> np.ndarray:
        """Pure dy/dt of the ODE states y[:35] (time excluded) for inputs u.

        Used by the TR-BDF2 stepper (through the same ``_rhs``) and by the
        Radau reference (:mod:`models.hydraulics.reference`).
        """
        y = np.asarray(y, dtype=float)
        ctx = self._context(np.asarray(u, dtype=float))
        z = y[:N_DYN].tolist()
        if not self.mechanics:
            z[1] = ctx[CTX_XV + 1]
        f, g = self._rhs(z, ctx)
        return np.array(f + g)

    def _fun(self, z: np.ndarray):
        f, g = self._rhs(z.tolist(), self._ctx)
        return np.array(f), np.array(g)

    # ------------------------------------------------------------------- step
    def _project(self, y: np.ndarray) -> np.ndarray:
        """Valve anti-windup on y[:14] (in place, returns y)."""
        for j, vp in enumerate(self.m.valves.as_tuple()):
            if y[6 + j] < 0.0:
                y[6 + j] = 0.0
                y[10 + j] = max(y[10 + j], 0.0)
            elif y[6 + j] > vp.K_max:
                y[6 + j] = vp.K_max
                y[10 + j] = min(y[10 + j], 0.0)
        return y

    def step(self, dt: float, inputs: Mapping[str, float] | None = None) -> dict:
        """Advance the plant by ``dt`` [s] with inputs held constant; returns :meth:`outputs`.

        ``inputs`` may name any of :data:`INPUT_NAMES` (``x_in``/``v_in`` also
        as ``x``/``v``).  Raises :class:`IntegrationError` rather than ever
        returning a non-finite state.
        """
        dt = require_finite("dt", dt)
        if dt <= 0.0:
            raise ParameterError(f"dt must be > 0, got {dt!r}")
        if inputs:
            kw = {}
            for k, val in inputs.items():
                key = {"x_in": "x", "v_in": "v"}.get(k, k)
                if key not in ("i_sa", "i_sb", "i_at", "i_bt", "p_s_cmd", "p_r_cmd", "F_ext", "x", "v"):
                    raise ParameterError(f"unknown actuator input {k!r}")
                kw[key] = val
            self.set_inputs(**kw)
        self._ctx = self._context(self.u)
        self._stepper.tag = self.u  # the Jacobian's context, for the saved stepper memory
        y = self.y
        if not self.mechanics:
            y = y.copy()
            y[0], y[1] = self.u[_IU["x_in"]], self.u[_IU["v_in"]]
        z0 = y[:N_DYN]
        q0 = y[N_DYN:N_ODE]

        z1, q1 = self._stepper.integrate(z0, q0, dt, post=self._project)
        ynew = np.empty(N_PHYS)
        ynew[:N_DYN] = z1
        ynew[N_DYN:N_ODE] = q1
        ynew[-1] = y[-1] + dt
        if not np.all(np.isfinite(ynew)):
            j = int(np.nonzero(~np.isfinite(ynew))[0][0])
            raise IntegrationError(f"non-finite state {STATE_NAMES[j]} = {ynew[j]!r} at t = {ynew[-1]:.6g} s")
        self.y = ynew
        return self.outputs()

    # ---------------------------------------------------------------- outputs
    def outputs(self) -> dict:
        """Named outputs at the current state (SI)."""
        if self._ctx is None:
            self._ctx = self._context(self.u)
        y = self.y
        z = y[:N_DYN].tolist()
        if not self.mechanics:
            z[1] = self._ctx[CTX_XV + 1]
        _, _, out = self._rhs(z, self._ctx, full=True)
        res = {
            "t": float(y[-1]), "x": z[0], "v": z[1],
        }
        res.update(out)
        res["E_pump"] = float(y[IDX["E_pump"]])
        for n in VALVE_NAMES:
            res[f"E_thr_{n}"] = float(y[IDX[f"E_thr_{n}"]])
        res["E_throttle"] = float(sum(y[IDX[f"E_thr_{n}"]] for n in VALVE_NAMES))
        res["t_cav_a"] = float(y[IDX["t_cav_a"]])
        res["t_cav_b"] = float(y[IDX["t_cav_b"]])
        return res

    def with_machine(self, **changes) -> Machine:
        """Convenience: a copy of the machine with replaced sub-dataclasses."""
        return replace(self.m, **changes)
