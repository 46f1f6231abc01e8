"""Continuously variable mode (CVM) controllers: PLSRE, PHSRE, PLSRR (chapter VIII).

Three valves are modulated; one *split* w in [0, 1] moves the controller
continuously between the regenerative special case (w = 0: LSRE, HSRE, LSRR)
and the powered one (w = 1: PE, PE, PR).  w changes continuously with the
operating point, so the valve that closes and the valve that opens overlap and
the flow path is never interrupted (8.1, 8.8: the reason CVMs exist).

PLSRE - the valve control of section 8.6 (:func:`models.modes.plsre_valve_control`)
------------------------------------------------------------------------------------
* K_bt for minimum outlet throttling: fully open (``margin`` K_bt,max), reduced
  only as far as needed to keep the head chamber above p_cav with an
  overrunning load (p_b,Des >= R p_cav - F/A_b, i.e. the anti-cavitation idea
  of chapter 3 applied to the outlet valve);
* desired pressures P_b,Des, P_a,Des from eq. 8.26-8.27;
* split: regeneration through K_at needs p_r > p_a.  With the margin
  d = p_r - P_a,Des: w = 0 for d >= d_hi, w = 1 for d <= d_lo, linear in
  between so that w is continuous (band: see CVMParams);
  w is also raised as far as needed when K_at alone could not pass the
  regenerated flow (K_at <= margin K_at,max);
* gamma = K_sa/K_at then follows from w: the head inflow splits as
  q_sa = w A_a v, q_at = (1 - w) A_a v, so gamma = [w / sg(p_s - p_a)] /
  [(1 - w) / sg(p_r - p_a)] at the measured p_s; K_CVM (8.31) and K_at (8.34)
  from the thesis algebra, K_sa = gamma K_at;
* supply set point: standby when w = 0 (pure LSRE); otherwise
  p_a,Des + max(P_min, (q_sa / (margin K_sa,max))^2) so that K_sa can pass its
  share of the flow, and while K_at still regenerates (w < 1) at least eq. 8.39
  (:func:`models.modes.cvm_supply_setpoint`, at the desired pressures; at w = 1
  K_at is closed and eq. 8.39's regeneration drop R (p_r - p_a) < 0 would raise
  the supply for nothing: 14.4 instead of 7.5 MPa on the 63 mm machine of
  issue 13); always at least p_r_cmd + P_min (makeup, see below).
* return request (contract v2).  The return-side drops of eq. 8.39 are
  P_2 = p_r - p_a (K_at) and P_3 = p_b - p_r (K_bt); regeneration needs the
  margin d = P_2 >= d_hi.  With P_a,Des = (F/A_b + P_b,Des)/R and P_b,Des =
  p_r + dp_bt (8.26-8.27, dp_bt = (A_b v / K_bt)^2) the return pressure giving
  d = d_hi is

      p_r,plan = (R d_hi + F'/A_b + dp_bt) / (R - 1),   F' = min(F, regen_load)

  (with d_hi = dp_bt = P_min this is exactly eq. 2.45).  Up to ``regen_load``
  (13.5 kN, chapter 9's switching load) PLSRE therefore runs as LSRE (w = 0);
  above it the request is held at its regen_load value, the margin shrinks as
  the load rises and w goes continuously to 1 (PE) over R A_b (d_hi - d_lo).
  The split is taken at the *planned* return pressure (a load schedule) and
  raised further when the measured one gives less margin.  At w = 1 (K_at
  closed) the request falls to p_crack: PE with a raised return line would
  only waste A_b v p_r.  Below the cracking pressure (overrunning loads) the
  request is p_crack, the minimum.

Load estimates (all three): the split schedule, the return plan and the
capability use the filtered estimate (``load_tau``), the openings the
ramp-tracking one (``open_omega``), and the return request is slew-limited
(``p_r_rate``): the return plan above with the raw estimate of the same sample
is the unity-gain loop explained in docs/discrete_controller.md ("Load
estimate"), which made PLSRE oscillate with a growing amplitude on the dynamic
plant.  While regenerating the request stays ``makeup_margin`` above p_crack
(the makeup reducing valve is off at p_crack, contract v2).

PHSRE and PLSRR (no valve control printed in the thesis)
--------------------------------------------------------
By analogy with cvm_openings (eq. 8.20): the two parallel valves split by w
(PHSRE: K_bt = w K_I', K_sb = (1 - w) K_I'; PLSRR: K_sb = w K_I', K_bt = (1 - w)
K_I'), the single valve on the alpha_opt line of the reduced PE/PR system,
K_single = R^(3/4) sqrt(K_sb^2 + K_bt^2) (eq. 8.4/8.8 have the PE/PR form, so
w = 1 and w = 0 are exactly the distinct modes on their alpha_opt lines).  Where a load that
overruns the motion would take the inlet chamber below p_cav on that line, the single valve's
factor moves off it as far as needed (:func:`cavitation_safe_factor`: the cavitation bound of
section 2.4 for the CVMs; docs/tuning.md item 7).
With the ratios fixed, the quasi-static pressures do not depend on a common
scale of the three openings and the velocity is proportional to it; the scale
is v_ref / v(unit openings), with v from the steady solve
:func:`models.modes.cvm_velocity` at the measured pressures.  The split w
follows the load linearly between F_lo and F_hi (PHSRE: powered at high
load; PLSRR: powered at low load).  Supply set point: the smallest p_s at which
the openings reach the speed within ``margin`` of full opening (bisection on
the steady solve), and at least eq. 8.37 / 8.38 at the predicted pressures.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from models import modes
from models.control.base import MODE_PHSRE, MODE_PLSRE, MODE_PLSRR, Controller, Measurement, finish_sample, follow_up
from models.control.estimation import LoadEstimate, LoadEstimating, LoadFilterParams, load_update, rate_limit
from models.machines import Machine, ParameterError, require_finite, require_range
from models.compiled import entry, jitable
from models.modes.cvm import (PLSRE_OK, phsre_supply_setpoint, plsre_openings, plsre_supply_setpoint,
                              plsrr_supply_setpoint)
from models.modes.steady import (ROOT_TOL, root_bounds, root_side, sg, steady_bracket, steady_flows, steady_guard,
                                  steady_root)

__all__ = ["CVMParams", "PLSREController", "PHSREController", "PLSRRController"]


@dataclass(frozen=True)
class CVMParams(LoadFilterParams):
    """CVM controller parameters.

    margin: 0.9, *assumed*: openings and the set point keep 10 % of full
        opening in reserve (as keq_margin of the discrete controller).
    d_lo, d_hi: PLSRE split band on the regeneration margin p_r - P_a,Des [Pa];
        None = d_hi = min(3 P_min, 0.8 (p_crack - p_cav)), d_lo = d_hi / 4,
        *assumed*: the margin can never exceed p_r - p_cav (K_bt keeps p_a >=
        p_cav), which is only 0.5 MPa with the 0.7 MPa return check of the
        backhoe, so the band must fit below it.
    regen_load: PLSRE only: the highest load for which the return line is raised to keep
        full regeneration [N]; None = derived from the machine
        (models.control.tuning.regen_load: the backhoe crowd's 13.5 kN of 9.3, the switching
        load of chapter 9, so that controllers 2, 3 and 4 regenerate over the same load
        range; else 0.19 of LSRE's force capability).
    F_lo, F_hi: PHSRE/PLSRR split band on the load [N]; None = *assumed*:
        PHSRE 0.2 and 0.5 of HSRE's largest force p_max (A_a - A_b) (eq. 4.65),
        where the regeneration valve still sees P_min; PLSRR: the load LSRR
        needs to move at all, (R - 1) A_b p_crack, and twice that.  Where the
        regenerating valve could not keep P_min in its direction the split is
        raised to the powered special case (w = 1).
    """

    margin: float = 0.9
    d_lo: float | None = None
    d_hi: float | None = None
    F_lo: float | None = None
    F_hi: float | None = None
    regen_load: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        require_range("margin", self.margin, 0.05, 1.0)
        if self.regen_load is not None:
            require_finite("regen_load", self.regen_load)
        for n in ("d_lo", "d_hi", "F_lo", "F_hi"):
            if getattr(self, n) is not None:
                require_finite(n, getattr(self, n))
        if self.d_lo is not None and self.d_hi is not None and not self.d_hi > self.d_lo:
            raise ParameterError(f"d_hi must be > d_lo, got d_lo={self.d_lo!r}, d_hi={self.d_hi!r}")
        if self.F_lo is not None and self.F_hi is not None and not self.F_hi > self.F_lo:
            raise ParameterError(f"F_hi must be > F_lo, got F_lo={self.F_lo!r}, F_hi={self.F_hi!r}")


class _CVMBase(LoadEstimating, Controller):
    params_class = CVMParams
    _n_extra = 1 + LoadEstimate.n_state
    cvm_mode = MODE_PLSRE
    direction = 1

    def _reset_extra(self) -> None:
        if not hasattr(self, "_est"):
            self._est = self._new_estimate()
        self._est.reset()
        self.w = 0.0

    def _extra_state(self):
        return (self.w,) + self._est.get_state()

    def _set_extra_state(self, s):
        self.w = float(s[0])
        self._est.set_state(s[1:])

    def _select(self, meas: Measurement, v_target: float) -> None:
        pass  # the conditioned load estimates (models.control.discrete) are the kernel's first step

    def _v_upper(self) -> float:
        return 4.0 * self.q_max / (self.A_a - self.A_b)

    def _bind_sample(self, kernel) -> None:
        """Bind the sample kernel (``kernel(b, inv, c, lc, est, meas, v_target, w, p_s_last,
        p_r_last, mode_last, dt)``) for this controller's records."""
        self._bind("_sample_kernel", kernel, self._bc, self._inv_tables[0], self._c, self._est.constants,
                   self._est.s, Measurement(*(0.0,) * 7), 0.0, 0.0, 0.0, 0.0, 0, 0.0)

    def _output(self, meas: Measurement, v_target: float, dt: float):
        """The sample, compiled (``self._sample_kernel``: the conditioned load estimates
        (:func:`models.control.estimation.load_update`), the capability search, the valve control,
        the follow-up and :func:`finish_sample` in one kernel)."""
        est, prev = self._est, self._out
        r = self._sample_kernel(self._bc, self._inv, self._c, est.constants, est.s, meas, v_target, self.w,
                                prev.p_s_cmd, prev.p_r_cmd, prev.mode, dt)
        self._v_ref, self.w, est.s = r[11], r[12], r[13]
        return self._held(r, self.cvm_mode, r[11])


# ----------------------------------------------------------------------- PLSRE
class PLSREConstants(NamedTuple):
    """What the compiled PLSRE valve control reads of its controller (SI units)."""

    A_a: float
    A_b: float
    R: float  #: area ratio, as the machine states it
    P_min: float
    p_cav: float
    p_crack: float
    p_r_max: float
    p_standby: float
    p_max: float
    q_max: float
    d_lo: float
    d_hi: float
    regen_load: float
    makeup_margin: float
    Kmax_sa: float  #: margin x K_max
    Kmax_at: float
    Kmax_bt: float
    K_max_sa: float  #: the valves' K_max
    K_max_at: float
    v_upper: float  #: upper end of the capability search
    p_r_rate: float  #: slew limit of the return request [Pa/s]


@jitable
def plsre_outlet(c, v, F, p_r):
    """K_bt for minimum outlet throttling and the desired (p_b, p_a), eq. 8.26-8.27."""
    K_bt = c.Kmax_bt
    p_b_min = c.R * c.p_cav - F / c.A_b
    if p_b_min > p_r:
        K_bt = min(K_bt, c.A_b * v / math.sqrt(p_b_min - p_r))
    p_b = p_r + (c.A_b * v / K_bt) ** 2
    p_a = (F / c.A_b + p_b) / c.R
    return K_bt, p_b, p_a


@jitable
def plsre_split_of_margin(c, d):
    return min(max((c.d_hi - d) / (c.d_hi - c.d_lo), 0.0), 1.0)


@jitable
def plsre_return_plan(c, v, F):
    """(planned return pressure p_r,plan, scheduled split w) for speed v and load F (module
    docstring); the request is p_r,plan while w < 1, else p_crack."""
    dp_bt = (c.A_b * v / c.Kmax_bt) ** 2
    F_c = min(F, c.regen_load)
    p_r = (c.R * c.d_hi + F_c / c.A_b + dp_bt) / (c.R - 1.0)
    # floor: p_crack + makeup_margin, so that the reducing valve feeds the makeup
    # while K_at regenerates (discrete.DiscreteController.p_r_floor)
    p_r = min(max(p_r, c.p_crack + c.makeup_margin), c.p_r_max)
    p_a = plsre_outlet(c, v, F, p_r)[2]
    return p_r, plsre_split_of_margin(c, p_r - p_a)


@jitable
def plsre_plan(c, v, F, p_s, p_r, w_min):
    """Openings, set point, split w and predicted pressures for speed v > 0 at supply p_s and
    return p_r, split at least ``w_min``: ``(feasible, K_sa, K_at, K_bt, p_s_cmd, w, p_a, p_b)``,
    feasible False (and zeros) when infeasible at this p_s."""
    K_bt, p_b, p_a = plsre_outlet(c, v, F, p_r)
    d = p_r - p_a
    w = max(plsre_split_of_margin(c, d), w_min)
    q_a = c.A_a * v
    if d > 0.0:  # regeneration valve capacity
        w = max(w, 1.0 - c.Kmax_at * math.sqrt(d) / q_a)
    else:
        w = 1.0
    if w < 1.0e-9:  # rounding of d ~ d_hi: pure LSRE, K_sa really closed
        w = 0.0
    if w > 0.0 and not p_s > p_a:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if w <= 0.0:
        gamma = 0.0
    elif w >= 1.0:
        gamma = 1.0e9  # the PE limit of eq. 8.34 (K_at -> 0)
    else:
        gamma = (w / sg(p_s - p_a)) / ((1.0 - w) / sg(p_r - p_a))
    code, K_sa, K_at, _, _, _, _, _, _ = plsre_openings(v, gamma, K_bt, F, c.A_a, c.A_b, max(p_s, p_r), p_r)
    if code != PLSRE_OK:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if w >= 1.0:
        K_at = 0.0
    if K_sa > c.K_max_sa or K_at > c.K_max_at:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if w <= 0.0:
        ps_cmd = c.p_standby
    else:
        q_sa = w * q_a
        ps_cmd = p_a + max(c.P_min, (q_sa / c.Kmax_sa) ** 2)
        if w < 1.0:  # eq. 8.39 balances three valves' drops; at w = 1 K_at is closed (PE)
            ps_cmd = max(plsre_supply_setpoint(p_a, p_b, p_r, c.R, c.P_min), ps_cmd)
    return True, K_sa, K_at, K_bt, ps_cmd, w, p_a, p_b


@jitable
def plsre_pump_flow(c, v, w):
    """Pump delivery for speed v and split w: K_sa's share w A_a v plus the makeup the return
    line needs when K_at draws more than K_bt returns."""
    return w * c.A_a * v + max(0.0, (1.0 - w) * c.A_a * v - c.A_b * v)


@jitable
def _plsre_feasible(c, v, F):
    if v <= 0.0:
        return True
    p_r, w_s = plsre_return_plan(c, v, F)
    ok, _, _, _, ps_cmd, w, _, _ = plsre_plan(c, v, F, c.p_max, p_r if w_s < 1.0 else c.p_crack, w_s)
    if not ok:
        return False
    return (max(ps_cmd, (p_r + c.P_min) if w < 1.0 else 0.0) <= c.p_max
            and plsre_pump_flow(c, v, w) <= c.q_max)


@jitable
def _plsre_capability(c, F):
    """Largest feasible speed (bisection; feasibility is monotone in v: True below, False above)."""
    hi = c.v_upper
    if _plsre_feasible(c, hi, F):
        return hi
    lo = 0.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if _plsre_feasible(c, mid, F):
            lo = mid
        else:
            hi = mid
    return lo


@jitable
def _plsre_compute(c, F, F_open, p_s, p_r, v_ref):
    """PLSRE valve control of a sample with v_ref > 0: ``(feasible, K_sa, K_at, K_bt, p_s_cmd,
    w, p_r_request)``; the openings with the ramp-tracking estimate F_open, the return plan with
    the filtered one F; infeasible (supply not yet high enough): the set point the plan needs at
    p_max (p_max if none)."""
    p_r_plan, w_s = plsre_return_plan(c, v_ref, F)
    p_r_req = p_r_plan if w_s < 1.0 else c.p_crack
    ok, K_sa, K_at, K_bt, ps_cmd, w, _, _ = plsre_plan(c, v_ref, F_open, p_s, p_r, w_s)
    if not ok:
        ok_max, _, _, _, ps_max, _, _, _ = plsre_plan(c, v_ref, F, c.p_max, p_r, w_s)
        return False, 0.0, 0.0, 0.0, (ps_max if ok_max else c.p_max), 0.0, p_r_req
    return True, K_sa, K_at, K_bt, ps_cmd, w, p_r_req


def _plsre_sample(b, inv, c, lc, est, meas, v_target, w, p_s_last, p_r_last, mode_last, dt):
    """A PLSRE sample under a motion command (the steps of
    :meth:`models.control.base.Controller._output` in one kernel): the load estimate ``est``
    (:func:`models.control.estimation.load_update`); the capability saturates the
    rate-limited command v_target; with v_ref > 0 the valve control at the supply the openings
    are sized for (the measured one, or the last request while the pump has not reached it:
    "Pressure lag", docs/discrete_controller.md); if infeasible (supply not yet high enough) the
    load is held (valves closed) and the request is the pressure the plan needs at p_max; the
    follow-up on the head chamber's inlets (K_sa from the supply, K_at regenerating);
    :func:`finish_sample`.  Returns finish_sample's tuple, v_ref, the split w and the estimate's
    state (with the slew-limited return request)."""
    est = load_update(lc, est, meas, dt)
    F, _, F_open, _, p_r_held, _, _ = est
    p_a, p_b, p_s, p_r, x, v = meas.p_a, meas.p_b, meas.p_s, meas.p_r, meas.x, meas.v
    v_ref = min(max(v_target, 0.0), _plsre_capability(c, F))
    K_sa = K_sb = K_at = K_bt = 0.0
    if v_ref <= 0.0:
        w = 0.0
        ps_cmd = c.p_standby
        p_r_cmd = rate_limit(p_r_held, c.p_crack, dt, c.p_r_rate)
    else:
        ok, K_sa_, K_at_, K_bt_, ps_cmd, w_, p_r_req = _plsre_compute(c, F, F_open, max(p_s, p_s_last), p_r, v_ref)
        p_r_cmd = rate_limit(p_r_held, p_r_req, dt, c.p_r_rate)
        if ok:
            w = w_
            K_sa, K_sb, K_at, K_bt = follow_up(b, 1.0, F, K_sa_, 0.0, K_at_, K_bt_, True, False, True, False, p_a, p_b,
                                               x, v, v_ref)
    r = finish_sample(b, inv, K_sa, K_sb, K_at, K_bt, ps_cmd, p_r_cmd, MODE_PLSRE, v_ref, v, x, p_s_last, p_r_last,
                      mode_last, dt)
    return r + (v_ref, w, est[:4] + (p_r_cmd,) + est[5:])


plsre_capability = entry(_plsre_capability)  #: compiled (or plain, see models.compiled)
plsre_compute = entry(_plsre_compute)
plsre_sample = entry(_plsre_sample)


class PLSREController(_CVMBase):
    """PLSRE CVM with the section 8.6 valve control (module docstring); runs compiled
    (:func:`plsre_sample`)."""

    cvm_mode = MODE_PLSRE

    def __init__(self, machine: Machine, params: CVMParams | None = None, log=None) -> None:
        super().__init__(machine, params, log)
        p = self.params
        room = machine.return_line.p_crack - machine.control.p_cav  # largest p_r - p_a
        d_hi = min(3.0 * self.P_min, 0.8 * room) if room > 0.0 else 3.0 * self.P_min
        self.d_hi = d_hi if p.d_hi is None else p.d_hi
        self.d_lo = 0.25 * self.d_hi if p.d_lo is None else p.d_lo
        if not self.d_hi > self.d_lo:
            raise ParameterError(f"d_hi must be > d_lo, got d_lo={self.d_lo!r}, d_hi={self.d_hi!r}")
        vs = machine.valves
        self.Kmax_sa, self.Kmax_at, self.Kmax_bt = (p.margin * vs.sa.K_max, p.margin * vs.at.K_max,
                                                    p.margin * vs.bt.K_max)
        self.p_cav = machine.control.p_cav
        self._c = PLSREConstants(*(float(x) for x in (
            self.A_a, self.A_b, self.R, self.P_min, self.p_cav, self.p_crack, self.p_r_max, self.p_standby,
            self.p_max, self.q_max, self.d_lo, self.d_hi, p.regen_load, p.makeup_margin, self.Kmax_sa,
            self.Kmax_at, self.Kmax_bt, vs.sa.K_max, vs.at.K_max, self._v_upper(), p.p_r_rate)))
        self._bind_sample(plsre_sample)

    def return_plan(self, v: float, F: float) -> tuple[float, float]:
        """(planned return pressure, scheduled split) for speed v and load F (:func:`plsre_return_plan`)."""
        return plsre_return_plan(self._c, float(v), float(F))

    def return_request(self, v: float, F: float) -> float:
        p_r, w = self.return_plan(v, F)
        return p_r if w < 1.0 else self.p_crack

    def plan(self, v: float, F: float, p_s: float, p_r: float, w_min: float = 0.0):
        """Openings (K_sa, K_at, K_bt), set point, split w and predicted (p_a, p_b) for
        speed v > 0 at supply p_s and return p_r, split at least ``w_min``; None when
        infeasible at this p_s (:func:`plsre_plan`)."""
        ok, K_sa, K_at, K_bt, ps_cmd, w, p_a, p_b = plsre_plan(self._c, float(v), float(F), float(p_s),
                                                               float(p_r), float(w_min))
        return ((K_sa, K_at, K_bt), ps_cmd, w, p_a, p_b) if ok else None

    def pump_flow(self, v: float, w: float) -> float:
        return plsre_pump_flow(self._c, float(v), float(w))


# -------------------------------------------------------------- PHSRE / PLSRR
class ScaledCVMConstants(NamedTuple):
    """What the compiled PHSRE/PLSRR search reads of its controller (SI units)."""

    A_a: float
    A_b: float
    R: float  #: area ratio, as the machine states it
    P_min: float
    p_standby: float
    p_max: float
    q_max: float
    direction: float  #: +1: PHSRE (extension), -1: PLSRR (retraction)
    phsre: bool
    a_opt: float  #: the single valve's alpha_opt line (eq. 8.4/8.8)
    F_lo: float
    F_hi: float
    Kmax: tuple  #: margin x K_max of (sa, sb, at, bt)
    p_cav: float  #: the chambers' cavitation guard (eq. 2.32)


@jitable
def scaled_unit_openings_a(c, w, a):
    """Unit openings (K_sa, K_sb, K_at, K_bt) of split w with the single valve's factor a: PHSRE
    K_bt = w, K_sb = 1 - w, K_sa = a sqrt(K_sb^2 + K_bt^2); PLSRR K_sb = w, K_bt = 1 - w, K_at
    likewise."""
    if c.phsre:
        K_sb, K_bt = 1.0 - w, w
        return (a * math.hypot(K_sb, K_bt), K_sb, 0.0, K_bt)
    K_sb, K_bt = w, 1.0 - w
    return (0.0, K_sb, a * math.hypot(K_sb, K_bt), K_bt)


@jitable
def scaled_unit_openings(c, w):
    """Unit openings of split w (module docstring) with the single valve on the alpha_opt line."""
    return scaled_unit_openings_a(c, w, c.a_opt)


@jitable
def _inlet_ok(c, w, a, F, p_s, p_r):
    """The quasi-static inlet chamber (PHSRE: head, PLSRR: rod) stays at or above p_cav."""
    found, _, p_a, p_b, _, _ = _steady_scaled(c, scaled_unit_openings_a(c, w, a), 1.0, F, max(p_s, p_r), p_r)
    return (not found) or (p_a if c.phsre else p_b) >= c.p_cav


@jitable
def _inlet_pressure_ok(c, R, f, pa):
    """The test of :func:`_inlet_ok` at head pressure pa (p_b = R pa - f as steady_root computes
    it); it does not decrease with pa."""
    return (pa if c.phsre else R * pa - f) >= c.p_cav


@jitable
def _monotone_threshold(x0):
    """Points just below and above x0 (1e-14 relative: beyond the rounding of a threshold computed
    to a few ulps) between which a monotone test that switches at x0 switches."""
    d = 1e-14 * max(1.0, abs(x0))
    return x0 - d, x0 + d


@jitable
def _inlet_decision(c, w, a, F, p_s, p_r):
    """:func:`_inlet_ok` without the steady solve wherever one or two evaluations of the mismatch
    decide it (:func:`models.modes.steady.root_side`): the inlet pressure is monotone in the head
    pressure, so only an operating point within the solver's tolerance of the cavitation
    threshold needs the solve.  The same answer, bit for bit."""
    K4 = scaled_unit_openings_a(c, w, a)  # at scale 1 (exact)
    ps = max(p_s, p_r)
    if not steady_guard(K4[0], K4[1], K4[2], K4[3], F, ps, p_r):
        return True
    R = c.A_a / c.A_b
    f = F / c.A_b
    x_lo, x_hi = _monotone_threshold(c.p_cav if c.phsre else (c.p_cav + f) / R)
    if _inlet_pressure_ok(c, R, f, x_hi) and not _inlet_pressure_ok(c, R, f, x_lo):
        side = root_side(K4[0], K4[1], K4[2], K4[3], R, f, c.A_a, c.A_b, ps, p_r, x_lo, x_hi)
        if side != 0:
            return side > 0
    return _inlet_ok(c, w, a, F, p_s, p_r)


@jitable
def cavitation_safe_factor(c, w, F, p_s, p_r):
    """The single valve's factor: alpha_opt where the inlet chamber stays above p_cav, else the
    factor nearest to it that keeps it there (the anti-cavitation ratio of chapter 3 / the
    cavitation bound of section 2.4 applied to the CVM's ratio; the chamber pressures of the
    quasi-static solution depend on the ratios only): PHSRE opens its inlet K_sa more (a > alpha_opt),
    PLSRR closes its outlet K_at further (a < alpha_opt); within a factor 100 of alpha_opt."""
    bad = c.a_opt
    if _inlet_decision(c, w, bad, F, p_s, p_r):
        return bad
    safe = 100.0 * bad if c.phsre else 0.01 * bad  # the end of the range on the safe side
    if not _inlet_decision(c, w, safe, F, p_s, p_r):
        return safe
    for _ in range(30):  # geometric bisection between the unsafe alpha_opt and the safe end
        mid = math.sqrt(bad * safe)
        if _inlet_decision(c, w, mid, F, p_s, p_r):
            safe = mid
        else:
            bad = mid
    return safe


@jitable
def _scale_max(c, K4u):
    """Largest common scale of the unit openings within margin x K_max."""
    s = math.inf
    for i in range(4):
        if K4u[i] > 0.0:
            r = c.Kmax[i] / K4u[i]
            if r < s:
                s = r
    return s


@jitable
def _steady_scaled(c, K4u, s, F, p_s, p_r):
    """steady_root of the openings s x K4u: (found, v, p_a, p_b, Q_s, Q_r)."""
    return steady_root(s * K4u[0], s * K4u[1], s * K4u[2], s * K4u[3], F, c.A_a, c.A_b, p_s, p_r)


@jitable
def _v_of(c, st):
    """(speed in the mode's direction, pump flow per unit speed, found, p_b) of a steady solve
    ``st`` (the tuple of steady_root)."""
    found, v, _, p_b, Q_s, _ = st
    if not found:
        return 0.0, math.inf, False, 0.0
    v = c.direction * v
    if v > 0.0:
        return v, Q_s / v, True, p_b
    return 0.0, math.inf, True, p_b


@jitable
def _v_at(c, K4u, F, p_s, p_r):
    """(speed in the mode's direction at full scale, pump flow per unit speed, found, p_b)."""
    return _v_of(c, _steady_scaled(c, K4u, _scale_max(c, K4u), F, p_s, p_r))


@jitable
def _regen_ok(c, K4u, p_b, p_s):
    """PHSRE: K_sb regenerates b -> supply only while p_b > p_s: keep P_min across it."""
    if c.phsre:
        return K4u[1] == 0.0 or p_b - p_s >= c.P_min
    return True


@jitable
def _setpoint_ok_of(c, K4u, v, p_s, st):
    """The openings at full scale reach speed v at supply p_s (and keep the regeneration valve's
    P_min), from their steady solve ``st`` at p_s."""
    vv, _, found, p_b = _v_of(c, st)
    if vv < v:
        return False
    return found and _regen_ok(c, K4u, p_b, p_s)


@jitable
def _setpoint_ok(c, K4u, v, F, p_s, p_r):
    return _setpoint_ok_of(c, K4u, v, p_s, _steady_scaled(c, K4u, _scale_max(c, K4u), F, p_s, p_r))


@jitable
def _setpoint_decided(c, K4u, v, p_s, R, f, P1, a1, b1, P2, a2, b2):
    """:func:`_setpoint_ok` where the steady solve's head pressure is known to lie in (P1, P2)
    and (a1, b1), (a2, b2) are :func:`models.modes.steady.steady_flows` at P1 and P2: 1 True, 0
    False, -1 not decided by these bounds.  The solve's speed is the mean of a and b at its root,
    a falls and b rises with the head pressure (as computed), so its speed lies between
    (a2 + b1)/2 and (a1 + b2)/2, its p_b between R P1 - f and R P2 - f."""
    v_lo, v_hi = 0.5 * (a2 + b1), 0.5 * (a1 + b2)
    if c.direction > 0.0:
        d_lo, d_hi = c.direction * v_lo, c.direction * v_hi
    else:
        d_lo, d_hi = c.direction * v_hi, c.direction * v_lo
    if (d_hi if d_hi > 0.0 else 0.0) < v:
        return 0
    if not (d_lo if d_lo > 0.0 else 0.0) >= v:
        return -1
    if not c.phsre or K4u[1] == 0.0:
        return 1
    if (R * P1 - f) - p_s >= c.P_min:
        return 1
    if not (R * P2 - f) - p_s >= c.P_min:
        return 0
    return -1


@jitable
def _secant(q1, h1, q2, h2):
    """The secant root of h between q1 (h1 > 0) and q2 (h2 < 0)."""
    x = q2 - h2 * (q2 - q1) / (h2 - h1)
    return x if q1 < x < q2 else 0.5 * (q1 + q2)


@jitable
def _pump_decided(c, K_sa, K_sb, v, p_s, R, f, P1, a1, b1, P2, a2, b2):
    """Whether the pump flow at supply p_s limits the capability speed v (the last step of
    :func:`_scaled_capability`: v = min(v, q_max / (Q_s / v_s)) with Q_s and v_s of the steady
    solve at p_s), with the solve's head pressure known to lie in (P1, P2) and the parts
    (a1, b1), (a2, b2) at P1, P2 (:func:`_setpoint_decided`): 1 certainly not (v unchanged), 0
    certainly or possibly limiting by more than the bounds' width (the solve gives the value), -1
    not decided.  Q_s falls with the head pressure (as computed)."""
    v_lo, v_hi = 0.5 * (a2 + b1), 0.5 * (a1 + b2)
    if c.direction > 0.0:
        d_lo, d_hi = c.direction * v_lo, c.direction * v_hi
    else:
        d_lo, d_hi = c.direction * v_hi, c.direction * v_lo
    if d_hi <= 0.0:
        return 1  # no speed in the mode's direction: no flow per speed
    if not d_lo > 0.0:
        return -1
    Q_hi = K_sa * sg(p_s - P1) + K_sb * sg(p_s - (R * P1 - f))
    Q_lo = K_sa * sg(p_s - P2) + K_sb * sg(p_s - (R * P2 - f))
    if Q_hi <= 0.0:
        return 1  # no pump flow per speed
    if not Q_lo > 0.0:
        return -1
    if c.q_max / (Q_hi / d_lo) >= v:
        return 1
    if c.q_max / (Q_lo / d_hi) < v:
        return 0
    return -1


@jitable
def _speed_decided(c, v, a1, b1, a2, b2):
    """Whether the speed in the mode's direction (0 if negative) of the steady solve reaches v > 0,
    with the bounds of :func:`_setpoint_decided`: 1 certainly, 0 certainly not, -1 not decided."""
    v_lo, v_hi = 0.5 * (a2 + b1), 0.5 * (a1 + b2)
    if c.direction > 0.0:
        d_lo, d_hi = c.direction * v_lo, c.direction * v_hi
    else:
        d_lo, d_hi = c.direction * v_hi, c.direction * v_lo
    if d_lo >= v:
        return 1
    if d_hi < v:
        return 0
    return -1


#: what :func:`_certify` decides: :func:`_setpoint_decided`, :func:`_pump_decided`,
#: :func:`_speed_decided`
_SETPOINT_OK, _PUMP_FREE, _SPEED_AT_LEAST = 0, 1, 2


@jitable
def _certify(kind, c, K4u, K_sa, K_sb, K_at, K_bt, v, F, p_s, p_r, L, U, pred, delta):
    """A decision on the steady solve of the openings K at supply p_s from bounds instead of the
    solve wherever they decide it (``kind``: :func:`_setpoint_decided` or :func:`_pump_decided`;
    the same answers the solve would give, bit for bit).

    ``L`` < ``U`` are certificates of the solve's head pressure at p_s (h(L) > 0 > h(U),
    :func:`models.modes.steady.root_bounds`), ``pred`` a prediction of it and ``delta`` its
    expected error.  The points pred -/+ delta (within [L, U]) are tested as certificates; where
    they are, the parts at their :func:`root_bounds` bound the solve's speed and pressures;
    undecided, the bracket shrinks around its secant root; a prediction that misses widens.  Four
    evaluations of the mismatch where the prediction holds.  Returns ``(d, L, U, root estimate)``
    with d 1 or 0 (decided; for _pump_decided 0 means: solve) or -1 (within the solve's own
    tolerance of the decision's threshold: solve) and L, U the certificates found.  The caller
    checks :func:`models.modes.steady.steady_guard` first.  (``kind`` _SPEED_AT_LEAST: whether the
    speed reaches v, :func:`_speed_decided`.)"""
    A_a, A_b = c.A_a, c.A_b
    R = A_a / A_b
    f = F / A_b
    r = pred
    for _ in range(16):
        q1 = max(pred - delta, L)
        q2 = min(pred + delta, U)
        if not q1 < q2:
            q1, q2 = L, U
        a1, b1 = steady_flows(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, q1)
        a2, b2 = steady_flows(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, q2)
        h1, h2 = a1 - b1, a2 - b2
        if h1 > 0.0 and h2 < 0.0:
            L, U = q1, q2
            r = _secant(q1, h1, q2, h2)
            P1, P2 = root_bounds(q1, q2)
            c1, d1 = steady_flows(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, P1)
            c2, d2 = steady_flows(K_sa, K_sb, K_at, K_bt, R, f, A_a, A_b, p_s, p_r, P2)
            if kind == _SETPOINT_OK:
                d = _setpoint_decided(c, K4u, v, p_s, R, f, P1, c1, d1, P2, c2, d2)
            elif kind == _PUMP_FREE:
                d = _pump_decided(c, K_sa, K_sb, v, p_s, R, f, P1, c1, d1, P2, c2, d2)
            else:
                d = _speed_decided(c, v, c1, d1, c2, d2)
            if d >= 0:
                return d, L, U, r
            if U - L <= 4.0 * ROOT_TOL * max(1.0, abs(L), abs(U)):
                break
            pred = r
            delta = max((U - L) / 256.0, 2.0 * ROOT_TOL * max(1.0, abs(r)))
        else:
            if h1 > 0.0:
                L = q1
            elif h1 < 0.0:
                U = min(U, q1)
            if h2 < 0.0:
                U = min(U, q2)
            elif h2 > 0.0:
                L = max(L, q2)
            delta *= 16.0
    return -1, L, U, r


@jitable
def _setpoint_decision(c, K4u, K_sa, K_sb, K_at, K_bt, v, F, p_s, p_r, L, U, pred, delta):
    """:func:`_setpoint_ok` at supply p_s (openings K = full scale x K4u) by :func:`_certify`,
    with the steady solve only where the bounds cannot decide: ``(ok, L, U, root estimate)``."""
    if not steady_guard(K_sa, K_sb, K_at, K_bt, F, p_s, p_r):
        return False, L, U, pred
    d, L, U, r = _certify(_SETPOINT_OK, c, K4u, K_sa, K_sb, K_at, K_bt, v, F, p_s, p_r, L, U, pred, delta)
    if d < 0:
        return _setpoint_ok(c, K4u, v, F, p_s, p_r), L, U, r
    return d == 1, L, U, r


@jitable
def _setpoint_search(c, K4u, v, F, p_r, st_hi, have_hi):
    """:func:`scaled_setpoint` given ``st_hi``, the steady solve of the openings at full scale at
    p_max (``have_hi``; else the first decision is certified too): ``(p_s set point, bisection
    result ps, the steady solve at ps, the head pressure estimate at p_max)``.

    The bisection on p_s is the one of the set point as written, decision for decision
    (:func:`_setpoint_decision`: the same answers, bit for bit).  Certificates carry over between
    its points: the mismatch h does not decrease with p_s, so a lower certificate at lo holds at
    every p_s >= lo, an upper one at hi at every p_s <= hi; the head pressure at the midpoint is
    predicted from those at the ends (their mean)."""
    lo, hi = max(c.p_standby, p_r), c.p_max
    s = _scale_max(c, K4u)
    K_sa, K_sb, K_at, K_bt = s * K4u[0], s * K4u[1], s * K4u[2], s * K4u[3]
    R = c.A_a / c.A_b
    f = F / c.A_b
    st = st_hi
    L0, U, _ = steady_bracket(R, f, hi, p_r)  # U: an upper certificate at hi, so at every p_s <= hi
    if have_hi:
        ok_hi, r_hi = _setpoint_ok_of(c, K4u, v, hi, st_hi), st_hi[2]
    else:
        ok_hi, _, U, r_hi = _setpoint_decision(c, K4u, K_sa, K_sb, K_at, K_bt, v, F, hi, p_r, L0, U,
                                               0.5 * (L0 + U), 0.25 * (U - L0))
    r_top = r_hi
    if not ok_hi:
        ps = hi
        if not have_hi:
            st = _steady_scaled(c, K4u, s, F, ps, p_r)
    else:
        L0, U0, _ = steady_bracket(R, f, lo, p_r)
        ok_lo, L, _, r_lo = _setpoint_decision(c, K4u, K_sa, K_sb, K_at, K_bt, v, F, lo, p_r, L0, min(U0, U),
                                               0.5 * (L0 + U0), 0.25 * (U0 - L0))
        if ok_lo:
            ps = lo
        else:
            delta = 0.25 * abs(r_hi - r_lo)
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                pred = 0.5 * (r_lo + r_hi)
                ok, L_m, U_m, r = _setpoint_decision(c, K4u, K_sa, K_sb, K_at, K_bt, v, F, mid, p_r, L, U, pred,
                                                     delta)
                delta = max(2.0 * abs(r - pred), 4.0 * ROOT_TOL * max(1.0, abs(r)))
                if ok:
                    hi, U, r_hi = mid, min(U, U_m), r
                else:
                    lo, L, r_lo = mid, max(L, L_m), r
            ps = hi
        st = _steady_scaled(c, K4u, s, F, ps, p_r)
    ps_b = ps
    found, _, p_a, p_b, _, _ = st
    if found:
        # eq. 8.37/8.38 balance the drops of all three valves (w = 0: the regenerative mode);
        # with the regenerating valve closed (w = 1: PE or PR) two remain, and the powered
        # mode's own floor keeps P_min across both, P_eq = (R + 1) P_min (eq. 2.37 in eq. 2.38
        # PE / eq. 2.41 PR); in between the floor moves with the split w (PHSRE: w = K_bt;
        # PLSRR: w = K_sb of the unit openings)
        peq2 = (c.R + 1.0) * c.P_min
        if c.phsre:
            w, floor3 = K4u[3], phsre_supply_setpoint(p_a, p_b, p_r, c.R, c.P_min)
            floor2 = (peq2 + p_r + F / c.A_b) / c.R
        else:
            w, floor3 = K4u[1], plsrr_supply_setpoint(p_a, p_b, p_r, c.R, c.P_min)
            floor2 = peq2 + c.R * p_r - F / c.A_b
        ps = min(max(ps, (1.0 - w) * floor3 + w * floor2), c.p_max)
    return ps, ps_b, st, r_top


@jitable
def scaled_setpoint(c, K4u, v, F, p_r):
    """Smallest p_s giving speed v within the opening margin (and the regeneration valve's P_min
    while it is open), by bisection on the steady solve; at least eq. 8.37/8.38 while the
    regenerating valve (PHSRE K_sb, PLSRR K_bt) is open (:func:`_setpoint_search`)."""
    st_hi = _steady_scaled(c, K4u, _scale_max(c, K4u), F, c.p_max, p_r)
    return _setpoint_search(c, K4u, v, F, p_r, st_hi, True)[0]


@jitable
def _p_b_above(c, K4, s, F, ps, p_r, thr, strict):
    """The steady solve of the openings s x K4 at (ps, p_r) gives p_b > thr (``strict``) or
    p_b - ps >= thr (not strict; p_b as steady_root computes it); False where it has no operating
    point.  Without the solve wherever one or two evaluations of the mismatch decide it
    (:func:`models.modes.steady.root_side`: p_b rises with the head pressure)."""
    K_sa, K_sb, K_at, K_bt = s * K4[0], s * K4[1], s * K4[2], s * K4[3]
    if not steady_guard(K_sa, K_sb, K_at, K_bt, F, ps, p_r):
        return False
    R = c.A_a / c.A_b
    f = F / c.A_b
    x_lo, x_hi = _monotone_threshold(((thr if strict else ps + thr) + f) / R)
    if strict:
        bracketed = R * x_hi - f > thr and not R * x_lo - f > thr
    else:
        bracketed = (R * x_hi - f) - ps >= thr and not (R * x_lo - f) - ps >= thr
    if bracketed:
        side = root_side(K_sa, K_sb, K_at, K_bt, R, f, c.A_a, c.A_b, ps, p_r, x_lo, x_hi)
        if side != 0:
            return side > 0
    found, _, _, p_b, _, _ = steady_root(K_sa, K_sb, K_at, K_bt, F, c.A_a, c.A_b, ps, p_r)
    return found and (p_b > thr if strict else p_b - ps >= thr)


@jitable
def scaled_split(c, F, p_s, p_r, measured):
    """Split w of load F: the linear load schedule over [F_lo, F_hi], then (with ``measured``
    pressures p_s, p_r) raised to 1, the powered special case, where the regenerating valve could
    not work: PHSRE if even p_max cannot keep P_min across K_sb (p_b - p_s >= P_min, else it would
    feed b from the supply); PLSRR if the blend's steady solve at the measured pressures puts p_b
    above p_r - P_min (K_bt would drain the rod chamber instead of regenerating into it).  The
    test on p_b needs the solve only near its threshold (:func:`_p_b_above`)."""
    if c.phsre:
        w = min(max((F - c.F_lo) / (c.F_hi - c.F_lo), 0.0), 1.0)
        if w < 1.0 and measured:
            K4u = scaled_unit_openings(c, w)  # K_sb = 1 - w > 0: _regen_ok is the test on p_b
            if not _p_b_above(c, K4u, _scale_max(c, K4u), F, max(c.p_max, p_r), p_r, c.P_min, False):
                w = 1.0
        return w
    w = min(max((c.F_hi - F) / (c.F_hi - c.F_lo), 0.0), 1.0)
    if w < 1.0 and measured:
        K4 = scaled_unit_openings(c, w)
        ps = max(p_s, p_r)
        if not steady_guard(K4[0], K4[1], K4[2], K4[3], F, ps, p_r) or _p_b_above(c, K4, 1.0, F, ps, p_r,
                                                                                 p_r - c.P_min, True):
            w = 1.0
    return w


@jitable
def _capability_search(c, F, p_s, p_r, v_target, clip):
    """:func:`scaled_capability`; with ``clip`` the speed returned is min(v, |v_target|) (all a
    sample needs to saturate v_target), which saves the steady solve at p_max wherever the
    openings certainly reach |v_target| there (:func:`_speed_decided`), and the solve at the set
    point wherever the pump flow certainly does not limit that speed."""
    w = scaled_split(c, F, p_s, p_r, True)
    a = cavitation_safe_factor(c, w, F, p_s, p_r)
    K4u = scaled_unit_openings_a(c, w, a)
    s = _scale_max(c, K4u)
    K_sa, K_sb, K_at, K_bt = s * K4u[0], s * K4u[1], s * K4u[2], s * K4u[3]
    p_top = max(c.p_max, p_r)
    v_t = abs(v_target)
    reached = False
    if clip and steady_guard(K_sa, K_sb, K_at, K_bt, F, p_top, p_r):
        if v_t > 0.0:
            L, U, _ = steady_bracket(c.A_a / c.A_b, F / c.A_b, p_top, p_r)
            reached = _certify(_SPEED_AT_LEAST, c, K4u, K_sa, K_sb, K_at, K_bt, v_t, F, p_top, p_r, L, U,
                               0.5 * (L + U), 0.25 * (U - L))[0] == 1
        else:
            reached = True
    if reached:  # min(v, |v_target|) = |v_target|
        v = v_t
        st_hi = (False, 0.0, 0.0, 0.0, 0.0, 0.0)
        have_hi = False
    else:
        st_top = _steady_scaled(c, K4u, s, F, p_top, p_r)
        v = _v_of(c, st_top)[0]
        st_hi = st_top if p_top == c.p_max else _steady_scaled(c, K4u, s, F, c.p_max, p_r)
        have_hi = True
    v_sp = min(v, v_t)
    if clip:
        v = v_sp
    ps_sp, ps_b, st_b, pa_hi = _setpoint_search(c, K4u, v_sp, F, p_r, st_hi, have_hi)
    if ps_sp == ps_b:
        st_sp = st_b
    else:
        # the pump flow per speed at the set point only matters where it limits v: certified
        # bounds on the solve at ps_sp, its head pressure predicted between ps_b's and p_max's
        d = 0
        if st_b[0] and steady_guard(K_sa, K_sb, K_at, K_bt, F, ps_sp, p_r):
            L, U, _ = steady_bracket(c.A_a / c.A_b, F / c.A_b, ps_sp, p_r)
            pa_b = st_b[2]
            pred = pa_b + (pa_hi - pa_b) * ((ps_sp - ps_b) / (c.p_max - ps_b)) if c.p_max > ps_b else pa_b
            d = _certify(_PUMP_FREE, c, K4u, K_sa, K_sb, K_at, K_bt, v, F, ps_sp, p_r, L, U, pred,
                         0.25 * abs(pa_hi - pa_b) + ROOT_TOL * max(1.0, abs(pred)))[0]
        if d == 1:
            return v, w, a, v_sp, ps_sp
        st_sp = _steady_scaled(c, K4u, s, F, ps_sp, p_r)
    qs_per_v = _v_of(c, st_sp)[1]
    if qs_per_v > 0.0 and math.isfinite(qs_per_v):
        v = min(v, c.q_max / qs_per_v)
    return v, w, a, v_sp, ps_sp


@jitable
def _scaled_capability(c, F, p_s, p_r, v_target):
    """``(v, w, a, v_sp, p_s_sp)``: the largest speed v in the mode's direction (full scale at
    p_max, limited by the pump flow at the set point p_s_sp that speed v_sp would ask for), the
    split w and the single valve's factor a of this sample; :func:`scaled_compute` reuses w, a and
    p_s_sp (same arguments, same result).  A steady solve with the arguments of an earlier one of
    the sample is not repeated (the capability's at p_max is the set point search's first; the
    search's last is the pump flow's where the set point is not raised by the floor of
    eq. 8.37/8.38), and the pump flow per speed at the set point is solved for only where it may
    limit v (:func:`_pump_decided`)."""
    return _capability_search(c, F, p_s, p_r, v_target, False)


@jitable
def _scaled_compute(c, F, F_open, p_a, p_b, p_s, p_r, speed, w, a, v_sp, ps_sp):
    """(K4, p_s_cmd, w) for speed > 0 and this sample's split w: the openings' common scale
    speed / v(unit openings), v from the steady solve at the measured pressures with the
    ramp-tracking load F_open (not at the last request as the discrete controllers' "Pressure
    lag": measured on the family test, that made PHSRE/PLSRR fall short of the command in the
    powered end: pass rate 45 / 20 % against 57 / 48 % on 20 machines); the set point is ps_sp when
    speed == v_sp (the capability's search with the same arguments)."""
    K4u = scaled_unit_openings_a(c, w, a)
    ps_cmd = ps_sp if speed == v_sp else scaled_setpoint(c, K4u, speed, F, p_r)
    found, v, _, _, _, _ = _steady_scaled(c, K4u, 1.0, F_open, max(p_s, p_r), p_r)  # openings' scale
    v_unit = c.direction * v if found else 0.0
    if not v_unit > 0.0:
        # the openings' steady state with the *measured* hydraulic force p_a A_a - p_b A_b
        # (eq. 3.2): does it move the piston in the mode's direction?
        found_m, v_m, _, _, _, _ = _steady_scaled(c, K4u, 1.0, p_a * c.A_a - p_b * c.A_b, max(p_s, p_r), p_r)
        if not (found_m and c.direction * v_m > 0.0):
            return (0.0, 0.0, 0.0, 0.0), ps_cmd, w
        # the estimate says no drive, the measured pressures say the flow goes the mode's way:
        # the continuous limit v_unit -> 0+ (full scale), not closed valves (see
        # docs/discrete_controller.md, "Drive limit")
        s = _scale_max(c, K4u)
    else:
        s = min(speed / v_unit, _scale_max(c, K4u))
    return (s * K4u[0], s * K4u[1], s * K4u[2], s * K4u[3]), ps_cmd, w


def _scaled_sample(b, inv, c, lc, est, meas, v_target, w_last, p_s_last, p_r_last, mode_last, dt):
    """A PHSRE/PLSRR sample under a motion command (the steps of
    :meth:`models.control.base.Controller._output` in one kernel): the load estimate ``est``
    (:func:`models.control.estimation.load_update`); the capability
    (:func:`scaled_capability`) saturates the rate-limited command v_target; with a speed the
    openings of :func:`scaled_compute` with this sample's split and set point, the follow-up on the
    inlet chamber's valves (PHSRE the head's K_sa; PLSRR the rod's K_sb and K_bt); the return
    request is the check's cracking pressure (PHSRE regenerates on the high side; PLSRR into the
    rod chamber, which needs p_r > p_b, and a higher p_r only raises the load LSRR needs (2.5)
    and the supply of eq. 8.38 ((R - 1) p_r term): the minimum is best); :func:`finish_sample`.
    Returns finish_sample's tuple, v_ref, the split w and the estimate's state."""
    est = load_update(lc, est, meas, dt)
    F, F_open = est[0], est[2]
    p_a, p_b, p_s, p_r, x, v = meas.p_a, meas.p_b, meas.p_s, meas.p_r, meas.x, meas.v
    v_cap, w, a, v_sp, ps_sp = _capability_search(c, F, p_s, p_r, v_target, True)  # v_cap <= |v_target|
    v_ref = min(max(v_target, 0.0), v_cap) if c.direction > 0 else min(max(v_target, -v_cap), 0.0)
    speed = abs(v_ref)
    K_sa = K_sb = K_at = K_bt = 0.0
    if speed == 0.0:
        ps_cmd, w = c.p_standby, w_last
    else:
        K4, ps_cmd, w = _scaled_compute(c, F, F_open, p_a, p_b, p_s, p_r, speed, w, a, v_sp, ps_sp)
        K_sa, K_sb, K_at, K_bt = follow_up(b, c.direction, F, K4[0], K4[1], K4[2], K4[3], c.phsre, not c.phsre,
                                           False, not c.phsre, p_a, p_b, x, v, v_ref)
    mode = MODE_PHSRE if c.phsre else MODE_PLSRR
    r = finish_sample(b, inv, K_sa, K_sb, K_at, K_bt, ps_cmd, b.p_crack, mode, v_ref, v, x, p_s_last, p_r_last,
                      mode_last, dt)
    return r + (v_ref, w, est)


scaled_capability = entry(_scaled_capability)  #: compiled (or plain, see models.compiled)
scaled_compute = entry(_scaled_compute)
scaled_sample = entry(_scaled_sample)


class _ScaledCVM(_CVMBase):
    """PHSRE/PLSRR: ratio schedule + exact common scale (module docstring); the sample runs
    compiled (:func:`scaled_sample`)."""

    def __init__(self, machine: Machine, params: CVMParams | None = None, log=None) -> None:
        super().__init__(machine, params, log)
        p = self.params
        lo, hi = self._default_band()
        self.F_lo = lo if p.F_lo is None else p.F_lo
        self.F_hi = hi if p.F_hi is None else p.F_hi
        if not self.F_hi > self.F_lo:
            raise ParameterError(f"F_hi must be > F_lo, got F_lo={self.F_lo!r}, F_hi={self.F_hi!r}")
        self.a_opt = modes.alpha_opt(self.R)
        self._c = ScaledCVMConstants(
            float(self.A_a), float(self.A_b), float(self.R), float(self.P_min), float(self.p_standby),
            float(self.p_max), float(self.q_max), float(self.direction), self.cvm_mode == MODE_PHSRE,
            float(self.a_opt), float(self.F_lo), float(self.F_hi),
            tuple(float(p.margin * k) for k in self.K_max), float(machine.control.p_cav))
        self._bind_sample(scaled_sample)

    def split(self, F: float, meas: Measurement | None = None) -> float:
        """Split w of load F (:func:`scaled_split`); with ``meas`` raised to 1 where the
        regenerating valve could not work at the measured pressures."""
        if meas is None:
            return scaled_split(self._c, float(F), 0.0, 0.0, False)
        return scaled_split(self._c, float(F), float(meas.p_s), float(meas.p_r), True)

    def unit_openings(self, w: float) -> tuple[float, float, float, float]:
        return scaled_unit_openings(self._c, float(w))

    def setpoint(self, K4u, v: float, F: float, p_r: float) -> float:
        """Smallest p_s giving speed v within the opening margin (:func:`scaled_setpoint`)."""
        return scaled_setpoint(self._c, tuple(float(k) for k in K4u), float(v), float(F), float(p_r))


class PHSREController(_ScaledCVM):
    """PHSRE CVM: K_sa + (K_sb, K_bt); w = 0 HSRE, w = 1 PE."""

    cvm_mode = MODE_PHSRE
    direction = 1

    def _default_band(self):
        f = self.machine.pump.p_max * (self.machine.cylinder.A_a - self.machine.cylinder.A_b)
        return 0.2 * f, 0.5 * f


class PLSRRController(_ScaledCVM):
    """PLSRR CVM: K_at + (K_sb, K_bt); w = 0 LSRR, w = 1 PR (retraction, v < 0)."""

    cvm_mode = MODE_PLSRR
    direction = -1

    def _default_band(self):
        cyl = self.machine.cylinder
        f = (cyl.R - 1.0) * cyl.A_b * self.machine.return_line.p_crack
        return f, 2.0 * f
