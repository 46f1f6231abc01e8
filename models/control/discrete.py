"""Discrete-mode controller (chapter II valve control, chapter VI mode switching).

Per sample (see :mod:`models.control.base` for sampling, command handling and
faults):

1. load estimate from the measured pressures, ``F = p_a A_a - p_b A_b``
   (eq. 3.2: the hydraulic force that balances load plus friction in steady
   state; positive resists extension), conditioned (see "Load estimate" in docs/discrete_controller.md):
   a first-order low-pass ``F`` (``load_tau``) for the set points, the mode
   decisions and the capability, a ramp-tracking estimate ``F_open``
   (``open_omega``) for the valve openings;
2. the mode policy picks one of PE, PR, HSRE, LSRE, LSRR (fixed; real-time
   PE/HSRE schedule of 6.5.1; position switch of Table 6.1; load switch of
   chapter 9) - see :mod:`models.control.policies`;
3. the reference velocity is saturated at the capability of that mode for
   this load (:func:`mode_speed_limit`);
4. openings on the alpha_opt line within the prioritised limits of section 2.4
   (:func:`models.modes.valve_openings`, evaluated with the *measured* supply and
   return pressures).  Its cavitation bound (chamber pressure >= control.p_cav,
   eq. 2.32/2.34) is the anti-cavitation ratio of chapter 3 with the cavitation
   pressure p_cav instead of 0: with an overrunning load it raises alpha above
   the critical ratio of eq. 3.17 (tested against eq. 3.17 directly);
5. supply set point of eq. 2.36-2.43 (:func:`models.modes.supply_setpoint`) with
   the K_eq that the valves reach on the alpha_opt line at ``keq_margin`` of
   full opening; return request ``p_r_cmd`` = the return check's cracking
   pressure in the powered modes;
6. LSRE/LSRR (contract v2): "no supply pressure from the pump is needed but
   rather a minimum return pressure is needed to allow for flow recirculation"
   (2.5): LSRE requests the return pressure set point of eq. 2.44-2.46
   (:func:`models.modes.return_setpoint`, floored at p_crack + makeup_margin):

       (R - 1) p_r = max((A_b v / K_eq)^2, P_eq,min) + F/A_b,  P_eq,min = (R + 1) P_min

   (LSRE: p_na = p_nb = p_r, so P_eq = (R - 1) p_r - F/A_b by eq. 2.22; set equal
   to the larger of the speed and the P_min requirement, as eq. 2.36-2.39 for
   PE), and the pump request is p_r_cmd + P_min (at least standby): the makeup
   flow (A_a - A_b) v comes from the pump through the reducing valve (2.3.4:
   "the check valve builds the pressure necessary"); the floor keeps that
   reducer energised (a request at p_crack is the plain check, contract v2).
   The request is slew-limited (``p_r_rate``).  LSRR requests the minimum,
   p_crack (2.5: a higher p_r only lowers LSRR's P_eq).
   The LSRE capability is evaluated at the highest return pressure the
   makeup can hold, p_max - P_min, with the makeup flow limit q_max / (A_a - A_b),
   just as the powered modes' capability is evaluated at p_max: the openings
   use the *measured* return pressure, so while the return line is still
   rising (P_eq <= 0 at the measured p_r) the valves stay closed for that sample.

Design notes (why the load estimate is filtered, how the openings are sized, the drive limit,
the pressure lag): docs/discrete_controller.md; the sections there are the names cited below.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from models import modes
from models.control.base import (MODE_HSRE, MODE_LSRE, MODE_LSRR, MODE_PE, MODE_PR, Controller, follow_up_gain,
                                 Measurement)
from models.control.estimation import LoadEstimate, LoadEstimating, LoadFilterParams
from models.machines import Machine, ParameterError, require_finite, require_range

__all__ = ["DiscreteParams", "DiscreteController", "mode_speed_limit", "keq_line_max",
           "EXTEND_MODES", "RETRACT_MODES"]

EXTEND_MODES = (MODE_PE, MODE_HSRE, MODE_LSRE)
RETRACT_MODES = (MODE_PR, MODE_LSRR)
_VALVE_INDEX = {"sa": 0, "sb": 1, "at": 2, "bt": 3}
#: P_eq (as a fraction of P_min) at which the drive-limited openings are evaluated:
#: small enough that every mode is at its opening limit there (K_eq,req = A_b v /
#: sqrt(P_eq) >> K_max for any v > 1 mm/s on the four machines), *assumed*
DRIVE_EPS = 1.0e-6
POLICIES = ("fixed", "realtime", "position", "load")


@dataclass(frozen=True)
class DiscreteParams(LoadFilterParams):
    """Discrete-mode controller parameters (plus the common ones of ControllerParams).

    policy: "fixed" | "realtime" (PE/HSRE, 6.5.1) | "position" (Table 6.1) |
        "load" (chapter 9 controller 2).
    mode_extend / mode_retract: modes of the fixed policy and the retraction mode
        of every policy (retraction has no switching here).
    keq_margin: 0.9, *assumed*: the supply set point is computed for 90 % of
        the largest K_eq on the alpha_opt line, keeping an opening reserve so
        that valve errors and the pump's pressure error stay correctable
        (priority "physically possible openings" of 2.4).
    hysteresis: 0.1, *assumed*: relative width of the r_switch hysteresis zone
        around the transition line r_mode (6.5.1 asks for one, gives no value).
    dwell: 0.3 s, *assumed* (issue 13): the real-time policy makes no new PE/HSRE decision
        for this long after a switch: the switch's own transient (the pump's pressure change,
        six time constants of 0.05 s) moves v and with it r_switch = v_cmd / v, and a
        decision inside it chattered between the modes at 3-6 Hz on the family test's
        machines (docs/family.md).  0: a decision every sample (6.5.1 as printed).
    switch_fraction: 0.5: PE -> HSRE at this fraction of the stroke (Table 6.1
        uses 1/4, 1/2, 3/4).
    switch_load: LSRE -> PE when F >= switch_load [N]; None = derived from the machine
        (models.control.tuning.regen_load: the machine file's control.regen_load, the
        backhoe crowd's 13.5 kN of 9.3 controller 2, else 0.19 of LSRE's force capability).
    load_band: 1 kN, *assumed*: PE -> LSRE again only when F < switch_load -
        load_band (hysteresis; chapter 9 switches once per stroke).
    load_low_mode / load_high_mode: LSRE / PE (chapter 9).
    lag_sizing: True, *designed* (docs/discrete_controller.md, "Pressure lag"): while the pump (or
        the return valve) has not yet reached the last sample's request, the openings'
        common scale is sized at the request, their ratio at the measured pressures.
        False sizes both at the measured pressures (the behaviour before issue 13).
    """

    policy: str = "fixed"
    mode_extend: int = MODE_PE
    mode_retract: int = MODE_PR
    keq_margin: float = 0.9
    hysteresis: float = 0.1
    dwell: float = 0.3
    switch_fraction: float = 0.5
    switch_load: float | None = None
    load_band: float = 1.0e3
    load_low_mode: int = MODE_LSRE
    load_high_mode: int = MODE_PE
    lag_sizing: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.lag_sizing, bool):
            raise ParameterError(f"lag_sizing must be a bool, got {self.lag_sizing!r}")
        if self.policy not in POLICIES:
            raise ParameterError(f"policy must be one of {POLICIES}, got {self.policy!r}")
        for name in ("mode_extend", "load_low_mode", "load_high_mode"):
            if getattr(self, name) not in EXTEND_MODES:
                raise ParameterError(f"{name} must be an extension mode {EXTEND_MODES}, "
                                     f"got {getattr(self, name)!r}")
        if self.mode_retract not in RETRACT_MODES:
            raise ParameterError(f"mode_retract must be one of {RETRACT_MODES}, got {self.mode_retract!r}")
        require_range("keq_margin", self.keq_margin, 0.05, 1.0)
        require_range("hysteresis", self.hysteresis, 0.0, 0.9)
        require_range("dwell", self.dwell, 0.0, 60.0)
        require_range("switch_fraction", self.switch_fraction, 0.0, 1.0)
        if self.switch_load is not None:
            require_finite("switch_load", self.switch_load)
        require_range("load_band", self.load_band, 0.0, 1.0e7)


def keq_line_max(machine: Machine, mode: int, alpha: float | None = None) -> float:
    """Largest K_eq reachable on the line K_a = alpha K_b (default alpha_opt = R^(3/4)).

    The line leaves the box [0, K_a_max] x [0, K_b_max] at K_b = K_b_max when
    alpha <= K_a_max/K_b_max, else at K_a = K_a_max (fig. 2.13); K_eq there by eq. 2.28.
    """
    R = machine.R
    a = modes.alpha_opt(R) if alpha is None else alpha
    va, vb = modes.open_valves(mode)
    ka_max = getattr(machine.valves, va).K_max
    kb_max = getattr(machine.valves, vb).K_max
    if a <= ka_max / kb_max:
        K_a, K_b = a * kb_max, kb_max
    else:
        K_a, K_b = ka_max, ka_max / a
    return modes.k_eq(mode, K_a, K_b, R)


def _pump_area(machine: Machine, mode: int) -> float:
    """Piston area whose displacement the pump supplies (Q_s = A v), 0 if none."""
    cyl = machine.cylinder
    # LSRE: the makeup (A_a - A_b) v comes from the pump through the reducing valve;
    # LSRR: the excess head flow goes to tank, no pump flow
    return {MODE_PE: cyl.A_a, MODE_PR: cyl.A_b, MODE_HSRE: cyl.A_a - cyl.A_b,
            MODE_LSRE: cyl.A_a - cyl.A_b, MODE_LSRR: 0.0}[mode]


def mode_speed_limit(machine: Machine, mode: int, F: float, p_r: float, keq: float) -> float:
    """Speed capability [m/s, >= 0] of a discrete mode for load F (section 6.3).

    The smaller of (i) the pump flow limit q_max / A_pump (eq. 4.66-4.67:
    A_a for PE, A_a - A_b for HSRE and for the makeup of LSRE, A_b for PR, none
    for LSRR) and (ii) the speed the valves reach with equivalent opening ``keq``
    at the highest supply pressure p_max (eq. 2.27 solved for the speed:
    A_b v = K_eq sqrt(P_eq)); for LSRE/LSRR the return pressure ``p_r`` drives
    (eq. 2.22, 2.25): the controllers pass the highest requestable one for LSRE.
    0 when the mode cannot move the load at all (P_eq <= 0).
    """
    cyl = machine.cylinder
    A_p = _pump_area(machine, mode)
    v_pump = machine.pump.q_max / A_p if A_p > 0.0 else math.inf
    p_s = max(machine.pump.p_max, p_r)
    peq = modes.p_eq(mode, F=F, A_a=cyl.A_a, A_b=cyl.A_b, p_s=p_s, p_r=p_r)
    if not peq > 0.0:
        return 0.0
    return min(v_pump, keq * math.sqrt(peq) / cyl.A_b)


class DiscreteController(LoadEstimating, Controller):
    """Discrete-mode controller with a pluggable mode policy (see module docstring)."""

    params_class = DiscreteParams

    def __init__(self, machine: Machine, params: DiscreteParams | None = None, log=None,
                 policy=None) -> None:
        from models.control import policies as _pol

        from models.control.tuning import resolve

        p = resolve(params if params is not None else DiscreteParams(), machine)
        self._policy = policy if policy is not None else _pol.make_policy(p, machine)
        self._n_extra = 1 + LoadEstimate.n_state + self._policy.n_state
        self._keq_sp = {m: keq_line_max(machine, m) * p.keq_margin
                        for m in EXTEND_MODES + RETRACT_MODES}
        super().__init__(machine, p, log)
        self.p_r_setpoint = self.p_crack

    # --------------------------------------------------------------- state
    @property
    def mode(self) -> int:
        return self._mode

    def _reset_extra(self) -> None:
        self._mode = 0
        if not hasattr(self, "_est"):
            self._est = LoadEstimate(self.params, self.p_crack, self.p_r_max)
        self._est.reset()
        self._policy.reset()

    def _extra_state(self):
        return (float(self._mode),) + self._est.get_state() + tuple(self._policy.get_state())

    def _set_extra_state(self, s):
        self._mode = int(s[0])
        n = LoadEstimate.n_state
        self._est.set_state(s[1:1 + n])
        self._policy.set_state(s[1 + n:])

    def _select(self, meas: Measurement, v_target: float) -> None:
        F = self._update_load(meas)
        if v_target > 0.0 or (v_target == 0.0 and meas.v_cmd > 0.0):
            self._mode = int(self._policy.select(self, meas, F, v_target))
        else:
            self._policy.reset()
            self._mode = self.params.mode_retract

    def p_r_floor(self, mode: int) -> float:
        """Lowest return request of a mode: LSRE needs the makeup (A_a - A_b) v from the
        pump, so its request stays ``makeup_margin`` above p_crack (a request at p_crack
        is the plain check, contract v2, and the makeup would have to come from the
        tank through the anti-cavitation check, below tank pressure); else p_crack."""
        return self.p_crack + self.params.makeup_margin if mode == MODE_LSRE else self.p_crack

    def _p_r_capability(self, mode: int, meas: Measurement) -> float:
        """Return pressure at which a mode's capability is evaluated."""
        return self.p_r_max if mode == MODE_LSRE else meas.p_r

    def _capability(self, meas: Measurement) -> tuple[float, float]:
        m = self._mode
        vmax = mode_speed_limit(self.machine, m, self._F, self._p_r_capability(m, meas),
                                self._keq_sp[m])
        return (0.0, vmax) if m in EXTEND_MODES else (-vmax, 0.0)

    def openings(self, mode: int, v_ref: float, F: float, meas: Measurement):
        """Four wanted conductances (sa, sb, at, bt) of a discrete mode (section 2.4)."""
        K4 = [0.0, 0.0, 0.0, 0.0]
        if v_ref == 0.0:
            return K4, None
        p_s = meas.p_s
        if mode not in (MODE_LSRE, MODE_LSRR):
            p_s = max(p_s, meas.p_r)
        vo = modes.valve_openings(mode, v_ref, F=F, p_s=p_s, p_r=meas.p_r, machine=self.machine,
                                  v_max=10.0 * abs(v_ref) + 1.0)
        if vo.limit == "no_drive":
            F_drive = self._drive_limited_load(mode, F, p_s, meas)
            if F_drive is not None:
                vo = modes.valve_openings(mode, v_ref, F=F_drive, p_s=p_s, p_r=meas.p_r,
                                          machine=self.machine, v_max=10.0 * abs(v_ref) + 1.0)
        K_a, K_b = vo.K_a, vo.K_b
        # pressure lag: the speed is sized at the requests of the last sample where the pump (or
        # the return valve) has not reached them yet, the ratio at the measured pressures (see
        # "Pressure lag" in docs/discrete_controller.md)
        p_s_req, p_r_req = max(p_s, self._out.p_s_cmd), max(meas.p_r, self._out.p_r_cmd)
        if self.params.lag_sizing and vo.K_eq > 0.0 and (p_s_req > p_s or p_r_req > meas.p_r):
            if mode not in (MODE_LSRE, MODE_LSRR):
                p_s_req = max(p_s_req, p_r_req)
            vo_req = modes.valve_openings(mode, v_ref, F=F, p_s=p_s_req, p_r=p_r_req, machine=self.machine,
                                          v_max=10.0 * abs(v_ref) + 1.0)
            if vo_req.limit != "no_drive" and 0.0 < vo_req.K_eq < vo.K_eq:
                scale = vo_req.K_eq / vo.K_eq
                K_a, K_b = scale * K_a, scale * K_b
        va, vb = modes.open_valves(mode)
        grow = follow_up_gain(meas.v, v_ref)
        p_fed = meas.p_a if mode in EXTEND_MODES else meas.p_b  # the chamber the inlet feeds
        if (grow > 1.0 and "cavitation" in vo.limits and p_fed < self.p_follow_up
                and self.stroke_ahead(meas.x, v_ref)):
            # overrunning load faster than the reference (a deceleration the outlet is still
            # braking): the inlet passes the flow of the speed the piston has, not of v_ref, or
            # the fed chamber cavitates ("Anti-cavitation follow-up", docs/discrete_controller.md)
            if mode in EXTEND_MODES:
                K_a = min(grow * K_a, self.K_max[_VALVE_INDEX[va]])
            else:
                K_b = min(grow * K_b, self.K_max[_VALVE_INDEX[vb]])
        K4[_VALVE_INDEX[va]] = K_a
        K4[_VALVE_INDEX[vb]] = K_b
        return K4, vo

    def _drive_limited_load(self, mode: int, F: float, p_s: float, meas: Measurement) -> float | None:
        """Load for the openings when the estimate ``F`` says the measured supply cannot
        drive the load (P_eq(F) <= 0) but the measured chamber pressures say it does
        (P_eq,meas = D (R p_na - p_nb) - D (R p_a - p_b) > 0, eq. 2.13-2.25: the
        flow through the open valves is in the mode's direction): the load at which
        P_eq is ``DRIVE_EPS`` of P_min, i.e. the openings at their largest (the
        continuous limit of the opening-limited branch as P_eq(F) -> 0+).  None when
        the measurement agrees that there is no drive (then the valves stay closed:
        open, they would let the load push oil back).  See "Drive limit" in
        docs/discrete_controller.md."""
        cyl = self.machine.cylinder
        peq_meas = modes.p_eq_measured(mode, p_a=meas.p_a, p_b=meas.p_b, p_s=p_s, p_r=meas.p_r,
                                       R=cyl.R)
        if not peq_meas > 0.0:
            return None
        D = 1.0 if mode in EXTEND_MODES else -1.0
        peq_F = modes.p_eq(mode, F=F, A_a=cyl.A_a, A_b=cyl.A_b, p_s=p_s, p_r=meas.p_r)
        # P_eq is affine in F with slope -D / A_b: shift F until P_eq = DRIVE_EPS P_min
        return F + D * cyl.A_b * (peq_F - DRIVE_EPS * self.P_min)

    def setpoint(self, mode: int, v_ref: float, F: float, meas: Measurement) -> tuple[float, float]:
        """(supply request, return request) of a discrete mode.

        Powered modes: eq. 2.36-2.43 at the measured p_r, return request p_crack.
        LSRE: return set point eq. 2.44-2.46 (floored at p_crack), supply
        p_r_cmd + P_min for the makeup (at least standby).  LSRR: p_crack, standby.
        """
        cyl = self.machine.cylinder
        keq = self._keq_sp[mode]
        if mode in (MODE_LSRE, MODE_LSRR):
            p_r = modes.return_setpoint(mode, v_ref, F=F, A_a=cyl.A_a, A_b=cyl.A_b, K_eq=keq,
                                        P_min=self.P_min, p_r_min=self.p_r_floor(mode))
            p_r = min(p_r, self.p_r_max)
            self.p_r_setpoint = p_r
            p_s = self.p_standby if mode == MODE_LSRR else max(self.p_standby, p_r + self.P_min)
            return p_s, p_r
        self.p_r_setpoint = self.p_crack
        return (modes.supply_setpoint(mode, v_ref, F=F, A_a=cyl.A_a, A_b=cyl.A_b, p_r=meas.p_r,
                                      K_eq=keq, P_min=self.P_min), self.p_crack)

    def _compute(self, meas: Measurement, v_ref: float, dt: float):
        mode = self._mode
        F = self._F
        K4, _ = self.openings(mode, v_ref, self._F_open, meas)
        p_s, p_r = self.setpoint(mode, v_ref, F, meas)
        return K4, p_s, mode, self._limit_return(p_r, dt)
