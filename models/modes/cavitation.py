"""Anti-cavitation analysis: overrunning load that empties the inlet chamber (chapter III).

Re-derivation (the extraction lost the squares; the retraction results need (R/alpha)^2)
-------------------------------------------------------------------------------------
Extension modes (PE, HSRE, LSRE), alpha = K_a/K_b: the orifice laws give
dP2 = (alpha/R)^2 dP1 with dP1 = p_na - p_a and dP2 = p_b - p_nb (eq. 3.6-3.9), so
p_b = p_nb + (alpha/R)^2 (p_na - p_a).  With p_a = 0 the steady force balance
p_a A_a - p_b A_b = F + F_f (F < 0 for an overrunning load, eq. 3.2) gives the load
magnitude

    |F_cav| = A_b [p_nb + (alpha/R)^2 p_na] + F_f

PE (p_na = p_s, p_nb = p_r): A_b [(alpha/R)^2 p_s + p_r] + F_f        (eq. 3.16)
HSRE (p_na = p_nb = p_s):   A_b [1 + (alpha/R)^2] p_s + F_f           (eq. 3.27)
LSRE (p_na = p_nb = p_r):   A_b [1 + (alpha/R)^2] p_r + F_f           (eq. 3.37)

Retraction modes (PR, LSRR), alpha = K_at / K_b: dP1 = p_a - p_r = (R/alpha)^2 dP2 with
dP2 = p_nb - p_b.  With p_b = 0 and p_a A_a = F - F_f (F > 0 overrunning, pushing in):

PR (p_nb = p_s):   |F_cav| = A_a [(R/alpha)^2 p_s + p_r] + F_f         (eq. 3.47 corrected)
LSRR (p_nb = p_r): |F_cav| = A_a [1 + (R/alpha)^2] p_r + F_f           (eq. 3.56 corrected)

The printed 3.47/3.56 read (alpha/R)^2; the text's own numbers (about 210 kN and 12.5 kN at
alpha_opt for R = 1.658, A_a = 7854 mm^2) match (R/alpha)^2 (207.8 kN, 12.58 kN) and not
(alpha/R)^2 (127.5 kN, 9.77 kN).  Friction always raises the load needed to cavitate.
"""
from __future__ import annotations

import math

from models.machines import ParameterError
from models.modes.core import (
    _SWITCHING, Mode, _check_areas, _discrete, check_finite, check_nonneg, check_positive,
)

__all__ = ["cavitation_load", "critical_alpha"]


def _prep(mode, A_a, A_b, p_s, p_r, friction):
    m = _discrete(mode)
    A_a, A_b = _check_areas(A_a, A_b)
    p_s = check_finite("p_s", p_s)
    p_r = check_nonneg("p_r", p_r)
    friction = check_nonneg("friction", friction)
    if m not in (Mode.LSRE, Mode.LSRR) and p_s < p_r:
        raise ParameterError(f"p_s must be >= p_r for the powered mode {m.name}, got p_s={p_s!r} < p_r={p_r!r}")
    S_a, S_b, D = _SWITCHING[m]
    p_na = p_s if S_a > 0 else p_r
    p_nb = p_s if S_b > 0 else p_r
    return m, A_a, A_b, p_na, p_nb, D, friction


def cavitation_load(mode, alpha, *, A_a, A_b, p_s, p_r, friction=0.0) -> float:
    """Magnitude [N] of the overrunning load at which the inlet chamber pressure reaches
    zero (gauge) in ``mode`` with valve ratio ``alpha`` = K_a / K_b (eq. 3.16, 3.27, 3.37,
    3.47, 3.56; see the module docstring for the corrected retraction forms)."""
    m, A_a, A_b, p_na, p_nb, D, f = _prep(mode, A_a, A_b, p_s, p_r, friction)
    alpha = check_positive("alpha", alpha)
    R = A_a / A_b
    if D > 0:
        return A_b * (p_nb + (alpha / R) ** 2 * p_na) + f
    return A_a * (p_r + (R / alpha) ** 2 * p_nb) + f


def critical_alpha(mode, F_load, *, A_a, A_b, p_s, p_r, friction=0.0) -> float:
    """Valve ratio alpha_crit at which the overrunning load of magnitude ``F_load`` [N]
    just cavitates the inlet chamber (eq. 3.17 and its analogues).

    Extension modes cavitate for alpha < alpha_crit (open the inlet valve more to avoid
    it); retraction modes for alpha > alpha_crit.  A load too small to cavitate at any
    ratio returns 0.0 (extension) or inf (retraction): every alpha is safe.
    """
    m, A_a, A_b, p_na, p_nb, D, f = _prep(mode, A_a, A_b, p_s, p_r, friction)
    F_load = check_nonneg("F_load", abs(check_finite("F_load", F_load)))
    R = A_a / A_b
    if D > 0:
        if p_na <= 0.0:
            return 0.0 if F_load <= A_b * p_nb + f else math.inf
        x = (F_load - f - A_b * p_nb) / (A_b * p_na)  # (alpha/R)^2
        return R * math.sqrt(x) if x > 0.0 else 0.0
    if p_nb <= 0.0:
        return math.inf if F_load <= A_a * p_r + f else 0.0
    x = (F_load - f - A_a * p_r) / (A_a * p_nb)  # (R/alpha)^2
    return R / math.sqrt(x) if x > 0.0 else math.inf
