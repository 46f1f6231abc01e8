"""Cylinder linkage: beam rotation and deflection -> piston stroke (eq. 7.18).

Geometry (fig. 7.1), ground frame with origin at the beam hinge, y up:

* the beam axis is at angle theta from the horizontal, unit vectors
  e1 = (cos theta, sin theta) along and n = (-sin theta, cos theta) normal;
* the cylinder base pivot is fixed at B = (base_x, base_y);
* the rod eye is on the beam at A = L_a e1 + h_a n (arc position L_a,
  offset h_a from the beam axis);
* pin-to-pin length l = |A - B|; piston position x = l - l_min, where
  ``l_min`` is the fully retracted pin-to-pin length (x = 0 retracted).

Flexural contribution: the beam deflection w(L_a) = sum phi_i(L_a) q_i moves
the rod eye along n, so to first order in w

    x(theta, q) = l(theta) - l_min + c(theta) w_a,   c = u . n = cos(gamma),

with u = (A - B)/l the cylinder axis and gamma the angle between the cylinder
and the beam normal.  Its time derivative is eq. 7.18::

    v = (dl/dtheta + dc/dtheta w_a) omega + cos(gamma) sum phi_i(L_a) dq_i/dt,

dl/dtheta = u . dA/dtheta = L_a u.n - h_a u.e1 (= L_a cos(gamma) for h_a = 0,
the moment arm of eq. 7.7).  The cylinder force F (positive pushing the rod
out) does virtual work F dx, so its generalised forces are F dx/dtheta on
the rotation and F cos(gamma) phi_i(L_a) on mode i (eq. 7.5, 7.7) -- the
same kinematic Jacobian, so that the power F v is exactly what the beam
receives.

:class:`ConstantArmLinkage` is the thesis's linearised linkage (L_a cos gamma
constant, eq. 7.18 about one angle) used by the non-dimensional model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from models.compiled import jitable
from models.machines import ParameterError, require_finite, require_positive


@jitable
def pin_jacobian(lk, theta: float, w_a: float):
    """(x, dx/dtheta, dx/dw_a) of a :class:`PinLinkage` ``lk`` (or its record) at angle theta and
    rod-eye deflection w_a (module docstring, eq. 7.18)."""
    ct, st = math.cos(theta), math.sin(theta)
    ax = lk.L_a * ct - lk.h_a * st
    ay = lk.L_a * st + lk.h_a * ct
    dx, dy = ax - lk.base_x, ay - lk.base_y
    l = math.hypot(dx, dy)
    ux, uy = dx / l, dy / l
    # e1 = (ct, st), n = (-st, ct), dA/dtheta = (-ay, ax)
    c = -ux * st + uy * ct
    arm = -ux * ay + uy * ax
    # dc/dtheta = du/dtheta . n + u . dn/dtheta, du/dtheta = (dA - u (u.dA))/l, dn/dtheta = -e1
    dux, duy = (-ay - ux * arm) / l, (ax - uy * arm) / l
    dc = -dux * st + duy * ct - (ux * ct + uy * st)
    return l - lk.l_min + c * w_a, arm + dc * w_a, c


@jitable
def constant_arm_jacobian(lk, theta: float, w_a: float):
    """(x, dx/dtheta, dx/dw_a) of a :class:`ConstantArmLinkage` (the thesis's linearised linkage)."""
    arm = lk.L_a * lk.cos_gamma
    return arm * (theta - lk.theta0) + lk.cos_gamma * w_a, arm, lk.cos_gamma


@dataclass(frozen=True)
class PinLinkage:
    """Pin-jointed cylinder between a ground pivot and the beam (SI units)."""

    base_x: float  #: base pivot, horizontal from the hinge [m]
    base_y: float  #: base pivot, vertical from the hinge [m]
    L_a: float  #: rod eye position along the beam from the hinge [m]
    h_a: float  #: rod eye offset from the beam axis (positive on the n side) [m]
    l_min: float  #: pin-to-pin length fully retracted [m]
    stroke: float  #: cylinder stroke [m]
    beam_length: float  #: L, to check that the rod eye is on the beam [m]

    def __post_init__(self) -> None:
        require_finite("linkage.base_x", self.base_x)
        require_finite("linkage.base_y", self.base_y)
        require_finite("linkage.h_a", self.h_a)
        require_positive("linkage.L_a", self.L_a)
        require_positive("linkage.l_min", self.l_min)
        require_positive("linkage.stroke", self.stroke)
        require_positive("linkage.beam_length", self.beam_length)
        if self.L_a > self.beam_length:
            raise ParameterError(
                f"linkage.L_a = {self.L_a!r} m puts the rod eye beyond the beam "
                f"(beam_length = {self.beam_length!r} m)")
        rA, rB = self.r_attach, self.r_base
        if rB == 0.0:
            raise ParameterError("linkage.base_x, base_y: the base pivot must not be at the hinge")
        lo, hi = abs(rA - rB), rA + rB
        # the linkage must pass x = 0 .. stroke without reaching a dead centre
        # (l = lo or hi: the cylinder in line with the hinge, zero moment arm)
        l_max = self.l_min + self.stroke
        if self.l_min <= lo:
            raise ParameterError(
                f"linkage.l_min = {self.l_min!r} m cannot be reached: the shortest pin-to-pin "
                f"length this geometry allows is {lo:.6g} m (dead centre)")
        if l_max >= hi:
            raise ParameterError(
                f"linkage.stroke = {self.stroke!r} m cannot be reached: l_min + stroke = "
                f"{l_max:.6g} m, the longest pin-to-pin length this geometry allows is {hi:.6g} m")

    # ---- geometry
    @property
    def r_attach(self) -> float:
        return math.hypot(self.L_a, self.h_a)

    @property
    def r_base(self) -> float:
        return math.hypot(self.base_x, self.base_y)

    def theta_of_x(self, x: float) -> float:
        """Beam angle at piston position x (rigid beam), on the branch where
        extension raises the beam (dl/dtheta > 0)."""
        l = self.l_min + float(x)
        rA, rB = self.r_attach, self.r_base
        c = (rA * rA + rB * rB - l * l) / (2.0 * rA * rB)
        if not -1.0 <= c <= 1.0:
            raise ParameterError(f"piston position x = {x!r} m is out of reach of the linkage")
        psi = math.acos(c)  # angle between A and B seen from the hinge, in (0, pi)
        return math.atan2(self.base_y, self.base_x) + psi - math.atan2(self.h_a, self.L_a)

    @property
    def theta_range(self) -> tuple[float, float]:
        """Beam angles at x = 0 and x = stroke."""
        return self.theta_of_x(0.0), self.theta_of_x(self.stroke)

    def _vectors(self, theta: float):
        ct, st = math.cos(theta), math.sin(theta)
        e1 = (ct, st)
        n = (-st, ct)
        ax = self.L_a * ct - self.h_a * st
        ay = self.L_a * st + self.h_a * ct
        dx, dy = ax - self.base_x, ay - self.base_y
        l = math.hypot(dx, dy)
        u = (dx / l, dy / l)
        dA = (-ay, ax)  # dA/dtheta
        return e1, n, u, l, dA

    def length(self, theta: float) -> float:
        return self._vectors(theta)[3]

    def cos_gamma(self, theta: float) -> float:
        """c = u . n, cosine of the angle between the cylinder and the beam normal."""
        _, n, u, _, _ = self._vectors(theta)
        return u[0] * n[0] + u[1] * n[1]

    def moment_arm(self, theta: float) -> float:
        """dl/dtheta [m]: moment of a unit cylinder force about the hinge (L_a cos gamma)."""
        _, _, u, _, dA = self._vectors(theta)
        return u[0] * dA[0] + u[1] * dA[1]

    def jacobian(self, theta: float, w_a: float) -> tuple[float, float, float]:
        """(x, dx/dtheta, dx/dw_a) at angle theta and rod-eye deflection w_a (:func:`pin_jacobian`)."""
        return pin_jacobian(self, theta, w_a)


@dataclass(frozen=True)
class ConstantArmLinkage:
    """Linearised linkage of the thesis: x = L_a cos(gamma) (theta - theta0) + cos(gamma) w_a."""

    L_a: float  #: rod eye position along the beam [m]
    cos_gamma: float  #: constant cosine of the cylinder-to-normal angle
    beam_length: float  #: [m]
    theta0: float = 0.0  #: beam angle at x = 0 [rad]

    def __post_init__(self) -> None:
        require_positive("linkage.L_a", self.L_a)
        require_positive("linkage.beam_length", self.beam_length)
        require_finite("linkage.theta0", self.theta0)
        if not 0.0 < float(self.cos_gamma) <= 1.0:
            raise ParameterError(f"linkage.cos_gamma must be in (0, 1], got {self.cos_gamma!r}")
        if self.L_a > self.beam_length:
            raise ParameterError(
                f"linkage.L_a = {self.L_a!r} m puts the rod eye beyond the beam "
                f"(beam_length = {self.beam_length!r} m)")

    def theta_of_x(self, x: float) -> float:
        return self.theta0 + float(x) / (self.L_a * self.cos_gamma)

    def moment_arm(self, theta: float) -> float:
        return self.L_a * self.cos_gamma

    def jacobian(self, theta: float, w_a: float) -> tuple[float, float, float]:
        return constant_arm_jacobian(self, theta, w_a)


def linkage_from_dict(d, beam_length: float, stroke: float) -> PinLinkage:
    """Build a :class:`PinLinkage` from a machine file's [linkage] section (SI dict)."""
    try:
        return PinLinkage(base_x=d["base_x"], base_y=d["base_y"], L_a=d["L_a"],
                          h_a=d.get("h_a", 0.0), l_min=d["l_min"], stroke=stroke,
                          beam_length=beam_length)
    except KeyError as exc:
        raise ParameterError(f"[linkage] lacks {exc.args[0]!r}") from None
