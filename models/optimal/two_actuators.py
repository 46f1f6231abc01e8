"""Two actuators on one pump, each switching PE -> HSRE at its own time: two switching times
(thesis 6.2 "Generalization to Multiple Switching Systems", eq. 6.16-6.18; 6.4.3).

State: the 14 dynamic states of each actuator (:class:`models.hydraulics.actuator.FourValveActuator`
with its rigid load), stacked, 28 in all.  The modes of the combined system are the pairs
(PE|HSRE, PE|HSRE); actuator k leaves PE at tau_k, so the segments are ordered by the sorted
switching times and eq. 6.17 applies at each one with f_i - f_{i+1} non-zero only in the rows of
the actuator that switches.

Pump (adapter for :mod:`models.hydraulics.multi`, whose :class:`~models.hydraulics.multi.PumpStation`
is a stepped co-simulation component, not a right-hand side): as in the co-simulation split that
module documents, each actuator's own pump model stands for the supply downstream of its ideal
reducing valve (it follows that actuator's request with its lag and flow limit); the station's
pump runs at the system pressure, the highest supply pressure, and delivers the total flow, so
its power (fig. 5.10, the station's steady state P_pump = p_sys Q_total) is

    L = smax(p_s,1, p_s,2) (Q_pump,1 + Q_pump,2),   smax(a, b) = (a + b)/2 + sqrt((a - b)^2 + d^2)/2

(a C-infinity max, d = :data:`SMAX_WIDTH`; the reducing-valve loss (p_sys - p_s,k) Q_k of the
lower actuator is part of it: the 6.4.3 insight, a low-load actuator pays the pressure the other
one sets, which makes HSRE cheaper for it).  Simplification, stated: the two actuators' flows are
not limited jointly (each has the machine's q_max).

Cost: fixed horizon T (the thesis's setting, lambda(T) = phi_x): J = int_0^T L dt - w_x (x_1(T) +
x_2(T)), a reward w_x [J/m] on the distance both pistons cover in T (productivity) as the terminal
cost phi, so lambda(T) = -w_x (e_x1 + e_x2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from models.hydraulics.actuator import N_DYN
from models.hydraulics.chamber import pressure_from_state
from models.machines import ParameterError, require_nonnegative, require_positive
from models.optimal.stroke import StrokeProblem
from models.optimal.switched import Mode, Terminal, cost_and_gradient, simulate

__all__ = ["SMAX_WIDTH", "smooth_max", "TwoActuatorProblem"]

SMAX_WIDTH = 1.0e5  #: [Pa] rounding of the system-pressure max (0.1 MPa, assumed; 1 % of the pressures here)


def smooth_max(a: float, b: float, width: float = SMAX_WIDTH) -> float:
    """C-infinity max(a, b), within width/2 of the max."""
    return 0.5 * (a + b) + 0.5 * math.sqrt((a - b) ** 2 + width * width)


@dataclass(frozen=True)
class TwoActuatorProblem:
    """Actuators ``a`` and ``b`` (:class:`StrokeProblem` each: machine, mode inputs, start) on one
    pump over the fixed horizon ``T`` [s]; ``distance_weight`` w_x [J/m] (module docstring)."""

    a: StrokeProblem
    b: StrokeProblem
    T: float = 2.0
    distance_weight: float = 0.0
    rtol: float = 1e-9

    def __post_init__(self) -> None:
        require_positive("T", self.T)
        require_nonnegative("distance_weight", self.distance_weight)

    def _mode(self, hsre_a: bool, hsre_b: bool) -> Mode:
        pa, pb = self.a, self.b
        ca = pa.context(pa.hsre if hsre_a else pa.pe)
        cb = pb.context(pb.hsre if hsre_b else pb.pe)
        acts = (pa.actuator, pb.actuator)

        fla, flb = pa.machine.fluid, pb.machine.fluid

        def rhs(z):
            fa, ga, _ = acts[0].hydraulic_rhs(z[:N_DYN], ca)
            fb, gb, _ = acts[1].hydraulic_rhs(z[N_DYN:], cb)
            # supply pressures from the node states; g[0] = p_s Q_pump (p_s >= the pump's standby > 0)
            ps_a = pressure_from_state(fla, z[4])[0]
            ps_b = pressure_from_state(flb, z[N_DYN + 4])[0]
            L = smooth_max(ps_a, ps_b) * (ga[0] / ps_a + gb[0] / ps_b)
            return np.concatenate([fa, fb]), L

        name = f"{'HSRE' if hsre_a else 'PE'}|{'HSRE' if hsre_b else 'PE'}"
        return Mode(name, rhs, np.concatenate([pa.actuator.fd_scale, pb.actuator.fd_scale]))

    @cached_property
    def _modes(self) -> dict:
        return {(i, j): self._mode(i, j) for i in (False, True) for j in (False, True)}

    @cached_property
    def terminal(self) -> Terminal:
        e = np.zeros(2 * N_DYN)
        e[0] = e[N_DYN] = 1.0
        w = float(self.distance_weight)
        return Terminal(self.T, phi=lambda z: -w * float(z[0] + z[N_DYN]), phi_x=lambda z: -w * e)

    def sequence(self, tau_a: float, tau_b: float):
        """(modes, ordered switching times, index of actuator a's and b's switch in them)."""
        if not (math.isfinite(tau_a) and math.isfinite(tau_b) and tau_a >= 0.0 and tau_b >= 0.0):
            raise ParameterError(f"switching times must be finite and >= 0, got tau_a={tau_a!r}, tau_b={tau_b!r}")
        first_a = tau_a <= tau_b
        m = self._modes
        if first_a:
            return (m[False, False], m[True, False], m[True, True]), (tau_a, tau_b), (0, 1)
        return (m[False, False], m[False, True], m[True, True]), (tau_b, tau_a), (1, 0)

    def evaluate(self, tau_a: float, tau_b: float, gradient: bool = True) -> dict:
        """J, pump energy, distances and (with ``gradient``) (dJ/dtau_a, dJ/dtau_b) by the costate."""
        modes, taus, (ia, ib) = self.sequence(float(tau_a), float(tau_b))
        z0 = np.concatenate([self.a.z0, self.b.z0])
        tol = self.a._tols()
        atol = np.concatenate([tol["atol"], self.b._tols()["atol"]])
        if gradient:
            lam_atol = np.concatenate([tol["costate_atol"], self.b._tols()["costate_atol"]])
            r = cost_and_gradient(modes, taus, z0, self.terminal, rtol=self.rtol, atol=atol,
                                  costate_rtol=self.rtol, costate_atol=lam_atol)
            traj, grad = r["traj"], (float(r["grad"][ia]), float(r["grad"][ib]))
        else:
            traj, grad = simulate(modes, taus, z0, self.terminal, rtol=self.rtol, atol=atol), (math.nan, math.nan)
        xe = traj.x_end
        E = traj.running_cost
        d = float(xe[0] + xe[N_DYN])
        return {"J": E - self.distance_weight * d, "energy": E, "x_a": float(xe[0]), "x_b": float(xe[N_DYN]),
                "grad": grad}
