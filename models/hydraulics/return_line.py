"""Return node: electro-proportional back-pressure valve to tank, makeup reducing valve from the
pump, anti-cavitation makeup check from the tank.

Return node (fig. 5.1, 5.9): the tank-side valves K_at, K_bt discharge into a
return line of volume ``V_return`` that drains through a check valve to tank.
The check cracks at ``p_crack`` (0.7 MPa, seed 3.2) and opens linearly over
``p_full_open`` to ``K_check`` (C1-rounded corners, no events):

    Q_check = K_check ramp((p_r - p_tank - p_crack)/p_full_open) Q_orifice(p_r - p_tank).

Makeup (anti-cavitation) check, tank -> return node.  In LSRE with A_a > A_b
the head chamber needs (A_a - A_b) v more than the rod side gives.  The thesis
(2.3.4) says this comes "at low pressure" from the pump or from the return
flow of other functions.  Choice here (documented): a single actuator has no
other return flow, so the makeup is drawn from the tank through a makeup check
into the return node, cracking at ``MakeupCheck.p_crack`` below tank pressure.
The return pressure in LSRE then sits slightly below tank pressure, and the
head-chamber pressure below that: LSRE only works for strongly overrunning
loads and small valve drops - which is the thesis' own conclusion for LSRE
(chapter 3: LSRE cavitates unless the load assists).  Parameters are assumed.

Return pressure set point (controller contract v2, thesis eq. 2.44-2.46 and
2.3.4: LSRE/PLSRE need a minimum return pressure, the makeup comes "from the
pump ... at a low pressure ... The check valve builds the pressure
necessary").  With a request ``p_r_cmd`` [Pa]:

* the back-pressure valve is an electro-proportional relief/check whose
  cracking pressure is ``p_c = max(return_line.p_crack, p_r_cmd)``
  (:func:`back_pressure_setting`); the flow law above with p_crack -> p_c.
  Assumed: no lag of its own on the setting (a pilot-operated proportional
  relief settles in a few ms, below the 10 ms controller sample; the return
  pressure itself lags through the return-node compliance).  A request at or
  below p_crack is the plain check (the spring is the minimum setting).
* a pressure-reducing valve supply node -> return node set to ``p_r_cmd``
  (:class:`MakeupReducer`, :func:`reducer_flow`) opens as p_r falls below the
  setting, fully open ``p_band`` below it, one-way (no flow back into the
  supply, C1 cut-off over the check valves' laminar band):

      Q_red = K g(p_r_cmd) ramp((p_r_cmd - p_r)/p_band) ramp((p_s - p_r)/dp_l) Q_orifice(p_s - p_r),
      g(p_r_cmd) = ramp((p_r_cmd - p_crack)/p_band)

  The gate g keeps it de-energised for requests at or below the cracking
  pressure (contract: p_r_cmd = p_crack means "plain check", so the powered
  modes see exactly the old plant) and fades it in continuously above.
  The relief (opens above p_c >= p_r_cmd) and the reducer (opens below
  p_r_cmd) never pass pump flow straight to tank.  Its loss is
  (p_s - p_r) Q_red (:mod:`models.energy`, E_reducer).
"""
from __future__ import annotations

from dataclasses import dataclass

from models.hydraulics.orifice import orifice_flow_scalar
from models.hydraulics.pump import ramp01
from models.machines import ReturnLine, require_nonnegative, require_positive
from models.compiled import jitable

__all__ = ["MakeupCheck", "default_makeup", "check_flow", "makeup_flow", "CHECK_P_LAMINAR",
           "MakeupReducer", "default_reducer", "back_pressure_setting", "reducer_flow"]

CHECK_P_LAMINAR = 0.01e6  #: [Pa] assumed laminar band of the check valves' orifice law


