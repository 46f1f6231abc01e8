"""Switched-system cost and its gradient by the costate (thesis 6.2, eq. 6.2-6.18), re-derived.

Problem
-------
Modes i = 1 .. N+1 run in sequence, mode i on [tau_{i-1}, tau_i] (tau_0 = 0, tau_{N+1} = t_f):

    x' = f_i(x),       J(tau) = sum_i int_{tau_{i-1}}^{tau_i} L_i(x) dt + phi(x(t_f))      (eq. 6.7, 6.16)

The end time t_f is either fixed (t_f = T, the thesis's setting) or the first time the state
reaches a terminal surface s(x) = 0 (here: the piston reaches the end of the stroke; "stroke
time" is then t_f itself, so a weight w on the time is simply L_i + w).

Derivation (the extraction lost the signs and the subscripts of eq. 6.8-6.14; done again)
---------------------------------------------------------------------------------------
Move tau_i by d tau.  Before tau_i nothing changes.  On [tau_i, tau_i + d tau] the system runs
mode i instead of mode i+1, so the cost changes by (L_i - L_{i+1})(x(tau_i)) d tau and the state
leaves that interval displaced by

    eta(tau_i+) = (f_i - f_{i+1})(x(tau_i)) d tau                                          (jump condition)

After it the displacement obeys the variational equation of the mode in force, eta' = A eta with
A = df/dx of that mode, and adds int L_x eta dt to the cost.  Take any costate lambda(t) that
satisfies, piecewise on every later mode k,

    lambda' = -(dL_k/dx)^T - (df_k/dx)^T lambda                                           (eq. 6.13, 6.18)

and is continuous at the later switching times (the state is continuous there, so eta is).  Then
d/dt (lambda^T eta) = -L_x eta, i.e. int_{tau_i}^{t_f} L_x eta dt = lambda(tau_i)^T eta(tau_i+) -
lambda(t_f)^T eta(t_f), and

    dJ = [L_i - L_{i+1} + lambda(tau_i)^T (f_i - f_{i+1})](x(tau_i)) d tau
         + [phi_x - lambda(t_f)^T] eta(t_f) + (L_{N+1} + phi_x f)(x(t_f)) d t_f.

* Fixed end time: d t_f = 0; lambda(T) = phi_x^T (= 0 without a terminal cost: eq. 6.6, 6.13).
* Terminal surface s(x) = 0: s(x(t_f) + eta + f d t_f) = 0 gives d t_f = -s_x eta / (s_x f); the
  eta(t_f) terms cancel for the transversality condition

      lambda(t_f) = phi_x^T - (L + phi_x f) / (s_x f) * s_x^T      (all at x(t_f), last mode).

Either way

    dJ/dtau_i = L_i(x(tau_i)) - L_{i+1}(x(tau_i)) + lambda(tau_i)^T (f_i - f_{i+1})(x(tau_i))   (eq. 6.14, 6.17)

with lambda integrated *backward* from t_f.  (The printed 6.4 reads f_1 - f_1: a lost subscript;
6.5/6.13 lost the minus signs; the costate of 6.13 runs only on [tau, T], before tau it is not
needed.)  A switching time at or after t_f never happens: its gradient is 0.

Numerics: the forward trajectory is integrated mode by mode with scipy ``solve_ivp`` (Radau, a
stiff method; restarted at every switch; the running cost as a quadrature state; the terminal
surface as a terminal event) with dense output; the costate backward with Radau over that dense
output.  Jacobians: :func:`fd_jacobian`, central finite differences of the same right-hand side
(a mode may supply an analytic one instead, see :class:`Mode`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from models.machines import ParameterError

__all__ = ["Mode", "Terminal", "Trajectory", "fd_jacobian", "switch_gradient", "costate_rhs",
           "terminal_costate", "simulate", "costate", "cost_and_gradient"]


# ------------------------------------------------------------------ pure pieces of the equations
def switch_gradient(L_before: float, L_after: float, lam: np.ndarray, f_before: np.ndarray,
                    f_after: np.ndarray) -> float:
    """dJ/dtau_i = L_i - L_{i+1} + lambda^T (f_i - f_{i+1}), all at x(tau_i) (eq. 6.14, 6.17)."""
    return float(L_before - L_after + np.dot(lam, np.asarray(f_before) - np.asarray(f_after)))


def costate_rhs(lam: np.ndarray, A: np.ndarray, L_x: np.ndarray) -> np.ndarray:
    """lambda' = -(dL/dx)^T - (df/dx)^T lambda (eq. 6.13, 6.18); A = df/dx, L_x = dL/dx."""
    return -L_x - A.T @ lam


