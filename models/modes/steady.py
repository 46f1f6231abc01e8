"""Steady (quasi-static) operating point of the four-valve actuator for any valve openings.

This is the general solution behind every mode (discrete or CVM): with all four
conductances given, the steady state solves (signed orifice law sg(x) = sign(x) sqrt|x|)

    K_sa sg(p_s - p_a) + K_at sg(p_r - p_a) = A_a v        (flow into A)
    K_sb sg(p_b - p_s) + K_bt sg(p_b - p_r) = A_b v        (flow out of B)
    p_a A_a - p_b A_b = F + F_f sign(v)                     (force balance, eq. 3.2)

Eliminating p_b = R p_a - F_eff/A_b and v leaves one equation in p_a whose left side
(head inflow / A_a minus rod outflow / A_b) strictly decreases with p_a, so the root is
unique and a bracketed scalar iteration finds it (compiled, :mod:`models.compiled`: the CVM
controllers call it about fifty times per sample).
"""
from __future__ import annotations

import math
from typing import NamedTuple

from models.machines import ParameterError
from models.compiled import entry, jitable
from models.modes.core import _check_areas, check_finite, check_nonneg

__all__ = ["SteadyState", "steady_state", "sg", "steady_root", "steady_flows", "steady_guard", "steady_bracket",
           "root_bounds", "root_side", "ROOT_TOL"]


@jitable
def sg(x: float) -> float:
    """Signed square root: sign(x) sqrt(|x|) (turbulent orifice with flow reversal)."""
    return math.sqrt(x) if x >= 0.0 else -math.sqrt(-x)


class SteadyState(NamedTuple):
    v: float  #: piston velocity [m/s]
    p_a: float  #: head pressure [Pa]
    p_b: float  #: rod pressure [Pa]
    Q_s: float  #: flow drawn from the supply node [m^3/s] (eq. 5.1 generalised)
    Q_r: float  #: flow delivered to the return node [m^3/s] (eq. 5.2 generalised)


#: relative width of steady_root's bracket at convergence
ROOT_TOL = 1e-13


@jitable
def steady_guard(K_sa, K_sb, K_at, K_bt, F, p_s, p_r):
    """steady_root has an operating point: a valve open on each side and finite inputs."""
    return (K_sa + K_at > 0.0 and K_sb + K_bt > 0.0 and math.isfinite(K_sa + K_sb + K_at + K_bt)
            and math.isfinite(F) and math.isfinite(p_s) and math.isfinite(p_r))


@jitable
def steady_bracket(R, f, p_s, p_r):
    """steady_root's first bracket (lo, hi) of the head pressure, ``span`` around the node
    pressures (R = A_a/A_b, f = F/A_b): (lo, hi, span).  Where :func:`steady_guard` holds,
    h(lo) > 0 > h(hi) strictly: below every node the head inflow is positive and the rod outflow
    negative, above them the reverse."""
    span = max(abs(p_s), abs(p_r), abs(f) / R, 1e5)
    return (min(p_s, p_r, (p_r + f) / R, (p_s + f) / R) - span,
            max(p_s, p_r, (p_s + f) / R, (p_r + f) / R) + span, span)


@jitable
def steady_flows(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, pa):
    """(a, b) = (head inflow / A_a, rod outflow / A_b) at head pressure ``pa`` (p_b = R pa - f):
    both continuity estimates of the speed; steady_root's mismatch is h = a - b.

    As computed (every rounding monotone), a does not increase and b does not decrease with pa
    (so h does not increase), and h does not decrease with p_s: :func:`root_bounds`."""
    pb = R * pa - f
    qa = K_sa * sg(p_s - pa) + K_at * sg(p_r - pa)
    qb = K_sb * sg(pb - p_s) + K_bt * sg(pb - p_r)
    return qa / A_a, qb / A_b


@jitable
def root_bounds(L, U):
    """(P1, P2) with P1 < p_a < P2 for the head pressure p_a that steady_root returns, given a
    lower and an upper certificate: h(L) > 0 > h(U) (:func:`steady_flows`, at the same openings
    and pressures).  h does not increase with pa, so steady_root's last bracket [lo, hi] (h(lo) >
    0 > h(hi), or lo = hi at an exact root) has lo < U and hi > L; its width is at most ROOT_TOL
    max(1, |x|) with x one of its ends, within that width of L and of U, so p_a = (lo + hi)/2 lies
    within 1.1 ROOT_TOL max(1, |L|) below L and as much above U.  (This assumes steady_root
    converged within its 200 iterations, as the Illinois iteration on a monotone h does.)"""
    return L - 1.1 * ROOT_TOL * max(1.0, abs(L)), U + 1.1 * ROOT_TOL * max(1.0, abs(U))


@jitable
def root_side(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, x_lo, x_hi):
    """Where the head pressure that steady_root returns lies, from one or two evaluations of the
    mismatch (:func:`root_bounds`): 1 certainly above ``x_hi``, -1 certainly below ``x_lo``, 0 not
    certain (within about 3 ROOT_TOL of them).  A caller that needs a monotone property of the
    operating point (a chamber pressure above a threshold) evaluates the property at x_lo and x_hi
    instead of solving; it solves where the answer is 0."""
    L = x_hi + 2.5 * ROOT_TOL * max(1.0, abs(x_hi))
    if root_bounds(L, L)[0] >= x_hi:
        a, b = steady_flows(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, L)
        if a - b > 0.0:
            return 1
    U = x_lo - 2.5 * ROOT_TOL * max(1.0, abs(x_lo))
    if root_bounds(U, U)[1] <= x_lo:
        a, b = steady_flows(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, U)
        if a - b < 0.0:
            return -1
    return 0


