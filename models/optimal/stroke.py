"""PE -> HSRE switching of one actuator as a switched system (thesis 6.4, Table 6.1), re-derived.

The modes (f_1 = PE, f_2 = HSRE) are the chapter 5 dynamic model itself: the 14 dynamic states of
:class:`models.hydraulics.actuator.FourValveActuator` with a rigid load (x, v, the node states
w_a, w_b, w_s, w_r, four valve conductances and their rates; eq. 5.11-5.22), its public
right-hand side ``hydraulic_rhs`` evaluated with the mode's inputs held constant
(:class:`ModeInputs`).  Running cost (eq. 6.32 with the time term of the brief):

    L_i(x) = p_s Q_pump (the pump power, eq. 6.33: the actuator's own E_pump rate) + w,

so J = E_pump(t_f) + w t_f with t_f the stroke time: the first time x reaches
:data:`STROKE_END` of the stroke (the terminal surface s(x) = x - 0.98 stroke of
:mod:`models.optimal.switched`, transversality lambda(t_f) = -(L_2/v) e_x).  The pump power
differs between the modes at the same state (L_1 != L_2) because the pump's set point p_s_cmd
does (the compensator's demand, :mod:`models.hydraulics.pump`).

Mode inputs (an open-loop stand-in for the controller; choice documented here): the currents and
the supply/return requests that the project's discrete controller (``make_controller``: kind
``pe``, and ``position_switch`` with fraction 0 = HSRE throughout, the same code as the
controller FMUs) settles at in that mode on this machine at the machine's v_max command, averaged
over the last ``window`` of a ``t_settle`` run of the plain models.  Held constant they make f_i an
autonomous, smooth function of the state - what the costate needs - and reproduce the controller's
steady stroke; what they do not reproduce is the controller's reaction in the transients (start,
switch).  Thesis 6.3/6.4 states the modes at "maximum valve opening" with the set point of eq.
6.34/6.35; :func:`full_open_inputs` gives that variant.

Jacobian: central finite differences of the same right-hand side (:func:`models.optimal.switched.
fd_jacobian`, step 1e-6 of the state's magnitude or of the actuator's own finite-difference scale).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from models.hydraulics.actuator import N_DYN, FourValveActuator
from models.machines import Machine, ParameterError, load_machine, require_finite, require_nonnegative
from models.optimal.switched import Mode, Terminal, cost_and_gradient, simulate

__all__ = ["STROKE_END", "ModeInputs", "settled_mode_inputs", "full_open_inputs", "StrokeProblem"]

#: fraction of the stroke at which a stroke counts as done: the project's one definition
#: (cosim.metrics.STROKE_END, repeated here because models/ does not import cosim/)
STROKE_END = 0.98
MODE_KINDS = {"PE": ("pe", {}), "HSRE": ("position_switch", {"switch_fraction": 0.0})}


@dataclass(frozen=True)
class ModeInputs:
    """Constant actuator inputs of one mode: valve currents (sa, sb, at, bt) [A], supply and
    return pressure requests [Pa]."""

    mode: str
    currents: tuple[float, float, float, float]
    p_s_cmd: float
    p_r_cmd: float = 0.0

    def __post_init__(self) -> None:
        if len(self.currents) != 4:
            raise ParameterError(f"ModeInputs.currents needs 4 values (sa, sb, at, bt), got {self.currents!r}")
        for k, i in zip(("i_sa", "i_sb", "i_at", "i_bt"), self.currents):
            require_nonnegative(f"{self.mode}: {k}", i)
        require_finite(f"{self.mode}: p_s_cmd", self.p_s_cmd)
        require_finite(f"{self.mode}: p_r_cmd", self.p_r_cmd)


def _machine(machine) -> Machine:
    return machine if isinstance(machine, Machine) else load_machine(machine)


def settled_mode_inputs(machine, mode: str, *, t_settle: float = 2.0, window: float = 0.5,
                        sample_time: float = 0.01, v_cmd: float | None = None) -> ModeInputs:
    """The discrete controller's settled outputs in ``mode`` ("PE" or "HSRE"), see module docstring."""
    from models.control import make_controller
    from models.control.loop import closed_loop

    m = _machine(machine)
    if mode not in MODE_KINDS:
        raise ParameterError(f"mode must be one of {sorted(MODE_KINDS)}, got {mode!r}")
    kind, params = MODE_KINDS[mode]
    v = m.control.v_max if v_cmd is None else require_finite("v_cmd", v_cmd)
    act = FourValveActuator(m, mechanics=True, x0=0.0)
    ctrl = make_controller(kind, m, sample_time=sample_time, **params)
    keep = max(1, int(round(window / sample_time)))
    hist = [(*out.currents, out.p_s_cmd, out.p_r_cmd)
            for _, out, _ in closed_loop(ctrl, act, v, sample_time, int(round(t_settle / sample_time)))]
    a = np.mean(np.array(hist[-keep:]), axis=0)
    return ModeInputs(mode, tuple(float(c) for c in a[:4]), float(a[4]), float(a[5]))