def terminal_costate(L_end: float, f_end: np.ndarray, s_x: np.ndarray | None = None,
                     phi_x: np.ndarray | None = None) -> np.ndarray:
    """lambda(t_f): phi_x for a fixed end time (0 without terminal cost, eq. 6.6); with a
    terminal surface s(x) = 0: phi_x - (L + phi_x f)/(s_x f) s_x (module docstring)."""
    f_end = np.asarray(f_end, dtype=float)
    phi_x = np.zeros_like(f_end) if phi_x is None else np.asarray(phi_x, dtype=float)
    if s_x is None:
        return phi_x.copy()
    s_x = np.asarray(s_x, dtype=float)
    rate = float(s_x @ f_end)
    if not abs(rate) > 0.0:
        raise ParameterError(f"terminal surface: the trajectory does not cross it (s_x f = {rate!r})")
    return phi_x - (L_end + float(phi_x @ f_end)) / rate * s_x


def fd_jacobian(fun: Callable[[np.ndarray], tuple[np.ndarray, float]], x: np.ndarray,
                scale: np.ndarray, rel: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central finite differences of ``fun(x) -> (f, L)``: (df/dx, dL/dx).

    Step of state j: ``rel * max(|x_j|, scale_j)`` (``scale`` = the state's typical magnitude)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    h = rel * np.maximum(np.abs(x), scale)
    A = np.empty((n, n))
    Lx = np.empty(n)
    xp = x.copy()
    for j in range(n):
        xp[j] = x[j] + h[j]
        fp, Lp = fun(xp)
        xp[j] = x[j] - h[j]
        fm, Lm = fun(xp)
        xp[j] = x[j]
        d = 2.0 * h[j]
        A[:, j] = (fp - fm) / d
        Lx[j] = (Lp - Lm) / d
    return A, Lx


# ------------------------------------------------------------------------------- problem data
@dataclass(frozen=True)
class Mode:
    """One mode: ``rhs(x) -> (f(x), L(x))`` (dynamics and running cost, SI), and optionally
    ``jac(x) -> (df/dx, dL/dx)``; without it :func:`fd_jacobian` with ``scale``."""

    name: str
    rhs: Callable[[np.ndarray], tuple[np.ndarray, float]]
    scale: np.ndarray
    jac: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None

    def jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.jac is not None:
            A, Lx = self.jac(x)
            return np.asarray(A, dtype=float), np.asarray(Lx, dtype=float)
        return fd_jacobian(self.rhs, x, self.scale)


@dataclass(frozen=True)
class Terminal:
    """End of the horizon: a fixed time ``T`` [s], or the first crossing of s(x) = 0 upward
    (``s``, its gradient ``s_x``; ``T`` is then the longest horizon searched); ``phi``/``phi_x``
    an optional terminal cost and its gradient."""

    T: float
    s: Callable[[np.ndarray], float] | None = None
    s_x: np.ndarray | None = None
    phi: Callable[[np.ndarray], float] | None = None
    phi_x: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.T) and self.T > 0.0):
            raise ParameterError(f"Terminal.T must be a finite time > 0 s, got {self.T!r}")
        if (self.s is None) != (self.s_x is None):
            raise ParameterError("Terminal: give both the surface s and its gradient s_x, or neither")


