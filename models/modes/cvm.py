"""Continuously variable modes PHSRE, PLSRR, PLSRE (chapter VIII).

Two-step reduction (eq. 8.1-8.12), re-derived with the signed orifice law sg(x)
-------------------------------------------------------------------------------
The two valves of the three-valve side are replaced by one conductance
K_CVM,Inter = sqrt(K_1^2 + K_2^2) and an intermediate pressure P_CVM,Inter chosen so that
the side passes the same flow at the same chamber pressure:

* PHSRE (K_sa; rod side K_sb to p_s, K_bt to p_r), flow out of B
  q_b = K_bt sg(p_b - p_r) + K_sb sg(p_b - p_s) = K_I sg(p_b - P_I).
  For p_b >= p_s this is eq. 8.2:
  P_I = [K_bt^2 p_r + K_sb^2 p_s - 2 K_bt K_sb sqrt((p_b - p_r)(p_b - p_s))] / K_I^2.
  Then, like PE with return pressure P_I (eq. 8.4):
  P_CVM = R (p_s - p_a) + (p_b - P_I) = R p_s - P_I - F/A_b,
  K_CVM = K_sa K_I / sqrt(K_sa^2 + R^3 K_I^2), A_b v = K_CVM sqrt(P_CVM).
* PLSRR (K_at; rod side K_sb from p_s, K_bt from p_r), flow into B
  q = K_sb sg(p_s - p_b) + K_bt sg(p_r - p_b) = K_I sg(P_I - p_b); for p_b <= p_r this is
  eq. 8.6 with +2 K_bt K_sb sqrt((p_r - p_b)(p_s - p_b)).  Like PR (eq. 8.8):
  P_CVM = R (p_a - p_r) + (P_I - p_b) = P_I - R p_r + F/A_b,
  K_CVM = K_at K_I / sqrt(K_at^2 + R^3 K_I^2), A_b |v| = K_CVM sqrt(P_CVM).
* PLSRE (K_bt; head side K_sa from p_s, K_at from p_r), flow into A
  q_a = K_sa sg(p_s - p_a) + K_at sg(p_r - p_a) = K_I sg(P_I - p_a); for p_a <= p_r this is
  eq. 8.10.  Like PE with supply P_I (eq. 8.12):
  P_CVM = R (P_I - p_a) + (p_b - p_r) = R P_I - F/A_b - p_r   (eq. 8.30),
  K_CVM = K_I K_bt / sqrt(K_I^2 + R^3 K_bt^2).

P_I depends on the chamber pressure, so these are exact identities at the operating point
rather than explicit solutions; the forward solution uses :func:`models.modes.steady.steady_state`.
The inverse (PLSRE valve control, eq. 8.24-8.34) is explicit.
With one of the two valves closed every reduction collapses to the distinct mode
(P_I = p_s or p_r, K_I = the open valve): PHSRE -> PE (K_sb = 0) or HSRE (K_bt = 0),
PLSRR -> PR (K_bt = 0) or LSRR (K_sb = 0), PLSRE -> PE (K_at = 0) or LSRE (K_sa = 0).
"""
from __future__ import annotations

import math
from typing import NamedTuple

from models.compiled import jitable
from models.machines import ParameterError
from models.modes.core import (
    Mode, _check_areas, _check_R, _mode, check_finite, check_nonneg, check_positive,
)
from models.modes.steady import sg, steady_state

__all__ = [
    "p_cvm_inter", "k_cvm_inter", "p_cvm", "k_cvm", "cvm_velocity", "PLSREOpening",
    "plsre_valve_control", "cvm_supply_setpoint", "cvm_openings",
]


def _cvm(mode) -> Mode:
    m = _mode(mode)
    if m not in (Mode.PHSRE, Mode.PLSRR, Mode.PLSRE):
        raise ParameterError(f"mode must be a CVM (PHSRE, PLSRR, PLSRE), got {m.name}")
    return m


def k_cvm_inter(K_1, K_2) -> float:
    """K_CVM,Inter = sqrt(K_1^2 + K_2^2) of the two parallel valves (eq. 8.3, 8.7, 8.11)."""
    K_1 = check_nonneg("K_1", K_1)
    K_2 = check_nonneg("K_2", K_2)
    return math.hypot(K_1, K_2)


