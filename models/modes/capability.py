"""Force-speed capability of the modes and the PE/HSRE switching schedule (chapter VI, 8.5).

Capability (eq. 6.19-6.31, 8.13-8.20).  For a load force F (resisting the motion) and the
valves of the mode fully open (CVMs: the split of eq. 8.20), the steady speed at the
maximum pump pressure p_s,max is the quasi-static solution; for the discrete modes it is
the closed form |v| = K_eq sqrt(P_eq)/A_b (eq. 6.21, 6.28).  If the pump flow this needs,
Q_s, exceeds Q_max the pump becomes flow limited: its pressure falls until Q_s = Q_max.
Here Q_s follows from continuity (PE: A_a v, HSRE: (A_a - A_b) v, LSRE/LSRR: 0, PR: A_b|v|,
CVMs: the flow through the supply-side valves), so the flow-limited speed is exact; the
thesis writes the flow from a power balance, Q = (p_s A_a - p_r A_b) v / p_s (eq. 6.24),
which is PE continuity when p_r = 0 and for HSRE gives the same (A_a - A_b) v (eq. 6.30).

Maximum force (v -> 0): PE p_s A_a - p_r A_b (eq. 6.48), HSRE p_s (A_a - A_b) (eq. 6.49),
LSRE p_r (A_a - A_b).  Maximum speed: PE Q_max/A_a (6.66), HSRE Q_max/(A_a - A_b) (4.67).

PE/HSRE switching point.  Eq. 6.43 as printed, F = p_s A_b (3R^2 - 3R + 1)/(2R - 1), is
the root of the power equality 6.42 after squaring; it lies above HSRE's own force limit
(for R = 2 it is 7/3 p_s A_b > p_s A_b), where HSRE cannot move at all, so it is a
spurious root.  With equal K_eq the PE valve-limited curve lies above HSRE's at every
speed (their forces differ by A_b (p_s - p_r)), so the curves meet on PE's flow-limit
line v = Q_max/A_a, at the force HSRE can still push at that speed.
:func:`pe_hsre_switch_point` finds that intersection numerically from the two curves.

PHSRE envelope (8.5).  Regeneration through K_sb needs p_b >= p_s, and then
F = p_a A_a - p_b A_b <= p_s (A_a - A_b) and Q_s >= (A_a - A_b) v; without regeneration
Q_s >= A_a v and F <= p_s A_a - p_r A_b.  So with the raw orifice equations every PHSRE
point lies inside the union of the PE and HSRE rectangles; the claim of 8.5 that PHSRE
pushes 50.3 kN at 0.7 m/s (outside both) comes from the approximations of eq. 8.2 (a
real root only for p_b >= p_s) and the power-balance flow of eq. 8.18, not from the
physics.  The CVM's benefit is the continuous flow path during the transition.

Real-time schedule (eq. 6.44-6.50).  r_switch = v_cmd / v_current = F_req / F_load.  As
printed, eq. 6.46-6.50 evaluate each mode's force at its own set point, which makes
r_mode = 1 identically (both maxima reduce to F_load + A_b P_eq,min).  The schedule of
fig. 6.12 needs the gear-ratio reading: both maxima at one supply pressure p (the HSRE set
point for the load, or the pump limit), r_mode = (p A_a - p_r A_b) / (p (A_a - A_b)),
about A_a/(A_a - A_b), the ratio of HSRE to PE speed for equal pump flow.
"""
from __future__ import annotations

import math

import numpy as np

from models.machines import ParameterError
from models.modes.core import (
    CVM_MODES, Mode, _check_areas, _mode, _SWITCHING, check_finite, check_nonneg, check_positive,
)
from models.modes.cvm import cvm_openings
from models.modes.steady import steady_state

__all__ = [
    "capability_point", "capability_curve", "max_force", "max_speed", "pe_hsre_switch_point",
    "r_switch", "r_mode", "schedule_pe_hsre", "pe_hsre_switch_point_printed",
]

_K_OF = {Mode.PE: ("sa", "bt"), Mode.PR: ("at", "sb"), Mode.HSRE: ("sa", "sb"),
         Mode.LSRE: ("at", "bt"), Mode.LSRR: ("at", "bt")}