@dataclass(frozen=True)
class MakeupCheck:
    """Anti-cavitation check tank -> return node (assumed values, see module docstring)."""

    K: float  #: fully open conductance [m^3/(s sqrt(Pa))]
    p_crack: float = 0.02e6  #: cracking pressure [Pa]: assumed soft makeup spring
    p_full_open: float = 0.05e6  #: [Pa] assumed

    def __post_init__(self) -> None:
        require_positive("makeup.K", self.K)
        require_nonnegative("makeup.p_crack", self.p_crack)
        require_positive("makeup.p_full_open", self.p_full_open)


def default_makeup(ret: ReturnLine) -> MakeupCheck:
    """Makeup check with the conductance of the return check (assumed)."""
    return MakeupCheck(K=ret.K_check)


@dataclass(frozen=True)
class MakeupReducer:
    """Pressure-reducing valve supply node -> return node, set to p_r_cmd (module docstring).

    Assumed values: ``K`` = the return check's conductance (it passes the LSRE
    makeup (A_a - A_b) v_max (backhoe crowd: 0.9 L/s) at about 10 kPa of droop below the
    setting with the P_min margin the controllers keep, p_s >= p_r_cmd + P_min); ``p_band`` =
    0.05 MPa regulation band (proportional reducing valves: droop of a few
    percent of a 1-5 MPa setting), also the gate's fade-in above p_crack.
    """

    K: float  #: fully open conductance [m^3/(s sqrt(Pa))]
    p_band: float = 0.05e6  #: [Pa] setting - p_r at which it is fully open

    def __post_init__(self) -> None:
        require_positive("reducer.K", self.K)
        require_positive("reducer.p_band", self.p_band)


def default_reducer(ret: ReturnLine) -> MakeupReducer:
    """Makeup reducing valve with the conductance of the return check (assumed)."""
    return MakeupReducer(K=ret.K_check)


@jitable
def back_pressure_setting(ret: ReturnLine, p_r_cmd: float) -> float:
    """Cracking pressure of the electro-proportional back-pressure valve: max(p_crack, p_r_cmd) [Pa]."""
    return max(ret.p_crack, p_r_cmd)


@jitable
def reducer_flow(rd: MakeupReducer, ret: ReturnLine, p_r_cmd: float, p_s: float, p_r: float) -> float:
    """Makeup flow supply node -> return node through the reducing valve [m^3/s] (>= 0)."""
    gate = ramp01((p_r_cmd - ret.p_crack) / rd.p_band)
    if gate <= 0.0:
        return 0.0
    frac = ramp01((p_r_cmd - p_r) / rd.p_band)
    if frac <= 0.0:
        return 0.0
    dp = p_s - p_r
    one_way = ramp01(dp / CHECK_P_LAMINAR)
    if one_way <= 0.0:
        return 0.0
    return rd.K * gate * frac * one_way * orifice_flow_scalar(1.0, dp, CHECK_P_LAMINAR)


@jitable
def check_flow(ret: ReturnLine, p_r: float, p_c: float | None = None) -> float:
    """Flow return node -> tank through the back-pressure valve [m^3/s] (>= 0).

    ``p_c``: its cracking pressure (default ``ret.p_crack``; with a return
    request, :func:`back_pressure_setting`)."""
    dp = p_r - ret.p_tank
    crack = ret.p_crack if p_c is None else p_c
    frac = ramp01((dp - crack) / ret.p_full_open)
    if frac <= 0.0:
        return 0.0
    return ret.K_check * frac * orifice_flow_scalar(1.0, dp, CHECK_P_LAMINAR)


@jitable
def makeup_flow(mk: MakeupCheck, p_tank: float, p_r: float) -> float:
    """Flow tank -> return node through the makeup check [m^3/s] (>= 0)."""
    dp = p_tank - p_r
    frac = ramp01((dp - mk.p_crack) / mk.p_full_open)
    if frac <= 0.0:
        return 0.0
    return mk.K * frac * orifice_flow_scalar(1.0, dp, CHECK_P_LAMINAR)
