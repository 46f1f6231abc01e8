"""Non-dimensional actuator-beam model of thesis 7.5-7.7 (eq. 7.21-7.45).

Notation: A = A_b cos(gamma) (so A_a cos(gamma) = R A), R = A_a/A_b the area
ratio, R_f the total fluid resistance (R_f Q = P, thesis "R" of eq. 7.21),
V the chamber capacitance volume (one value for both chambers, as eq. 7.32-7.33
use one K_C), beta the effective bulk modulus, P_s the supply pressure,
phi_1(L_a) the mass-normalised first flexural mode at the rod eye.

Derivation (re-done; the extraction lost the squares)
----------------------------------------------------
Reference frequency and time (eq. 7.21-7.22): omega_r = A^2 L_a^2 R_f / J,
t_r = 1/omega_r, T = omega_r t.

Dimensionless variables: p = P/P_s, Q_k = Q R_f/P_s (eq. 7.26),
Phi = A^3 L_a^3 R_f^2 theta/(P_s J) (7.29), Omega = dPhi/dT,
Z_i = A^3 L_a^2 R_f^2 phi_i(L_a) q_i/(P_s J) (7.30).  Note A R_f omega_r L_a /P_s
is the factor that makes the continuity terms R A L_a cos.. dtheta/dt
dimensionless; Phi and Z_i are exactly (A R_f omega_r / P_s) (L_a theta) and
(A R_f omega_r / P_s) (phi_i(L_a) q_i).

Groups: K_C = V R_f omega_r/beta = V A^2 L_a^2 R_f^2/(beta J) (7.31);
K_Bi = omega_bi/omega_r (7.37); K_Mi = L_a^2/(J phi_i(L_a)^2) (7.39: the
mode's mass at the rod eye, 1/phi_i^2, over the rigid inertia referred to
the rod eye, J/L_a^2; a uniform beam with the rod eye at mid-length gives
0.55, the thesis's "typical 0.5").

Continuity (7.17 with 7.18) divided by P_s/R_f:
    K_C dp_a/dT + R Omega + R sum dZ_i/dT = Q_1 - Q_2           (7.32)
    K_C dp_b/dT -   Omega -   sum dZ_i/dT = Q_3 - Q_4           (7.33)
Rigid mode (7.7, 7.34) divided by P_s A L_a:  dOmega/dT = R p_a - p_b   (7.35)
Mode i (7.5) times A R_f omega_r phi_i(L_a)/(P_s omega_r^2):
    Z_i'' + 2 zeta_i K_Bi Z_i' + K_Bi^2 Z_i = (R p_a - p_b)/K_Mi = Omega'/K_Mi   (7.39)
Differentiating 7.35 and inserting 7.32-7.33:
    Omega'' + (1+R^2)/K_C (Omega + sum Z_i') = [R (Q_1-Q_2) + (Q_4-Q_3)]/K_C    (7.41)

With one flexural mode, matrix form (7.42), forcing u = R(Q_1-Q_2) + (Q_4-Q_3):
    [1 0; 0 K_C] [Z'' ; Omega''] + [2 zeta K_B, -1/K_M; 1+R^2, 0] [Z'; Omega']
      + [K_B^2, 0; 0, 1+R^2] [Z; Omega] = [0; u]
Characteristic equation det(s^2 M + s D + K) = 0 (7.43, corrected):
    K_C s^4 + 2 zeta K_B K_C s^3 + [K_B^2 K_C + (1+R^2)(1 + 1/K_M)] s^2
      + 2 zeta K_B (1+R^2) s + K_B^2 (1+R^2) = 0.
The printed 7.43 (and 7.45, dx2/dT = ... - K_B1 x1 ...) show K_B1 where K_B1^2
belongs.  "Linearised" here means the flows Q_k are treated as inputs (valve
flow-pressure gains neglected), which is what makes 7.42 linear.

The simulation (:func:`simulate_reduced`) integrates 7.32, 7.33, 7.35, 7.39
with the orifice flows of eq. 7.44 in terms of dimensionless conductances
k = K R_f / sqrt(P_s), so Q_1 = k_sa ssqrt(1 - p_a), Q_2 = k_at ssqrt(p_a - p_r),
Q_3 = k_sb ssqrt(1 - p_b), Q_4 = k_bt ssqrt(p_b - p_r); the printed 7.45 alone
is not closed (the flows need p_a and p_b, not only Omega' = R p_a - p_b).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from models.machines import ParameterError, require_finite, require_nonnegative, require_positive
from .modal import BeamParameters, modal_analysis


# ------------------------------------------------------------------ groups


@dataclass(frozen=True)
class NondimGroups:
    """Dimensionless groups of the reduced model (thesis 7.5)."""

    K_B1: float  #: first flexural frequency over the reference frequency (7.37)
    K_M1: float  #: modal mass coefficient (7.39)
    K_C: float  #: hydraulic capacitance (7.31)
    zeta_1: float  #: modal damping ratio of the first flexural mode
    R: float  #: cylinder area ratio A_a/A_b

    def __post_init__(self) -> None:
        require_positive("K_B1", self.K_B1)
        require_positive("K_M1", self.K_M1)
        require_positive("K_C", self.K_C)
        require_nonnegative("zeta_1", self.zeta_1)
        require_positive("R", self.R)


#: the chapter 7 study (7.7.1, 8.8): K_B1 = 2, K_M1 = 0.5, K_C = 0.1, zeta_1 = 0.6;
#: R is not printed with it: the telehandler boom cylinder's 1.69 is used (assumed).
CHAPTER7_STUDY = NondimGroups(K_B1=2.0, K_M1=0.5, K_C=0.1, zeta_1=0.6, R=1.69)


def reduced_matrices(g: NondimGroups) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, damping and stiffness matrices of eq. 7.42 for (Z_1, Omega)."""
    r2 = 1.0 + g.R**2
    M = np.array([[1.0, 0.0], [0.0, g.K_C]])
    D = np.array([[2.0 * g.zeta_1 * g.K_B1, -1.0 / g.K_M1], [r2, 0.0]])
    K = np.array([[g.K_B1**2, 0.0], [0.0, r2]])
    return M, D, K