def _defaults(machine, p_s, p_r, K_max, Q_max):
    p_s = machine.pump.p_max if p_s is None else check_positive("p_s", p_s)
    p_r = machine.return_line.p_crack if p_r is None else check_nonneg("p_r", p_r)
    if K_max is None:
        K_max = min(v.K_max for v in machine.valves.as_tuple())
    K_max = check_positive("K_max", K_max)
    Q_max = machine.pump.q_max if Q_max is None else check_positive("Q_max", Q_max)
    return p_s, p_r, K_max, Q_max


def _openings(m: Mode, K_max: float, ratio) -> dict:
    if m in CVM_MODES:
        return cvm_openings(m, 0.5 if ratio is None else ratio, K_max)
    ks = {"K_sa": 0.0, "K_sb": 0.0, "K_at": 0.0, "K_bt": 0.0}
    for name in _K_OF[m]:
        ks["K_" + name] = K_max
    return ks


def _point(m, ks, F_res, A_a, A_b, p_s, p_r, D):
    st = steady_state(ks["K_sa"], ks["K_sb"], ks["K_at"], ks["K_bt"], F=D * F_res, A_a=A_a,
                      A_b=A_b, p_s=p_s, p_r=p_r)
    return st


def capability_point(mode, F, *, A_a, A_b, p_s, p_r, Q_max, K_max, ratio=None) -> float:
    """Maximum speed magnitude [m/s] of ``mode`` against a load ``F`` [N] resisting its
    motion, with pump pressure limit ``p_s`` and flow limit ``Q_max`` (eq. 6.21-6.31,
    8.14-8.19).  0.0 if the mode cannot move the load (or moves backwards)."""
    m = _mode(mode)
    if m not in _K_OF and m not in CVM_MODES:
        raise ParameterError(f"capability is defined for PE, PR, HSRE, LSRE, LSRR and the CVMs, got {m.name}")
    A_a, A_b = _check_areas(A_a, A_b)
    F = check_finite("F", F)
    p_s = check_positive("p_s", p_s)
    p_r = check_nonneg("p_r", p_r)
    Q_max = check_positive("Q_max", Q_max)
    K_max = check_positive("K_max", K_max)
    D = 1 if m in (Mode.PE, Mode.HSRE, Mode.LSRE, Mode.PHSRE, Mode.PLSRE) else -1
    ks = _openings(m, K_max, ratio)
    st = _point(m, ks, F, A_a, A_b, p_s, p_r, D)
    v = D * st.v
    if v <= 0.0:
        return 0.0
    if st.Q_s <= Q_max:
        return v
    # flow limited: lower the supply pressure until the pump flow equals Q_max (Q_s rises
    # with p_s); bisection on p in [p_low, p_s]
    lo, hi = min(p_r, 0.0), p_s
    st_lo = _point(m, ks, F, A_a, A_b, lo, p_r, D)
    if st_lo.Q_s > Q_max:
        return D * st_lo.v if D * st_lo.v > 0.0 else 0.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        st_m = _point(m, ks, F, A_a, A_b, mid, p_r, D)
        if st_m.Q_s > Q_max:
            hi = mid
        else:
            lo = mid
        if hi - lo < 1e-9 * p_s:
            break
    st = _point(m, ks, F, A_a, A_b, 0.5 * (lo + hi), p_r, D)
    return max(D * st.v, 0.0)


def max_force(mode, *, A_a, A_b, p_s, p_r) -> float:
    """Largest load the mode can hold at zero speed: A_b (R p_na - p_nb) in the mode's
    direction (eq. 4.64, 4.65, 6.48, 6.49; LSRE p_r (A_a - A_b))."""
    m = _mode(mode)
    if m not in _SWITCHING:
        raise ParameterError(f"max_force is defined for the discrete modes, got {m.name}")
    A_a, A_b = _check_areas(A_a, A_b)
    S_a, S_b, D = _SWITCHING[m]
    p_na = p_s if S_a > 0 else p_r
    p_nb = p_s if S_b > 0 else p_r
    return D * (A_a * p_na - A_b * p_nb)


def max_speed(mode, *, A_a, A_b, Q_max) -> float:
    """Flow-limited speed: PE Q_max/A_a (4.66), HSRE Q_max/(A_a - A_b) (4.67), PR Q_max/A_b;
    LSRE/LSRR need no pump flow (inf)."""
    m = _mode(mode)
    A_a, A_b = _check_areas(A_a, A_b)
    Q_max = check_positive("Q_max", Q_max)
    return {Mode.PE: Q_max / A_a, Mode.HSRE: Q_max / (A_a - A_b), Mode.PR: Q_max / A_b,
            Mode.LSRE: math.inf, Mode.LSRR: math.inf}[m]


