"""Cylinder chambers: volumes, compressibility, cavitation floor, friction, end stops.

Chamber volumes (eq. 5.13-5.14; the thesis writes CV_b = V0_b - A_b x with its
V0_b measured at x = 0; here ``Cylinder.V0_b`` is the dead volume at full
extension, see models.machines.Cylinder):

    V_a = V0_a + A_a x,      V_b = V0_b + A_b (stroke - x),

each limited from below by ``V_min = MIN_VOLUME_FRACTION * V0`` with a C1
rounding (so a piston driven past an end stop never gives V <= 0).

Compressibility (eq. 5.16-5.17): for every hydraulic node of volume V,

    dp/dt = B_eff(p) / V * (Q_in - Q_out - dV/dt)   (in terms of the state w below).

``B_eff``: without air it is ``Fluid.bulk_modulus`` (thesis assumption 5: a
constant effective bulk modulus).  With entrained air (``air_fraction`` a0 > 0
at atmospheric pressure) the usual composite oil + polytropic-air model is
used (e.g. Merritt, Hydraulic Control Systems, 1967; surveyed as the
"Merritt/Nykanen" model by Gholizadeh, Burton & Schoenau, Int. J. Fluid Power
12(3), 2011): with P = p + p_atm absolute, the air volume per oil volume is
``r = a0/(1-a0) (p_atm/P)^(1/n)`` and, in series compliance,

    1/B_eff = 1/(1+r) * 1/B_oil + r/(1+r) * 1/(n P).

Cavitation floor.  A pressure state whose compliance grows near the floor
(p' = B s(p)/V n with s -> 0) has a *positive* Jacobian eigenvalue while the
void collapses, which an implicit method at 1 ms cannot follow (it stays stuck
at the floor).  The node state is therefore a pseudo-pressure w (B times the
volumetric strain) with dw/dt = B_eff(p)/V * n, and the physical pressure is

    p = P(w) = p_vapour + b ln(1 + exp((w - p_vapour)/b)),   b = CAV_BAND,

so p > p_vapour always, p = w to within b exp(-(w - p_vapour)/b) (below 1 Pa
0.2 MPa above the floor), and for w < p_vapour the state holds the void
volume, V_void ~ V (p_vapour - w)/B, which must be refilled before the
pressure rises (mass is conserved).  The Jacobian d(w')/dw = B/V n'(p) P'(w)
is never positive for constant B.  The time at the floor is integrated as
``int (1 - P'(w)) dt`` (P' = logistic((w - p_vapour)/b): 1/2 at w = p_vapour,
-> 1 in the void).  CAV_BAND = 0.02 MPa is assumed (air-release band of
mineral oil is of this order).

Friction (eq. 5.20, F_f = a1 (p_a - p_b) + a2 p_b + C v, Bonchis et al.):
as printed the seal terms do not change sign with the velocity, so they would
push the piston during retraction.  Deviation (documented): the seal terms are
taken as magnitudes times a smooth sign of v,

    F_f = (|a1 (p_a - p_b)| + |a2 p_b|) tanh(v / v_smooth) + C v,

so that F_f v >= 0 always (friction always dissipates).  |.| is smoothed to
keep the Jacobian continuous, but only inside a band |x| < e, e = 10 N
(``_ABS_EPS``, assumed; 10 N is a1 x 0.17 MPa or a2 x 0.33 MPa for the
backhoe):

    sabs(x) = |x|                     for |x| >= e,
    sabs(x) = 2 x^2/e - |x|^3/e^2     for |x| <  e.

Derivation: an even C1 function with sabs(0) = 0, sabs'(0) = 0 and value e,
slope 1 at |x| = e: a x^2 + b |x|^3 with a e^2 + b e^3 = e and
2 a e + 3 b e^2 = 1 gives b = -1/e^2, a = 2/e.  It is monotone in |x|
(slope |x|/e (4 - 3|x|/e) > 0) and 0 <= |x| - sabs(x) = |x| (1 - |x|/e)^2 <= 4e/27,
so away from zero the seal friction equals eq. 5.20 exactly.  (The earlier
sqrt(x^2 + e^2) - e was biased by -e for |x| >> e: about 20 N below eq. 5.20
on the two seal terms, e.g. 820.9 N for 840 N.)

End stops: one-sided spring-damper at x < 0 and x > stroke; the damper acts
only in contact and the contact force never pulls:
F_stop = max(0, k(-x) - c v) for x < 0, -max(0, k(x - stroke) + c v) for
x > stroke (positive F_stop pushes the piston towards extension).
"""
from __future__ import annotations