def state_matrix(g: NondimGroups) -> np.ndarray:
    """State matrix of eq. 7.45 (corrected) for x = (Z_1, Z_1', Omega, Omega')."""
    M, D, K = reduced_matrices(g)
    Minv = np.linalg.inv(M)
    A = np.zeros((4, 4))
    # x = (Z, Z', Om, Om'): positions (Z, Om) at 0, 2; velocities at 1, 3
    pos, vel = [0, 2], [1, 3]
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[np.ix_(vel, pos)] = -Minv @ K
    A[np.ix_(vel, vel)] = -Minv @ D
    return A


def characteristic_polynomial(g: NondimGroups) -> np.ndarray:
    """Coefficients (s^4 .. s^0) of the corrected eq. 7.43."""
    r2 = 1.0 + g.R**2
    kb, kc, z = g.K_B1, g.K_C, g.zeta_1
    return np.array([kc, 2 * z * kb * kc, kb**2 * kc + r2 * (1.0 + 1.0 / g.K_M1),
                     2 * z * kb * r2, kb**2 * r2])


def coupled_eigenvalues(K_B1: float, K_M1: float, K_C: float, zeta_1: float, R: float) -> np.ndarray:
    """The four eigenvalues (dimensionless, per unit T) of the linearised reduced
    actuator-beam model eq. 7.42, from its state matrix, sorted by imaginary part."""
    ev = np.linalg.eigvals(state_matrix(NondimGroups(K_B1, K_M1, K_C, zeta_1, R)))
    return ev[np.lexsort((ev.real, ev.imag))]


# ------------------------------------------------------ dimensional mapping


