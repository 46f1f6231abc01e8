"""Power comparison: PCLS versus independent metering (chapter IV).

Re-derivation, powered extension (PE), alpha = K_sa / K_bt, F = p_a A_a - p_b A_b
-------------------------------------------------------------------------------
Orifices: p_b - p_r = (alpha/R)^2 (p_s - p_a) (eq. 4.4, 4.19).  A PCLS pump holds
p_s = p_a + P_m (eq. 4.13), so p_b = p_r + (alpha/R)^2 P_m and, from the force balance,
p_a = (F/A_b + p_b)/R:

    p_s,PCLS = (1 + alpha^2/R^3) P_m + F/(R A_b) + p_r/R                    (eq. 4.16)

With back-pressure regulation the rod pressure is held at P_0 (eq. 4.20), so
p_a = (P_0 + F/A_b)/R and p_s,IM = P_0/R + F/(R A_b) + P_m (eq. 4.24); the saving is

    dP_s = p_s,PCLS - p_s,IM = (alpha^2/R^3) P_m + (p_r - P_0)/R           (eq. 4.29)

Powered retraction (PR), alpha = K_at / K_sb, F_hyd = p_b A_b - p_a A_a (eq. 4.38):
p_a - p_r = (R/alpha)^2 (p_s - p_b) (eq. 4.36), p_s = p_b + P_m (eq. 4.45):

    p_s,PCLS = (1 + R^3/alpha^2) P_m + F_hyd/A_b + R p_r                   (eq. 4.48)
    p_s,IM   = R P_0 + P_m + F_hyd/A_b                                      (eq. 4.55)
    dP_s     = (R^3/alpha^2) P_m + R (p_r - P_0)                           (eq. 4.59)

With the set-point control of section 2.5 (set point 2, P_eq = (R + 1) P_min) instead
of back-pressure regulation, PE saves dP_s = (1 + alpha^2/R^3) P_m - (R + 1) P_min / R
(eq. 4.61-4.63).  Throttling loss ratio of the head to the rod valve in any two-valve
mode: q_a dP_a / (q_b dP_b) = R^3 / alpha^2 (eq. 4.75-4.85), equal at alpha_ETPL = R^1.5.
"""
from __future__ import annotations

from models.machines import ParameterError
from models.modes.core import Mode, _check_areas, _check_R, _mode, check_finite, check_nonneg, check_positive

__all__ = [
    "pcls_supply_pressure", "im_supply_pressure", "saved_pressure_backpressure",
    "saved_pressure_setpoint", "saved_power", "throttling_loss_ratio", "pcls_chamber_pressures",
]


def _pm(mode):
    m = _mode(mode)
    if m not in (Mode.PE, Mode.PR):
        raise ParameterError(f"the PCLS comparison of chapter IV is defined for PE and PR, got {m.name}")
    return m


def _check_supply_inputs(A_a, A_b, F, name, p, P_m) -> tuple[float, float, float, float, float]:
    """(R, A_b, F, p, P_m) of the supply pressures: the areas, the force, the pressure ``name``
    the outlet side is referred to (p_r or P_0) and the inlet margin, checked in this order."""
    A_a, A_b = _check_areas(A_a, A_b)
    F = check_finite("F", F)
    p = check_finite(name, p)
    P_m = check_positive("P_m", P_m)
    return A_a / A_b, A_b, F, p, P_m


def pcls_chamber_pressures(mode, alpha, *, F, A_a, A_b, p_r, P_m) -> tuple[float, float, float]:
    """(p_s, p_a, p_b) of a PCLS-controlled PE or PR actuator (eq. 4.16-4.19, 4.48-4.51).

    ``F`` is the hydraulic force in the direction of motion: p_a A_a - p_b A_b for PE,
    p_b A_b - p_a A_a for PR (eq. 4.6, 4.38).
    """
    m = _pm(mode)
    alpha = check_positive("alpha", alpha)
    R, A_b, F, p_r, P_m = _check_supply_inputs(A_a, A_b, F, "p_r", p_r, P_m)
    if m is Mode.PE:
        p_b = p_r + (alpha / R) ** 2 * P_m
        p_a = (F / A_b + p_b) / R
        return p_a + P_m, p_a, p_b
    p_a = p_r + (R / alpha) ** 2 * P_m
    p_b = F / A_b + R * p_a
    return p_b + P_m, p_a, p_b


def pcls_supply_pressure(mode, alpha, *, F, A_a, A_b, p_r, P_m) -> float:
    """Supply pressure of a PCLS system, p_s = p_inlet + P_m (eq. 4.16 PE, 4.48 PR)."""
    return pcls_chamber_pressures(mode, alpha, F=F, A_a=A_a, A_b=A_b, p_r=p_r, P_m=P_m)[0]


def im_supply_pressure(mode, *, F, A_a, A_b, P_0, P_m) -> float:
    """Supply pressure of independent metering with the outlet chamber held at P_0 and
    the same inlet margin P_m (eq. 4.24 PE, 4.55 PR)."""
    m = _pm(mode)
    R, A_b, F, P_0, P_m = _check_supply_inputs(A_a, A_b, F, "P_0", P_0, P_m)
    if m is Mode.PE:
        return P_0 / R + F / (R * A_b) + P_m
    return R * P_0 + P_m + F / A_b


def saved_pressure_backpressure(mode, alpha, *, R, P_m, p_r, P_0) -> float:
    """Supply pressure saved by back-pressure regulation, dP_s (eq. 4.29 PE, 4.59 PR)."""
    m = _pm(mode)
    alpha = check_positive("alpha", alpha)
    R = _check_R(R)
    P_m = check_positive("P_m", P_m)
    p_r = check_finite("p_r", p_r)
    P_0 = check_finite("P_0", P_0)
    if m is Mode.PE:
        return alpha ** 2 / R ** 3 * P_m + (p_r - P_0) / R
    return R ** 3 / alpha ** 2 * P_m + R * (p_r - P_0)


def saved_pressure_setpoint(alpha, *, R, P_m, P_min) -> float:
    """PE supply pressure saved by the set-point control of section 2.5 against PCLS:
    dP_s = (1 + alpha^2/R^3) P_m - (R + 1) P_min / R (eq. 4.61-4.63)."""
    alpha = check_positive("alpha", alpha)
    R = _check_R(R)
    P_m = check_positive("P_m", P_m)
    P_min = check_nonneg("P_min", P_min)
    return (alpha ** 2 + R ** 3) / R ** 3 * P_m - (R + 1.0) * P_min / R


def saved_power(dP_s, Q_s) -> float:
    """Pump power saved at equal pump flow, dP_s Q_s (eq. 4.27, 4.30, 4.57)."""
    return check_finite("dP_s", dP_s) * check_nonneg("Q_s", Q_s)


def throttling_loss_ratio(alpha, R) -> float:
    """Throttling power loss of the head-side valve over the rod-side valve, R^3/alpha^2
    (eq. 4.85); 1 at alpha_ETPL = R^(3/2) (eq. 4.87)."""
    return _check_R(R) ** 3 / check_positive("alpha", alpha) ** 2
