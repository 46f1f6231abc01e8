"""Modal model of a hinged-free Euler-Bernoulli beam with a tip mass (thesis 7.3).

The beam (fig. 7.1) is hinged at s = 0 and free at s = L, where it carries a
tip mass ``M_tip`` (point mass) and optionally a rotary inertia ``I_tip``.
Bending stiffness EI(s) and mass per length m(s) may vary along the beam.

Discretisation
--------------
Hermite cubic beam elements (nodal DOFs w, w' = dw/ds), consistent mass,
matrices integrated by 4-point Gauss quadrature so that a non-uniform EI(s),
m(s) given as callables is handled. The hinge removes the transverse DOF
w(0); the rotation at the hinge stays free.  The generalised eigenproblem
K phi = omega^2 M phi of the constrained system then has one zero eigenvalue,
the rigid rotation w = s theta, and the flexural modes.

Mass normalisation (eq. 7.3-7.4): phi_i^T M phi_j = delta_ij and
phi_i^T K phi_j = omega_i^2 delta_ij, where M includes the tip mass
(the m_tip delta(x - L) term of eq. 7.3).

Rigid-body mode (eq. 7.6-7.7): phi_0(s) q_0 = s theta, so that phi_0 = s/sqrt(J)
with J = int m s^2 ds + M_tip L^2 + I_tip (the mass moment of inertia about
the hinge).  Because K r = 0 for the rigid vector r (Hermite cubics represent
a straight line exactly), every flexural mode is M-orthogonal to r:
int m s phi_i ds + M_tip L phi_i(L) + I_tip phi_i'(L) = 0.  This is the
separation the thesis uses: the rigid rotation and the flexural modes are
inertially uncoupled (a floating frame whose axis is the mean rotation), and
couple only through the actuator force, the actuator kinematics (eq. 7.18)
and gravity.  Terms quadratic in the small deflection (centrifugal
stiffening, Coriolis) are neglected, as in eq. 7.1.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Union

import numpy as np
from scipy.linalg import eigh

from models.machines import ParameterError, require_nonnegative, require_positive, require_range

Profile = Union[float, Callable[[np.ndarray], np.ndarray]]

# 4-point Gauss-Legendre on [0, 1]
_GX, _GW = np.polynomial.legendre.leggauss(4)
_GX = 0.5 * (_GX + 1.0)
_GW = 0.5 * _GW


def _hermite(xi: np.ndarray, h: float):
    """Hermite cubic shape functions N (4, n) and their second derivative
    d2N/ds2 (4, n) at local coordinates xi in [0, 1] of an element of length h."""
    xi = np.asarray(xi, dtype=float)
    N = np.array([
        1 - 3 * xi**2 + 2 * xi**3,
        h * (xi - 2 * xi**2 + xi**3),
        3 * xi**2 - 2 * xi**3,
        h * (-xi**2 + xi**3),
    ])
    dN = np.array([
        (-6 * xi + 6 * xi**2) / h,
        1 - 4 * xi + 3 * xi**2,
        (6 * xi - 6 * xi**2) / h,
        -2 * xi + 3 * xi**2,
    ])
    d2N = np.array([
        (-6 + 12 * xi) / h**2,
        (-4 + 6 * xi) / h,
        (6 - 12 * xi) / h**2,
        (-2 + 6 * xi) / h,
    ])
    return N, dN, d2N


def _profile(name: str, p: Profile, s: np.ndarray) -> np.ndarray:
    if callable(p):
        v = np.asarray(p(s), dtype=float) * np.ones_like(s)
    else:
        v = float(p) * np.ones_like(s)
    if not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        bad = v[~(np.isfinite(v) & (v > 0))][0]
        raise ParameterError(f"{name} must be finite and > 0 along the beam, got {bad!r}")
    return v


@dataclass(frozen=True)
class BeamParameters:
    """Beam data in SI.  ``EI`` [N m^2] and ``mass_per_length`` [kg/m] are
    constants or callables of the arc length s [m] (non-uniform beam)."""

    length: float  #: L [m]
    EI: Profile  #: bending stiffness [N m^2]
    mass_per_length: Profile  #: m_b(s) [kg/m]
    tip_mass: float = 0.0  #: M_tip [kg]
    tip_inertia: float = 0.0  #: rotary inertia of the tip body about its own centre [kg m^2]
    n_elements: int = 40  #: finite elements along the beam

    def __post_init__(self) -> None:
        require_positive("beam.length", self.length)
        require_nonnegative("beam.tip_mass", self.tip_mass)
        require_nonnegative("beam.tip_inertia", self.tip_inertia)
        if not isinstance(self.n_elements, (int, np.integer)) or self.n_elements < 1:
            raise ParameterError(f"beam.n_elements must be an integer >= 1, got {self.n_elements!r}")
        s = np.linspace(0.0, self.length, 9)
        _profile("beam.EI", self.EI, s)
        _profile("beam.mass_per_length", self.mass_per_length, s)


def assemble(p: BeamParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Global stiffness and consistent mass matrices, unconstrained.

    DOF order: (w_0, w'_0, w_1, w'_1, ..., w_N, w'_N).  Returns (K, M, nodes).
    The tip mass adds M_tip to the w_N diagonal, the tip inertia I_tip to w'_N.
    """
    ne = int(p.n_elements)
    nodes = np.linspace(0.0, p.length, ne + 1)
    ndof = 2 * (ne + 1)
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    N, _, d2N = _hermite(_GX, 1.0)  # placeholders, recomputed per h below
    for e in range(ne):
        s0, s1 = nodes[e], nodes[e + 1]
        h = s1 - s0
        N, _, d2N = _hermite(_GX, h)
        sg = s0 + h * _GX
        EI = _profile("beam.EI", p.EI, sg)
        m = _profile("beam.mass_per_length", p.mass_per_length, sg)
        w = _GW * h
        Ke = (d2N * (EI * w)) @ d2N.T
        Me = (N * (m * w)) @ N.T
        idx = slice(2 * e, 2 * e + 4)
        K[idx, idx] += Ke
        M[idx, idx] += Me
    M[-2, -2] += p.tip_mass
    M[-1, -1] += p.tip_inertia
    return K, M, nodes