@dataclass(frozen=True)
class DimensionalSystem:
    """A dimensional actuator + beam parameter set of the reduced model (SI).

    The beam is represented by its modal data (J, omega_1, phi_1(L_a)); when
    built by :func:`dimensional_from_groups` it also carries a finite-element
    :class:`BeamParameters` realising them.
    """

    J: float  #: inertia about the hinge [kg m^2]
    L_a: float  #: rod eye position [m]
    cos_gamma: float  #: linkage cosine (constant, linearised)
    A_b: float  #: rod-side area [m^2]
    R: float  #: area ratio A_a/A_b
    R_f: float  #: fluid resistance [Pa s/m^3]
    V: float  #: chamber volume [m^3]
    beta: float  #: bulk modulus [Pa]
    P_s: float  #: supply pressure [Pa]
    omega_1: float  #: first flexural frequency [rad/s]
    phi_a: float  #: phi_1(L_a) [1/sqrt(kg)]
    zeta_1: float  #: modal damping ratio
    beam: BeamParameters | None = None

    def __post_init__(self) -> None:
        for k in ("J", "L_a", "A_b", "R", "R_f", "V", "beta", "P_s", "omega_1"):
            require_positive(k, getattr(self, k))
        require_nonnegative("zeta_1", self.zeta_1)
        require_finite("phi_a", self.phi_a)
        if self.phi_a == 0.0:
            raise ParameterError("phi_a = 0: the rod eye is at a node of the first mode (K_M1 infinite)")
        if not 0.0 < self.cos_gamma <= 1.0:
            raise ParameterError(f"cos_gamma must be in (0, 1], got {self.cos_gamma!r}")

    @property
    def A(self) -> float:
        return self.A_b * self.cos_gamma

    @property
    def omega_r(self) -> float:
        """Reference frequency A^2 L_a^2 R_f / J [rad/s] (eq. 7.22)."""
        return self.A**2 * self.L_a**2 * self.R_f / self.J

    @property
    def t_r(self) -> float:
        """Reference time (eq. 7.21) [s]."""
        return 1.0 / self.omega_r

    def groups(self) -> NondimGroups:
        """Dimensionless groups (eq. 7.31, 7.37, 7.39)."""
        return NondimGroups(K_B1=self.omega_1 / self.omega_r,
                            K_M1=self.L_a**2 / (self.J * self.phi_a**2),
                            K_C=self.V * self.R_f * self.omega_r / self.beta,
                            zeta_1=self.zeta_1, R=self.R)

    # scale factors dimensional -> dimensionless
    @property
    def scale_rot(self) -> float:
        """Phi = scale_rot * L_a * theta; Z_1 = scale_rot * phi_a * q_1 (eq. 7.29-7.30)."""
        return self.A * self.R_f * self.omega_r / self.P_s

    def conductance_scale(self) -> float:
        """K [m^3/(s sqrt(Pa))] = k * conductance_scale() (k dimensionless)."""
        return math.sqrt(self.P_s) / self.R_f


def dimensional_from_groups(g: NondimGroups, *, beam_length: float = 7.0,
                            mass_per_length: float = 120.0, tip_mass: float = 400.0,
                            cos_gamma: float = 0.9, A_b: float = 5.596e-3, beta: float = 7.0e8,
                            P_s: float = 20.0e6, t_r: float = 0.02,
                            n_elements: int = 40) -> DimensionalSystem:
    """A dimensional parameter set whose groups are ``g`` (the inverse mapping).

    Chosen freely (defaults: a 7 m telehandler-like boom, telehandler boom
    cylinder rod area, 700 MPa oil, 20 MPa supply, t_r = 20 ms): the beam length,
    mass per length, tip mass, cos(gamma), A_b, beta, P_s and t_r.  Then
    omega_1 = K_B1/t_r fixes EI (frequencies scale with sqrt(EI)), the rod eye
    L_a is found (brentq, between the hinge and the first mode's node) such
    that L_a^2/(J phi_1(L_a)^2) = K_M1, R_f = omega_r J/(A^2 L_a^2) and
    V = K_C beta/(R_f omega_r).
    """
    from scipy.optimize import brentq

    L = beam_length
    base = BeamParameters(L, 1.0, mass_per_length, tip_mass, 0.0, n_elements)
    mb = modal_analysis(base, 1)
    J = mb.J

    def km(s):
        return s * s / (J * mb.shape_at(s)[0] ** 2)

    # K_M1 grows from its hinge value to infinity at the first mode's node
    ss = np.linspace(1e-3 * L, L, 400)
    ph = np.array([mb.shape_at(s)[0] for s in ss])
    idx = np.nonzero(np.sign(ph[:-1]) != np.sign(ph[1:]))[0]
    lo = ss[0]
    hi = ss[idx[0]] if idx.size else L
    if not km(lo) < g.K_M1 < km(hi):
        raise ParameterError(
            f"K_M1 = {g.K_M1!r} is not reachable with this beam (range {km(lo):.4g} .. "
            f"{km(hi):.4g}); change tip_mass or mass_per_length")
    L_a = brentq(lambda s: km(s) - g.K_M1, lo, hi, xtol=1e-12)
    omega_1 = g.K_B1 / t_r
    EI = (omega_1 / mb.omega[0]) ** 2
    beam = BeamParameters(L, EI, mass_per_length, tip_mass, 0.0, n_elements)
    phi_a = float(mb.shape_at(L_a)[0])
    A = A_b * cos_gamma
    omega_r = 1.0 / t_r
    R_f = omega_r * J / (A**2 * L_a**2)
    V = g.K_C * beta / (R_f * omega_r)
    return DimensionalSystem(J=J, L_a=L_a, cos_gamma=cos_gamma, A_b=A_b, R=g.R, R_f=R_f, V=V,
                             beta=beta, P_s=P_s, omega_1=omega_1, phi_a=phi_a, zeta_1=g.zeta_1,
                             beam=beam)


