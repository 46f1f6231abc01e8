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
from typing import NamedTuple

from models import modes
from models.compiled import entry, jitable
from models.control.base import (MODE_HSRE, MODE_LSRE, MODE_LSRR, MODE_OFF, MODE_PE, MODE_PR, Controller, finish_sample,
                                 follow_up_gain, follows_up, Measurement)
from models.control.estimation import LoadEstimate, LoadEstimating, LoadFilterParams, rate_limit
from models.machines import Machine, ParameterError, require_finite, require_range
from models.modes.core import (LIMIT_BIT, limit_names, p_eq_core, p_eq_measured_core, return_setpoint_core,
                               supply_setpoint_core, valve_openings_core)

__all__ = ["DiscreteParams", "DiscreteController", "DiscreteConstants", "mode_speed_limit", "keq_line_max",
           "EXTEND_MODES", "RETRACT_MODES", "discrete_sample"]

EXTEND_MODES = (MODE_PE, MODE_HSRE, MODE_LSRE)
RETRACT_MODES = (MODE_PR, MODE_LSRR)
#: P_eq (as a fraction of P_min) at which the drive-limited openings are evaluated:
#: small enough that every mode is at its opening limit there (K_eq,req = A_b v /
#: sqrt(P_eq) >> K_max for any v > 1 mm/s on the four machines), *assumed*
DRIVE_EPS = 1.0e-6
POLICIES = ("fixed", "realtime", "position", "load")
LIMIT_BIT_NO_DRIVE = LIMIT_BIT["no_drive"]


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


@jitable
def pump_area(A_a: float, A_b: float, mode: int) -> float:
    """Piston area whose displacement the pump supplies (Q_s = A v), 0 if none."""
    # LSRE: the makeup (A_a - A_b) v comes from the pump through the reducing valve;
    # LSRR: the excess head flow goes to tank, no pump flow
    if mode == MODE_PE:
        return A_a
    if mode == MODE_PR:
        return A_b
    if mode == MODE_LSRR:
        return 0.0
    return A_a - A_b  # HSRE, LSRE


@jitable
def speed_limit(A_a, A_b, q_max, p_max, mode, F, p_r, keq):
    """:func:`mode_speed_limit` on checked floats (for compiled callers)."""
    A_p = pump_area(A_a, A_b, mode)
    v_pump = q_max / A_p if A_p > 0.0 else math.inf
    p_s = max(p_max, p_r)
    peq = p_eq_core(mode, F, A_a, A_b, p_s, p_r, 0.0)
    if not peq > 0.0:
        return 0.0
    return min(v_pump, keq * math.sqrt(peq) / A_b)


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
    # checks mode, F and p_r (the P_eq of the capability)
    modes.p_eq(mode, F=F, A_a=cyl.A_a, A_b=cyl.A_b, p_s=max(machine.pump.p_max, p_r), p_r=p_r)
    return speed_limit(cyl.A_a, cyl.A_b, machine.pump.q_max, machine.pump.p_max, int(mode), float(F), float(p_r),
                       float(keq))


class DiscreteConstants(NamedTuple):
    """What the compiled discrete-mode sample reads of its controller (SI units)."""

    A_a: float
    A_b: float
    R: float  #: area ratio, as the machine states it
    K_max_sa: float
    K_max_sb: float
    K_max_at: float
    K_max_bt: float
    p_cav: float  #: the openings' cavitation bound (eq. 2.32/2.34)
    p_chamber_max: float  #: the openings' pressure bound (eq. 2.33/2.35; inf: none)
    P_min: float
    p_crack: float
    p_r_max: float
    p_standby: float
    p_max: float
    q_max: float
    makeup_margin: float
    p_r_rate: float
    lag_sizing: bool
    p_follow_up: float
    stroke: float
    keq_pe: float  #: the set points' K_eq per mode (keq_margin of keq_line_max)
    keq_pr: float
    keq_hsre: float
    keq_lsre: float
    keq_lsrr: float