@dataclass(frozen=True)
class ModalBeam:
    """Modal data of the hinged-free beam (computed by :func:`modal_analysis`).

    ``omega[i]``, ``shapes[:, i]`` are the i-th flexural mode (i = 0 is the
    first flexural mode, thesis i = 1), mass normalised (eq. 7.3-7.4) as full
    nodal vectors (w, w') including the hinge DOF (= 0).
    """

    params: BeamParameters
    J: float  #: moment of inertia about the hinge [kg m^2]
    S1: float  #: first moment of mass about the hinge, int m s ds + M_tip L [kg m]
    mass: float  #: total mass [kg]
    omega: np.ndarray  #: flexural natural frequencies [rad/s]
    shapes: np.ndarray  #: (ndof, n) mass-normalised flexural shapes
    gamma: np.ndarray  #: gravity participation int m phi_i ds + M_tip phi_i(L) [sqrt(kg)]
    nodes: np.ndarray = field(repr=False)

    @property
    def n_modes(self) -> int:
        return int(self.omega.size)

    def shape_at(self, s: float, derivative: int = 0) -> np.ndarray:
        """phi_i(s) (or phi_i'(s) for derivative=1) of every retained mode."""
        L = self.params.length
        s = float(s)
        if not -1e-12 * L <= s <= L * (1 + 1e-12):
            raise ParameterError(f"position on the beam must be in [0, {L}], got {s!r}")
        s = min(max(s, 0.0), L)
        nodes = self.nodes
        e = min(int(np.searchsorted(nodes, s, side="right")) - 1, nodes.size - 2)
        h = nodes[e + 1] - nodes[e]
        xi = np.array([(s - nodes[e]) / h])
        N, dN, _ = _hermite(xi, h)
        shp = N[:, 0] if derivative == 0 else dN[:, 0]
        return shp @ self.shapes[2 * e: 2 * e + 4, :]

    def truncated(self, n_modes: int) -> "ModalBeam":
        """The same beam keeping only the first ``n_modes`` flexural modes (0 = rigid)."""
        if not 0 <= n_modes <= self.n_modes:
            raise ParameterError(f"n_modes must be in [0, {self.n_modes}], got {n_modes!r}")
        return ModalBeam(self.params, self.J, self.S1, self.mass, self.omega[:n_modes].copy(),
                         self.shapes[:, :n_modes].copy(), self.gamma[:n_modes].copy(), self.nodes)