def p_cvm_inter(mode, *, K_sa=0.0, K_sb=0.0, K_at=0.0, K_bt=0.0, p_chamber, p_s, p_r) -> float:
    """Intermediate pressure P_CVM,Inter (eq. 8.2 PHSRE, 8.6 PLSRR, 8.10 PLSRE).

    ``p_chamber`` is p_b for PHSRE/PLSRR and p_a for PLSRE.  Defined through
    K_I sg(.) = sum of the two signed valve flows, so it also holds when one valve flow
    reverses (where the printed closed forms would take the root of a negative number).
    """
    m = _cvm(mode)
    p = check_finite("p_chamber", p_chamber)
    p_s = check_finite("p_s", p_s)
    p_r = check_finite("p_r", p_r)
    if m is Mode.PHSRE:
        k1, k2 = check_nonneg("K_sb", K_sb), check_nonneg("K_bt", K_bt)
        q = k1 * sg(p - p_s) + k2 * sg(p - p_r)  # out of the chamber
        sign = 1.0
    elif m is Mode.PLSRR:
        k1, k2 = check_nonneg("K_sb", K_sb), check_nonneg("K_bt", K_bt)
        q = k1 * sg(p_s - p) + k2 * sg(p_r - p)  # into the chamber
        sign = -1.0
    else:
        k1, k2 = check_nonneg("K_sa", K_sa), check_nonneg("K_at", K_at)
        q = k1 * sg(p_s - p) + k2 * sg(p_r - p)
        sign = -1.0
    ki2 = k1 * k1 + k2 * k2
    if ki2 == 0.0:
        raise ParameterError(f"{m.name}: both valves of the reduced side are closed")
    # out-flow: q = K_I sg(p - P_I)  -> P_I = p - sign(q) q^2/K_I^2 ; in-flow: P_I = p + ...
    return p - sign * math.copysign(q * q / ki2, q)


def k_cvm(mode, *, K_sa=0.0, K_sb=0.0, K_at=0.0, K_bt=0.0, R) -> float:
    """K_CVM of a CVM (eq. 8.4 PHSRE, 8.8 PLSRR, 8.12 PLSRE)."""
    m = _cvm(mode)
    R = _check_R(R)
    K_sa, K_sb = check_nonneg("K_sa", K_sa), check_nonneg("K_sb", K_sb)
    K_at, K_bt = check_nonneg("K_at", K_at), check_nonneg("K_bt", K_bt)
    R3 = R ** 3
    if m is Mode.PHSRE:
        ki = math.hypot(K_sb, K_bt)
        ka, kb = K_sa, ki
    elif m is Mode.PLSRR:
        ki = math.hypot(K_sb, K_bt)
        ka, kb = K_at, ki
    else:
        ki = math.hypot(K_sa, K_at)
        ka, kb = ki, K_bt
    if ka == 0.0 or kb == 0.0:
        return 0.0
    return ka * kb / math.sqrt(ka * ka + R3 * kb * kb)


def p_cvm(mode, *, P_inter, F, A_a, A_b, p_s, p_r) -> float:
    """P_CVM from P_CVM,Inter and the load (eq. 8.4, 8.8, 8.30):
    PHSRE R p_s - P_I - F/A_b;  PLSRR P_I - R p_r + F/A_b;  PLSRE R P_I - F/A_b - p_r."""
    m = _cvm(mode)
    A_a, A_b = _check_areas(A_a, A_b)
    P_I = check_finite("P_inter", P_inter)
    F = check_finite("F", F)
    p_s = check_finite("p_s", p_s)
    p_r = check_finite("p_r", p_r)
    R = A_a / A_b
    if m is Mode.PHSRE:
        return R * p_s - P_I - F / A_b
    if m is Mode.PLSRR:
        return P_I - R * p_r + F / A_b
    return R * P_I - F / A_b - p_r


def cvm_velocity(mode, *, K_sa=0.0, K_sb=0.0, K_at=0.0, K_bt=0.0, F, A_a, A_b, p_s, p_r,
                 friction=0.0) -> float:
    """Steady velocity of a CVM for given openings (quasi-static solve of the raw orifice
    and force equations; the identity A_b |v| = K_CVM sqrt(P_CVM) holds at the result)."""
    m = _cvm(mode)
    ks = {"sa": K_sa, "sb": K_sb, "at": K_at, "bt": K_bt}
    closed = {Mode.PHSRE: "at", Mode.PLSRR: "sa", Mode.PLSRE: "sb"}[m]
    if check_nonneg("K_" + closed, ks[closed]) != 0.0:
        raise ParameterError(f"{m.name} keeps K_{closed} closed, got K_{closed}={ks[closed]!r}")
    ks[closed] = 0.0
    return steady_state(ks["sa"], ks["sb"], ks["at"], ks["bt"], F=F, A_a=A_a, A_b=A_b,
                        p_s=p_s, p_r=p_r, friction=friction).v


