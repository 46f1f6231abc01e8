"""Mode selection policies of the discrete-mode controller (extension strokes).

A policy is a small stateful strategy: ``select(ctrl, meas, F, v_target) ->
mode`` is called once per sample while the reference velocity is positive;
``reset()`` is called at a stop command, a fault and a retraction (motion then
starts again in the policy's initial mode); ``get_state()/set_state()`` give
its memory as floats (part of the controller state vector).

* :class:`FixedPolicy` - one mode.
* :class:`RealTimePolicy` - the transmission-like PE/HSRE schedule of
  section 6.5.1: ``r_switch = v_cmd / v`` (eq. 6.45) against the transition
  line ``r_mode(F)`` (eq. 6.50), with a hysteresis zone.
* :class:`PositionPolicy` - Table 6.1 experiment: PE, then HSRE from a given
  fraction of the stroke on (latched for the stroke).
* :class:`LoadPolicy` - chapter 9 controller 2: LSRE, abrupt switch to PE at
  a load threshold (13.5 kN), with a hysteresis band.

The load F the policies see is the controller's *filtered* estimate
(docs/discrete_controller.md, "Load estimate"; ``load_tau``): the raw
p_a A_a - p_b A_b carries the inertia M a (4 kN for the 2000 kg crowd at the
2 m/s^2 ramp, more than the distance from 10 kN to the 13.5 kN switch) and the
pressure transient of the switch itself (K_at swapped for K_sa), which the
1 kN band alone did not cover (9 changes in a slow ramp on the dynamic plant;
1 with the filter, tests/test_ctrl_closedloop.py).
"""
from __future__ import annotations

import math

from models.control.base import MODE_HSRE, MODE_PE, Measurement
from models.machines import Machine, ParameterError

__all__ = ["FixedPolicy", "RealTimePolicy", "PositionPolicy", "LoadPolicy", "make_policy",
           "r_mode_hsre_feasible"]


class _Policy:
    n_state = 1
    initial = MODE_PE

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.mode = self.initial

    def get_state(self) -> tuple[float, ...]:
        return (float(self.mode),)

    def set_state(self, s) -> None:
        self.mode = int(s[0])


class FixedPolicy(_Policy):
    def __init__(self, mode: int) -> None:
        self.initial = int(mode)
        super().__init__()

    def select(self, ctrl, meas: Measurement, F: float, v_target: float) -> int:
        return self.mode


def r_mode_hsre_feasible(machine: Machine, F: float, meas: Measurement) -> float:
    """Transition line r_mode(F) used by :class:`RealTimePolicy` (section 6.5.1).

    Reading of eq. 6.46-6.50 used here: HSRE becomes feasible when the force
    the actuator must momentarily provide, F_req = r_switch F_load (eq. 6.44-
    6.45), is within the HSRE force capability at the highest pump pressure,
    F_HSRE,max = p_max (A_a - A_b) (eq. 4.65/6.49); so r_mode = F_HSRE,max / F_load
    (infinite for F_load <= 0: an assisting load never needs PE).

    Why not eq. 6.46-6.50 literally: with P_s,PE and P_s,HSRE taken from the set
    point equations 2.38 and 2.43 *for the same load*, F_PE,max = F_HSRE,max =
    F + (R + 1) P_min A_b, so the printed ratio is identically 1 (derivation:
    A_a P_s,PE - A_b P_r = A_b (P_eq,min + F/A_b) = (A_a - A_b) P_s,HSRE), which
    cannot be the load-dependent line of fig. 6.12.
    """
    cyl = machine.cylinder
    if F <= 0.0:
        return math.inf
    return machine.pump.p_max * (cyl.A_a - cyl.A_b) / F


class RealTimePolicy(_Policy):
    """PE/HSRE real-time switching (6.5.1) with hysteresis ``h``.

    In PE: switch to HSRE when r_switch <= r_mode (1 - h).
    In HSRE: back to PE when r_switch > r_mode (1 + h) (operator slowing down, or
    a load rising beyond HSRE's capability).  r_switch = v_cmd / v with v the
    measured velocity; while v <= v_stop (starting from rest) r_switch is
    infinite and the policy stays in PE (algorithm summary, step 1).
    """

    n_state = 2

    def __init__(self, machine: Machine, hysteresis: float, r_mode_fn=None, dwell: float = 0.0) -> None:
        self.machine = machine
        self.h = float(hysteresis)
        self.dwell = float(dwell)
        self.r_mode_fn = r_mode_fn if r_mode_fn is not None else r_mode_hsre_feasible
        super().__init__()

    def reset(self) -> None:
        super().reset()
        self.held = math.inf  #: time in the present mode since the last switch [s]

    def get_state(self) -> tuple[float, ...]:
        return (float(self.mode), self.held)

    def set_state(self, s) -> None:
        self.mode, self.held = int(s[0]), float(s[1])

    def select(self, ctrl, meas: Measurement, F: float, v_target: float) -> int:
        self.held += ctrl._dt
        if self.held < self.dwell:  # the last switch's transient has not settled: no new decision
            return self.mode
        v = meas.v
        r_switch = meas.v_cmd / v if v > ctrl.params.v_stop else math.inf
        r_mode = self.r_mode_fn(self.machine, F, meas)
        before = self.mode
        if self.mode == MODE_PE:
            if r_switch <= r_mode * (1.0 - self.h):
                self.mode = MODE_HSRE
        elif r_switch > r_mode * (1.0 + self.h):
            self.mode = MODE_PE
        if self.mode != before:
            self.held = 0.0
        return self.mode


class PositionPolicy(_Policy):
    """PE until x >= fraction * stroke, then HSRE for the rest of the stroke (Table 6.1)."""

    def __init__(self, machine: Machine, fraction: float, first: int = MODE_PE,
                 second: int = MODE_HSRE) -> None:
        self.x_switch = float(fraction) * machine.cylinder.stroke
        self.initial = int(first)
        self.second = int(second)
        super().__init__()

    def select(self, ctrl, meas: Measurement, F: float, v_target: float) -> int:
        if self.mode == self.initial and meas.x >= self.x_switch:
            self.mode = self.second
        return self.mode


class LoadPolicy(_Policy):
    """Low mode (LSRE) until F >= threshold, then high mode (PE); back only below
    threshold - band (chapter 9 controller 2)."""

    def __init__(self, threshold: float, band: float, low: int, high: int) -> None:
        self.threshold, self.band = float(threshold), float(band)
        self.initial, self.high = int(low), int(high)
        super().__init__()

    def select(self, ctrl, meas: Measurement, F: float, v_target: float) -> int:
        if self.mode == self.initial:
            if F >= self.threshold:
                self.mode = self.high
        elif F < self.threshold - self.band:
            self.mode = self.initial
        return self.mode


def make_policy(p, machine: Machine):
    """Policy for DiscreteParams ``p``."""
    if p.policy == "fixed":
        return FixedPolicy(p.mode_extend)
    if p.policy == "realtime":
        return RealTimePolicy(machine, p.hysteresis, dwell=p.dwell)
    if p.policy == "position":
        return PositionPolicy(machine, p.switch_fraction)
    if p.policy == "load":
        return LoadPolicy(p.switch_load, p.load_band, p.load_low_mode, p.load_high_mode)
    raise ParameterError(f"policy must be fixed/realtime/position/load, got {p.policy!r}")
