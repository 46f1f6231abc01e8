"""SLSQP over the PE -> HSRE switching time with the mode capability constraint (thesis 6.3-6.4).

Cost (eq. 6.32, with the time term of issue 15 in place of the terminal speed penalty): J = E_pump +
w t_f, t_f the stroke time (:class:`models.optimal.stroke.StrokeProblem`).  A range of weights w
[W] traces the energy / stroke-time trade-off; each optimum is a supported point of the Pareto
front (the convex hull of the swept (t_f, E) curve seen from below).

Capability constraint (eq. 6.19-6.31, re-derived in :mod:`models.modes.capability`): at the switch
the load must lie inside HSRE's force-speed envelope, i.e. HSRE's speed capability at the load
the piston carries then, v_HSRE(F(tau)) (valves fully open, p_s = p_max, flow limit q_max), must
be at least the speed it has:

    g(tau) = v_HSRE(F_hyd(x(tau))) - v(tau) >= 0,    F_hyd = p_a A_a - p_b A_b.

(The PE envelope needs no constraint: the stroke starts in PE by construction and PE carries any
load HSRE carries.)  x(tau) lies on the PE phase, which does not depend on tau, so g and its
derivative dg/dtau come from the all-PE trajectory (central difference in tau).  The switching
time is bounded by [0, t_f,PE] (a switch after the all-PE stroke end never happens).

SLSQP (scipy, as the thesis's MATLAB SQP) works on s = tau / t_f,PE in [0, 1] with the costate
gradient dJ/ds = t_f,PE dJ/dtau (:func:`models.optimal.switched.cost_and_gradient`).
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from scipy.optimize import minimize

from models.machines import ParameterError
from models.modes.capability import capability_point
from models.modes.core import Mode as HydMode
from models.optimal.stroke import StrokeProblem

__all__ = ["capability_margin", "optimize_switch", "sweep_fractions", "gradient_check", "supported_front",
           "on_front"]


def capability_margin(problem: StrokeProblem, tau: float) -> float:
    """g(tau) = v_HSRE(F_hyd(x(tau))) - v(tau) [m/s] (module docstring; >= 0 feasible)."""
    m = problem.machine
    z = problem.switch_state(tau)
    F = problem.hydraulic_force(z)
    v_cap = capability_point(HydMode.HSRE, F, A_a=m.cylinder.A_a, A_b=m.cylinder.A_b, p_s=m.pump.p_max,
                             p_r=m.return_line.p_crack, Q_max=m.pump.q_max,
                             K_max=min(v.K_max for v in m.valves.as_tuple()))
    return float(v_cap - z[1])


def optimize_switch(problem: StrokeProblem, starts: Sequence[float] = (0.0, 0.5, 1.0), *, ftol: float = 1e-9,
                    maxiter: int = 50, progress: Callable[[str], None] | None = None) -> dict:
    """Minimise J over the switching time by SLSQP from each start s0 = tau/t_f,PE in ``starts``
    and keep the best (J(tau) has a local minimum at each end: the switch transient costs time
    and energy that neither all-PE nor all-HSRE pays, so one interior start can end at the
    wrong end; measured in docs/optimal_switching.md).

    Returns tau, fraction, J, energy, stroke_time, grad (dJ/dtau at the optimum), capability_margin,
    iterations (SLSQP iterations summed over the starts), evaluations, success, message, starts."""
    starts = tuple(float(s) for s in starts)
    if not starts or not all(0.0 <= s <= 1.0 for s in starts):
        raise ParameterError(f"starts (fractions of the all-PE stroke time) must be in [0, 1], got {starts!r}")
    T = problem.tau_max
    J0 = max(abs(problem.evaluate(0.5 * T)["J"]), 1.0)
    n_eval = [0]

    def ev(s):
        n_eval[0] += 1
        r = problem.evaluate(float(np.clip(s[0], 0.0, 1.0)) * T)
        if progress is not None:
            progress(f"  tau = {r['tau']:.3f} s (fraction {r['fraction']:.3f}): J = {r['J']:.1f} J, "
                     f"dJ/dtau = {r['grad']:.2f} W")
        return r

    h = 1e-4

    def con(s):
        return np.array([capability_margin(problem, float(np.clip(s[0], 0.0, 1.0)) * T)])

    def con_jac(s):
        a, b = min(1.0, s[0] + h), max(0.0, s[0] - h)
        return np.array([[(con([a])[0] - con([b])[0]) / (a - b)]])

    best, nit, ok, msgs = None, 0, True, []
    for s0 in starts:
        sol = minimize(lambda s: ev(s)["J"] / J0, np.array([s0]), jac=lambda s: np.array([ev(s)["grad"] * T / J0]),
                       method="SLSQP", bounds=[(0.0, 1.0)],
                       constraints=[{"type": "ineq", "fun": con, "jac": con_jac}],
                       options={"ftol": ftol, "maxiter": maxiter})
        nit += int(sol.nit)
        ok = ok and bool(sol.success)
        msgs.append(str(sol.message))
        s = float(np.clip(sol.x[0], 0.0, 1.0))
        if con([s])[0] < -1e-9:
            continue  # infeasible end point of this start
        r = problem.evaluate(s * T)
        if best is None or r["J"] < best[1]["J"]:
            best = (s, r)
    if best is None:
        raise ParameterError("no switching time satisfies the HSRE capability constraint")
    s, r = best
    r = dict(r)
    r.update(capability_margin=float(con([s])[0]), iterations=nit, evaluations=n_eval[0], success=ok,
             message="; ".join(sorted(set(msgs))), time_weight=problem.time_weight, starts=list(starts))
    return r


def sweep_fractions(problem: StrokeProblem, fractions: Sequence[float]) -> list[dict]:
    """Brute force: the stroke for each switch fraction (PE up to fraction x stroke, then HSRE;
    a fraction at or beyond the stroke end is all PE).  E and t_f do not depend on the weight."""
    out = []
    for f in fractions:
        r = dict(problem.evaluate(problem.tau_at(float(f)), gradient=False))
        r["fraction_set"] = float(f)
        out.append(r)
    return out


def gradient_check(problem: StrokeProblem, taus: Sequence[float], h: float = 0.01) -> list[dict]:
    """Costate gradient against the central difference (J(tau + h) - J(tau - h)) / 2h."""
    out = []
    for tau in taus:
        g = problem.evaluate(tau)["grad"]
        a, b = problem.evaluate(tau + h, gradient=False), problem.evaluate(tau - h, gradient=False)
        fd = (a["J"] - b["J"]) / (a["tau"] - b["tau"])
        out.append({"tau": float(tau), "grad": g, "fd": fd, "rel_error": abs(g - fd) / abs(fd)})
    return out


def supported_front(times: Sequence[float], energies: Sequence[float]) -> list[int]:
    """Indices of the points on the lower-left convex hull of (time, energy) - the points some
    weight w >= 0 makes optimal for E + w t - sorted by time."""
    pts = sorted(range(len(times)), key=lambda i: (times[i], energies[i]))
    hull: list[int] = []
    for i in pts:
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            cross = ((times[b] - times[a]) * (energies[i] - energies[a])
                     - (energies[b] - energies[a]) * (times[i] - times[a]))
            if cross <= 0.0:
                hull.pop()
            else:
                break
        hull.append(i)
    # keep the part where energy falls as time grows (w >= 0)
    best = min(range(len(hull)), key=lambda k: energies[hull[k]])
    return hull[:best + 1]


def on_front(point: dict, sweep: Sequence[dict], w: float) -> dict:
    """Is an optimum on the swept front within the sweep's resolution, for weight w?

    ``ok``: the optimum's switch fraction is within one sweep step of the swept minimiser of
    E + w t, or its J is no larger than the swept minimum (a tie or better)."""
    Js = [s["energy"] + w * s["stroke_time"] for s in sweep]
    k = int(np.argmin(Js))
    fr = [s["fraction_set"] for s in sweep]
    step = max((abs(fr[i + 1] - fr[i]) for i in range(len(fr) - 1)), default=1.0)
    J_opt = point["energy"] + w * point["stroke_time"]
    frac_ok = abs(point["fraction"] - min(fr[k], 1.0)) <= step + 1e-9
    return {"J_opt": J_opt, "J_sweep_min": Js[k], "fraction_sweep": fr[k], "step": step,
            "ok": bool(frac_ok or J_opt <= Js[k] * (1.0 + 1e-6))}
