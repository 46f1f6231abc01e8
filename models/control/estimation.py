"""Signal conditioning of the controllers: load-estimate filter and rate limiter.

Small pure functions (SI units) used by the controllers that estimate the load
from the chamber pressures (discrete modes, chapter 9, CVMs); the reasoning is
in :class:`LoadFilterParams` and in :mod:`models.control.discrete`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from models.compiled import jitable
from models.control.base import ControllerParams
from models.machines import ParameterError, require_nonnegative, require_positive

__all__ = ["LoadFilterParams", "LoadEstimate", "LoadConstants", "load_update", "filter_update", "lowpass",
           "rate_limit", "track"]


@jitable
def lowpass(y: float, u: float, dt: float, tau: float) -> float:
    """One step of a first-order low-pass y' = (u - y)/tau, exact for u held over dt
    (zero-order hold: y_k+1 = y_k + (1 - exp(-dt/tau)) (u - y_k)); tau = 0 passes u."""
    if tau <= 0.0:
        return u
    return y - math.expm1(-dt / tau) * (u - y)


@jitable
def track(level: float, trend: float, u: float, dt: float, omega: float) -> tuple[float, float]:
    """One step of the critically damped type-2 tracking filter (bandwidth ``omega``):

        e = u - level,  trend' = omega^2 e,  level' = trend + 2 omega e,
        level/u = (2 omega s + omega^2) / (s + omega)^2

    It follows a ramp of u without steady lag (type 2: the trend state integrates
    the slope), unlike a first-order low-pass, which lags a ramp of slope r by
    tau r; above omega it attenuates like 2 omega / Omega.  Semi-implicit Euler
    (trend first), accurate for omega dt << 1; when omega dt > 0.25 (a long gap
    between samples) it restarts at u with no trend.  omega = inf passes u.
    Returns (level, trend)."""
    if not math.isfinite(omega) or omega * dt > 0.25:
        return u, 0.0
    e = u - level
    trend = trend + omega * omega * e * dt
    return level + (trend + 2.0 * omega * e) * dt, trend


@jitable
def rate_limit(prev: float, target: float, dt: float, rate: float) -> float:
    """``target`` limited to move at most ``rate * dt`` from ``prev``."""
    d = rate * dt
    return prev + min(max(target - prev, -d), d)


@dataclass(frozen=True)
class LoadFilterParams(ControllerParams):
    """Load-estimate conditioning (controllers that estimate the load, eq. 3.2).

    load_tau: 0.25 s, *designed* (docs/discrete_controller.md, "Load estimate"): time
        constant of the first-order filter on F = p_a A_a - p_b A_b used for the
        set points and the mode decisions.  In LSRE/PLSRE it is the integral time
        of the return-pressure loop (eq. 2.45 with the measured estimate is an
        integrator on the valve drops); it must be well above the return line's
        and pump's lags (tau_pump = 0.05 s, 10 ms sampling) and it averages the
        inertia spike M a of a command ramp (2000 kg x 2 m/s^2 = 4 kN for 0.07 s
        becomes about 1 kN) and the beam's vibration.  0 = unfiltered (old behaviour).
    p_r_rate: 5 MPa/s, *designed*: slew limit of the return pressure request
        p_r_cmd (both directions).  Chapter 9's crowd stroke raises the load by
        about 26 kN in 6.3 s, i.e. the eq. 2.45 request by 1.3 MPa/s
        (1/((R - 1) A_b) = 0.32 MPa/kN): 5 MPa/s follows it with reserve; it
        keeps the request slower than the pump (tau 0.05 s) can feed the makeup
        above it (p_s >= p_r_cmd + P_min).
    open_omega: 2 rad/s, *designed* (docs/discrete_controller.md, "Valve openings"):
        bandwidth of the ramp-tracking load estimate (:func:`track`) with which
        the valve openings are computed.  Below it the openings follow the load
        (a slowly rising chapter-9 load is tracked without lag, so the speed
        stays on the command); above it (the telehandler boom's 1 Hz bounce on
        the oil column, 6.3 rad/s: gain 0.6, and faster) the orifices keep their
        natural pressure-flow damping instead of being cancelled by a quasi-static
        inverse of the instantaneous load.
    makeup_margin: 0.1 MPa, *assumed*: LSRE/PLSRE (while regenerating) never ask for
        less than p_crack + makeup_margin.  Contract v2: a request at p_crack means
        "plain check", the makeup reducing valve is gated off (its fade-in band is
        0.05 MPa above p_crack, models.hydraulics.return_line, assumed there), and the
        makeup (A_a - A_b) v would come through the tank's anti-cavitation check with
        the return line below tank pressure: with an overrunning load the head chamber
        then cavitates.  Twice the fade-in band puts the reducer fully in.
    inertia_compensation: True, *designed* (issue 13): the estimate is the external load
        p_a A_a - p_b A_b - M dv/dt with M the machine's equivalent load mass
        (``load.mass``) and dv/dt the measured speed's change over the sample; without
        it the estimate carries the inertia force of every speed change, so a
        quasi-static inverse of it opens the valves further the harder the load
        accelerates and keeps them open after the acceleration ends: the speed
        overshoots (family test, docs/family.md; 63 mm machine of issue 13: 23 %).
        False: F = p_a A_a - p_b A_b (eq. 3.2, friction and inertia lumped in).
    """

    load_tau: float = 0.25
    p_r_rate: float = 5.0e6
    open_omega: float = 2.0
    makeup_margin: float = 0.1e6
    inertia_compensation: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.inertia_compensation, bool):
            raise ParameterError(f"inertia_compensation must be a bool, got {self.inertia_compensation!r}")
        require_nonnegative("load_tau", self.load_tau)
        require_positive("p_r_rate", self.p_r_rate)
        require_positive("open_omega", self.open_omega)
        require_nonnegative("makeup_margin", self.makeup_margin)


class LoadConstants(NamedTuple):
    """What the compiled load estimate (:func:`load_update`) reads of its controller (SI units)."""

    A_a: float
    A_b: float
    mass: float  #: the machine's equivalent load mass (inertia compensation) [kg]
    inertia_compensation: bool
    v_stop: float  #: below this measured speed the piston stands still
    load_tau: float
    open_omega: float
    p_r_lo: float  #: the return request's range
    p_r_hi: float


@jitable
def filter_update(lc, F, F_open, trend, p_r_last, started, F_raw, p_r_meas, dt, moving):
    """:meth:`LoadEstimate.update` on the estimate's state: ``(F, F_open, trend, p_r_last,
    started)`` after raw estimate ``F_raw``."""
    if started and not moving:
        return F_raw, F_raw, 0.0, p_r_last, started
    if not started:
        # bumpless: the return request starts from the measured return pressure
        return F_raw, F_raw, 0.0, min(max(p_r_meas, lc.p_r_lo), lc.p_r_hi), True
    F_open, trend = track(F_open, trend, F_raw, dt, lc.open_omega)
    return lowpass(F, F_raw, dt, lc.load_tau), F_open, trend, p_r_last, started


@jitable
def load_update(lc, state, meas, dt):
    """One sample of the load estimate (:meth:`LoadEstimating._update_load`): the state ``(F,
    F_raw, F_open, trend, p_r_last, started, v_last)`` (:attr:`LoadEstimate.s`) after the
    measurement ``meas``.  The raw estimate is F = p_a A_a - p_b A_b (eq. 3.2) less the inertia
    force M dv/dt of the measured speed change (``inertia_compensation``)."""
    F, _, F_open, trend, p_r_last, started, v_last = state
    v = meas.v
    F_raw = meas.p_a * lc.A_a - meas.p_b * lc.A_b
    if lc.inertia_compensation and started and dt > 0.0:
        F_raw -= lc.mass * (v - v_last) / dt
    F, F_open, trend, p_r_last, started = filter_update(lc, F, F_open, trend, p_r_last, started, F_raw, meas.p_r,
                                                         dt, abs(v) >= lc.v_stop)
    return F, F_raw, F_open, trend, p_r_last, started, v


def _state_field(i: int, doc: str) -> property:
    """Attribute i of LoadEstimate's state tuple."""

    def get(self):
        return self.s[i]

    def put(self, value) -> None:
        self.s = self.s[:i] + (value,) + self.s[i + 1:]

    return property(get, put, doc=doc)