class PLSREOpening(NamedTuple):
    K_sa: float
    K_at: float
    K_bt: float
    K_cvm: float
    P_inter: float
    P_cvm: float
    p_a: float  #: desired head pressure P_a,Des (eq. 8.27)
    p_b: float  #: desired rod pressure P_b,Des (eq. 8.26)


def plsre_valve_control(v_cmd, gamma, K_bt, *, F, A_a, A_b, p_s, p_r) -> PLSREOpening:
    """PLSRE valve control from the ratio gamma = K_sa/K_at and a chosen K_bt
    (eq. 8.24-8.34).

    P_b,Des = p_r + (A_b v/K_bt)^2 (8.26), P_a,Des = (F/A_b + P_b,Des)/R (8.27; the print
    'F/A_a + P_b/R' is the same), P_I from eq. 8.29 with gamma (signed-root form, see
    :func:`p_cvm_inter`), P_CVM = R P_I - F/A_b - p_r (8.30), K_CVM = A_b v/sqrt(P_CVM)
    (8.31) and, inverting K_CVM = K_I K_bt / sqrt(K_I^2 + R^3 K_bt^2) with
    K_I = sqrt(gamma^2 + 1) K_at (8.25, 8.32-8.33):

        K_at = R^(3/2) K_CVM K_bt / sqrt((gamma^2 + 1)(K_bt^2 - K_CVM^2))   (eq. 8.34)

    and K_sa = gamma K_at.  gamma = 0 is LSRE, gamma -> inf approaches PE.  Raises
    ParameterError if the command is infeasible (P_CVM <= 0 or K_CVM >= K_bt).
    """
    v = check_finite("v_cmd", v_cmd)
    if v < 0.0:
        raise ParameterError(f"v_cmd must be >= 0 for PLSRE (an extension mode), got {v_cmd!r}")
    gamma = check_nonneg("gamma", gamma)
    K_bt = check_positive("K_bt", K_bt)
    A_a, A_b = _check_areas(A_a, A_b)
    F = check_finite("F", F)
    p_s = check_finite("p_s", p_s)
    p_r = check_finite("p_r", p_r)
    if p_s < p_r:
        raise ParameterError(f"p_s must be >= p_r for PLSRE, got p_s={p_s!r} < p_r={p_r!r}")
    code, K_sa, K_at, K_bt, K_cvm, P_I, P_cvm, p_a, p_b = plsre_openings(v, gamma, K_bt, F, A_a, A_b, p_s, p_r)
    if code == PLSRE_NO_DRIVE:
        raise ParameterError(
            f"PLSRE cannot reach v_cmd={v_cmd!r} with gamma={gamma!r}: P_CVM={P_cvm!r} <= 0")
    if code == PLSRE_KBT_SMALL:
        raise ParameterError(f"PLSRE needs K_CVM={K_cvm!r} < K_bt={K_bt!r}: open K_bt more")
    return PLSREOpening(K_sa, K_at, K_bt, K_cvm, P_I, P_cvm, p_a, p_b)


PLSRE_OK, PLSRE_NO_DRIVE, PLSRE_KBT_SMALL = 0, 1, 2  #: outcomes of :func:`plsre_openings`


@jitable
def plsre_openings(v, gamma, K_bt, F, A_a, A_b, p_s, p_r):
    """The algebra of :func:`plsre_valve_control` on checked floats (for compiled callers):
    ``(code, K_sa, K_at, K_bt, K_cvm, P_I, P_cvm, p_a, p_b)`` with code PLSRE_OK, PLSRE_NO_DRIVE
    (P_CVM <= 0) or PLSRE_KBT_SMALL (K_CVM >= K_bt); openings 0 unless OK."""
    R = A_a / A_b
    p_b = p_r + (A_b * v / K_bt) ** 2
    p_a = (F / A_b + p_b) / R
    g2 = gamma * gamma
    q = gamma * sg(p_s - p_a) + sg(p_r - p_a)  # head inflow per unit K_at
    P_I = p_a + math.copysign(q * q / (g2 + 1.0), q)
    P_cvm = R * P_I - F / A_b - p_r
    if v == 0.0:
        return PLSRE_OK, 0.0, 0.0, K_bt, 0.0, P_I, P_cvm, p_a, p_b
    if not P_cvm > 0.0:
        return PLSRE_NO_DRIVE, 0.0, 0.0, K_bt, 0.0, P_I, P_cvm, p_a, p_b
    K_cvm = A_b * v / math.sqrt(P_cvm)
    if not K_cvm < K_bt:
        return PLSRE_KBT_SMALL, 0.0, 0.0, K_bt, K_cvm, P_I, P_cvm, p_a, p_b
    K_at = R ** 1.5 * K_cvm * K_bt / math.sqrt((g2 + 1.0) * (K_bt * K_bt - K_cvm * K_cvm))
    return PLSRE_OK, gamma * K_at, K_at, K_bt, K_cvm, P_I, P_cvm, p_a, p_b


