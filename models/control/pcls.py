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

from models.control.base import (MODE_PE, MODE_PR, MODE_SPOOL, Controller, ControllerParams,
                                 Measurement)
from models.machines import Machine, ParameterError, require_positive

__all__ = ["PCLSParams", "PCLSController", "pcls_supply_pressure"]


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


class PCLSController(Controller):
    """PCLS spool baseline (mode 9) or IM with PCLS pump logic (``back_pressure``)."""

    params_class = PCLSParams

    def __init__(self, machine: Machine, params: PCLSParams | None = None, log=None) -> None:
        super().__init__(machine, params, log)
        p = self.params
        r34 = machine.R ** 0.75
        self.alpha_ext = r34 if p.alpha_ext is None else p.alpha_ext
        self.alpha_ret = r34 if p.alpha_ret is None else p.alpha_ret
        if p.back_pressure is not None and p.back_pressure <= machine.return_line.p_crack:
            raise ParameterError(f"back_pressure must exceed the return pressure "
                                 f"{machine.return_line.p_crack!r} Pa, got {p.back_pressure!r}")
        v = machine.valves
        # largest meter-in opening such that the coupled meter-out stays physical
        self.K_in_ext = min(v.sa.K_max, v.bt.K_max * self.alpha_ext)
        self.K_in_ret = min(v.sb.K_max, v.at.K_max / self.alpha_ret)

    def _capability(self, meas: Measurement) -> tuple[float, float]:
        """Pump flow q_max and full spool opening at the margin: A_in v <= K_in,max sqrt(P_m)."""
        sq = math.sqrt(self.params.P_m)
        v_ext = min(self.q_max, self.K_in_ext * sq) / self.A_a
        v_ret = min(self.q_max, self.K_in_ret * sq) / self.A_b
        return (-v_ret, v_ext)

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