@jitable
def steady_root(K_sa, K_sb, K_at, K_bt, F, A_a, A_b, p_s, p_r):
    """``(found, v, p_a, p_b, Q_s, Q_r)``: the operating point as the root in p_a of the continuity
    mismatch h (regula falsi, Illinois); ``found`` False (and zeros) where there is none: a side
    with every valve closed, or a non-finite input.  Never raises: the compiled controllers
    search with it about a hundred times per sample (:mod:`models.control.cvm`)."""
    if not steady_guard(K_sa, K_sb, K_at, K_bt, F, p_s, p_r):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    R = A_a / A_b
    f = F / A_b

    def h(pa):
        a, b = steady_flows(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, pa)
        return a - b

    # bracket: h decreasing; start around the node pressures
    lo, hi, span = steady_bracket(R, f, p_s, p_r)
    hlo, hhi = h(lo), h(hi)
    k = 0
    while hlo < 0.0 and k < 200:
        lo -= 4.0 * span * (k + 1)
        hlo = h(lo)
        k += 1
    while hhi > 0.0 and k < 400:
        hi += 4.0 * span * (k + 1)
        hhi = h(hi)
        k += 1
    if hlo < 0.0 or hhi > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    # Illinois (regula falsi) with bisection fallback
    side = 0
    for _ in range(200):
        if hlo == hhi:
            x = 0.5 * (lo + hi)
        else:
            x = hi - hhi * (hi - lo) / (hhi - hlo)
            if not lo < x < hi:
                x = 0.5 * (lo + hi)
        hx = h(x)
        if hx == 0.0:
            lo = hi = x
            break
        if hx > 0.0:
            lo, hlo = x, hx
            if side == 1:
                hhi *= 0.5
            side = 1
        else:
            hi, hhi = x, hx
            if side == -1:
                hlo *= 0.5
            side = -1
        if hi - lo <= ROOT_TOL * max(1.0, abs(x)):
            break
    pa = 0.5 * (lo + hi)
    pb = R * pa - f
    a, b = steady_flows(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, pa)
    # average the two continuity estimates of v (they agree at the root)
    v = 0.5 * (a + b)
    Q_s = K_sa * sg(p_s - pa) + K_sb * sg(p_s - pb)
    Q_r = K_at * sg(pa - p_r) + K_bt * sg(pb - p_r)
    return True, v, pa, pb, Q_s, Q_r


def _solve(K_sa, K_sb, K_at, K_bt, F, A_a, A_b, p_s, p_r):
    """The operating point (v, p_a, p_b, Q_s, Q_r) of :func:`steady_root`; raises where there is
    none."""
    found, v, pa, pb, Q_s, Q_r = steady_root(K_sa, K_sb, K_at, K_bt, F, A_a, A_b, p_s, p_r)
    if not found:
        raise ParameterError("steady_state: no operating point (all valves closed on one side?)")
    return v, pa, pb, Q_s, Q_r


_solve_k = entry(_solve)  #: compiled (or plain, see models.compiled)


def steady_state(K_sa, K_sb, K_at, K_bt, *, F, A_a, A_b, p_s, p_r, friction=0.0) -> SteadyState:
    """Quasi-static operating point for arbitrary openings of the four EHPVs.

    ``F`` > 0 resists extension; ``friction`` is a Coulomb force magnitude opposing the
    motion (inside its dead band the piston stands still and v = 0 is returned with the
    pressures of the F-only balance clipped to the band edge nearest to F).
    """
    K_sa = check_nonneg("K_sa", K_sa)
    K_sb = check_nonneg("K_sb", K_sb)
    K_at = check_nonneg("K_at", K_at)
    K_bt = check_nonneg("K_bt", K_bt)
    A_a, A_b = _check_areas(A_a, A_b)
    p_s = check_finite("p_s", p_s)
    p_r = check_finite("p_r", p_r)
    F = check_finite("F", F)
    friction = check_nonneg("friction", friction)
    if K_sa + K_at == 0.0 or K_sb + K_bt == 0.0:
        raise ParameterError(
            "steady_state needs an open valve on each side (K_sa or K_at, and K_sb or K_bt)")
    if friction == 0.0:
        return SteadyState(*_solve_k(K_sa, K_sb, K_at, K_bt, F, A_a, A_b, p_s, p_r))
    up = _solve_k(K_sa, K_sb, K_at, K_bt, F + friction, A_a, A_b, p_s, p_r)
    if up[0] > 0.0:
        return SteadyState(*up)
    dn = _solve_k(K_sa, K_sb, K_at, K_bt, F - friction, A_a, A_b, p_s, p_r)
    if dn[0] < 0.0:
        return SteadyState(*dn)
    st = _solve_k(K_sa, K_sb, K_at, K_bt, F, A_a, A_b, p_s, p_r)
    return SteadyState(0.0, st[1], st[2], 0.0, 0.0)