@jitable
def plsre_supply_setpoint(p_a, p_b, p_r, R, P_min):
    """Eq. 8.39 (see :func:`cvm_supply_setpoint`; unchecked floats, for compiled callers)."""
    return ((2.0 * R + 1.0) * P_min + 2.0 * R * p_a - p_b - (R - 1.0) * p_r) / R


def cvm_openings(mode, ratio, K_max) -> dict:
    """Openings used for CVM capability (eq. 8.20): the powered valve fully open and the
    two parallel valves split by ``ratio`` in [0, 1].

    PHSRE: K_sa = K_max, K_bt = ratio K_max, K_sb = (1 - ratio) K_max (ratio 0 = HSRE,
    1 = PE).  PLSRR: K_at = K_max, K_sb = ratio K_max, K_bt = (1 - ratio) K_max (0 = LSRR,
    1 = PR).  PLSRE: K_bt = K_max, K_sa = ratio K_max, K_at = (1 - ratio) K_max (0 = LSRE,
    1 = PE).  The split for PLSRR and PLSRE is by analogy (assumed, not printed).
    """
    m = _cvm(mode)
    a = check_finite("ratio", ratio)
    if not 0.0 <= a <= 1.0:
        raise ParameterError(f"ratio must be in [0, 1], got {ratio!r}")
    K = check_positive("K_max", K_max)
    if m is Mode.PHSRE:
        return {"K_sa": K, "K_sb": (1.0 - a) * K, "K_at": 0.0, "K_bt": a * K}
    if m is Mode.PLSRR:
        return {"K_sa": 0.0, "K_sb": a * K, "K_at": K, "K_bt": (1.0 - a) * K}
    return {"K_sa": a * K, "K_sb": 0.0, "K_at": (1.0 - a) * K, "K_bt": K}


def cvm_supply_setpoint(mode, *, p_a, p_b, p_r, R, P_min) -> float:
    """Supply pressure set point of a CVM from measured chamber pressures (eq. 8.35-8.39).

    Each valve drop weighted as in the reduction (head-side drops by R) is replaced by
    P_min:
    PHSRE: R(p_s - p_a) + (p_b - p_r) + (p_b - p_s) = (R + 2) P_min
           -> p_s = [(R + 2) P_min + R p_a - 2 p_b + p_r] / (R - 1)          (eq. 8.37)
    PLSRR: R(p_a - p_r) + (p_s - p_b) + (p_r - p_b) = (R + 2) P_min
           -> p_s = (R + 2) P_min - R p_a + 2 p_b + (R - 1) p_r          (eq. 8.38 corrected;
              the print shows (R + 1) p_r, inconsistent with its own 2 p_b term)
    PLSRE: R(p_s - p_a) + R(p_r - p_a) + (p_b - p_r) = (2R + 1) P_min
           -> p_s = [(2R + 1) P_min + 2R p_a - p_b - (R - 1) p_r] / R        (eq. 8.39)
    """
    m = _cvm(mode)
    p_a = check_finite("p_a", p_a)
    p_b = check_finite("p_b", p_b)
    p_r = check_finite("p_r", p_r)
    R = _check_R(R)
    P_min = check_nonneg("P_min", P_min)
    if m is Mode.PHSRE:
        return phsre_supply_setpoint(p_a, p_b, p_r, R, P_min)
    if m is Mode.PLSRR:
        return plsrr_supply_setpoint(p_a, p_b, p_r, R, P_min)
    return plsre_supply_setpoint(p_a, p_b, p_r, R, P_min)


@jitable
def phsre_supply_setpoint(p_a, p_b, p_r, R, P_min):
    """Eq. 8.37 (see :func:`cvm_supply_setpoint`; unchecked floats, for compiled callers)."""
    return ((R + 2.0) * P_min + R * p_a - 2.0 * p_b + p_r) / (R - 1.0)


@jitable
def plsrr_supply_setpoint(p_a, p_b, p_r, R, P_min):
    """Eq. 8.38 corrected (see :func:`cvm_supply_setpoint`; unchecked floats, for compiled callers)."""
    return (R + 2.0) * P_min - R * p_a + 2.0 * p_b + (R - 1.0) * p_r