# ------------------------------------------------------------ valve programmes


def ssqrt(dp, delta: float = 1e-4):
    """Signed square root, regularised near 0 (laminar) so that the ODE stays smooth:
    dp/sqrt(|dp| + delta) -> sign(dp) sqrt(|dp|) for |dp| >> delta."""
    return dp / np.sqrt(np.abs(dp) + delta)


def ramp(T: float, T0: float, dT: float, k0: float, k1: float) -> float:
    """Linear change from k0 to k1 between T0 and T0 + dT (smoothstep-free, C0)."""
    if dT <= 0.0:
        return k0 if T < T0 else k1
    s = min(max((T - T0) / dT, 0.0), 1.0)
    return k0 + (k1 - k0) * s


@dataclass(frozen=True)
class ValveProgramme:
    """Dimensionless conductances k_sa, k_sb, k_at, k_bt as functions of T."""

    k_sa: Callable[[float], float]
    k_sb: Callable[[float], float]
    k_at: Callable[[float], float]
    k_bt: Callable[[float], float]
    name: str = ""
    T_event: float = 0.0  #: time of the mode change (start of the metrics window)

    def __call__(self, T: float) -> tuple[float, float, float, float]:
        return self.k_sa(T), self.k_sb(T), self.k_at(T), self.k_bt(T)


def pe_to_hsre_programme(T_switch: float = 20.0, dT_switch: float = 0.5, T_gap: float = 1.0,
                         k_pe: float = 0.5, k_hsre: float = 1.5,
                         dT_start: float = 1.0) -> ValveProgramme:
    """Fig. 7.2: PE (K_sa, K_bt open at k_pe), then the discrete switch to HSRE.

    The switch is break-before-make: K_bt (rod side to tank) closes within
    dT_switch from T_switch, and only T_gap later K_sb (supply to rod side)
    opens from closed, with K_sa, to k_hsre within dT_switch; K_bt and K_sb
    open together would short the supply to tank through the rod chamber.
    During the gap the rod-side flow path is interrupted -- the cause of the
    velocity disruption the thesis names in 8.8.

    The figure has no readable numbers (assumed): k_pe = 0.5 and k_hsre = 1.5
    make the steady HSRE speed about twice the PE speed (Omega 0.27 -> 0.52 at
    R = 1.69, no load), as the extender's 0.4 -> 0.8 m/s of 6.3; a poppet
    stroke (dT_switch) and a dead band/opening delay (T_gap) of about 10-40 ms
    (EHPV omega_n = 72 rad/s, zeta = 1.25, eq. 5.11; dead band of fig. 5.6)
    are 0.5 and 1 t_r for t_r of 20-40 ms.
    """
    T_open = T_switch + T_gap
    return ValveProgramme(
        k_sa=lambda T: ramp(T, 0.0, dT_start, 0.0, k_pe) if T < T_open
        else ramp(T, T_open, dT_switch, k_pe, k_hsre),
        k_sb=lambda T: ramp(T, T_open, dT_switch, 0.0, k_hsre),
        k_at=lambda T: 0.0,
        k_bt=lambda T: ramp(T, 0.0, dT_start, 0.0, k_pe) if T < T_switch
        else ramp(T, T_switch, dT_switch, k_pe, 0.0),
        name="PE->HSRE", T_event=T_switch)


def phsre_programme(T_switch: float = 20.0, dT_change: float = 15.0, k_pe: float = 0.5,
                    k_hsre: float = 1.5, k_sb0: float = 0.1, dT_start: float = 1.0) -> ValveProgramme:
    """Fig. 8.17: K_sa, K_sb and K_bt open from the start (PHSRE; K_sb at k_sb0);
    from T_switch K_bt closes gradually over dT_change while K_sa and K_sb open
    to the same HSRE openings as :func:`pe_to_hsre_programme`, so that both
    programmes go from (nearly) the same PE-like state to the same HSRE state,
    one abruptly and one with a flow path that is never interrupted.
    (Ramp durations and k_sb0 assumed: the figure has no readable numbers.)"""
    return ValveProgramme(
        k_sa=lambda T: ramp(T, 0.0, dT_start, 0.0, k_pe) if T < T_switch
        else ramp(T, T_switch, dT_change, k_pe, k_hsre),
        k_sb=lambda T: ramp(T, 0.0, dT_start, 0.0, k_sb0) if T < T_switch
        else ramp(T, T_switch, dT_change, k_sb0, k_hsre),
        k_at=lambda T: 0.0,
        k_bt=lambda T: ramp(T, 0.0, dT_start, 0.0, k_pe) if T < T_switch
        else ramp(T, T_switch, dT_change, k_pe, 0.0),
        name="PHSRE", T_event=T_switch)