class LoadEstimate:
    """Conditioned load estimate and return-request memory of one controller.

    Holds the raw estimate of the last sample ``F_raw``, its first-order
    low-pass ``F`` (time constant ``load_tau``: set points, mode decisions,
    capability), its ramp-tracking estimate ``F_open`` (bandwidth
    ``open_omega``: valve openings) and the last slew-limited return request.
    The filters start at the raw value at the first sample of a motion (after
    power-on, a stop command or a fault), so a controller started on a held load
    sees no filter transient.  State: 7 floats (:meth:`get_state`).
    """

    n_state = 7

    def __init__(self, params: LoadFilterParams, p_r_lo: float, p_r_hi: float, A_a: float = 0.0,
                 A_b: float = 0.0, mass: float = 0.0) -> None:
        self.params = params
        self.p_r_lo, self.p_r_hi = float(p_r_lo), float(p_r_hi)
        #: the estimate's constants (:func:`load_update`; A_a, A_b, mass: of the raw estimate)
        self.constants = LoadConstants(float(A_a), float(A_b), float(mass), params.inertia_compensation,
                                       float(params.v_stop), float(params.load_tau), float(params.open_omega),
                                       self.p_r_lo, self.p_r_hi)
        self.reset()

    def reset(self) -> None:
        #: the state (F, F_raw, F_open, trend, p_r_last, started, v_last) of :func:`load_update`
        self.s = (0.0, 0.0, 0.0, 0.0, self.p_r_lo, False, 0.0)

    F = _state_field(0, "filtered estimate [N] (set points, mode decisions, capability)")
    F_raw = _state_field(1, "raw estimate of the last sample [N]")
    F_open = _state_field(2, "ramp-tracking estimate [N] (valve openings)")
    trend = _state_field(3, "the tracking filter's slope state [N/s]")
    p_r_last = _state_field(4, "last slew-limited return request [Pa]")
    started = _state_field(5, "the filters run (a motion has started since the last reset)")
    v_last = _state_field(6, "measured speed of the last sample [m/s] (inertia compensation)")

    def update(self, F_raw: float, p_r_meas: float, dt: float, moving: bool = True) -> float:
        """New sample: returns the filtered estimate F.  While the piston stands still
        (``moving`` False: |v| below the stop threshold) the filters follow the raw
        estimate: no flow, no inertia, and a load that the end stop or friction still
        carries is only learnt as the pressure builds up, which the filter would slow
        down (the telehandler extender starting from its end stop: 1 s later).
        :func:`filter_update`."""
        F, _, F_open, trend, p_r_last, started, v_last = self.s
        F, F_open, trend, p_r_last, started = filter_update(self.constants, F, F_open, trend, p_r_last, started,
                                                            F_raw, p_r_meas, dt, moving)
        self.s = (F, F_raw, F_open, trend, p_r_last, started, v_last)
        return F

    def limit_return(self, p_r: float, dt: float) -> float:
        """Slew-limited return request (``p_r_rate``), remembered for the next sample."""
        self.p_r_last = p = rate_limit(self.p_r_last, p_r, dt, self.params.p_r_rate)
        return p

    def get_state(self) -> tuple[float, ...]:
        F, F_raw, F_open, trend, p_r_last, started, v_last = self.s
        return (F, F_raw, F_open, trend, p_r_last, float(started), v_last)

    def set_state(self, s) -> None:
        self.s = tuple(float(v) for v in s[:5]) + (bool(s[5]), float(s[6]))