@jitable
def open_valve_indices(mode: int) -> tuple[int, int]:
    """Indices (sa 0, sb 1, at 2, bt 3) of the head-side and the rod-side valve a discrete mode
    opens (:func:`models.modes.open_valves`)."""
    if mode == MODE_PE:
        return 0, 3
    if mode == MODE_PR:
        return 2, 1
    if mode == MODE_HSRE:
        return 0, 1
    return 2, 3  # LSRE, LSRR


@jitable
def extends(mode: int) -> bool:
    """The discrete mode is an extension mode (EXTEND_MODES)."""
    return mode == MODE_PE or mode == MODE_HSRE or mode == MODE_LSRE


@jitable
def keq_setpoint(c, mode: int) -> float:
    """K_eq of the set points of a discrete mode."""
    if mode == MODE_PE:
        return c.keq_pe
    if mode == MODE_PR:
        return c.keq_pr
    if mode == MODE_HSRE:
        return c.keq_hsre
    if mode == MODE_LSRE:
        return c.keq_lsre
    return c.keq_lsrr


@jitable
def _valve_openings(c, mode, v_ref, F, p_s, p_r):
    """:func:`models.modes.valve_openings_core` with the machine's limits, as the discrete
    controller asks for it (no speed limit within ten times the command)."""
    va, vb = open_valve_indices(mode)
    return valve_openings_core(mode, v_ref, F, p_s, p_r, c.A_a, c.A_b, c.K_max_sa if va == 0 else c.K_max_at,
                               c.K_max_sb if vb == 1 else c.K_max_bt, c.p_cav, c.p_chamber_max,
                               10.0 * abs(v_ref) + 1.0, math.nan, 0.0)


@jitable
def drive_limited_load(c, mode, F, p_a, p_b, p_s, p_r):
    """``(drive, F_drive)``: the load for the openings when the estimate ``F`` says the measured
    supply cannot drive the load (P_eq(F) <= 0) but the measured chamber pressures say it does
    (P_eq,meas = D (R p_na - p_nb) - D (R p_a - p_b) > 0, eq. 2.13-2.25: the flow through the
    open valves is in the mode's direction): the load at which P_eq is ``DRIVE_EPS`` of P_min,
    i.e. the openings at their largest (the continuous limit of the opening-limited branch as
    P_eq(F) -> 0+).  drive False when the measurement agrees that there is no drive (then the
    valves stay closed: open, they would let the load push oil back).  See "Drive limit" in
    docs/discrete_controller.md."""
    peq_meas = p_eq_measured_core(mode, p_a, p_b, p_s, p_r, c.R)
    if not peq_meas > 0.0:
        return False, 0.0
    D = 1.0 if extends(mode) else -1.0
    peq_F = p_eq_core(mode, F, c.A_a, c.A_b, p_s, p_r, 0.0)
    # P_eq is affine in F with slope -D / A_b: shift F until P_eq = DRIVE_EPS P_min
    return True, F + D * c.A_b * (peq_F - DRIVE_EPS * c.P_min)