def full_open_inputs(machine, mode: str) -> ModeInputs:
    """Thesis 6.3/6.4 variant: the mode's two valves at the top of their current table, pump
    request p_max (the flow-limited pump then sets p_s)."""
    m = _machine(machine)
    top = tuple(float(v.map.current[-1]) for v in m.valves.as_tuple())
    open_ = {"PE": (1, 0, 0, 1), "HSRE": (1, 1, 0, 0)}.get(mode)
    if open_ is None:
        raise ParameterError(f"mode must be PE or HSRE, got {mode!r}")
    return ModeInputs(mode, tuple(t * o for t, o in zip(top, open_)), m.pump.p_max, 0.0)


@dataclass(frozen=True)
class StrokeProblem:
    """One extension stroke, PE then HSRE from the switching time tau (module docstring).

    ``time_weight`` w [W = J/s]: J = E_pump + w t_f.  ``x0``: start position [m] (at rest, valves
    closed, pump at standby: the actuator's reset state).  ``T_max``: longest stroke searched [s].
    ``rtol``: relative tolerance of the forward and the costate integration."""

    machine: Machine
    pe: ModeInputs
    hsre: ModeInputs
    time_weight: float = 0.0
    x0: float = 0.0
    end_fraction: float = STROKE_END
    T_max: float = 30.0
    rtol: float = 1e-9
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        require_nonnegative("time_weight", self.time_weight)
        if not 0.0 < self.end_fraction <= 1.0:
            raise ParameterError(f"end_fraction must be in (0, 1], got {self.end_fraction!r}")
        if not 0.0 <= self.x0 < self.end_fraction * self.machine.cylinder.stroke:
            raise ParameterError(f"x0 must be in [0, end of stroke), got {self.x0!r} m")

    @classmethod
    def for_machine(cls, machine, time_weight: float = 0.0, inputs: str = "settled", **kw) -> "StrokeProblem":
        """The problem on a machine (name or Machine) with ``inputs`` "settled" or "full_open"."""
        m = _machine(machine)
        make = {"settled": settled_mode_inputs, "full_open": full_open_inputs}.get(inputs)
        if make is None:
            raise ParameterError(f"inputs must be 'settled' or 'full_open', got {inputs!r}")
        return cls(m, make(m, "PE"), make(m, "HSRE"), time_weight=float(time_weight), **kw)

    def with_weight(self, w: float) -> "StrokeProblem":
        return StrokeProblem(self.machine, self.pe, self.hsre, float(w), self.x0, self.end_fraction, self.T_max,
                             self.rtol)

    # ---------------------------------------------------------------- model pieces
    @cached_property
    def actuator(self) -> FourValveActuator:
        return FourValveActuator(self.machine, mechanics=True, x0=self.x0)

    @cached_property
    def x_end(self) -> float:
        return self.end_fraction * self.machine.cylinder.stroke

    def context(self, inputs: ModeInputs) -> np.ndarray:
        u = self.actuator.u.copy()
        u[0:4] = inputs.currents
        u[4], u[5], u[6] = inputs.p_s_cmd, inputs.p_r_cmd, self.machine.load.F_ext
        return self.actuator.context(u)

    def mode(self, inputs: ModeInputs) -> Mode:
        act, ctx, w = self.actuator, self.context(inputs), float(self.time_weight)

        def rhs(z):
            f, g, _ = act.hydraulic_rhs(z, ctx)
            return f, float(g[0]) + w  # pump power p_s Q_pump (+ time weight)

        return Mode(inputs.mode, rhs, np.asarray(act.fd_scale, dtype=float))

    @cached_property
    def modes(self) -> tuple[Mode, Mode]:
        return self.mode(self.pe), self.mode(self.hsre)

    @cached_property
    def terminal(self) -> Terminal:
        s_x = np.zeros(N_DYN)
        s_x[0] = 1.0
        xe = self.x_end
        return Terminal(self.T_max, s=lambda z: float(z[0] - xe), s_x=s_x)

    @cached_property
    def z0(self) -> np.ndarray:
        return np.array(self.actuator.y[:N_DYN])

    def _tols(self) -> dict:
        atol = np.asarray(self.actuator.atol) * 1e-3
        # costate: lambda_j [J per unit of state j]; typical |lambda| ~ (pump power x 1 s) / state scale
        J_scale = max(self.machine.pump.p_max * self.machine.pump.q_max * 1.0, 1.0)
        # (1e-11 of it: the gradient is a difference of costate terms some 4 x larger than itself;
        # measured: 1e-6 left 2-3 % errors, 1e-9 up to 1.1 % at some tau, docs/optimal_switching.md)
        lam_atol = 1e-11 * J_scale / np.asarray(self.actuator.fd_scale)
        return dict(rtol=self.rtol, atol=atol, costate_rtol=self.rtol, costate_atol=lam_atol)

    # -------------------------------------------------------------------- results
    @cached_property
    def pe_run(self):
        """The all-PE stroke (its first part is the PE phase of every tau): dense output, t_f."""
        t = self._tols()
        traj = simulate(self.modes[:1], (), self.z0, self.terminal, rtol=t["rtol"], atol=t["atol"])
        if not traj.reached:
            raise ParameterError(f"PE does not finish the stroke within T_max = {self.T_max} s on "
                                 f"{self.machine.name}")
        return traj

    @property
    def tau_max(self) -> float:
        """Latest useful switch: the all-PE stroke time."""
        return self.pe_run.t_f

    def fraction_at(self, tau: float) -> float:
        """Switch fraction x(tau)/stroke along the PE phase (the Table 6.1 parameter); 1.0 for
        tau >= tau_max: no switch, all PE (as Table 6.1's "all PE" row and a sweep's fraction 1)."""
        tau = max(float(tau), 0.0)
        if tau >= self.tau_max * (1.0 - 1e-6):  # (an optimiser's end point a hair before it: no switch either)
            return 1.0
        return float(self.pe_run.state(tau)[0] / self.machine.cylinder.stroke)

    def tau_at(self, fraction: float) -> float:
        """Inverse of :meth:`fraction_at` (x increases along the PE phase); tau_max for a fraction
        at or beyond the stroke end (no switch)."""
        from scipy.optimize import brentq

        xs = float(fraction) * self.machine.cylinder.stroke
        if xs >= self.x_end:
            return self.tau_max
        if xs <= self.pe_run.state(0.0)[0]:
            return 0.0
        return float(brentq(lambda t: self.pe_run.state(t)[0] - xs, 0.0, self.tau_max, xtol=1e-10))

    def evaluate(self, tau: float, gradient: bool = True) -> dict:
        """J, energy E [J], stroke time t_f [s], switch fraction and (with ``gradient``) dJ/dtau
        by the costate at the switching time tau [s] (clipped to [0, tau_max])."""
        tau = min(max(float(tau), 0.0), self.tau_max)
        key = (tau, gradient)
        if key in self._cache:
            return self._cache[key]
        t = self._tols()
        if gradient:
            r = cost_and_gradient(self.modes, (tau,), self.z0, self.terminal, **t)
            grad = float(r["grad"][0])
            traj = r["traj"]
        else:
            traj = simulate(self.modes, (tau,), self.z0, self.terminal, rtol=t["rtol"], atol=t["atol"])
            grad = math.nan
        if not traj.reached:
            raise ParameterError(f"the stroke with a switch at tau = {tau:.4g} s does not finish within "
                                 f"T_max = {self.T_max} s")
        J = traj.running_cost
        res = {"tau": tau, "fraction": self.fraction_at(tau), "J": J, "stroke_time": traj.t_f,
               "energy": J - self.time_weight * traj.t_f, "grad": grad}
        self._cache[key] = res
        return res

    def switch_state(self, tau: float) -> np.ndarray:
        """x(tau) on the PE phase."""
        return self.pe_run.state(min(max(float(tau), 0.0), self.tau_max))

    def hydraulic_force(self, z) -> float:
        """F_hyd = p_a A_a - p_b A_b at state z [N] (what the HSRE capability must carry)."""
        _, _, out = self.actuator.hydraulic_rhs(z, self.context(self.pe), full=True)
        return float(out["F_hyd"])