import math

from models.machines import Cylinder, EndStop, Fluid, Friction
from models.compiled import jitable

__all__ = [
    "MIN_VOLUME_FRACTION",
    "CAV_BAND",
    "chamber_volumes",
    "bulk_modulus",
    "pressure_from_state",
    "cavitation_indicator",
    "friction_force",
    "end_stop_force",
    "friction_slope",
    "end_stop_slopes",
    "hydraulic_stiffness",
]

MIN_VOLUME_FRACTION = 0.05  #: assumed: V_min = 5 % of the dead volume
CAV_BAND = 0.02e6  #: [Pa] assumed width of the cavitation (air-release) band above p_vapour
_ABS_EPS = 10.0  #: [N] assumed: |.| of each seal term rounded (C1) below 10 N only, exact above


@jitable
def _soft_min_volume(V_raw: float, V_min: float) -> tuple[float, float]:
    """max(V_raw, V_min) rounded C1 on [0, 2 V_min]; returns (V, dV/dV_raw)."""
    if V_raw >= 2.0 * V_min:
        return V_raw, 1.0
    if V_raw <= 0.0:
        return V_min, 0.0
    return V_min + V_raw * V_raw / (4.0 * V_min), V_raw / (2.0 * V_min)


@jitable
def chamber_volumes(cyl: Cylinder, x: float, v: float) -> tuple[float, float, float, float]:
    """(V_a, V_b, dV_a/dt, dV_b/dt) [m^3, m^3/s] of eq. 5.13-5.14 with minimum volume."""
    Va, ga = _soft_min_volume(cyl.V0_a + cyl.A_a * x, MIN_VOLUME_FRACTION * cyl.V0_a)
    Vb, gb = _soft_min_volume(cyl.V0_b + cyl.A_b * (cyl.stroke - x), MIN_VOLUME_FRACTION * cyl.V0_b)
    return Va, Vb, ga * cyl.A_a * v, -gb * cyl.A_b * v


@jitable
def bulk_modulus(fluid: Fluid, p: float) -> float:
    """Effective bulk modulus [Pa] at gauge pressure p, without the cavitation factor."""
    a0 = fluid.air_fraction
    if a0 <= 0.0:
        return fluid.bulk_modulus
    P = max(p + fluid.p_atm, 1.0)
    r = a0 / (1.0 - a0) * (fluid.p_atm / P) ** (1.0 / fluid.polytropic_n)
    return (1.0 + r) / (1.0 / fluid.bulk_modulus + r / (fluid.polytropic_n * P))


@jitable
def pressure_from_state(fluid: Fluid, w: float) -> tuple[float, float]:
    """(p, dp/dw): physical pressure [Pa] from the node state w (see module docstring)."""
    x = (w - fluid.p_vapour) / CAV_BAND
    if x > 35.0:
        return w, 1.0
    if x < -35.0:
        return fluid.p_vapour + CAV_BAND * math.exp(x), math.exp(x)
    e = math.exp(x)
    return fluid.p_vapour + CAV_BAND * math.log1p(e), e / (1.0 + e)


@jitable
def cavitation_indicator(fluid: Fluid, w: float) -> float:
    """1 - dP/dw in [0, 1]: about 1 in the void (at the floor), 0 well above it."""
    return 1.0 - pressure_from_state(fluid, w)[1]