def modal_analysis(p: BeamParameters, n_modes: int = 3) -> ModalBeam:
    """Rigid-body inertia and the first ``n_modes`` flexural modes (eq. 7.2-7.7)."""
    if not isinstance(n_modes, (int, np.integer)) or n_modes < 0:
        raise ParameterError(f"n_modes must be an integer >= 0, got {n_modes!r}")
    K, M, nodes = assemble(p)
    ndof = K.shape[0]
    if n_modes + 1 > ndof - 1:
        raise ParameterError(
            f"n_modes={n_modes} needs more finite elements than beam.n_elements={p.n_elements}")
    # rigid rotation r = (s, 1) at each node; unit vector u = (1, 0): w = 1
    r = np.zeros(ndof)
    r[0::2] = nodes
    r[1::2] = 1.0
    u = np.zeros(ndof)
    u[0::2] = 1.0
    J = float(r @ M @ r)
    S1 = float(r @ M @ u)
    mass = float(u @ M @ u)
    free = np.arange(1, ndof)  # hinge: w_0 = 0, rotation free
    Kr = K[np.ix_(free, free)]
    Mr = M[np.ix_(free, free)]
    lam, vec = eigh(Kr, Mr, subset_by_index=[0, n_modes])
    # lam[0] is the rigid rotation (0 up to round-off); drop it
    shapes = np.zeros((ndof, n_modes))
    shapes[free, :] = vec[:, 1:]
    # sign convention: positive deflection at the tip (or max |w| if the tip is a node)
    for i in range(n_modes):
        w = shapes[0::2, i]
        ref = w[-1] if abs(w[-1]) > 1e-9 * np.max(np.abs(w)) else w[np.argmax(np.abs(w))]
        if ref < 0:
            shapes[:, i] *= -1.0
    omega = np.sqrt(np.maximum(lam[1:], 0.0))
    gamma = shapes.T @ M @ u
    return ModalBeam(p, J, S1, mass, omega, shapes, gamma, nodes)


def natural_frequencies(EI: float, mass_per_length: float, length: float, tip_mass: float,
                        n_modes: int = 3, n_elements: int = 40) -> np.ndarray:
    """Flexural natural frequencies [rad/s] of a uniform hinged-free beam with a
    tip point mass, from the finite-element modal solver of this module."""
    p = BeamParameters(length=length, EI=require_positive("EI", EI),
                       mass_per_length=require_positive("mass_per_length", mass_per_length),
                       tip_mass=tip_mass, n_elements=n_elements)
    if not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise ParameterError(f"n_modes must be an integer >= 1, got {n_modes!r}")
    return modal_analysis(p, n_modes).omega


def hinged_free_tip_mass_equation(bL: float, mu: float) -> float:
    """Frequency equation of a uniform hinged-free beam with a tip point mass.

    w = A sin(b s) + B sinh(b s) satisfies w(0) = w''(0) = 0.  At s = L,
    w''(L) = 0 gives B = A sin(bL)/sinh(bL); the tip mass gives the shear
    condition EI w'''(L) = M_tip w_tt(L) = -M_tip omega^2 w(L) with
    omega^2 = EI b^4 / m, i.e. w'''(L) = -(M_tip/m) b^4 w(L).  Eliminating A, B::

        sin(bL) cosh(bL) - cos(bL) sinh(bL) + 2 mu bL sin(bL) sinh(bL) = 0,

    mu = M_tip/(m L).  mu = 0 gives tan(bL) = tanh(bL); mu -> inf gives
    sin(bL) = 0 (the tip becomes a pin).  Divided by cosh(bL) to stay finite.
    """
    return (math.sin(bL) - math.cos(bL) * math.tanh(bL)
            + 2.0 * mu * bL * math.sin(bL) * math.tanh(bL))


def analytical_frequencies(EI: float, mass_per_length: float, length: float, tip_mass: float,
                           n_modes: int = 3) -> np.ndarray:
    """Roots of :func:`hinged_free_tip_mass_equation` (brentq), as rad/s."""
    from scipy.optimize import brentq

    mu = tip_mass / (mass_per_length * length)
    f = lambda x: hinged_free_tip_mass_equation(x, mu)  # noqa: E731
    roots = []
    grid = np.linspace(0.5, (n_modes + 2) * math.pi, 4000)
    vals = [f(x) for x in grid]
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if fa == 0.0 or fa * fb < 0.0:
            roots.append(brentq(f, a, b, xtol=1e-14))
            if len(roots) == n_modes:
                break
    bL = np.array(roots)
    return (bL / length) ** 2 * math.sqrt(EI / mass_per_length)