def capability_curve(mode, machine, n=200, *, p_s=None, p_r=None, K_max=None, Q_max=None,
                     ratio=None, F_min=None, F_max=None):
    """Force-speed capability curve (arrays ``force`` [N], ``speed`` [m/s]) of ``mode``
    for ``machine`` (eq. 6.19-6.31, 8.13-8.20; figs. 6.2-6.6, 8.9).

    Defaults: p_s = pump.p_max, p_r = return_line.p_crack, K_max = the smallest valve
    K_max, Q_max = pump.q_max, CVM ``ratio`` 0.5 (eq. 8.20).  Forces run from ``F_min``
    (default -0.5 p_s A_a, overrunning) to ``F_max`` (default the mode's zero-speed force
    for discrete modes, p_s A_a for CVMs); speed is the magnitude in the mode's direction.
    """
    m = _mode(mode)
    n = int(n)
    if n < 2:
        raise ParameterError(f"n must be >= 2, got {n!r}")
    p_s, p_r, K_max, Q_max = _defaults(machine, p_s, p_r, K_max, Q_max)
    A_a, A_b = machine.cylinder.A_a, machine.cylinder.A_b
    if F_max is None:
        F_max = max_force(m, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r) if m in _SWITCHING else p_s * A_a
    if F_min is None:
        F_min = -0.5 * p_s * A_a
    F_min, F_max = check_finite("F_min", F_min), check_finite("F_max", F_max)
    if not F_max > F_min:
        raise ParameterError(f"F_max must be > F_min, got F_min={F_min!r}, F_max={F_max!r}")
    force = np.linspace(F_min, F_max, n)
    speed = np.array([capability_point(m, float(F), A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r,
                                       Q_max=Q_max, K_max=K_max, ratio=ratio) for F in force])
    return force, speed


def _seg_intersections(P, Q):
    """Intersections of polylines P and Q (N x 2 arrays of (x, y))."""
    out = []
    for i in range(len(P) - 1):
        p0, p1 = P[i], P[i + 1]
        r = p1 - p0
        for j in range(len(Q) - 1):
            q0, q1 = Q[j], Q[j + 1]
            s = q1 - q0
            den = r[0] * s[1] - r[1] * s[0]
            if den == 0.0:
                continue
            d = q0 - p0
            t = (d[0] * s[1] - d[1] * s[0]) / den
            u = (d[0] * r[1] - d[1] * r[0]) / den
            if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
                out.append(p0 + t * r)
    return out


