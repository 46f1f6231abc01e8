"""PCLS spool baseline emulated on the four EHPVs (chapter IV, section 4.2).

A conventional pressure-compensated load-sensing (PCLS) system: one four-way
spool whose position ``u`` in [-1, 1] opens meter-in and meter-out together
with a fixed area ratio, a pressure compensator that keeps the drop across the
meter-in notch at the margin P_m, and a load-sensing pump request

    p_s = p_LS + P_m                                                (eq. 4.13, 4.45)

with p_LS the inlet (load-sensed) chamber pressure: p_a in extension, p_b in
retraction.  Only PE-like (K_sa, K_bt) and PR-like (K_sb, K_at) paths exist.

Emulation on the four valves (mode 9 = spool):

* extension, spool position u > 0: meter-in K_sa = u K_sa,max, meter-out
  K_bt = K_sa / alpha_ext (alpha = K_sa / K_bt as in eq. 4.3);
* retraction: meter-in K_sb = |u| K_in,max, meter-out K_at = alpha_ret K_sb
  (alpha = K_at / K_sb as in eq. 4.35);
* the spool position follows the flow demand at the compensated drop,
  K_in = A_in |v| / sqrt(P_m) (the linear spool-flow relation PCLS exists for);
* the compensator in series with the meter-in notch is emulated by throttling
  the commanded inlet conductance to K_in sqrt(P_m / (p_s - p_in)) when the
  measured drop exceeds P_m (pump at its standby floor or other functions);
  the meter-out notch is not compensated (it is the spool's fixed ratio).

Steady state: p_s - p_a = P_m, (p_b - p_r) = (alpha/R)^2 P_m (eq. 4.3-4.4), and
the force balance give the supply pressure of eq. 4.16 (re-derived):

    p_s = (alpha^2 + R^3)/R^3 P_m + F/(R A_b) + p_r / R

(p_a = F/A_a + p_b/R, p_b = p_r + (alpha/R)^2 P_m, p_s = p_a + P_m).

With ``back_pressure = P_0`` the same pump logic drives *independent metering*
(section 4.2.2, "back pressure regulation"): the outlet valve is opened so that
the outlet chamber sits at P_0 (K_bt = A_b v / sqrt(P_0 - p_r)), giving
p_s = P_m + F/(R A_b) + P_0/R (eq. 4.24) and the saving of eq. 4.29
Delta p_s = (alpha^2/R^3) P_m + (p_r - P_0)/R against the spool; it then
reports mode 1 (PE) / 2 (PR).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from models.control.base import (MODE_PE, MODE_PR, MODE_SPOOL, Controller, ControllerParams,
                                 Measurement)
from models.hydraulics.chamber import friction_force
from models.hydraulics.return_line import check_flow
from models.machines import Machine, ParameterError, require_positive

__all__ = ["PCLSParams", "PCLSController", "SpoolSteady", "pcls_supply_pressure", "spool_alphas",
           "return_pressure", "spool_inlet_max", "spool_speed_limits", "spool_steady"]


@dataclass(frozen=True)
class PCLSParams(ControllerParams):
    """PCLS baseline parameters.

    P_m: 1.7 MPa, the margin of the chapter 4 example (4.2.3).
    alpha_ext: K_sa/K_bt of the spool's extension notches; None = alpha_opt =
        R^(3/4), *assumed*: chapter 4 compares spool and independent metering
        at the same alpha, so the default spool sits on the IM controller's line.
    alpha_ret: K_at/K_sb of the retraction notches; None = R^(3/4) likewise.
    back_pressure: None for the spool; a pressure P_0 [Pa] (> p_r) turns the
        outlet into an independently metered back-pressure regulator (4.2.2).
    """

    P_m: float = 1.7e6
    alpha_ext: float | None = None
    alpha_ret: float | None = None
    back_pressure: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive("P_m", self.P_m)
        if self.alpha_ext is not None:
            require_positive("alpha_ext", self.alpha_ext)
        if self.alpha_ret is not None:
            require_positive("alpha_ret", self.alpha_ret)
        if self.back_pressure is not None:
            require_positive("back_pressure", self.back_pressure)


def pcls_supply_pressure(alpha: float, R: float, P_m: float, F: float, A_b: float, p_r: float) -> float:
    """Steady PCLS supply pressure in powered extension, eq. 4.16 (derivation above)."""
    return (alpha * alpha + R ** 3) / R ** 3 * P_m + F / (R * A_b) + p_r / R


def spool_alphas(machine: Machine, params: PCLSParams) -> tuple[float, float]:
    """(alpha_ext = K_sa/K_bt, alpha_ret = K_at/K_sb) of the spool's notches: the parameters,
    or alpha_opt = R^(3/4) where they are None (see :class:`PCLSParams`)."""
    r34 = machine.cylinder.R ** 0.75
    return (r34 if params.alpha_ext is None else params.alpha_ext,
            r34 if params.alpha_ret is None else params.alpha_ret)


def spool_inlet_max(machine: Machine, alpha_ext: float, alpha_ret: float) -> tuple[float, float]:
    """Largest meter-in conductance (extension on K_sa, retraction on K_sb) whose coupled
    meter-out notch (K_bt = K_sa / alpha_ext, K_at = alpha_ret K_sb) stays within its valve."""
    v = machine.valves
    return min(v.sa.K_max, v.bt.K_max * alpha_ext), min(v.sb.K_max, v.at.K_max / alpha_ret)


def spool_speed_limits(machine: Machine, params: PCLSParams) -> tuple[float, float]:
    """(retraction, extension) speed limits of the spool [m/s], (-v_ret, v_ext): the pump flow
    and the full meter-in notch at the compensated drop, A_in v <= min(Q_max, K_in,max sqrt(P_m))
    (the linear spool-flow relation, eq. 4.13)."""
    k_ext, k_ret = spool_inlet_max(machine, *spool_alphas(machine, params))
    cyl, q_max, sq = machine.cylinder, machine.pump.q_max, math.sqrt(params.P_m)
    return (-min(q_max, k_ret * sq) / cyl.A_b, min(q_max, k_ext * sq) / cyl.A_a)


class SpoolSteady(NamedTuple):
    """Quasi-static state of the spool at one opening (:func:`spool_steady`)."""

    v: float  #: piston speed magnitude [m/s]
    cavitating: bool  #: the inlet chamber sits at the vapour floor (the load overruns the meter-out notch)
    p_a: float  #: head-side pressure [Pa]
    p_b: float  #: rod-side pressure [Pa]


def return_pressure(machine: Machine, Q: float) -> float:
    """Steady return-node pressure [Pa] that passes the flow ``Q`` [m^3/s] (>= 0) to tank
    through the back-pressure check (:func:`models.hydraulics.return_line.check_flow`, which
    rises monotonically from the cracking pressure): bisection to 1e-14 of the pressure."""
    ret = machine.return_line
    lo = ret.p_tank + ret.p_crack
    if not Q > 0.0:
        return lo
    hi = lo + ret.p_full_open
    while check_flow(ret, hi) < Q:
        hi = lo + 2.0 * (hi - lo)
        if hi - lo > 1e12:  # never for a physical flow: the check would pass it below 1 TPa
            raise ParameterError(f"return flow Q={Q!r} m^3/s exceeds the check valve's range")
    while hi - lo > 1e-14 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if check_flow(ret, mid) < Q else (lo, mid)
    return 0.5 * (lo + hi)


def spool_steady(machine: Machine, params: PCLSParams, direction: int, F: float, speed: float) -> SpoolSteady:
    """Steady state of the spool opened for ``speed`` [m/s] (> 0) in ``direction`` (+1 extension,
    -1 retraction) against the load ``F`` [N] (> 0 resists extension, the actuator's sign).

    The meter-in notch is opened for the flow A_in v at the compensated drop P_m, K_in =
    A_in v / sqrt(P_m), the meter-out notch coupled to it (K_out = K_in / alpha_ext in
    extension, alpha_ret K_in in retraction); at the commanded speed the outlet then needs the
    drop (A_out v / K_out)^2 = (alpha_ext / R)^2 P_m (extension; (R / alpha_ret)^2 P_m in
    retraction), independent of the speed (eq. 4.3-4.4).  With the force balance
    p_a A_a - p_b A_b = F + F_fric (eq. 5.19 at rest acceleration, friction eq. 5.20) this fixes
    the inlet chamber's pressure.  If it would lie below the vapour pressure p_v, the load
    overruns the notch: the spool has no anti-cavitation function, the inlet chamber cavitates
    (p_in = p_v) and the meter-out notch alone sets the speed, A_out v = K_out sqrt(p_out - p_r)
    with p_out from the force balance (extension: p_b = (p_v A_a - F - F_fric) / A_b), solved
    for v by bisection.  The return node passes the outlet flow through its check
    (:func:`return_pressure`).  ``speed`` above :func:`spool_speed_limits` is limited to it
    (the notch is fully open)."""
    if direction not in (1, -1):
        raise ParameterError(f"direction must be +1 or -1, got {direction!r}")
    require_positive("speed", speed)
    F = float(F)
    if not math.isfinite(F):
        raise ParameterError(f"F must be finite, got {F!r}")
    cyl, fr, p_v = machine.cylinder, machine.friction, machine.fluid.p_vapour
    A_a, A_b = cyl.A_a, cyl.A_b
    a_ext, a_ret = spool_alphas(machine, params)
    v_lo, v_hi = spool_speed_limits(machine, params)
    sq = math.sqrt(params.P_m)
    ext = direction > 0
    A_in, A_out = (A_a, A_b) if ext else (A_b, A_a)
    v = min(speed, v_hi if ext else -v_lo)
    K_out = A_in * v / sq / a_ext if ext else a_ret * A_in * v / sq

    def fric(p_in: float, p_out: float, u: float) -> float:  # friction at speed u (signed)
        return friction_force(fr, p_in, p_out, u) if ext else friction_force(fr, p_out, p_in, -u)

    def outlet(u: float) -> float:  # the outlet pressure that drives A_out u through K_out
        return return_pressure(machine, A_out * u) + (A_out * u / K_out) ** 2

    def held(p_in: float, p_out: float, u: float) -> float:  # the outlet pressure the load sustains
        f = fric(p_in, p_out, u)
        return (p_in * A_a - F - f) / A_b if ext else (F + f + p_in * A_b) / A_a

    p_out = outlet(v)
    p_in = p_v
    for _ in range(8):  # inlet pressure of the force balance (the seal friction depends on it, weakly)
        f = fric(p_in, p_out, v)
        p_in = (F + f + p_out * A_b) / A_a if ext else (p_out * A_a - F - f) / A_b
    if p_in >= p_v:
        return SpoolSteady(v, False, *((p_in, p_out) if ext else (p_out, p_in)))

    # overrun: the speed where what the load sustains with the inlet at p_v equals what the
    # notch needs (the first falls, the second rises with u: bisection)
    def excess(u: float) -> float:
        q = outlet(u)
        return held(p_v, q, u) - q

    lo, hi = v, 2.0 * v
    while excess(hi) > 0.0:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) > 0.0 else (lo, mid)
        if hi - lo <= 1e-12 * hi:
            break
    u = 0.5 * (lo + hi)
    p_out = outlet(u)
    return SpoolSteady(u, True, *((p_v, p_out) if ext else (p_out, p_v)))


class PCLSController(Controller):
    """PCLS spool baseline (mode 9) or IM with PCLS pump logic (``back_pressure``)."""

    params_class = PCLSParams

    def __init__(self, machine: Machine, params: PCLSParams | None = None, log=None) -> None:
        super().__init__(machine, params, log)
        p = self.params
        self.alpha_ext, self.alpha_ret = spool_alphas(machine, p)
        if p.back_pressure is not None and p.back_pressure <= machine.return_line.p_crack:
            raise ParameterError(f"back_pressure must exceed the return pressure "
                                 f"{machine.return_line.p_crack!r} Pa, got {p.back_pressure!r}")
        # largest meter-in opening such that the coupled meter-out stays physical
        self.K_in_ext, self.K_in_ret = spool_inlet_max(machine, self.alpha_ext, self.alpha_ret)
        self._limits = spool_speed_limits(machine, p)

    def _capability(self, meas: Measurement) -> tuple[float, float]:
        """Pump flow q_max and full spool opening at the margin (:func:`spool_speed_limits`)."""
        return self._limits

    def _compute(self, meas: Measurement, v_ref: float, dt: float):
        p = self.params
        sq = math.sqrt(p.P_m)
        K4 = [0.0, 0.0, 0.0, 0.0]
        if v_ref == 0.0:
            return K4, self.p_standby, MODE_SPOOL if p.back_pressure is None else MODE_PE, self.p_crack
        ext = v_ref > 0.0
        A_in = self.A_a if ext else self.A_b
        A_out = self.A_b if ext else self.A_a
        K_in = min(A_in * abs(v_ref) / sq, self.K_in_ext if ext else self.K_in_ret)
        p_in = meas.p_a if ext else meas.p_b
        dp = meas.p_s - p_in
        K_in_eff = K_in * math.sqrt(p.P_m / dp) if dp > p.P_m else K_in  # compensator
        if p.back_pressure is None:
            K_out = K_in / self.alpha_ext if ext else K_in * self.alpha_ret
            mode = MODE_SPOOL
        else:
            dpo = max(p.back_pressure - meas.p_r, 1.0)
            K_out = A_out * abs(v_ref) / math.sqrt(dpo)
            mode = MODE_PE if ext else MODE_PR
        if ext:
            K4[0], K4[3] = K_in_eff, K_out
        else:
            K4[1], K4[2] = K_in_eff, K_out
        # return line at the check's cracking pressure; the back pressure P_0 of 4.2.2
        # is held in the outlet chamber by the outlet valve, not in the return line
        return K4, p_in + p.P_m, mode, self.p_crack