@jitable
def discrete_openings(c, mode, v_ref, F, p_a, p_b, p_s, p_r, x, v, p_s_last, p_r_last):
    """Four wanted conductances (sa, sb, at, bt) of a discrete mode for v_ref != 0 (section 2.4,
    :meth:`DiscreteController.openings`) and the valve_openings result they come from:
    ``(K_sa, K_sb, K_at, K_bt, vo)``, vo the tuple of :func:`models.modes.valve_openings_core`.
    ``p_s_last``, ``p_r_last``: the requests of the last sample (pressure lag)."""
    if not (mode == MODE_LSRE or mode == MODE_LSRR):
        p_s = max(p_s, p_r)
    vo = _valve_openings(c, mode, v_ref, F, p_s, p_r)
    if vo[3] & LIMIT_BIT_NO_DRIVE:
        drive, F_drive = drive_limited_load(c, mode, F, p_a, p_b, p_s, p_r)
        if drive:
            vo = _valve_openings(c, mode, v_ref, F_drive, p_s, p_r)
    K_a, K_b, keq = vo[0], vo[1], vo[5]
    # pressure lag: the speed is sized at the requests of the last sample where the pump (or
    # the return valve) has not reached them yet, the ratio at the measured pressures (see
    # "Pressure lag" in docs/discrete_controller.md)
    p_s_req, p_r_req = max(p_s, p_s_last), max(p_r, p_r_last)
    if c.lag_sizing and keq > 0.0 and (p_s_req > p_s or p_r_req > p_r):
        if not (mode == MODE_LSRE or mode == MODE_LSRR):
            p_s_req = max(p_s_req, p_r_req)
        vo_req = _valve_openings(c, mode, v_ref, F, p_s_req, p_r_req)
        if not vo_req[3] & LIMIT_BIT_NO_DRIVE and 0.0 < vo_req[5] < keq:
            scale = vo_req[5] / keq
            K_a, K_b = scale * K_a, scale * K_b
    grow = follow_up_gain(v, v_ref)
    ext = extends(mode)
    va, vb = open_valve_indices(mode)
    p_fed = p_a if ext else p_b  # the chamber the inlet feeds
    if follows_up(grow, 1.0 if ext else -1.0, F, p_fed, c.p_follow_up, c.stroke, x, v_ref):
        # overrunning load faster than the reference (a deceleration the outlet is still
        # braking): the inlet passes the flow of the speed the piston has, not of v_ref, or
        # the fed chamber cavitates ("Anti-cavitation follow-up", docs/discrete_controller.md)
        if ext:
            K_a = min(grow * K_a, c.K_max_sa if va == 0 else c.K_max_at)
        else:
            K_b = min(grow * K_b, c.K_max_sb if vb == 1 else c.K_max_bt)
    K_sa = K_a if va == 0 else 0.0
    K_at = K_a if va == 2 else 0.0
    K_sb = K_b if vb == 1 else 0.0
    K_bt = K_b if vb == 3 else 0.0
    return K_sa, K_sb, K_at, K_bt, vo


@jitable
def discrete_setpoint(c, mode, v_ref, F, p_r):
    """(supply request, return request) of a discrete mode (:meth:`DiscreteController.setpoint`)."""
    keq = keq_setpoint(c, mode)
    if mode == MODE_LSRE or mode == MODE_LSRR:
        p_r_min = c.p_crack + c.makeup_margin if mode == MODE_LSRE else c.p_crack
        p_r_sp = return_setpoint_core(mode, v_ref, F, c.A_a, c.A_b, keq, c.P_min, p_r_min, 0.0)
        p_r_sp = min(p_r_sp, c.p_r_max)
        p_s_sp = c.p_standby if mode == MODE_LSRR else max(c.p_standby, p_r_sp + c.P_min)
        return p_s_sp, p_r_sp
    return supply_setpoint_core(mode, v_ref, F, c.A_a, c.A_b, p_r, keq, c.P_min, 0.0), c.p_crack


@jitable
def discrete_capability(c, mode, F, p_r):
    """(v_lo, v_hi): the capability of a discrete mode for the filtered load F (section 6.3,
    :func:`mode_speed_limit`; LSRE at the highest return request the makeup holds)."""
    vmax = speed_limit(c.A_a, c.A_b, c.q_max, c.p_max, mode, F, c.p_r_max if mode == MODE_LSRE else p_r,
                       keq_setpoint(c, mode))
    return (0.0, vmax) if extends(mode) else (-vmax, 0.0)


@jitable
def discrete_compute(c, mode, v_ref, F, F_open, p_a, p_b, p_s, p_r, x, v, p_s_last, p_r_last, p_r_held, dt):
    """One sample's wanted conductances and requests at the reference v_ref: the openings with the
    ramp-tracking load F_open, the set points with the filtered load F, the return request
    slew-limited from the held ``p_r_held`` (``p_r_rate``).  Returns ``(K_sa, K_sb, K_at, K_bt,
    p_s_cmd, p_r_cmd, p_r_setpoint)``."""
    if v_ref == 0.0:
        K_sa = K_sb = K_at = K_bt = 0.0
    else:
        K_sa, K_sb, K_at, K_bt, _ = discrete_openings(c, mode, v_ref, F_open, p_a, p_b, p_s, p_r, x, v, p_s_last,
                                                      p_r_last)
    p_s_sp, p_r_sp = discrete_setpoint(c, mode, v_ref, F, p_r)
    return K_sa, K_sb, K_at, K_bt, p_s_sp, rate_limit(p_r_held, p_r_sp, dt, c.p_r_rate), p_r_sp