@jitable
def _sabs(x: float) -> float:
    """|x| rounded C1 inside |x| < _ABS_EPS only (module docstring)."""
    a = abs(x)
    if a >= _ABS_EPS:
        return a
    return a * a * (2.0 - a / _ABS_EPS) / _ABS_EPS


@jitable
def friction_force(fr: Friction, p_a: float, p_b: float, v: float) -> float:
    """Cylinder friction [N] opposing v (eq. 5.20, with the dissipative sign fix)."""
    seal = _sabs(fr.a1 * (p_a - p_b)) + _sabs(fr.a2 * p_b)
    return seal * math.tanh(v / fr.v_smooth) + fr.C * v


@jitable
def friction_slope(fr: Friction, p_a: float, p_b: float, v: float) -> float:
    """d friction_force / dv at fixed pressures [N s/m] (>= 0)."""
    u = v / fr.v_smooth
    if abs(u) > 40.0:  # sech^2 below 1e-34: the seal term is flat (and cosh would overflow at ~710)
        return fr.C
    seal = _sabs(fr.a1 * (p_a - p_b)) + _sabs(fr.a2 * p_b)
    c = math.cosh(u)
    return seal / (fr.v_smooth * c * c) + fr.C


@jitable
def hydraulic_stiffness(cyl, B_a: float, B_b: float, V_a: float, V_b: float, g_a: float = 1.0,
                        g_b: float = 1.0) -> float:
    """-d F_hyd / d x of the trapped chambers [N/m] (> 0): extending by dx lowers p_a by
    B_a A_a dx / V_a and raises p_b by B_b A_b dx / V_b (eq. 5.16-5.17 with no flow), so
    F_hyd = p_a A_a - p_b A_b falls by (B_a A_a^2 / V_a + B_b A_b^2 / V_b) dx.  ``g_a``, ``g_b``:
    dP/dw of each chamber (1 above the cavitation band, 0 in the void: a chamber at the vapour
    floor is no spring)."""
    return g_a * B_a * cyl.A_a ** 2 / V_a + g_b * B_b * cyl.A_b ** 2 / V_b


#: penetration [m] above which the end-cap contact stiffens (assumed: the cap, the rod and the
#: pin take the load in series; a linear spring would let a load far beyond the machine push the
#: piston centimetres through the cap): F = k d (1 + (d / END_STOP_D0)^2)
END_STOP_D0 = 1.0e-3


@jitable
def end_stop_slopes(stop: EndStop, stroke: float, x: float, v: float) -> tuple[float, float]:
    """(dF_stop/dx, dF_stop/dv) of :func:`end_stop_force` [N/m, N s/m] (0 outside contact)."""
    if x < 0.0 or x > stroke:
        if end_stop_force(stop, stroke, x, v) == 0.0:
            return 0.0, 0.0  # separating: the contact pulls nothing
        d = -x if x < 0.0 else x - stroke
        return -stop.stiffness * (1.0 + 3.0 * (d / END_STOP_D0) ** 2), -stop.damping
    return 0.0, 0.0


@jitable
def end_stop_force(stop: EndStop, stroke: float, x: float, v: float) -> float:
    """Contact force [N] on the piston from the end caps (positive towards extension).

    Progressive spring with damping: k d (1 + (d/d0)^2) - c v_in (d the penetration,
    v_in its rate; never pulling).  At a few tenths of a millimetre (normal stops) it is the
    linear stop within a few %; a load of 1e7 N stops the backhoe crowd within 5 mm."""
    if x < 0.0:
        d = -x
        return max(0.0, stop.stiffness * d * (1.0 + (d / END_STOP_D0) ** 2) - stop.damping * v)
    if x > stroke:
        d = x - stroke
        return -max(0.0, stop.stiffness * d * (1.0 + (d / END_STOP_D0) ** 2) + stop.damping * v)
    return 0.0