# ----------------------------------------------------------------- simulation


def reduced_rhs(T: float, y: np.ndarray, g: NondimGroups, programme: ValveProgramme,
                p_r: float = 0.0) -> np.ndarray:
    """RHS for y = (Z_1, Z_1', Phi, Omega, p_a, p_b): eq. 7.32, 7.33, 7.35, 7.39, 7.44."""
    Z, Zd, _, Om, pa, pb = y
    k_sa, k_sb, k_at, k_bt = programme(T)
    Q1 = k_sa * ssqrt(1.0 - pa)
    Q2 = k_at * ssqrt(pa - p_r)
    Q3 = k_sb * ssqrt(1.0 - pb)
    Q4 = k_bt * ssqrt(pb - p_r)
    Omd = g.R * pa - pb
    Zdd = Omd / g.K_M1 - 2.0 * g.zeta_1 * g.K_B1 * Zd - g.K_B1**2 * Z
    pad = (Q1 - Q2 - g.R * Om - g.R * Zd) / g.K_C
    pbd = (Q3 - Q4 + Om + Zd) / g.K_C
    return np.array([Zd, Zdd, Om, Omd, pad, pbd])


def simulate_reduced(g: NondimGroups, programme: ValveProgramme, T_end: float = 50.0,
                     n_out: int = 5001, p_r: float = 0.0, y0: Sequence[float] | None = None,
                     rtol: float = 1e-8, atol: float = 1e-10) -> dict[str, np.ndarray]:
    """Integrate the reduced model from rest (pressures at p_r) and return
    T, Z1, dZ1, Phi, Omega, dOmega, p_a, p_b sampled on n_out points."""
    require_positive("T_end", T_end)
    y0 = np.array([0.0, 0.0, 0.0, 0.0, p_r, p_r] if y0 is None else y0, dtype=float)
    Tout = np.linspace(0.0, T_end, n_out)
    sol = solve_ivp(reduced_rhs, (0.0, T_end), y0, method="LSODA", t_eval=Tout,
                    args=(g, programme, p_r), rtol=rtol, atol=atol, max_step=0.05)
    if not sol.success:
        raise RuntimeError(f"reduced model integration failed: {sol.message}")
    Z, Zd, Phi, Om, pa, pb = sol.y
    return dict(T=sol.t, Z1=Z, dZ1=Zd, Phi=Phi, Omega=Om, dOmega=g.R * pa - pb, p_a=pa, p_b=pb)


# ------------------------------------------------- dimensional reference actuator


@dataclass(frozen=True)
class ChamberActuator:
    """Dimensional actuator of eq. 7.8-7.17 (orifices, compressibility, continuity)
    with constant chamber volume V (as the reduced model), supply P_s and return p_r.

    Used to run the chapter 7 study in dimensional form and compare with the
    non-dimensional model.  Pressures are relative to the static ones (7.9).
    """

    A_a: float
    A_b: float
    V: float
    beta: float
    P_s: float
    p_r: float = 0.0
    delta: float = 1e-4  #: laminar regularisation, as a fraction of P_s (same as ssqrt)

    def force(self, p_a: float, p_b: float) -> float:
        """F = P_a A_a - P_b A_b (eq. 7.8)."""
        return p_a * self.A_a - p_b * self.A_b

    def pressure_rates(self, p_a: float, p_b: float, x_dot: float,
                       K: tuple[float, float, float, float]) -> tuple[float, float]:
        """dP_a/dt, dP_b/dt from eq. 7.10-7.17 with conductances K = (K_sa, K_sb, K_at, K_bt)."""
        K_sa, K_sb, K_at, K_bt = K
        Ps, d = self.P_s, self.delta * self.P_s

        def q(k, dp):
            return k * dp / math.sqrt(abs(dp) + d)

        Qa = q(K_sa, Ps - p_a) - q(K_at, p_a - self.p_r)
        Qb = q(K_sb, Ps - p_b) - q(K_bt, p_b - self.p_r)
        c = self.beta / self.V
        return c * (Qa - self.A_a * x_dot), c * (Qb + self.A_b * x_dot)
