"""The four controllers of chapter IX (backhoe crowd, extension stroke, 9.3).

1. all PE: :class:`~models.control.discrete.DiscreteController`, fixed PE;
2. LSRE, then an abrupt switch to PE when the load reaches 13.5 kN:
   discrete controller with the load policy (hysteresis band ``load_band``);
3. linear interpolation from LSRE to PE over a load range [F_1, F_2]
   (:class:`InterpolatingController`);
4. the PLSRE CVM (:class:`~models.control.cvm.PLSREController`).

Controller 3 ("transition happens gradually over a range of loads with an
interpolation being done between calculations for both LSRE and PE modes",
9.1): both mode calculations of section 2.4 are done for the same load and
speed, and the wanted openings and the supply set points are blended with
w = clip((F - F_1)/(F_2 - F_1), 0, 1): K = (1 - w) K_LSRE + w K_PE; the supply
request is the blend of the two set points but never below PE's (K_sa is open
in the blend and must not flow back into the supply).  Return request (contract
v2): while w < 1, K_at regenerates from the return line, which needs p_r > p_a:
the request is LSRE's set point of eq. 2.44-2.46 for the present load (a blend
towards p_crack would make p_r < p_a inside the range and K_at would drain the
head chamber to the return line); at w = 1 (K_at closed) it falls to p_crack.
That step happens with K_at already closed, so the flow path K_sa - K_bt is not
interrupted.  A plain
blend of two openings that each give v_ref does not give v_ref (three valves
open, the flows do not add linearly); with ``normalise`` (default, an
addition of this project) the blended set is scaled by v_ref / v_blend, where
v_blend is the quasi-static speed of the blend at the measured pressures
(:func:`models.modes.steady.steady_state`): a common scale of all openings
scales the steady speed exactly (same pressures, all flows times the scale).
While 0 < w < 1 three valves (K_sa, K_at, K_bt) are open, so the controller
reports mode 8 (the PLSRE flow path; it also selects the reverse curve for
K_at); 4 for w = 0, 1 for w = 1.  Within ``SEARCH_END_FRACTION`` of the stroke's end
(models.control.base, as the start-up search) the mode is kept: there the end cap, not
the load, carries the force, and the inertia-compensated estimate swings by kilonewtons
with the impact's bounce (crowd_air: 8 -> 1 -> 8 -> 1 within 40 ms at the cap without it).

Chapter 9 gives no numbers for the range: F_1 = 10 kN, F_2 = 17 kN are
*assumed* (centred on controller 2's 13.5 kN switching load).

Load estimates (docs/discrete_controller.md, "Load estimate"): the weight w,
the set points and the capability use the filtered estimate (load_tau), the
openings and the normalising steady solve the ramp-tracking one (open_omega);
the return request is slew-limited (p_r_rate).  With the raw estimate the
weight followed the return-pressure loop and the inertia of the 2000 kg crowd,
and the reported mode chattered between 4, 8 and 1 (33 changes in a 4 s load
ramp on the dynamic plant; 2 with the filter, tests/test_ctrl_closedloop.py).
"""
from __future__ import annotations

from dataclasses import dataclass

from models.control.base import MODE_LSRE, MODE_PE, MODE_PLSRE, Controller, Measurement
from models.control.discrete import DiscreteController, DiscreteParams, mode_speed_limit
from models.machines import Machine, ParameterError, require_finite
from models.modes.steady import steady_state

__all__ = ["InterpParams", "InterpolatingController"]


@dataclass(frozen=True)
class InterpParams(DiscreteParams):
    """Controller 3: F_1, F_2 the interpolation range [N] (None = derived from the machine,
    models.control.tuning.interp_band: 10 and 17 kN on the backhoe crowd, 9.3); normalise the
    blend."""

    F_1: float | None = None
    F_2: float | None = None
    normalise: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("F_1", "F_2"):
            if getattr(self, name) is not None:
                require_finite(name, getattr(self, name))
        if self.F_1 is not None and self.F_2 is not None and not self.F_2 > self.F_1:
            raise ParameterError(f"F_2 must be > F_1, got F_1={self.F_1!r}, F_2={self.F_2!r}")