def pe_hsre_switch_point(machine, *, p_s=None, p_r=None, K_max=None, Q_max=None, n=400):
    """Optimal PE -> HSRE switching point (force [N], speed [m/s]): the intersection of
    the PE and HSRE capability curves (fig. 6.8), found numerically.

    Both curves are sampled with ``n`` points on F in [0, HSRE max force] and intersected
    as polylines (in speed/force scaled to their maxima), then the intersection is refined
    by bisection on the HSRE curve against the PE boundary.  See the module docstring for
    why the printed eq. 6.43 is not used.
    """
    p_s, p_r, K_max, Q_max = _defaults(machine, p_s, p_r, K_max, Q_max)
    A_a, A_b = machine.cylinder.A_a, machine.cylinder.A_b
    Fh = max_force(Mode.HSRE, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    Fp = max_force(Mode.PE, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    kw = dict(A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r, Q_max=Q_max, K_max=K_max)
    # PE boundary: sample the whole curve down to F = 0 to include its flow-limit segment
    fp = np.linspace(0.0, Fp, n)
    vp = np.array([capability_point(Mode.PE, float(F), **kw) for F in fp])
    fh = np.linspace(0.0, Fh, n)
    vh = np.array([capability_point(Mode.HSRE, float(F), **kw) for F in fh])
    sx, sy = max(vh.max(), vp.max()), Fp
    P = np.column_stack([vp / sx, fp / sy])
    H = np.column_stack([vh / sx, fh / sy])
    pts = [p for p in _seg_intersections(P, H) if p[1] > 1e-9]
    if not pts:
        raise ParameterError("PE and HSRE capability curves do not intersect for these parameters")
    # the switching point is the one at the highest force (HSRE leaves the PE region)
    x0, y0 = max(pts, key=lambda p: p[1])
    # refine: find F on the HSRE curve where v_HSRE(F) equals the PE speed at that F
    def g(F):
        return capability_point(Mode.HSRE, F, **kw) - capability_point(Mode.PE, F, **kw)

    F0 = y0 * sy
    lo, hi = max(0.0, F0 - 2.0 * Fh / n), min(Fh, F0 + 2.0 * Fh / n)
    glo, ghi = g(lo), g(hi)
    if glo * ghi < 0.0:
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            gm = g(mid)
            if gm * glo > 0.0:
                lo, glo = mid, gm
            else:
                hi = mid
        F0 = 0.5 * (lo + hi)
    return F0, capability_point(Mode.HSRE, F0, **kw)


def pe_hsre_switch_point_printed(R, *, p_s, A_b) -> float:
    """Eq. 6.43 as printed, F = p_s A_b (3R^2 - 3R + 1)/(2R - 1) (kept to document that
    it exceeds HSRE's force limit p_s A_b (R - 1); do not use for control)."""
    R = check_positive("R", R)
    return check_positive("p_s", p_s) * check_positive("A_b", A_b) * (3 * R * R - 3 * R + 1) / (2 * R - 1)


def r_switch(v_cmd, v_current) -> float:
    """r_switch = v_cmd / v_current = F_req / F_load (eq. 6.44-6.45); inf at rest."""
    v_cmd = abs(check_finite("v_cmd", v_cmd))
    v_current = abs(check_finite("v_current", v_current))
    if v_current == 0.0:
        return math.inf
    return v_cmd / v_current


def r_mode(F_load, *, A_a, A_b, p_r, P_min, p_s=None) -> float:
    """Mode ratio r_mode = F_PE,max / F_HSRE,max at a common supply pressure (eq. 6.46-6.50,
    gear-ratio reading, see the module docstring).

    ``p_s`` None uses the HSRE set point for the load (eq. 6.47 with R p_a - p_b = F/A_b):
    p = ((R + 1) P_min + F_load/A_b) / (R - 1).
    """
    A_a, A_b = _check_areas(A_a, A_b)
    F_load = check_finite("F_load", F_load)
    p_r = check_nonneg("p_r", p_r)
    P_min = check_nonneg("P_min", P_min)
    R = A_a / A_b
    if p_s is None:
        p = ((R + 1.0) * P_min + F_load / A_b) / (R - 1.0)
    else:
        p = check_positive("p_s", p_s)
    if not p > 0.0:
        raise ParameterError(f"r_mode needs a positive supply pressure, got {p!r} for F_load={F_load!r}")
    return (p * A_a - p_r * A_b) / (p * (A_a - A_b))


def schedule_pe_hsre(current_mode, v_cmd, v_current, F_load, *, A_a, A_b, p_r, P_min, p_s_max,
                     hysteresis=0.05, p_s=None):
    """Real-time PE/HSRE mode schedule (section 6.5.1, fig. 6.12-6.13).

    Stay in / go to PE while r_switch > r_mode (the load needs more force than HSRE gives
    at constant power) or the load exceeds HSRE's force limit p_s,max (A_a - A_b); go to
    HSRE when r_switch <= r_mode / (1 + hysteresis); back to PE when
    r_switch >= r_mode (1 + hysteresis).  Returns Mode.PE or Mode.HSRE.
    """
    cm = _mode(current_mode)
    h = check_nonneg("hysteresis", hysteresis)
    p_s_max = check_positive("p_s_max", p_s_max)
    A_a, A_b = _check_areas(A_a, A_b)
    F_load = check_finite("F_load", F_load)
    rs = r_switch(v_cmd, v_current)
    rm = r_mode(F_load, A_a=A_a, A_b=A_b, p_r=p_r, P_min=P_min, p_s=p_s)
    hs_ok = F_load <= p_s_max * (A_a - A_b)
    if cm is Mode.HSRE:
        return Mode.PE if (rs >= rm * (1.0 + h) or not hs_ok) else Mode.HSRE
    return Mode.HSRE if (rs <= rm / (1.0 + h) and hs_ok) else Mode.PE
