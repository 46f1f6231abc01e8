"""Electro-hydraulic poppet valve (EHPV): steady map and second-order dynamics.

Steady map (fig. 5.6, numbers lost in the extraction; the machine file gives a
monotone table, ``Valve.map``): ``f(i, Phi) = K_max * frac_Phi(i)`` with linear
interpolation in the current table, a dead band (fraction 0 up to the first
current where the table leaves 0) and saturation at ``i_max`` (last current).

Dynamics (eq. 5.11, conductance independent of dp above 0.4 MPa):

    K'' + 2 zeta omega_n K' + omega_n^2 K = omega_n^2 f(i, Phi),

omega_n = 72.05 rad/s, zeta = 1.25 (seed 5.3.3).  The system is over-damped,
so its impulse response is non-negative with unit integral: from rest, any
target in [0, K_max] keeps K(t) in [0, K_max] - the state cannot wind up.  The
actuator still limits the *output* to [0, K_max] and, after every step,
projects a state that left the band (only possible from a user-set state) back
onto it with zero rate (anti-windup).

Flow direction Phi (fig. 5.3: forward = side port -> nose, reverse = nose ->
side).  Convention of this project, per valve (the valve block of fig. 5.1 is
built so that the *normal* flow of every valve is forward):

==== ============================ ===================================
valve side port (inlet, forward)    forward when (dp of eq. 5.12 > 0)
==== ============================ ===================================
sa   supply node                    p_s > p_a
sb   supply node                    p_s > p_b
at   head chamber a                 p_a > p_r
bt   rod chamber b                  p_b > p_r
==== ============================ ===================================

So reverse flow occurs in K_sb during HSRE (b -> supply) and in K_at during
LSRE (return -> a).  Inside the ODE the target switches between the forward
and reverse curves with a smooth blend ``0.5 (1 + tanh(dp / (0.2 p_laminar)))`` so
that a direction change is not an event.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from models.machines import ParameterError, Valve
from models.compiled import jitable

__all__ = [
    "check_current",
    "steady_conductance",
    "current_for_conductance",
    "direction_weight",
    "valve_rates",
]


def _number(value, name: str, what: str) -> float:
    """``value`` as a float that is not NaN; ParameterError naming "``name`` ``what``" otherwise."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} {what} must be a number, got {value!r}") from None
    if math.isnan(x):
        raise ParameterError(f"{name} {what} must not be NaN, got {value!r}")
    return x


def check_current(valve: Valve, i: float, name: str = "valve", clip: bool = False) -> float:
    """Validate a solenoid current [A] against ``[0, i_max]`` of the valve map.

    NaN always raises; out-of-range values raise unless ``clip`` is true, in
    which case they are clipped into the range (for controllers).
    """
    v = _number(i, name, "current")
    i_max = valve.map.i_max
    if v < 0.0 or v > i_max:
        if clip:
            return min(max(v, 0.0), i_max)
        raise ParameterError(f"{name} current must be in [0, {i_max}] A, got {i!r}")
    return v


def steady_conductance(valve: Valve, i: float, forward: bool = True, name: str = "valve",
                       clip: bool = False) -> float:
    """Steady-state conductance f(i, Phi) [m^3/(s sqrt(Pa))] of fig. 5.6 (table)."""
    v = check_current(valve, i, name, clip)
    frac = valve.map.forward if forward else valve.map.reverse
    return valve.K_max * float(np.interp(v, valve.map.current, frac))


@functools.lru_cache(maxsize=256)
def inverse_table(valve: Valve, forward: bool) -> tuple[tuple, tuple]:
    """(fractions, currents) of the inverse map, once per valve (a controller asks every sample)."""
    cur = np.asarray(valve.map.current, dtype=float)
    fr = np.asarray(valve.map.forward if forward else valve.map.reverse, dtype=float)
    # dead-band edge: last index where the fraction is still 0
    j = int(np.nonzero(fr <= 0.0)[0][-1]) if np.any(fr <= 0.0) else 0
    fr, cur = fr[j:], cur[j:]
    # keep the first current of any flat segment (smallest current giving that K)
    keep = np.concatenate(([True], np.diff(fr) > 0.0))
    return tuple(fr[keep].tolist()), tuple(cur[keep].tolist())


def current_for_conductance(valve: Valve, K_wanted: float, forward: bool = True,
                            name: str = "valve") -> float:
    """Inverse steady map: the smallest current giving conductance ``K_wanted``.

    Monotone.  ``K_wanted <= 0`` gives the dead-band edge current (valve just
    closed, ready to open); ``K_wanted`` above the largest conductance of the
    curve gives ``i_max``.  NaN raises :class:`ParameterError`.
    """
    k = _number(K_wanted, name, "K_wanted")
    fr, cur = inverse_table(valve, forward)
    return inverse_current(k, valve.K_max, fr, cur, valve.map.i_max)


@jitable
def inverse_current(k: float, K_max: float, fr, cur, i_max: float) -> float:
    """The inverse map of :func:`current_for_conductance` on its table ``(fr, cur)`` of
    :func:`inverse_table` (``k`` a float, not NaN; tuples or arrays; compiled callers:
    :func:`models.control.base.finish_sample`)."""
    if len(fr) == 1:
        return float(cur[0]) if k <= 0.0 else i_max
    frac = k / K_max
    if frac >= fr[-1]:
        return float(cur[-1]) if frac <= fr[-1] else i_max
    return table_interp(max(frac, 0.0), fr, cur)


@jitable
def table_interp(x: float, xs, ys) -> float:
    """Piecewise-linear table y(x), held constant outside [xs[0], xs[-1]] (np.interp for a
    strictly increasing xs; scalar, for the compiled kernels; xs, ys tuples or arrays)."""
    n = len(xs)
    if x <= xs[0]:
        return float(ys[0])
    if x >= xs[n - 1]:
        return float(ys[n - 1])
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    return float(ys[lo] + (ys[hi] - ys[lo]) * (x - xs[lo]) / (xs[hi] - xs[lo]))


DIRECTION_WIDTH = 0.2  #: assumed: forward/reverse blend width as a fraction of p_laminar


@jitable
def direction_weight(dp: float, p_laminar: float) -> float:
    """Weight of the forward curve, 0.5 (1 + tanh(dp / (0.2 p_laminar))), in [0, 1]."""
    return 0.5 * (1.0 + math.tanh(dp / (DIRECTION_WIDTH * p_laminar)))


@jitable
def valve_rates(K: float, Kd: float, target: float, omega_n: float, zeta: float) -> tuple[float, float]:
    """Right-hand side of eq. 5.11 as two first-order equations: (K', K'')."""
    return Kd, omega_n * omega_n * (target - K) - 2.0 * zeta * omega_n * Kd