def _discrete_sample(b, inv, c, est, mode, meas, v_target, p_s_last, p_r_last, mode_last, dt):
    """A discrete-mode sample under a motion command, after the load estimate ``est``
    (:attr:`models.control.estimation.LoadEstimate.s`) and the mode policy (the steps of
    :meth:`models.control.base.Controller._output` in one kernel): the capability saturates the
    rate-limited command v_target, :func:`discrete_compute`, :func:`finish_sample`.  Returns
    finish_sample's tuple, v_ref, the return set point and the estimate's state (with the
    slew-limited return request)."""
    F, _, F_open, _, p_r_held, _, _ = est
    p_a, p_b, p_s, p_r, x, v = meas.p_a, meas.p_b, meas.p_s, meas.p_r, meas.x, meas.v
    v_lo, v_hi = discrete_capability(c, mode, F, p_r)
    v_ref = min(max(v_target, v_lo), v_hi)
    K_sa, K_sb, K_at, K_bt, p_s_cmd, p_r_cmd, p_r_sp = discrete_compute(
        c, mode, v_ref, F, F_open, p_a, p_b, p_s, p_r, x, v, p_s_last, p_r_last, p_r_held, dt)
    r = finish_sample(b, inv, K_sa, K_sb, K_at, K_bt, p_s_cmd, p_r_cmd, mode, v_ref, v, x, p_s_last, p_r_last,
                      mode_last, dt)
    return r + (v_ref, p_r_sp, est[:4] + (p_r_cmd,) + est[5:])


discrete_sample = entry(_discrete_sample)  #: compiled (or plain, see models.compiled)