@dataclass
class Trajectory:
    """Forward solution: per segment (mode index, t0, t1, dense output of [x, running cost])."""

    modes: tuple[Mode, ...]
    taus: tuple[float, ...]
    segments: list = field(default_factory=list)
    t_f: float = math.nan
    reached: bool = False  #: the terminal surface was reached (always True for a fixed T)
    n_fev: int = 0

    def state(self, t: float, seg: int | None = None) -> np.ndarray:
        """x(t) (the segment's own dense output; at a switch the earlier one unless ``seg``)."""
        k = self._segment_at(t) if seg is None else seg
        return self.segments[k][3](t)[:-1]

    def _segment_at(self, t: float) -> int:
        for k, (_, t0, t1, _) in enumerate(self.segments):
            if t <= t1:
                return k
        return len(self.segments) - 1

    @property
    def x_end(self) -> np.ndarray:
        return self.segments[-1][3](self.t_f)[:-1]

    @property
    def running_cost(self) -> float:
        return float(self.segments[-1][3](self.t_f)[-1])


def simulate(modes: Sequence[Mode], taus: Sequence[float], x0, terminal: Terminal, *, rtol: float = 1e-8,
             atol: np.ndarray | float = 1e-9, atol_cost: float = 1e-6, max_step: float = np.inf) -> Trajectory:
    """Integrate mode i on [tau_{i-1}, tau_i] (len(modes) = len(taus) + 1, taus non-decreasing),
    to T or to the terminal surface (Radau, restarted at each switch, dense output)."""
    modes = tuple(modes)
    taus = tuple(float(t) for t in taus)
    if len(modes) != len(taus) + 1:
        raise ParameterError(f"{len(modes)} modes need {len(modes) - 1} switching times, got {len(taus)}")
    for a, b in zip((0.0,) + taus, taus):
        if not (math.isfinite(b) and b >= a):
            raise ParameterError(f"switching times must be finite, >= 0 and non-decreasing, got {taus!r}")
    x = np.array(x0, dtype=float)
    n = x.size
    atol_v = np.append(np.broadcast_to(np.asarray(atol, dtype=float), (n,)), atol_cost)
    traj = Trajectory(modes, taus)
    y = np.append(x, 0.0)
    bounds = (0.0,) + taus + (terminal.T,)
    for k, mode in enumerate(modes):
        t0, t1 = bounds[k], min(bounds[k + 1], terminal.T)
        if t1 <= t0 and k < len(modes) - 1:
            continue  # an empty segment (two switches at one time, or a switch at 0)
        counter = [0]

        def fun(t, yy, mode=mode, counter=counter):
            counter[0] += 1
            f, L = mode.rhs(yy[:-1])
            return np.append(f, L)

        def jac(t, yy, mode=mode):
            A, Lx = mode.jacobian(yy[:-1])
            J = np.zeros((n + 1, n + 1))
            J[:n, :n] = A
            J[n, :n] = Lx
            return J

        events = None
        if terminal.s is not None:
            def ev(t, yy):
                return terminal.s(yy[:-1])
            ev.terminal, ev.direction = True, 1.0
            events = ev
        sol = solve_ivp(fun, (t0, t1), y, method="Radau", rtol=rtol, atol=atol_v, jac=jac, dense_output=True,
                        events=events, max_step=max_step)
        traj.n_fev += counter[0]
        if sol.status < 0:
            raise ParameterError(f"forward integration of mode {mode.name!r} failed at t = {sol.t[-1]:.6g} s: "
                                 f"{sol.message}")
        t_end = float(sol.t[-1])
        traj.segments.append((k, t0, t_end, sol.sol))
        y = sol.y[:, -1].copy()
        if sol.status == 1:  # terminal surface reached
            traj.t_f, traj.reached = t_end, True
            return traj
    traj.t_f = float(traj.segments[-1][2])
    traj.reached = terminal.s is None
    return traj


def total_cost(traj: Trajectory, terminal: Terminal) -> float:
    """J: the running cost plus phi(x(t_f))."""
    J = traj.running_cost
    if terminal.phi is not None:
        J += float(terminal.phi(traj.x_end))
    return J