class LoadEstimating:
    """Mixin of the controllers that estimate the load from the chamber pressures.

    Needs ``self._est`` (a :class:`LoadEstimate`) and ``self.A_a``, ``self.A_b``.
    """

    @property
    def _F(self) -> float:
        """Filtered load estimate (set points, mode decisions, capability)."""
        return self._est.s[0]

    @property
    def _F_open(self) -> float:
        """Ramp-tracking load estimate (valve openings)."""
        return self._est.s[2]

    @property
    def load(self) -> float:
        """The filtered load estimate of the last sample [N]."""
        return self._est.s[0]

    def load_estimate(self, m) -> float:
        """F = p_a A_a - p_b A_b (eq. 3.2, friction lumped into the load)."""
        return m.p_a * self.A_a - m.p_b * self.A_b

    def _update_load(self, meas) -> float:
        """Raw, filtered and ramp-tracking load estimates of this sample (models.control.discrete);
        the raw one less the inertia force M dv/dt of the measured speed change
        (``inertia_compensation``, LoadFilterParams): :func:`load_update`."""
        est = self._est
        est.s = load_update(est.constants, est.s, meas, self._dt)
        return est.s[0]

    def _new_estimate(self) -> LoadEstimate:
        """A LoadEstimate of this controller (return requests in [p_crack, p_r_max])."""
        return LoadEstimate(self.params, self.p_crack, self.p_r_max, self.A_a, self.A_b, self.machine.load.mass)

    def _limit_return(self, p_r: float, dt: float) -> float:
        """Slew-limited return request (p_r_rate), remembered for the next sample."""
        return self._est.limit_return(p_r, dt)