class InterpolatingController(DiscreteController):
    """Chapter 9 controller 3 (module docstring)."""

    params_class = InterpParams
    #: the blend composes capability and openings in Python (the discrete sample's steps)
    _output = Controller._output

    def __init__(self, machine: Machine, params: InterpParams | None = None, log=None) -> None:
        p = params if params is not None else InterpParams()
        super().__init__(machine, p, log)
        self._mode_kept = False  #: this sample keeps the mode (on the end cap): _select sets it first

    def weight(self, F: float) -> float:
        p = self.params
        return min(max((F - p.F_1) / (p.F_2 - p.F_1), 0.0), 1.0)

    #: the blend's weight while its mode is kept on the end cap stays this far inside (0, 1): the
    #: three-valve flow path of mode 8 (a weight of 0 or 1 is the pure mode's two valves)
    HELD_EDGE = 1e-3

    def _blend_weight(self) -> float:
        """The weight of this sample: ``weight(F)``, or, with the mode kept on the end cap, the
        weight of that mode (1 for PE, 0 for LSRE, the estimate's within the blend for 8)."""
        w = self.weight(self._F)
        if not self._mode_kept:
            return w  # the mode follows from w (_select)
        if self._mode == MODE_PE:
            return 1.0
        if self._mode == MODE_LSRE:
            return 0.0
        return min(max(w, self.HELD_EDGE), 1.0 - self.HELD_EDGE)

    def _select(self, meas: Measurement, v_target: float) -> None:
        self._update_load(meas)
        self._mode_kept = False
        if v_target > 0.0 or (v_target == 0.0 and meas.v_cmd > 0.0):
            if self._mode in (MODE_LSRE, MODE_PE, MODE_PLSRE) and (self._stopping
                                                                    or not self.stroke_ahead(meas.x, 1.0)):
                # on the end cap the cap carries the force (no load to follow); a stop ramp makes
                # no mode decision either
                self._mode_kept = True
                return
            w = self.weight(self._F)
            self._mode = MODE_LSRE if w <= 0.0 else (MODE_PE if w >= 1.0 else MODE_PLSRE)
        else:
            self._mode = self.params.mode_retract

    def _capability(self, meas: Measurement) -> tuple[float, float]:
        if self._mode not in (MODE_LSRE, MODE_PE, MODE_PLSRE):
            return super()._capability(meas)
        w = self._blend_weight()
        v_pe = mode_speed_limit(self.machine, MODE_PE, self._F, meas.p_r, self._keq_sp[MODE_PE])
        v_ls = mode_speed_limit(self.machine, MODE_LSRE, self._F, self.p_r_max,
                                self._keq_sp[MODE_LSRE])
        if w <= 0.0:
            return (0.0, v_ls)
        if w >= 1.0:
            return (0.0, v_pe)
        return (0.0, max(v_pe, v_ls) if self.params.normalise else min(v_pe, v_ls) if v_ls > 0 else v_pe)

    def _compute(self, meas: Measurement, v_ref: float, dt: float):
        mode = self._mode
        if mode not in (MODE_LSRE, MODE_PE, MODE_PLSRE):
            return super()._compute(meas, v_ref, dt)
        F, Fo = self._F, self._F_open  # set points / valve openings (models.control.discrete)
        w = self._blend_weight()
        if w <= 0.0 or w >= 1.0:
            K4, _ = self.openings(mode, v_ref, Fo, meas)
            ps, pr = self.setpoint(mode, v_ref, F, meas)
            return K4, ps, mode, self._limit_return(pr, dt)
        KL, _ = self.openings(MODE_LSRE, v_ref, Fo, meas)
        KP, _ = self.openings(MODE_PE, v_ref, Fo, meas)
        K4 = [(1.0 - w) * a + w * b for a, b in zip(KL, KP)]
        ps_pe, _ = self.setpoint(MODE_PE, v_ref, F, meas)
        ps_ls, pr = self.setpoint(MODE_LSRE, v_ref, F, meas)
        # blended set point, but never below PE's: K_sa is open and must not back-flow
        ps = max((1.0 - w) * ps_ls + w * ps_pe, ps_pe)
        if self.params.normalise and v_ref > 0.0 and K4[0] + K4[2] > 0.0 and K4[1] + K4[3] > 0.0:
            st = steady_state(*K4, F=Fo, A_a=self.A_a, A_b=self.A_b, p_s=max(meas.p_s, meas.p_r),
                              p_r=meas.p_r)
            if st.v > 0.0:
                s = v_ref / st.v
                s = min(s, min(km / k for km, k in zip(self.K_max, K4) if k > 0.0))
                K4 = [s * k for k in K4]
        return K4, ps, MODE_PLSRE, self._limit_return(pr, dt)
