"""Return node with the back-pressure check valve to tank and an anti-cavitation makeup check.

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
"""
from __future__ import annotations

from dataclasses import dataclass

from models.hydraulics.orifice import orifice_flow_scalar
from models.hydraulics.pump import ramp01
from models.machines import ReturnLine, require_nonnegative, require_positive

__all__ = ["MakeupCheck", "default_makeup", "check_flow", "makeup_flow", "CHECK_P_LAMINAR"]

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


def check_flow(ret: ReturnLine, p_r: float) -> float:
    """Flow return node -> tank through the back-pressure check [m^3/s] (>= 0)."""
    dp = p_r - ret.p_tank
    frac = ramp01((dp - ret.p_crack) / ret.p_full_open)
    if frac <= 0.0:
        return 0.0
    return ret.K_check * frac * orifice_flow_scalar(1.0, dp, CHECK_P_LAMINAR)


def makeup_flow(mk: MakeupCheck, p_tank: float, p_r: float) -> float:
    """Flow tank -> return node through the makeup check [m^3/s] (>= 0)."""
    dp = p_tank - p_r
    frac = ramp01((dp - mk.p_crack) / mk.p_full_open)
    if frac <= 0.0:
        return 0.0
    return mk.K * frac * orifice_flow_scalar(1.0, dp, CHECK_P_LAMINAR)
