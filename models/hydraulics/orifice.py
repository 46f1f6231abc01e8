"""Turbulent orifice flow with a C1 laminar regularisation (eq. 5.12).

Thesis eq. 5.12 (the extraction lost the roots) reads, for every EHPV,
``Q = K sgn(dp) sqrt(|dp|)`` with ``dp`` the pressure drop in the positive flow
direction.  The square root has an infinite slope at dp = 0, which makes the
Jacobian of the actuator ODE singular and implicit integrators fail whenever a
valve sees a vanishing pressure drop (regeneration with valves wide open).

Regularisation (no events, Hopsan/Simscape practice): inside the laminar band
``|dp| < p_l`` the root is replaced by the odd cubic

    Q = K sqrt(p_l) (5/4 z - 1/4 z^3),    z = dp / p_l.

Derivation: with Q = K (a dp + b dp^3), matching value and slope of
K sqrt(dp) at dp = p_l gives ``a p_l + b p_l^3 = sqrt(p_l)`` and
``a + 3 b p_l^2 = 1/(2 sqrt(p_l))``, so ``b = -1/(4 p_l^(5/2))`` and
``a = 5/(4 sqrt(p_l))``.  The blend is odd, monotone (dQ/ddp =
K (5 - 3 z^2)/(4 sqrt(p_l)) > 0 on |z| <= 1), C1 at |dp| = p_l, and its slope at
dp = 0 is finite: 5 K / (4 sqrt(p_l)).  Above p_l the flow is exactly eq. 5.12.

Functions accept numpy arrays (vectorised) or floats; ``*_scalar`` variants are
plain-float fast paths used inside the ODE right-hand side (numpy per-call
overhead dominates for a 4-valve system) and are tested against the
vectorised ones.
"""
from __future__ import annotations

import math

import numpy as np
from models.compiled import jitable

__all__ = [
    "orifice_flow",
    "orifice_dflow",
    "orifice_flow_scalar",
    "orifice_dflow_scalar",
]


def orifice_flow(K, dp, p_laminar):
    """Flow [m^3/s] through conductance ``K`` [m^3/(s sqrt(Pa))] at drop ``dp`` [Pa].

    Positive ``dp`` gives positive flow (eq. 5.12); C1 cubic blend for
    ``|dp| < p_laminar``.  Vectorised over K and dp.
    """
    K = np.asarray(K, dtype=float)
    dp = np.asarray(dp, dtype=float)
    pl = float(p_laminar)
    adp = np.abs(dp)
    turb = np.sign(dp) * np.sqrt(adp)
    z = dp / pl
    lam = math.sqrt(pl) * (1.25 * z - 0.25 * z**3)
    return K * np.where(adp >= pl, turb, lam)


def orifice_dflow(K, dp, p_laminar):
    """dQ/d(dp) of :func:`orifice_flow` (finite everywhere, continuous)."""
    K = np.asarray(K, dtype=float)
    dp = np.asarray(dp, dtype=float)
    pl = float(p_laminar)
    adp = np.abs(dp)
    with np.errstate(divide="ignore"):
        turb = 0.5 / np.sqrt(np.maximum(adp, pl))
    z = dp / pl
    lam = (1.25 - 0.75 * z * z) / math.sqrt(pl)
    return K * np.where(adp >= pl, turb, lam)


@jitable
def orifice_flow_scalar(K: float, dp: float, p_laminar: float) -> float:
    """Plain-float version of :func:`orifice_flow`."""
    if dp >= p_laminar:
        return K * math.sqrt(dp)
    if dp <= -p_laminar:
        return -K * math.sqrt(-dp)
    z = dp / p_laminar
    return K * math.sqrt(p_laminar) * (1.25 * z - 0.25 * z * z * z)


@jitable
def orifice_dflow_scalar(K: float, dp: float, p_laminar: float) -> float:
    """Plain-float version of :func:`orifice_dflow`."""
    a = abs(dp)
    if a >= p_laminar:
        return 0.5 * K / math.sqrt(a)
    z = dp / p_laminar
    return K * (1.25 - 0.75 * z * z) / math.sqrt(p_laminar)


@jitable
def smooth_clip01(z: float, w: float = 0.1) -> float:
    """Clip z to [0, 1] with C1 quadratic rounding of half-width ``w`` at both corners.

    0 for z <= -w, (z + w)^2 / (4 w) on [-w, w], z on [w, 1 - w],
    1 - (1 + w - z)^2 / (4 w) on [1 - w, 1 + w], 1 above.
    """
    if z <= -w:
        return 0.0
    if z < w:
        return (z + w) * (z + w) / (4.0 * w)
    if z <= 1.0 - w:
        return z
    if z < 1.0 + w:
        u = 1.0 + w - z
        return 1.0 - u * u / (4.0 * w)
    return 1.0


@jitable
def soft_clip01_exact(z: float, w: float = 0.01, w_low: float | None = None) -> float:
    """Clip z to [0, 1], exact (identity) on [2 w_low, 1 - 2w], exactly 0 for z <= 0 and 1 for z >= 1.

    C1 cubic rounding y = z^2/w_low - z^3/(4 w_low^2) on [0, 2 w_low] (value 0
    and slope 0 at z = 0, value 2 w_low and slope 1 at z = 2 w_low; monotone),
    and the mirrored cubic of half-width ``w`` on [1 - 2w, 1] at the top.
    ``w_low`` defaults to ``w`` (symmetric rounding).  Requires
    2 (w + w_low) <= 1.
    """
    wl = w if w_low is None else w_low
    if z <= 0.0:
        return 0.0
    if z >= 1.0:
        return 1.0
    if z < 2.0 * wl:
        return z * z / wl - z * z * z / (4.0 * wl * wl)
    if z > 1.0 - 2.0 * w:
        u = 1.0 - z
        return 1.0 - (u * u / w - u * u * u / (4.0 * w * w))
    return z
