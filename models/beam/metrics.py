"""Vibration and velocity metrics after an event (a mode switch, a load step).

All functions take sampled signals (t increasing) and the event time; they
are used on tip deflection / modal coordinate (vibration) and on the beam or
piston velocity (the velocity dip of fig. 7.3, 7.5).
"""
from __future__ import annotations

import numpy as np

from models.machines import ParameterError, require_finite, require_positive


def _window(t, y, t0: float, t1: float | None):
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 2:
        raise ParameterError(f"t and signal must be 1-D of equal length >= 2, got {t.shape}, {y.shape}")
    if np.any(np.diff(t) <= 0):
        raise ParameterError("t must be strictly increasing")
    require_finite("t_event", t0)
    t1 = t[-1] if t1 is None else t1
    m = (t >= t0) & (t <= t1)
    if m.sum() < 2:
        raise ParameterError(f"window [{t0!r}, {t1!r}] holds fewer than 2 samples")
    return t[m], y[m]


def peak(t, y, t_event: float = -np.inf, t_end: float | None = None, baseline: float = 0.0) -> float:
    """max |y - baseline| over [t_event, t_end]."""
    _, yw = _window(t, y, max(t_event, np.asarray(t)[0]), t_end)
    return float(np.max(np.abs(yw - baseline)))


def rms(t, y, t_event: float = -np.inf, t_end: float | None = None, baseline: float = 0.0) -> float:
    """Time-weighted RMS of y - baseline over [t_event, t_end] (trapezoidal rule)."""
    tw, yw = _window(t, y, max(t_event, np.asarray(t)[0]), t_end)
    e = (yw - baseline) ** 2
    return float(np.sqrt(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(tw)) / (tw[-1] - tw[0])))


def velocity_dip(t, v, t_event: float, t_end: float | None = None, pre_window: float | None = None) -> dict:
    """Velocity dip after an event.

    ``v_pre`` is the mean velocity over ``pre_window`` before the event (default:
    one tenth of the post-event window); ``dip`` = v_pre - min v after the event
    (> 0 when the motion slows down; <= 0 when it never falls below v_pre),
    ``relative`` = dip / |v_pre|, and ``rms`` the RMS of the shortfall
    max(v_pre - v, 0) after the event.
    """
    t = np.asarray(t, dtype=float)
    v = np.asarray(v, dtype=float)
    t_end = t[-1] if t_end is None else t_end
    pw = 0.1 * (t_end - t_event) if pre_window is None else require_positive("pre_window", pre_window)
    _, vpre = _window(t, v, t_event - pw, t_event)
    v_pre = float(np.mean(vpre))
    tw, vw = _window(t, v, t_event, t_end)
    dip = v_pre - float(np.min(vw))
    short = np.maximum(v_pre - vw, 0.0)
    return dict(v_pre=v_pre, v_min=float(np.min(vw)), t_min=float(tw[np.argmin(vw)]), dip=dip,
                relative=dip / abs(v_pre) if v_pre != 0.0 else np.inf,
                rms=rms(tw, short))


def settling_time(t, y, t_event: float, band: float | None = None, rel_band: float = 0.05,
                  final: float | None = None) -> float:
    """Time after ``t_event`` from which |y - final| stays within the band.

    ``final`` defaults to the last sample; ``band`` (absolute) defaults to
    ``rel_band`` times the peak deviation |y - final| after the event.
    Returns 0 if the signal never leaves the band, and inf if it is still
    outside at the last sample (not settled within the record).
    """
    tw, yw = _window(t, y, t_event, None)
    f = float(yw[-1]) if final is None else float(final)
    dev = np.abs(yw - f)
    b = rel_band * float(dev.max()) if band is None else require_positive("band", band)
    outside = np.nonzero(dev > b)[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == dev.size - 1:
        return float("inf")
    return float(tw[last + 1] - t_event)