def costate(traj: Trajectory, terminal: Terminal, *, rtol: float = 1e-7, atol: np.ndarray | float = 1e-9,
            t_stop: float = 0.0) -> list:
    """Backward costate over the forward trajectory's segments (eq. 6.13/6.18; Radau, jac -A^T).

    Returns per segment (mode index, t0, t1, dense output of lambda) from the last segment back
    to ``t_stop`` (earlier segments are not needed for switches after t_stop)."""
    if not traj.reached:
        raise ParameterError(f"the trajectory did not reach the terminal surface within T = {terminal.T!r} s")
    k_last, _, _, _ = traj.segments[-1]
    mode = traj.modes[k_last]
    x_end = traj.x_end
    f_end, L_end = mode.rhs(x_end)
    phi_x = terminal.phi_x(x_end) if terminal.phi_x is not None else None
    lam = terminal_costate(L_end, f_end, terminal.s_x, phi_x)
    out = []
    for k, t0, t1, dense in reversed(traj.segments):
        if t1 <= t_stop:
            break
        m = traj.modes[k]
        cache = {}

        def lin(t, m=m, dense=dense, cache=cache):
            if cache.get("t") != t:
                cache["t"] = t
                cache["AL"] = m.jacobian(dense(t)[:-1])
            return cache["AL"]

        def fun(t, lm, lin=lin):
            A, Lx = lin(t)
            return costate_rhs(lm, A, Lx)

        def jac(t, lm, lin=lin):
            return -lin(t)[0].T

        if t1 > t0:
            sol = solve_ivp(fun, (t1, t0), lam, method="Radau", rtol=rtol, atol=atol, jac=jac, dense_output=True)
            if sol.status < 0:
                raise ParameterError(f"costate integration of mode {m.name!r} failed: {sol.message}")
            lam = sol.y[:, -1].copy()
            out.append((k, t0, t1, sol.sol))
    return out


def cost_and_gradient(modes: Sequence[Mode], taus: Sequence[float], x0, terminal: Terminal, *,
                      rtol: float = 1e-8, atol=1e-9, costate_rtol: float = 1e-7, costate_atol=1e-9) -> dict:
    """J(tau) and dJ/dtau_i by the costate (eq. 6.14/6.17); also the trajectory and t_f.

    Keys: J, grad (array, one per switching time), t_f, reached, traj, lam_at (lambda(tau_i))."""
    traj = simulate(modes, taus, x0, terminal, rtol=rtol, atol=atol)
    J = total_cost(traj, terminal)
    taus = traj.taus
    grad = np.zeros(len(taus))
    lam_at = [None] * len(taus)
    live = [i for i, t in enumerate(taus) if t < traj.t_f]
    if live and traj.reached:
        t_first = min(taus[i] for i in live)
        lam_segs = costate(traj, terminal, rtol=costate_rtol, atol=costate_atol, t_stop=t_first)
        for i in live:
            t = taus[i]
            # lambda is continuous: any backward segment covering t
            lam = next(d(t) for (_, a, b, d) in lam_segs if a <= t <= b)
            x = _state_at_switch(traj, i)
            f1, L1 = modes[i].rhs(x)
            f2, L2 = modes[i + 1].rhs(x)
            grad[i] = switch_gradient(L1, L2, lam, f1, f2)
            lam_at[i] = lam
    return {"J": J, "grad": grad, "t_f": traj.t_f, "reached": traj.reached, "traj": traj, "lam_at": lam_at}


def _state_at_switch(traj: Trajectory, i: int) -> np.ndarray:
    """x(tau_i): the end of the last segment that ends at tau_i (or the start of the next one)."""
    t = traj.taus[i]
    for k, t0, t1, dense in traj.segments:
        if t0 <= t <= t1:
            return dense(t)[:-1]
    return traj.segments[0][3](traj.segments[0][1])[:-1]