class DiscreteController(LoadEstimating, Controller):
    """Discrete-mode controller with a pluggable mode policy (see module docstring); the sample
    after the policy runs compiled (:func:`discrete_sample`)."""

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
        ctl, vs = machine.control, machine.valves
        self._dc = DiscreteConstants(*(float(x) for x in (
            self.A_a, self.A_b, self.R, vs.sa.K_max, vs.sb.K_max, vs.at.K_max, vs.bt.K_max, ctl.p_cav,
            math.inf if ctl.p_chamber_max is None else ctl.p_chamber_max, self.P_min, self.p_crack, self.p_r_max,
            self.p_standby, self.p_max, self.q_max, p.makeup_margin, p.p_r_rate)), p.lag_sizing,
            *(float(x) for x in (self.p_follow_up, self.stroke) + tuple(self._keq_sp[m] for m in (
                MODE_PE, MODE_PR, MODE_HSRE, MODE_LSRE, MODE_LSRR))))
        self._bind("_sample_kernel", discrete_sample, self._bc, self._inv_tables[0], self._dc, self._est.s, 1,
                   Measurement(*(0.0,) * 7), 0.0, 0.0, 0.0, 0, 0.0)

    # --------------------------------------------------------------- state
    @property
    def mode(self) -> int:
        return self._mode

    def _reset_extra(self) -> None:
        self._mode = 0
        if not hasattr(self, "_est"):
            self._est = self._new_estimate()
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
        if self._stopping and self._mode != MODE_OFF:
            return  # a stop ramp keeps the mode (the real-time policy read v_cmd = 0 as a switch)
        if v_target > 0.0 or (v_target == 0.0 and meas.v_cmd > 0.0):
            self._mode = int(self._policy.select(self, meas, F, v_target))
        else:
            self._policy.reset()
            self._mode = int(self.params.mode_retract)

    def _output(self, meas: Measurement, v_target: float, dt: float):
        """The sample after the policy, compiled (:func:`discrete_sample`)."""
        est, prev, mode = self._est, self._out, self._mode
        s = est.s
        self._check_load(s[0], s[2])
        r = self._sample_kernel(self._bc, self._inv, self._dc, s, mode, meas, v_target, prev.p_s_cmd, prev.p_r_cmd,
                                prev.mode, dt)
        self._v_ref, self.p_r_setpoint, est.s = r[11], r[12], r[13]
        return self._held(r, mode, r[11])

    @staticmethod
    def _check_load(F: float, F_open: float) -> None:
        """The load estimates are finite (the checked functions of models.modes raise as they
        did before the sample was compiled)."""
        if not math.isfinite(F + F_open):
            require_finite("F", F)
            require_finite("F", F_open)

    def p_r_floor(self, mode: int) -> float:
        """Lowest return request of a mode: LSRE needs the makeup (A_a - A_b) v from the
        pump, so its request stays ``makeup_margin`` above p_crack (a request at p_crack
        is the plain check, contract v2, and the makeup would have to come from the
        tank through the anti-cavitation check, below tank pressure); else p_crack."""
        return self.p_crack + self.params.makeup_margin if mode == MODE_LSRE else self.p_crack

    def _capability(self, meas: Measurement) -> tuple[float, float]:
        """(v_lo, v_hi) of the mode for the filtered load (:func:`discrete_capability`)."""
        self._check_load(self._F, 0.0)
        return discrete_capability(self._dc, self._mode, self._F, meas.p_r)

    def openings(self, mode: int, v_ref: float, F: float, meas: Measurement):
        """Four wanted conductances (sa, sb, at, bt) of a discrete mode (section 2.4) and the
        :class:`models.modes.ValveOpening` they come from (None when v_ref is 0):
        :func:`discrete_openings` at the requests of the last sample (pressure lag)."""
        modes.switching(mode)  # a discrete mode, else ParameterError
        m = modes.Mode(mode)
        if v_ref == 0.0:
            return [0.0, 0.0, 0.0, 0.0], None
        self._check_load(F, 0.0)
        if require_finite("v_cmd", v_ref) * m.D < 0.0:
            raise ParameterError(f"v_cmd={v_ref!r} m/s has the wrong sign for mode {m.name} (direction D={m.D})")
        mode = int(m)
        K_sa, K_sb, K_at, K_bt, vo = discrete_openings(self._dc, mode, float(v_ref), float(F), meas.p_a, meas.p_b,
                                                       meas.p_s, meas.p_r, meas.x, meas.v, self._out.p_s_cmd,
                                                       self._out.p_r_cmd)
        lim = limit_names(vo[3])
        return [K_sa, K_sb, K_at, K_bt], modes.ValveOpening(vo[0], vo[1], vo[2], lim[0] if lim else "none", lim,
                                                            vo[4], vo[5], vo[6], vo[7])

    def setpoint(self, mode: int, v_ref: float, F: float, meas: Measurement) -> tuple[float, float]:
        """(supply request, return request) of a discrete mode (:func:`discrete_setpoint`).

        Powered modes: eq. 2.36-2.43 at the measured p_r, return request p_crack.
        LSRE: return set point eq. 2.44-2.46 (floored at p_crack), supply
        p_r_cmd + P_min for the makeup (at least standby).  LSRR: p_crack, standby.
        """
        self._check_load(F, 0.0)
        p_s, p_r = discrete_setpoint(self._dc, int(mode), float(v_ref), float(F), meas.p_r)
        self.p_r_setpoint = p_r
        return p_s, p_r

    def _compute(self, meas: Measurement, v_ref: float, dt: float):
        """Wanted conductances and requests of the mode (:func:`discrete_compute`)."""
        est = self._est
        F, _, F_open, _, p_r_held, _, _ = est.s
        self._check_load(F, F_open)
        K_sa, K_sb, K_at, K_bt, p_s, p_r, self.p_r_setpoint = discrete_compute(
            self._dc, self._mode, v_ref, F, F_open, meas.p_a, meas.p_b, meas.p_s, meas.p_r, meas.x, meas.v,
            self._out.p_s_cmd, self._out.p_r_cmd, p_r_held, dt)
        est.p_r_last = p_r
        return [K_sa, K_sb, K_at, K_bt], p_s, self._mode, p_r
