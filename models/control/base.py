"""Sampled, stateful controller base: command handling, fault handling, state I/O.

Every controller of :mod:`models.control` turns the measurements of the
controller FMU contract (docs/interfaces.md) ::

    v_cmd [m/s], p_a, p_b, p_s, p_r [Pa gauge], x [m], v [m/s]

into four EHPV solenoid currents, a pump pressure request ``p_s_cmd``, a
return-line pressure request ``p_r_cmd`` (contract version 2) and a mode
number, sampled like a valve ECU:

* **Sampling.**  Outputs change only at sample instants ``t_k = k * sample_time``
  and are held in between.  The sample index is an integer computed as
  ``floor(t / sample_time + 1e-6)``, so float drift of the master's time
  (``0.1 + 0.2``) never skips or doubles a sample.  A call at a time whose
  index is not larger than the last sampled index returns the held output.
* **Command handling common to all controllers** (issue 4, item 5): the command
  is in m/s (+ = extension); the reference velocity ``v_ref`` follows
  the command through a rate limiter (``accel_limit`` m/s^2, applied over the
  time elapsed between samples) and each controller saturates it at the
  capability of its active mode (:meth:`Controller._capability`).
  ``|v_cmd| < v_stop`` is a *stop command*: the reference ramps down to 0 through
  the same rate limiter (keeping the mode; no pressure request rises meanwhile),
  then all valves close (currents 0), the pump is asked for
  standby pressure ``pump.p_min``, the return line for the check's cracking
  pressure and the mode is 0 (off).  (Until 2026-12-24 the valves closed at the
  first sample in the dead band, whatever the reference: a command sweeping
  through zero whose sample fell in the band stopped a moving load on closed
  valves, and whether it fell there depended on the sampling instants: the
  family test's cavitation on reversals, docs/tuning.md.)
* **Bad measurements** (NaN/inf, an absolute pressure below zero, i.e.
  gauge ``< -p_atm``, a position outside ``[-x_tol, stroke + x_tol]``) give the
  *safe output*: currents 0, ``p_s_cmd = pump.p_min``, ``p_r_cmd =
  return_line.p_crack``, mode 0, ``fault = True``;
  the reason is kept in :attr:`Controller.fault_reason`, sent to the optional
  ``log`` callback and to the ``models.control`` logger.  Never an exception.
  With ``fault_latch`` the safe output stays until :meth:`Controller.reset`;
  otherwise the controller restarts from standstill (``v_ref = 0``, initial
  mode) at the first good sample.
* **Start-up search** (issue 13).  Standing still under a motion command (``|v| <
  v_stop``, the mode unchanged since the last sample), the pressure-based load estimate
  is only a lower bound: an end stop or static friction carries the rest of the load, and
  the set points that follow the estimate would climb only as fast as the pressure they
  themselves raise (the 63 mm machine of issue 13 on its end stop against 20 kN: PHSRE
  0.15 MPa/s, LSRE 5 MPa/s, 2.5 s without moving).  The request of the mode's driving
  node (the return line in LSRE/PLSRE while raised, else the supply) then rises at
  ``search_rate`` = (p_max - p_standby) / (10 tau_pump) per second until the piston moves;
  the pressure that moves the load then keeps the estimate.  Not within
  ``SEARCH_END_FRACTION`` of the stroke end the motion heads for: a piston held by its end
  cap at the end of a stroke is not a load to search for.
* **State.**  :meth:`get_state` returns one flat float64 array with *all* the
  memory (sample index, v_ref, mode, policy/hysteresis state, last output,
  fault code and value); :meth:`set_state` restores it, so an FMU can
  implement get/setFMUstate and a restored controller continues bit for bit.

* **Return pressure request** ``p_r_cmd`` (contract v2): the setting of an
  electro-proportional back-pressure valve in the return line; the plant feeds
  makeup flow from the pump through a reducing valve at that pressure.  The
  low-side regenerative modes need it: "no supply pressure from the pump is
  needed but rather a minimum return pressure" (2.5, eq. 2.44-2.46).  Every
  controller returns one; the base clips it to ``[p_crack, p_max - P_min]``
  (the return check is the floor of the line; the reducing valve needs
  ``P_min`` below the highest pump pressure) and raises the pump request to
  ``p_s_cmd >= p_r_cmd + P_min`` so that the pump can always supply the makeup
  (a no-op whenever p_r_cmd = p_crack, since standby > p_crack + P_min).

Conductances to currents: each controller computes wanted conductances
(m^3/(s sqrt(Pa))) and the base turns them into currents with the inverse
steady map :func:`models.hydraulics.valve.current_for_conductance`, choosing the
forward or reverse curve from the flow direction the active mode expects in
each valve (:data:`FLOW_FORWARD`).  A wanted conductance of exactly 0 gives
current 0 (closed, de-energised), not the dead-band edge.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from models.compiled import COMPILED, entry, jitable, pure, specialize
from models.control.tuning import resolve as resolve_tuning
from models.control.tuning import search_rate as tuning_search_rate
from models.hydraulics.valve import inverse_current, inverse_table
from models.machines import Machine, ParameterError, require_nonnegative, require_positive
from models.modes.core import MODE_LABELS, Mode

__all__ = [
    "MODE_OFF", "MODE_PE", "MODE_PR", "MODE_HSRE", "MODE_LSRE", "MODE_LSRR",
    "MODE_PHSRE", "MODE_PLSRR", "MODE_PLSRE", "MODE_SPOOL", "MODE_NAMES",
    "FLOW_FORWARD", "MEAS_NAMES", "Measurement", "ControllerOutput",
    "ControllerParams", "Controller",
]

_log = logging.getLogger("models.control")

# Mode numbers of the controller FMU contract (docs/interfaces.md).
MODE_OFF, MODE_PE, MODE_PR, MODE_HSRE, MODE_LSRE, MODE_LSRR = (int(m) for m in (
    Mode.OFF, Mode.PE, Mode.PR, Mode.HSRE, Mode.LSRE, Mode.LSRR))
MODE_PHSRE, MODE_PLSRR, MODE_PLSRE, MODE_SPOOL = (int(m) for m in (Mode.PHSRE, Mode.PLSRR, Mode.PLSRE, Mode.SPOOL))
MODE_NAMES = MODE_LABELS  #: mode number -> label (models.modes.core: the one table)


@jitable
def flow_forward(mode: int) -> tuple[bool, bool, bool, bool]:
    """Expected flow direction per valve (sa, sb, at, bt) in ``mode``: True = forward
    (side -> nose: supply -> chamber for sa/sb, chamber -> return for at/bt, the
    convention of models.hydraulics.valve), False = reverse.  Reverse flow:
    K_sb in HSRE/PHSRE (b -> supply), K_at in LSRE/PLSRE (return -> a), K_bt in
    LSRR/PLSRR (return -> b).  Closed valves use the forward curve."""
    return (True, not (mode == MODE_HSRE or mode == MODE_PHSRE), not (mode == MODE_LSRE or mode == MODE_PLSRE),
            not (mode == MODE_LSRR or mode == MODE_PLSRR))


#: :func:`flow_forward` of every mode number
FLOW_FORWARD: dict[int, tuple[bool, bool, bool, bool]] = {m: flow_forward(m) for m in MODE_NAMES}

MEAS_NAMES = ("v_cmd", "p_a", "p_b", "p_s", "p_r", "x", "v")

#: the start-up search and the anti-cavitation follow-up stay off within this fraction of the
#: stroke from the end the motion heads for (there the cap, not the load, stops the piston),
#: *assumed*: 2 %
SEARCH_END_FRACTION = 0.02
#: the anti-cavitation follow-up opens an inlet by at most this factor over its v_ref sizing,
#: *assumed*: a deceleration of an overrunning load from twice the reference at most; more would
#: feed an oscillation (crowd_air at a 5 ms zero-order hold diverged at the end cap without it)
FOLLOW_UP_MAX = 2.0


@jitable
def follow_up_gain(v: float, v_ref: float) -> float:
    """The factor by which the anti-cavitation follow-up opens an inlet (1 = none): the piston's
    speed over the reference, at most FOLLOW_UP_MAX; 1 unless both move the same way."""
    if v * v_ref <= 0.0:
        return 1.0
    return min(max(abs(v) / abs(v_ref), 1.0), FOLLOW_UP_MAX)


@jitable
def follows_up(grow: float, direction: float, F: float, p_fed: float, p_follow_up: float, stroke: float,
               x: float, v_ref: float) -> bool:
    """The anti-cavitation follow-up applies (docs/discrete_controller.md; the discrete modes and
    the CVMs alike): the piston faster than the reference (``grow`` = :func:`follow_up_gain` > 1)
    under a load that overruns the motion (it assists the mode's direction: direction x F < 0),
    the fed chamber below ``p_follow_up``, not on the last part of the stroke."""
    return (grow > 1.0 and direction * F < 0.0 and p_fed < p_follow_up
            and stroke_ahead_of(stroke, x, v_ref))


@jitable
def stroke_ahead_of(stroke: float, x: float, v_ref: float) -> bool:
    """The piston is further than SEARCH_END_FRACTION of the stroke from the end that a motion
    at v_ref heads for (there the end cap, not the load, stops it)."""
    end = SEARCH_END_FRACTION * stroke
    return x < stroke - end if v_ref > 0.0 else x > end


# fault codes (stored in the state vector; the reason text is rebuilt from them)
_F_NONE, _F_NONFINITE, _F_PRESSURE, _F_POSITION, _F_INTERNAL = 0, 1, 2, 3, 4
_F_TEXT = {
    _F_NONFINITE: "measurement is not finite",
    _F_PRESSURE: "absolute pressure below zero (gauge < -p_atm)",
    _F_POSITION: "position outside the stroke",
    _F_INTERNAL: "controller computed a non-finite output",
}


class Measurement(NamedTuple):
    """One sample of the controller inputs (SI, pressures gauge); an immutable named tuple
    (a controller samples at 100 Hz: a named tuple is built in a quarter of a frozen dataclass's
    time)."""

    v_cmd: float
    p_a: float
    p_b: float
    p_s: float
    p_r: float
    x: float
    v: float

    @classmethod
    def from_any(cls, m: Any) -> "Measurement":
        """Accept a Measurement, a mapping with the seven names, or a 7-sequence."""
        if isinstance(m, Measurement):
            return m
        if isinstance(m, Mapping):
            return cls(*(m[k] for k in MEAS_NAMES))
        if isinstance(m, (Sequence, np.ndarray)) and len(m) == 7:
            return cls(*m)
        return cls(*(getattr(m, k) for k in MEAS_NAMES))

    def as_tuple(self) -> tuple[float, ...]:
        return tuple(self)


#: number of fields of ControllerOutput (its state vector part)
_N_OUT = 13
#: a named tuple from a tuple of its fields (what its _make does, without the length check)
_tuple_new = tuple.__new__


class ControllerOutput(NamedTuple):
    """Held controller output (an immutable named tuple); the first eight fields are the FMU
    outputs."""

    i_sa: float
    i_sb: float
    i_at: float
    i_bt: float
    p_s_cmd: float
    #: return-line pressure request [Pa] (contract v2, eq. 2.44-2.46)
    p_r_cmd: float
    mode: int
    fault: bool
    #: wanted conductances [m^3/(s sqrt(Pa))] that the currents realise
    K_sa: float = 0.0
    K_sb: float = 0.0
    K_at: float = 0.0
    K_bt: float = 0.0
    #: rate-limited, saturated reference velocity [m/s]
    v_ref: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.i_sa, self.i_sb, self.i_at, self.i_bt, self.p_s_cmd,
                         self.p_r_cmd, float(self.mode), float(self.fault), self.K_sa,
                         self.K_sb, self.K_at, self.K_bt, self.v_ref], dtype=float)

    @classmethod
    def from_array(cls, a: np.ndarray) -> "ControllerOutput":
        a = [float(v) for v in a]
        return cls(a[0], a[1], a[2], a[3], a[4], a[5], int(a[6]), bool(a[7]), a[8], a[9],
                   a[10], a[11], a[12])

    @property
    def currents(self) -> tuple[float, float, float, float]:
        return (self.i_sa, self.i_sb, self.i_at, self.i_bt)

    @property
    def conductances(self) -> tuple[float, float, float, float]:
        return (self.K_sa, self.K_sb, self.K_at, self.K_bt)


@dataclass(frozen=True)
class ControllerParams:
    """Parameters common to every controller (subclassed per controller).

    sample_time: 0.01 s, the ECU period of the FMU contract (ARCHITECTURE.md).
    accel_limit: 2.0 m/s^2, *assumed*: a joystick ramp that reaches the 0.3 m/s
        PE limit of the backhoe crowd in 0.15 s, well above what the 72 rad/s
        valves and the load dynamics follow, so it only removes command steps.
        ``make_controller`` derives it from the machine (models.control.tuning.accel_limit:
        control.v_max / 0.15 s, 2.0 on the crowd) unless given.
    v_stop: 1e-3 m/s, *assumed*: stop-command threshold (joystick dead band,
        0.3 % of the largest commanded speed of the machines).
    x_tol: 0.02 m, *assumed*: position sensor tolerance beyond the stroke ends
        before a position is treated as a sensor fault.
    fault_latch: False: the safe output lasts while measurements are bad; True
        keeps it until reset().
    """

    sample_time: float = 0.01
    accel_limit: float = 2.0
    v_stop: float = 1.0e-3
    x_tol: float = 0.02
    fault_latch: bool = False

    def __post_init__(self) -> None:
        require_positive("sample_time", self.sample_time)
        require_positive("accel_limit", self.accel_limit)
        require_positive("v_stop", self.v_stop)
        require_nonnegative("x_tol", self.x_tol)
        if not isinstance(self.fault_latch, bool):
            raise ParameterError(f"fault_latch must be a bool, got {self.fault_latch!r}")


class BaseConstants(NamedTuple):
    """What the compiled end of every sample (:func:`finish_sample`) reads of its controller (SI)."""

    K_max_sa: float
    K_max_sb: float
    K_max_at: float
    K_max_bt: float
    i_max_sa: float  #: the valves' largest currents [A]
    i_max_sb: float
    i_max_at: float
    i_max_bt: float
    p_crack: float
    p_r_max: float
    p_standby: float
    p_max: float
    P_min: float
    search_rate: float
    stroke: float
    v_stop: float
    p_follow_up: float  #: the anti-cavitation follow-up acts below this fed-chamber pressure


def inverse_tables(machine: Machine, compiled: bool = True):
    """The inverse steady maps (:func:`models.hydraulics.valve.inverse_table`) of the four valves,
    forward and reverse, as row ``2 i + (0 forward, 1 reverse)`` of valve i (sa, sb, at, bt): each
    row is (fractions, currents).  Rows shorter than the longest are padded with their last point
    (the inverse map reads the same: a flat tail beyond the last fraction is never interpolated
    on).  ``compiled``: one C-contiguous float64 array (8, 2, n), else nested tuples (faster to
    index for the interpreter)."""
    rows = [inverse_table(v, f) for v in machine.valves.as_tuple() for f in (True, False)]
    n = max(len(fr) for fr, _ in rows)
    pad = [tuple(tuple(col) + (col[-1],) * (n - len(col)) for col in row) for row in rows]
    return np.ascontiguousarray(np.array(pad, dtype=np.float64)) if compiled else tuple(pad)


@jitable
def _current(k, K_max, i_max, inv, j):
    """Current of wanted conductance k on inverse map row j (0 for k <= 0: closed)."""
    if not k > 0.0:
        return 0.0
    row = inv[j]
    return inverse_current(k, K_max, row[0], row[1], i_max)


@jitable
def finish_sample(b, inv, K_sa, K_sb, K_at, K_bt, p_s_cmd, p_r_cmd, mode, v_ref, v, x, prev_p_s, prev_p_r,
                  prev_mode, dt):
    """The end of every sample (module docstring): the wanted conductances clipped to [0, K_max],
    the start-up search, the return request clipped to [p_crack, p_r_max], the pump request to
    [max(standby, p_r_cmd + P_min), p_max], the currents of the inverse steady maps ``inv``
    (:func:`inverse_tables`) in the flow directions of ``mode`` (:func:`flow_forward`).

    Returns ``(ok, i_sa, i_sb, i_at, i_bt, p_s_cmd, p_r_cmd, K_sa, K_sb, K_at, K_bt)``; ok False
    (the internal fault) when a request or conductance is not finite."""
    K_sa = min(max(K_sa, 0.0), b.K_max_sa)
    K_sb = min(max(K_sb, 0.0), b.K_max_sb)
    K_at = min(max(K_at, 0.0), b.K_max_at)
    K_bt = min(max(K_bt, 0.0), b.K_max_bt)
    if (abs(v) < b.v_stop and v_ref != 0.0 and stroke_ahead_of(b.stroke, x, v_ref)
            and mode == prev_mode and prev_mode != MODE_OFF):
        # start-up search (module docstring): standing still under a motion command, the
        # load estimate is only a lower bound (an end stop or friction carries the rest):
        # the request of the mode's driving node rises at search_rate until the piston moves
        rise = b.search_rate * dt
        if (mode == MODE_LSRE or mode == MODE_PLSRE) and prev_p_r > b.p_crack:
            p_r_cmd = max(p_r_cmd, prev_p_r + rise)
        else:
            p_s_cmd = max(p_s_cmd, prev_p_s + rise)
    p_r_cmd = min(max(p_r_cmd, b.p_crack), b.p_r_max)
    # the pump must be able to feed the makeup through the reducing valve
    p_s_cmd = min(max(p_s_cmd, b.p_standby, p_r_cmd + b.P_min), b.p_max)
    if not math.isfinite(K_sa + K_sb + K_at + K_bt + p_s_cmd + p_r_cmd):
        return False, 0.0, 0.0, 0.0, 0.0, p_s_cmd, p_r_cmd, K_sa, K_sb, K_at, K_bt
    fwd = flow_forward(mode)
    return (True, _current(K_sa, b.K_max_sa, b.i_max_sa, inv, 0 if fwd[0] else 1),
            _current(K_sb, b.K_max_sb, b.i_max_sb, inv, 2 if fwd[1] else 3),
            _current(K_at, b.K_max_at, b.i_max_at, inv, 4 if fwd[2] else 5),
            _current(K_bt, b.K_max_bt, b.i_max_bt, inv, 6 if fwd[3] else 7),
            p_s_cmd, p_r_cmd, K_sa, K_sb, K_at, K_bt)


_finish = entry(finish_sample)  #: compiled (or plain, see models.compiled)


@jitable
def follow_up(b, direction, F, K_sa, K_sb, K_at, K_bt, inlet_sa, inlet_sb, inlet_at, inlet_bt, p_a, p_b, x, v,
              v_ref):
    """Anti-cavitation follow-up of the CVMs (docs/discrete_controller.md): with a load that
    overruns the motion (it assists the mode's direction: direction x F < 0) and the piston faster
    than the reference, the valves that feed the inlet chamber (``inlet_*``) pass the flow of the
    measured speed (:func:`follow_up_gain`), at most K_max.  Returns the four conductances."""
    grow = follow_up_gain(v, v_ref)
    p_fed = p_a if direction > 0 else p_b  # the inlet chamber
    if not follows_up(grow, direction, F, p_fed, b.p_follow_up, b.stroke, x, v_ref):
        return K_sa, K_sb, K_at, K_bt
    return (min(grow * K_sa, b.K_max_sa) if inlet_sa else K_sa, min(grow * K_sb, b.K_max_sb) if inlet_sb else K_sb,
            min(grow * K_at, b.K_max_at) if inlet_at else K_at, min(grow * K_bt, b.K_max_bt) if inlet_bt else K_bt)


def _check_params_type(params: Any, cls: type) -> Any:
    if not isinstance(params, cls):
        raise ParameterError(f"params must be a {cls.__name__}, got {type(params).__name__}")
    return params


class Controller:
    """Base of all controllers; subclasses implement :meth:`_compute`.

    Subclass contract: ``_compute(meas, v_ref, dt) -> (K4, p_s_cmd, mode, p_r_cmd)``
    with ``K4`` the four wanted conductances (sa, sb, at, bt) and ``p_r_cmd`` the
    return-line request (:attr:`p_crack` for the powered modes); ``_capability``
    returns the largest achievable (v_lo <= 0 <= v_hi) for the present sample;
    ``_select(meas, v_target)`` updates the mode policy before the capability
    is evaluated; ``_extra_state`` / ``_set_extra_state`` serialise the
    subclass memory (a tuple of floats of fixed length ``_n_extra``).
    """

    params_class: type = ControllerParams
    _n_extra: int = 0

    def __init__(self, machine: Machine, params: ControllerParams | None = None,
                 log: Callable[[float, str], None] | None = None) -> None:
        if not isinstance(machine, Machine):
            raise ParameterError(f"machine must be a Machine, got {type(machine).__name__}")
        self.machine = machine
        self.params = resolve_tuning(_check_params_type(params if params is not None else self.params_class(),
                                                        self.params_class), machine)
        self.log = log
        cyl = machine.cylinder
        self.A_a, self.A_b, self.R = cyl.A_a, cyl.A_b, cyl.R
        self.stroke = cyl.stroke
        self.p_atm = machine.fluid.p_atm
        self.p_standby = machine.pump.p_min
        self.p_max = machine.pump.p_max
        self.q_max = machine.pump.q_max
        self.P_min = machine.control.P_min
        #: return-line floor: the return check's cracking pressure (seed 3.2, fig. 5.1)
        self.p_crack = machine.return_line.p_crack
        #: highest return pressure the makeup can hold: the reducing valve needs P_min
        #: below the pump's highest pressure
        self.p_r_max = max(self.p_crack, self.p_max - self.P_min)
        self.K_max = tuple(v.K_max for v in machine.valves.as_tuple())
        #: the anti-cavitation follow-up acts while the fed chamber is below this pressure [Pa]: the
        #: cavitation guard plus the controllable drop, p_cav + P_min (eq. 2.32, 2.37)
        self.p_follow_up = machine.control.p_cav + self.P_min
        #: start-up search rate of the driving node's request [Pa/s] (module docstring)
        self.search_rate = tuning_search_rate(machine)
        vs = machine.valves.as_tuple()
        #: what the compiled end of a sample reads (:func:`finish_sample`)
        self._bc = BaseConstants(*(float(x) for x in self.K_max + tuple(v.map.i_max for v in vs) + (
            self.p_crack, self.p_r_max, self.p_standby, self.p_max, self.P_min, self.search_rate, self.stroke,
            self.params.v_stop, self.p_follow_up)))
        #: inverse steady maps of the valves (:func:`inverse_tables`): (compiled path, plain path)
        self._inv_tables = (inverse_tables(machine), inverse_tables(machine, compiled=False))
        self._kernels: dict[str, tuple] = {}
        self.compiled = COMPILED
        self._bind("_finish", _finish, self._bc, self._inv_tables[0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0, 0.0,
                   0.0, 0.0, 0.0, 0, 0.0)
        self.reset()

    # ------------------------------------------------------------ kernels
    def _bind(self, name: str, kernel, *args) -> None:
        """Set attribute ``name`` to the kernel entry ``kernel`` (:mod:`models.compiled`) for
        arguments of the types of ``args`` (the controller's constant records first): the compiled
        machine code's entry point (:func:`models.compiled.specialize`), or the same function as
        plain Python when :attr:`compiled` is False."""
        self._kernels[name] = (kernel, args)
        setattr(self, name, specialize(kernel, *args) if self._compiled else pure(kernel))

    @property
    def compiled(self) -> bool:
        """Whether the per-sample kernels run compiled (numba, :mod:`models.compiled`); False runs
        the same source as plain Python (a test compares both in one process).  Settable; the
        default is :data:`models.compiled.COMPILED`."""
        return self._compiled

    @compiled.setter
    def compiled(self, value: bool) -> None:
        if not isinstance(value, bool):
            raise ParameterError(f"compiled must be a bool, got {value!r}")
        self._compiled = value and COMPILED
        #: the valves' inverse maps in the form the kernels' path indexes fastest
        self._inv = self._inv_tables[0 if self._compiled else 1]
        for name, (kernel, args) in list(self._kernels.items()):
            self._bind(name, kernel, *args)

    # ------------------------------------------------------------ public API
    def reset(self) -> None:
        """Back to power-on: no sample yet, v_ref 0, initial mode, no fault."""
        self._k_last = -1  # integer index of the last sample, -1 = none yet
        self._dt = self.params.sample_time
        self._v_ref = 0.0
        self._stopping = False  #: this sample ramps down under a stop command (set by _sample first)
        self._fault_code = _F_NONE
        self._fault_var = -1
        self._fault_value = 0.0
        self._fault_count = 0
        self._out = self._safe_output(fault=False)
        self._reset_extra()

    @property
    def output(self) -> ControllerOutput:
        """The output held since the last sample."""
        return self._out

    @property
    def fault(self) -> bool:
        return self._fault_code != _F_NONE

    @property
    def fault_count(self) -> int:
        """Number of samples that saw a bad measurement since reset()."""
        return self._fault_count

    @property
    def fault_reason(self) -> str:
        """Why the last faulted sample gave the safe output ('' when none)."""
        if self._fault_code == _F_NONE:
            return ""
        name = MEAS_NAMES[self._fault_var] if 0 <= self._fault_var < 7 else "output"
        return f"{_F_TEXT[self._fault_code]}: {name}={self._fault_value!r}"

    def safe_output(self, fault: bool = True) -> ControllerOutput:
        """The safe output (currents 0, standby, p_crack, mode 0) without changing state."""
        return self._safe_output(fault)

    def sample_index(self, t: float) -> int:
        """Integer sample index k of time t (``t_k = k sample_time <= t``)."""
        return int(math.floor(float(t) / self.params.sample_time + 1.0e-6))

    def step(self, t: float, meas: Any) -> ControllerOutput:
        """Advance to time ``t`` with measurement ``meas``; return the held output.

        Never raises for bad measurement values (it answers with the safe
        output); raises only if ``meas`` does not have the seven fields.
        """
        try:
            tf = float(t)
        except (TypeError, ValueError):
            tf = math.nan
        if not math.isfinite(tf):
            return self._out
        T = self.params.sample_time
        k = int(math.floor(tf / T + 1.0e-6))  # sample_index(tf)
        k_last = self._k_last
        if k <= k_last:
            return self._out
        dt = T * (k - k_last if k_last >= 0 else 1)
        self._k_last = k
        self._out = out = self._sample(tf, Measurement.from_any(meas), dt)
        return out

    def get_state(self) -> np.ndarray:
        """All controller memory as one flat float64 array (see set_state)."""
        head = [float(self._k_last), self._v_ref, float(self._fault_code),
                float(self._fault_var), self._fault_value, float(self._fault_count)]
        extra = [float(v) for v in self._extra_state()]
        if len(extra) != self._n_extra:  # pragma: no cover - subclass bug
            raise RuntimeError(f"{type(self).__name__}: extra state has {len(extra)} values, "
                               f"declared {self._n_extra}")
        return np.array(head + list(self._out.as_array()) + extra, dtype=np.float64)

    def set_state(self, state: Any) -> None:
        """Restore memory saved by :meth:`get_state` (of the same controller kind)."""
        s = np.asarray(state, dtype=np.float64).ravel()
        n = 6 + _N_OUT + self._n_extra
        if s.shape != (n,):
            raise ParameterError(f"state must have {n} values for {type(self).__name__}, "
                                 f"got shape {s.shape}")
        self._k_last = int(s[0])
        self._v_ref = float(s[1])
        self._fault_code = int(s[2])
        self._fault_var = int(s[3])
        self._fault_value = float(s[4])
        self._fault_count = int(s[5])
        self._out = ControllerOutput.from_array(s[6:6 + _N_OUT])
        self._set_extra_state(tuple(float(v) for v in s[6 + _N_OUT:]))

    # ------------------------------------------------------------ internals
    def _validate(self, m: Measurement) -> tuple[int, int, float]:
        vals = tuple(m)
        try:  # fast screen: a sum of numbers is finite only if every one is (else: look closer)
            fast = math.isfinite(sum(vals))
        except TypeError:
            fast = False
        if fast:
            lo = -self.p_atm
            if vals[1] >= lo and vals[2] >= lo and vals[3] >= lo and vals[4] >= lo:
                tol = self.params.x_tol
                if -tol <= vals[5] <= self.stroke + tol:
                    return _F_NONE, -1, 0.0
        for i, v in enumerate(vals):
            if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                return _F_NONFINITE, i, v if isinstance(v, float) else math.nan
        for i in (1, 2, 3, 4):
            if vals[i] < -self.p_atm:
                return _F_PRESSURE, i, float(vals[i])
        tol = self.params.x_tol
        if not -tol <= vals[5] <= self.stroke + tol:
            return _F_POSITION, 5, float(vals[5])
        return _F_NONE, -1, 0.0

    def _raise_fault(self, t: float, code: int, var: int, value: float) -> ControllerOutput:
        new = self._fault_code == _F_NONE
        self._fault_code, self._fault_var, self._fault_value = code, var, value
        self._fault_count += 1
        self._v_ref = 0.0
        self._reset_extra()
        if new:
            msg = f"t={t:.6g} s: safe output ({self.fault_reason})"
            _log.warning("%s: %s", type(self).__name__, msg)
            if self.log is not None:
                try:
                    self.log(t, msg)
                except Exception:  # a failing log callback must not kill the run
                    _log.exception("controller log callback failed")
        return self._safe_output(fault=True)

    def _safe_output(self, fault: bool) -> ControllerOutput:
        return ControllerOutput(0.0, 0.0, 0.0, 0.0, self.p_standby, self.p_crack, MODE_OFF, fault)

    def _sample(self, t: float, m: Measurement, dt: float) -> ControllerOutput:
        code, var, value = self._validate(m)
        if code != _F_NONE:
            return self._raise_fault(t, code, var, value)
        if self._fault_code != _F_NONE:
            if self.params.fault_latch:
                self._fault_count += 1
                return self._safe_output(fault=True)
            self._fault_code, self._fault_var, self._fault_value = _F_NONE, -1, 0.0
        meas = _tuple_new(Measurement, map(float, m))  # Measurement._make (from_any gave seven fields)
        p = self.params
        dv_max = p.accel_limit * dt
        stop = abs(meas.v_cmd) < p.v_stop
        if stop and abs(self._v_ref) <= dv_max:
            # stop command with the reference at rest: close everything, standby pressure,
            # policies restart
            self._v_ref = 0.0
            self._reset_extra()
            return self._safe_output(fault=False)
        # rate limiter on the command (a stop command: on 0, the reference ramps down first),
        # then the controller's own saturation
        v_target = self._v_ref + min(max((0.0 if stop else meas.v_cmd) - self._v_ref, -dv_max), dv_max)
        self._dt = dt  # time since the last sample, for the subclasses' filters
        self._stopping = stop  # the mode policies make no decision while the reference ramps down
        self._select(meas, v_target)
        out = self._output(meas, v_target, dt)
        if out is None:
            return self._raise_fault(t, _F_INTERNAL, -1, math.nan)
        prev = self._out
        if stop and (out.p_s_cmd > prev.p_s_cmd or out.p_r_cmd > prev.p_r_cmd):
            # a stop ramp never raises a pressure request (the start-up search of a piston that
            # stands still, a new mode's set point): each stays at most where it was
            out = out._replace(p_s_cmd=min(out.p_s_cmd, prev.p_s_cmd), p_r_cmd=min(out.p_r_cmd, prev.p_r_cmd))
        return out

    def _output(self, meas: Measurement, v_target: float, dt: float) -> ControllerOutput | None:
        """The output of a sample under a motion command (None: the internal fault): the
        capability saturates the rate-limited command, the subclass computes the wanted
        conductances and requests, :func:`finish_sample` (compiled) the rest.  A controller whose
        whole sample is one kernel overrides this."""
        v_lo, v_hi = self._capability(meas)
        v_ref = min(max(v_target, v_lo), v_hi)
        self._v_ref = v_ref
        K4, p_s_cmd, mode, p_r_cmd = self._compute(meas, v_ref, dt)
        mode = int(mode)
        prev = self._out
        return self._held(self._finish(self._bc, self._inv, float(K4[0]), float(K4[1]), float(K4[2]),
                                       float(K4[3]), float(p_s_cmd), float(p_r_cmd), mode, v_ref, meas.v, meas.x,
                                       prev.p_s_cmd, prev.p_r_cmd, prev.mode, dt), mode, v_ref)

    @staticmethod
    def _held(r: tuple, mode: int, v_ref: float) -> ControllerOutput | None:
        """The ControllerOutput of a :func:`finish_sample` result (None if not ok)."""
        if not r[0]:
            return None
        return _tuple_new(ControllerOutput, (r[1], r[2], r[3], r[4], r[5], r[6], mode, False, r[7], r[8], r[9], r[10],
                                             v_ref))

    def stroke_ahead(self, x: float, v_ref: float) -> bool:
        """The piston is further than SEARCH_END_FRACTION of the stroke from the end that a motion
        at v_ref heads for (there the end cap, not the load, stops it; :func:`stroke_ahead_of`)."""
        return stroke_ahead_of(self.stroke, x, v_ref)

    # ------------------------------------------------ subclass hooks (defaults)
    def _reset_extra(self) -> None:
        pass

    def _extra_state(self) -> tuple[float, ...]:
        return ()

    def _set_extra_state(self, s: tuple[float, ...]) -> None:
        pass

    def _select(self, meas: Measurement, v_target: float) -> None:
        pass

    def _capability(self, meas: Measurement) -> tuple[float, float]:
        return (-math.inf, math.inf)

    def _compute(self, meas: Measurement, v_ref: float, dt: float):  # pragma: no cover
        raise NotImplementedError


def params_from_kwargs(cls: type, **kw: Any) -> Any:
    """Build a frozen params dataclass, naming unknown parameters in the error."""
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(kw) - names)
    if unknown:
        raise ParameterError(f"unknown parameter(s) {unknown} for {cls.__name__}; "
                             f"known: {sorted(names)}")
    return cls(**kw)
