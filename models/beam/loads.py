"""Mechanical loads driven by the cylinder: :class:`FlexibleBeamLoad` and :class:`RigidMass`.

Both implement one protocol, :class:`PistonLoad` (as scipy's OdeSolver gives its subclasses one
interface): the load FMUs, the co-simulation master (which exchanges F_cyl in and x, v out every
communication step) and the monolithic plant (models/plant.py, which integrates the load's state
together with the actuator's) use only what it lists.

Sign conventions: F_cyl > 0 pushes the rod out (extension).  ``external`` is
a load that resists extension when positive: a force [N] on the rigid mass, a
moment about the hinge [N m] on the beam (e.g. digging resistance, payload).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import ClassVar, Protocol, Union, runtime_checkable

import numpy as np
from scipy.optimize import fsolve

from models.compiled import COMPILED, entry, jitable, pure, record, specialize
from models.machines import ParameterError, require_finite, require_nonnegative, require_positive
from .linkage import ConstantArmLinkage, PinLinkage, constant_arm_jacobian, linkage_from_dict, pin_jacobian
from .modal import BeamParameters, ModalBeam, modal_analysis

Linkage = Union[PinLinkage, ConstantArmLinkage]


@runtime_checkable
class PistonLoad(Protocol):
    """What every load on the piston provides.

    State: ``y``, the load's own ODE state (``state_names``; with ``atol`` and ``fd_scale``,
    per entry, for an integrator that carries it, e.g. the monolithic plant); the saved state
    ``get_state()`` is ``y``, the port work, then the time (time last, as FourValveActuator's),
    restored by ``set_state(s)``.  Properties ``t``, ``x``, ``v`` (piston position [m] and
    velocity [m/s]) and ``W_port``: the work [J] the cylinder force has done on the load since
    it was made, int F_cyl v dt with the load's own v over the steps it took (the load's end of
    the power bond F_cyl, v; the Actuator's end is its ``W_port``: their difference is the
    energy a co-simulation's coupling created, cosim.observers.PowerBondGuard).

    * ``step(dt, F_cyl, external=0.0, *, dF_dx=0.0, dF_dv=0.0, dF_dt=0.0)``: advance by dt with
      F_cyl and ``external`` held; the keywords are co-simulation interface terms (the cylinder
      force's sensitivity to the load's own motion within the step, and its ramp about the
      step's middle); a load that cannot use one refuses a non-zero value, naming it; adds the
      step's int F v dt to ``W_port``;
    * ``derivatives(t, y, F_cyl, external=0.0)``: the pure right-hand side dy/dt;
    * ``outputs(y=None)`` -> (x, v) of state y (default: now); ``named_outputs(y)`` -> a dict of
      what else the load shows at state y (the beam: angle, rate, tip deflection, modal
      coordinates; the rigid mass: nothing);
    * ``energy(y=None)``: mechanical energy [J] (kinetic plus the potential of the load's own
      constant force or gravity, and the elastic energy);
    * ``power(y, external)`` -> (P_damp, P_ext): the power [W] the load's internal damping
      dissipates and the power it delivers against ``external`` at state y (the plant's
      energy-balance accumulators E_damp, W_ext);
    * ``pin_impedance(external=0.0, y=None)`` -> (M_eff, F_load): the load as the piston feels
      it, M_eff a = F_cyl - F_load (a: the piston's acceleration), for an actuator that
      integrates the piston motion itself (impedance coupling, cosim);
    * ``static_hold(x0, external=0.0)`` -> (y, F_hold): at rest in static equilibrium with the
      piston exactly at x0 and the cylinder force that holds it; ``reset_hold(x0, external)``
      starts there and returns F_hold (``FourValveActuator.reset_hold``); ``rest_state(x0)``:
      at rest with the piston at x0, not necessarily in equilibrium (the beam undeformed);
    * ``default_external(machine)`` (class method): the external load a machine file gives it
      (the rigid mass: ``load.F_ext`` [N]; the beam: no moment).
    """

    kind: ClassVar[str]  #: "rigid" | "beam": the name a scenario or the plant uses
    state_names: tuple[str, ...]
    atol: np.ndarray
    fd_scale: np.ndarray

    @property
    def t(self) -> float: ...
    @property
    def x(self) -> float: ...
    @property
    def v(self) -> float: ...
    W_port: float
    def step(self, dt: float, F_cyl: float, external: float = 0.0, *, dF_dx: float = 0.0,
             dF_dv: float = 0.0, dF_dt: float = 0.0) -> None: ...
    def derivatives(self, t: float, y: np.ndarray, F_cyl: float, external: float = 0.0) -> np.ndarray: ...
    def outputs(self, y: np.ndarray | None = None) -> tuple[float, float]: ...
    def named_outputs(self, y: np.ndarray) -> dict[str, float]: ...
    def energy(self, y: np.ndarray | None = None) -> float: ...
    def power(self, y: np.ndarray, external: float) -> tuple[float, float]: ...
    def pin_impedance(self, external: float = 0.0, y: np.ndarray | None = None) -> tuple[float, float]: ...
    def static_hold(self, x0: float, external: float = 0.0) -> tuple[np.ndarray, float]: ...
    def reset_hold(self, x0: float, external: float = 0.0) -> float: ...
    def rest_state(self, x0: float) -> np.ndarray: ...
    def get_state(self) -> np.ndarray: ...
    def set_state(self, s) -> None: ...

# ------------------------------------------------------------- beam kernels
#: the flexible beam's scalars as the kernels see them: number of modes, J, S1, gravity, length,
#: external moment applied at the tip (see FlexibleBeamLoad)
BeamScalars = collections.namedtuple("BeamScalars", "n J S1 g L tip")
#: rows of the modal table (shape (5, n)): phi_i(L_a), phi_i(L), omega_i^2, 2 zeta_i omega_i, Gamma_i
M_PHI_A, M_PHI_L, M_W2, M_2ZW, M_GAMMA = range(5)


def _beam_functions(linkage_jacobian):
    """The beam's right-hand side, piston motion and RK4 step for one kind of linkage."""

    @jitable
    def derivatives(bs, lk, modes, y, F, ext, dy):
        """dy/dt of the beam (the class doc of FlexibleBeamLoad; eq. 7.5, 7.7) into dy."""
        n = bs.n
        theta = y[0]
        om = y[n + 1]
        w_a = 0.0
        gq = 0.0
        for i in range(n):
            w_a += modes[M_PHI_A, i] * y[1 + i]
            gq += modes[M_GAMMA, i] * y[1 + i]
        _, dx_dth, dx_dw = linkage_jacobian(lk, theta, w_a)
        ct, st = math.cos(theta), math.sin(theta)
        dy[0] = om
        for i in range(n):
            dy[1 + i] = y[n + 2 + i]
        dy[n + 1] = (F * dx_dth - bs.g * (bs.S1 * ct - st * gq) - ext) / bs.J
        for i in range(n):
            f = F * dx_dw * modes[M_PHI_A, i] - bs.g * ct * modes[M_GAMMA, i]
            if bs.tip:
                f = f - (ext / bs.L) * modes[M_PHI_L, i]
            dy[n + 2 + i] = f - modes[M_2ZW, i] * y[n + 2 + i] - modes[M_W2, i] * y[1 + i]

    @jitable
    def motion(bs, lk, modes, y):
        """Piston (x, v) of beam state y (eq. 7.18)."""
        n = bs.n
        w_a = 0.0
        wd = 0.0
        for i in range(n):
            w_a += modes[M_PHI_A, i] * y[1 + i]
            wd += modes[M_PHI_A, i] * y[n + 2 + i]
        x, dx_dth, dx_dw = linkage_jacobian(lk, y[0], w_a)
        return x, dx_dth * y[n + 1] + dx_dw * wd

    @jitable
    def rk4(bs, lk, modes, y, F, ext, dt, nsub):
        """Classical RK4 over dt in nsub equal sub-steps, F and ext held; y in place.
        Returns False if the state became non-finite (y then holds it)."""
        m = y.shape[0]
        h = dt / nsub
        k1 = np.empty(m)
        k2 = np.empty(m)
        k3 = np.empty(m)
        k4 = np.empty(m)
        tmp = np.empty(m)
        for _ in range(nsub):
            derivatives(bs, lk, modes, y, F, ext, k1)
            for i in range(m):
                tmp[i] = y[i] + 0.5 * h * k1[i]
            derivatives(bs, lk, modes, tmp, F, ext, k2)
            for i in range(m):
                tmp[i] = y[i] + 0.5 * h * k2[i]
            derivatives(bs, lk, modes, tmp, F, ext, k3)
            for i in range(m):
                tmp[i] = y[i] + h * k3[i]
            derivatives(bs, lk, modes, tmp, F, ext, k4)
            for i in range(m):
                y[i] = y[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for i in range(m):
            if not math.isfinite(y[i]):
                return False
        return True

    @jitable
    def impedance(bs, lk, modes, y, ext):
        """(M_eff, F_load) of beam state y: FlexibleBeamLoad.pin_impedance."""
        n = bs.n
        m = y.shape[0]
        w_a = 0.0
        phi2 = 0.0
        for i in range(n):
            w_a += modes[M_PHI_A, i] * y[1 + i]
            phi2 += modes[M_PHI_A, i] * modes[M_PHI_A, i]
        _, dx_dth, dx_dw = linkage_jacobian(lk, y[0], w_a)
        mobility = dx_dth * dx_dth / bs.J + dx_dw * dx_dw * phi2
        dy = np.empty(m)
        derivatives(bs, lk, modes, y, 0.0, ext, dy)
        eps = 1e-6  # [s]
        yp = np.empty(m)
        ym = np.empty(m)
        for i in range(m):
            yp[i] = y[i] + eps * dy[i]
            ym[i] = y[i] - eps * dy[i]
        a0 = (motion(bs, lk, modes, yp)[1] - motion(bs, lk, modes, ym)[1]) / (2.0 * eps)
        return 1.0 / mobility, -a0 / mobility

    return derivatives, motion, rk4, impedance


_deriv_pin, _motion_pin, _rk4_pin, _imp_pin = _beam_functions(pin_jacobian)
_deriv_arm, _motion_arm, _rk4_arm, _imp_arm = _beam_functions(constant_arm_jacobian)


def _step_pin(bs, lk, modes, y, F, ext, dt, nsub):
    return _rk4_pin(bs, lk, modes, y, F, ext, dt, nsub)


def _step_arm(bs, lk, modes, y, F, ext, dt, nsub):
    return _rk4_arm(bs, lk, modes, y, F, ext, dt, nsub)


def _derivatives_pin(bs, lk, modes, y, F, ext, dy):
    _deriv_pin(bs, lk, modes, y, F, ext, dy)


def _derivatives_arm(bs, lk, modes, y, F, ext, dy):
    _deriv_arm(bs, lk, modes, y, F, ext, dy)


def _xv_pin(bs, lk, modes, y):
    return _motion_pin(bs, lk, modes, y)


def _xv_arm(bs, lk, modes, y):
    return _motion_arm(bs, lk, modes, y)


def _impedance_pin(bs, lk, modes, y, ext):
    return _imp_pin(bs, lk, modes, y, ext)


def _impedance_arm(bs, lk, modes, y, ext):
    return _imp_arm(bs, lk, modes, y, ext)


#: (step, derivatives, x-v, impedance) entries per linkage kind
_BEAM_ENTRIES = {PinLinkage: tuple(entry(f) for f in (_step_pin, _derivatives_pin, _xv_pin, _impedance_pin)),
                 ConstantArmLinkage: tuple(entry(f) for f in (_step_arm, _derivatives_arm, _xv_arm, _impedance_arm))}


# ------------------------------------------------------------------ rigid mass


@dataclass(frozen=True)
class RigidMassParameters:
    """Translational rigid load on the piston (eq. 5.18: M dv/dt = F - F_load)."""

    mass: float  #: moving mass referred to the piston [kg]
    F_const: float = 0.0  #: constant force resisting extension (weight) [N]

    def __post_init__(self) -> None:
        require_positive("rigid_mass.mass", self.mass)
        require_finite("rigid_mass.F_const", self.F_const)


def _forced_response(kk: float, cc: float, a: float, t: float) -> tuple[float, float]:
    """e(t), e'(t) of e'' = a + kk e + cc e' from rest (kk, cc <= 0): closed form.

    Roots r = cc/2 +- sqrt(cc^2/4 + kk) (complex when underdamped); for kk != 0 the
    particular solution is e_p = -a / kk and e = e_p (1 + (r2 e^{r1 t} - r1 e^{r2 t}) / (r1 - r2));
    repeated roots and kk = 0 by their limits (series where the closed form cancels)."""
    import cmath

    if kk == 0.0:  # e'' = a + cc e'
        if abs(cc * t) < 1e-6:
            return a * t * t / 2 * (1 + cc * t / 3), a * t * (1 + cc * t / 2)
        g = math.expm1(cc * t)
        return a / cc * (g / cc - t), a / cc * g
    disc = cc * cc / 4.0 + kk
    sq = cmath.sqrt(disc)
    r1, r2 = cc / 2.0 + sq, cc / 2.0 - sq
    ep = -a / kk
    if abs(sq) * t < 1e-6:  # repeated root r: e = ep (1 - e^{rt} (1 - r t))
        r = cc / 2.0
        ert = math.exp(r * t)
        return ep * (1.0 - ert * (1.0 - r * t)), ep * ert * r * r * t
    e1, e2 = cmath.exp(r1 * t), cmath.exp(r2 * t)
    e = ep * (1.0 + (r2 * e1 - r1 * e2) / (r1 - r2))
    de = ep * (r1 * r2 * (e1 - e2)) / (r1 - r2)
    if abs(ep) > 1e5 * max(abs(e), 1e-300):  # the closed form cancels (weak spring over the step)
        from scipy.linalg import expm

        e, de, _ = expm(np.array([[0.0, 1.0, 0.0], [kk, cc, a], [0.0, 0.0, 0.0]]) * t) @ np.array([0.0, 0.0, 1.0])
    return float(e.real), float(de.real)


class RigidMass:
    """Rigid mass on the piston (:class:`PistonLoad`).  State y = (x, v).

    With F_cyl and the external force constant over a step the motion is a
    constant acceleration, integrated exactly.
    """

    kind: ClassVar[str] = "rigid"
    state_names = ("x", "v")
    #: absolute tolerances and finite-difference scales of (x, v) for an integrator carrying them
    atol = np.array([1e-6, 1e-5])
    fd_scale = np.array([1e-3, 1e-3])

    def __init__(self, params: RigidMassParameters, x0: float = 0.0, v0: float = 0.0):
        self.params = params
        self._y = np.array([require_finite("x0", x0), require_finite("v0", v0)])
        self._t = 0.0
        self.v_mean = float(self._y[1])  #: mean velocity over the last step [m/s] (v0 before the first)
        self.W_port = 0.0  #: int F_cyl v dt [J] over the steps taken (:class:`PistonLoad`)

    @classmethod
    def from_machine(cls, machine, x0: float = 0.0) -> "RigidMass":
        """The machine's load mass, no constant force: the machine's ``load.F_ext`` is the
        external load (:meth:`default_external`), as in the plant and the RigidMass FMU."""
        return cls(RigidMassParameters(machine.load.mass, 0.0), x0=x0)

    @staticmethod
    def default_external(machine) -> float:
        return float(machine.load.F_ext)

    def derivatives(self, t: float, y: np.ndarray, F_cyl: float, external: float = 0.0) -> np.ndarray:
        a = (F_cyl - self.params.F_const - external) / self.params.mass
        return np.array([y[1], a])

    def outputs(self, y: np.ndarray | None = None) -> tuple[float, float]:
        """(x, v) of state y (default: now)."""
        y = self._y if y is None else y
        return float(y[0]), float(y[1])

    def named_outputs(self, y: np.ndarray) -> dict[str, float]:
        return {}

    def power(self, y: np.ndarray, external: float) -> tuple[float, float]:
        """(0, external v): no internal damping; the power against the external force."""
        return 0.0, external * float(y[1])

    def rest_state(self, x0: float) -> np.ndarray:
        return np.array([require_finite("x0", x0), 0.0])

    def pin_impedance(self, external: float = 0.0, y: np.ndarray | None = None) -> tuple[float, float]:
        """(M_eff, F_load) with M_eff dv/dt = F_cyl - F_load (eq. 5.18): the mass and F_const +
        external (at any state)."""
        return self.params.mass, self.params.F_const + require_finite("external", external)

    def static_hold(self, x0: float, external: float = 0.0) -> tuple[np.ndarray, float]:
        """Rest state (x0, 0) and the holding force F_hold = F_const + external
        (eq. 5.18 with dv/dt = 0)."""
        x0 = require_finite("x0", x0)
        external = require_finite("external", external)
        return np.array([x0, 0.0]), self.params.F_const + external

    def reset_hold(self, x0: float, external: float = 0.0) -> float:
        """Start at rest at x0 (time kept); returns the holding force (:meth:`static_hold`)."""
        y, F = self.static_hold(x0, external)
        self._y = y
        return F

    def step(self, dt: float, F_cyl: float, external: float = 0.0, dF_dx: float = 0.0, dF_dv: float = 0.0,
             dF_dt: float = 0.0) -> None:
        """Advance by dt with F_cyl and ``external`` held.

        ``dF_dt`` [N/s]: the cylinder force ramps through the step about its middle,
        F(s) = F_cyl + dF_dt (s - dt/2) (its mean, the impulse / dt, stays F_cyl): a force with the
        impulse and first moment of the Actuator's over its step (impedance coupling,
        ``Actuator`` F_mean and dF_dt) moves the mass as the actuator moved it; exact (the ramp
        adds -dF_dt dt^3 / (12 M) to x, nothing to v).

        ``dF_dx`` [N/m], ``dF_dv`` [N s/m] (<= 0; co-simulation interface sensitivities, e.g. the
        Actuator's hydraulic stiffness and friction slope): within the step the cylinder force
        follows the mass's own motion away from the one the actuator assumed (x0 + v0 s, v0),
        F(s) = F_cyl + dF_dx e(s) + dF_dv e'(s) with e(s) = x(s) - x0 - v0 s.  Then
        M e'' = F_cyl - F_load + dF_dx e + dF_dv e' with e(0) = e'(0) = 0 is integrated exactly
        (matrix exponential), so the stiff actuator-load loop is stable at any step.  With both 0:
        constant acceleration, exact.
        """
        try:
            ok = dt > 0.0 and math.isfinite(dt + F_cyl + external + dF_dx + dF_dv + dF_dt)  # the common case
        except TypeError:
            ok = False
        if not ok:  # find the bad one, with its name
            require_positive("dt", dt)
            require_finite("F_cyl", F_cyl)
            require_finite("external", external)
            require_finite("dF_dx", dF_dx)
            require_finite("dF_dv", dF_dv)
            require_finite("dF_dt", dF_dt)  # (all finite, only their sum overflowed: go on)
        k, c = float(dF_dx), float(dF_dv)
        M = self.params.mass
        a = (F_cyl - self.params.F_const - external) / M
        x, v = self._y.tolist()
        if k == 0.0 and c == 0.0:
            self._y = np.array([x + v * dt + 0.5 * a * dt * dt - dF_dt * dt ** 3 / (12.0 * M), v + a * dt])
        elif dF_dt == 0.0:
            e, de = _forced_response(k / M, c / M, a, dt)
            self._y = np.array([x + v * dt + e, v + de])
        else:  # both: e'' = a - b dt/2 + b s + kk e + cc e' from rest, b = dF_dt / M (matrix exponential)
            from scipy.linalg import expm

            b = dF_dt / M
            A = np.zeros((4, 4))
            A[0, 1] = 1.0
            A[1, :] = (k / M, c / M, a - 0.5 * b * dt, b)
            A[3, 2] = 1.0
            e, de, _, _ = expm(A * dt) @ np.array([0.0, 0.0, 1.0, 0.0])
            self._y = np.array([x + v * dt + e, v + de])
        self.v_mean = float((self._y[0] - x) / dt)  # mean velocity over the step (displacement / dt)
        x1, v1 = self._y.tolist()
        # the step's int F_cyl v dt from the work-energy theorem of eq. 5.18 (exact for any F_cyl(s)
        # the step used, ramp and interface terms included, as the motion is integrated exactly):
        # the kinetic energy gained plus the work against F_const + external, both held
        self.W_port += 0.5 * M * (v1 * v1 - v * v) + (self.params.F_const + external) * (x1 - x)
        self._t += dt

    @property
    def t(self) -> float:
        return self._t

    @property
    def x(self) -> float:
        return float(self._y[0])

    @property
    def v(self) -> float:
        return float(self._y[1])

    def energy(self, y: np.ndarray | None = None) -> float:
        """Kinetic energy plus the potential of F_const [J] at state y (default: now)."""
        x, v = self.outputs(y)
        return 0.5 * self.params.mass * v * v + self.params.F_const * x

    def get_state(self) -> np.ndarray:
        """(x, v, W_port, t): the state, the port work, time last."""
        return np.concatenate([self._y, [self.W_port, self._t]])

    def set_state(self, s) -> None:
        s = np.array(s, dtype=float)
        if s.shape != (4,) or not np.all(np.isfinite(s)):
            raise ParameterError(f"RigidMass state must be 4 finite numbers (x, v, W_port, t), got {s!r}")
        self._y, self.W_port, self._t = s[:2].copy(), float(s[2]), float(s[3])


# ---------------------------------------------------------------- flexible beam


@dataclass(frozen=True)
class FlexibleBeamParameters:
    """Beam load options.  ``zeta`` is one modal damping ratio per flexural mode
    (or a single value for all); ``gravity`` g [m/s^2] acts in -y; with
    ``external_at_tip`` the external moment is applied as a force normal to
    the beam at its tip (digging at the bucket, which also excites the
    flexural modes), otherwise as a pure moment at the hinge."""

    beam: BeamParameters
    n_modes: int = 1  #: retained flexural modes (0 = rigid beam)
    zeta: tuple[float, ...] = (0.02,)
    gravity: float = 9.81
    external_at_tip: bool = True
    h_omega: float = 0.2  #: RK4 sub-step limit: h * omega_max <= h_omega

    def __post_init__(self) -> None:
        if not isinstance(self.n_modes, (int, np.integer)) or self.n_modes < 0:
            raise ParameterError(f"beam.n_modes must be an integer >= 0, got {self.n_modes!r}")
        z = tuple(self.zeta) if np.ndim(self.zeta) else (float(self.zeta),)
        object.__setattr__(self, "zeta", z)
        if len(z) != 1 and len(z) < self.n_modes:
            raise ParameterError(f"beam.zeta needs 1 or n_modes={self.n_modes} values, got {len(z)}")
        for i, zi in enumerate(z):
            require_nonnegative(f"beam.zeta[{i}]", zi)
        require_nonnegative("beam.gravity", self.gravity)
        require_positive("beam.h_omega", self.h_omega)
        if self.h_omega > 1.0:
            raise ParameterError(f"beam.h_omega must be <= 1 for an accurate RK4, got {self.h_omega!r}")

    def zetas(self) -> np.ndarray:
        z = np.asarray(self.zeta, dtype=float)
        return np.full(self.n_modes, z[0]) if z.size == 1 else z[: self.n_modes]


class FlexibleBeamLoad:
    """Hinged beam with n flexural modes driven through a linkage (eq. 7.5-7.7, 7.18);
    a :class:`PistonLoad`.

    State y = (theta, q_1..q_n, omega, dq_1/dt..dq_n/dt) with q_i the
    mass-normalised modal coordinates [sqrt(kg) m].  Equations of motion::

        J theta''     = F dx/dtheta - g (S1 cos(theta) - sin(theta) Gamma.q) - M_ext
        q_i'' + 2 zeta_i w_i q_i' + w_i^2 q_i
                      = F cos(gamma) phi_i(L_a) - g cos(theta) Gamma_i - M_ext phi_i(L)/L

    (eq. 7.5 and 7.7 with the static force F_s kept explicit as gravity; the
    last term only when the external moment acts at the tip).  x, v from the
    linkage include the flexural contribution (eq. 7.18).  These follow from
    Lagrange's equations with T = J omega^2/2 + |q'|^2/2,
    V = |w q|^2/2 + g (S1 sin(theta) + cos(theta) Gamma.q) and the virtual
    work F dx - M_ext d(theta) (or - M_ext/L dw(L) at the tip), so
    :meth:`energy` is conserved without damping and forcing.
    """

    kind: ClassVar[str] = "beam"

    def __init__(self, params: FlexibleBeamParameters, linkage: Linkage, x0: float = 0.0,
                 omega0: float = 0.0, modal: ModalBeam | None = None, compiled: bool | None = None):
        self.params = params
        self.linkage = linkage
        mb = modal if modal is not None else modal_analysis(params.beam, max(params.n_modes, 1))
        self.modal = mb.truncated(params.n_modes)
        L = params.beam.length
        if abs(linkage.beam_length - L) > 1e-9 * L:
            raise ParameterError(
                f"linkage.beam_length = {linkage.beam_length!r} differs from beam.length = {L!r}")
        n = params.n_modes
        self.n = n
        self.state_names = (("theta",) + tuple(f"q_{i + 1}" for i in range(n)) + ("omega",)
                            + tuple(f"qd_{i + 1}" for i in range(n)))
        #: absolute tolerances (angles and modal coordinates, then their rates) and
        #: finite-difference scales for an integrator carrying the state
        self.atol = np.array([1e-6] * (n + 1) + [1e-5] * (n + 1))
        self.fd_scale = np.full(2 * n + 2, 1e-3)
        self._phi_a = self.modal.shape_at(linkage.L_a) if n else np.zeros(0)
        self._phi_L = self.modal.shape_at(L) if n else np.zeros(0)
        self._w = self.modal.omega.copy()
        self._w2 = self._w**2
        self._2zw = 2.0 * params.zetas() * self._w
        self._gamma = self.modal.gamma.copy()
        self._h_max = params.h_omega / float(self._w.max()) if n else math.inf
        # the kernels' view (models.compiled): scalars, the modal table, the linkage's record
        kinds = _BEAM_ENTRIES.get(type(linkage))
        if kinds is None:
            raise ParameterError(f"linkage must be a PinLinkage or a ConstantArmLinkage, got {type(linkage).__name__}")
        self.compiled = COMPILED if compiled is None else bool(compiled)
        self._bs = BeamScalars(int(n), float(self.modal.J), float(self.modal.S1), float(params.gravity), float(L),
                               bool(params.external_at_tip) and n > 0)
        self._modes = np.ascontiguousarray(np.vstack([self._phi_a, self._phi_L, self._w2, self._2zw, self._gamma])
                                           if n else np.zeros((5, 0)))
        self._lk = record(linkage)
        self._kernels = kinds if self.compiled else tuple(pure(e) for e in kinds)
        y_ex = np.zeros(2 * n + 2)
        step, deriv, xv, imp = self._kernels
        self._step_k = specialize(step, self._bs, self._lk, self._modes, y_ex, 0.0, 0.0, 1e-3, 1)
        self._deriv_k = specialize(deriv, self._bs, self._lk, self._modes, y_ex, 0.0, 0.0, y_ex)
        self._xv_k = specialize(xv, self._bs, self._lk, self._modes, y_ex)
        self._imp_k = specialize(imp, self._bs, self._lk, self._modes, y_ex, 0.0)
        theta0 = linkage.theta_of_x(require_finite("x0", x0))
        self._y = np.zeros(2 * n + 2)
        self._y[0] = theta0
        self._y[n + 1] = require_finite("omega0", omega0)
        self._t = 0.0
        self.W_port = 0.0  #: int F_cyl v dt [J] over the steps taken (:class:`PistonLoad`)
        self._xv = (None, (math.nan, math.nan))  #: (the state array, its (x, v)) after the last step

    # ---------------------------------------------------------- construction
    @classmethod
    def from_machine(cls, machine, x0: float = 0.0, n_modes: int | None = None, compiled: bool | None = None,
                     **overrides) -> "FlexibleBeamLoad":
        """Build from a machine's [beam] and [linkage] sections (SI dicts in
        ``machine.extra``) and its cylinder stroke."""
        try:
            b = machine.extra["beam"]
            lk = machine.extra["linkage"]
        except KeyError as exc:
            raise ParameterError(f"machine {machine.name!r} has no [{exc.args[0]}] section") from None
        beam = BeamParameters(length=b["length"], EI=b["EI"], mass_per_length=b["mass_per_length"],
                              tip_mass=b.get("tip_mass", 0.0), tip_inertia=b.get("tip_inertia", 0.0))
        kw = dict(n_modes=int(b.get("n_modes", 1)) if n_modes is None else n_modes,
                  zeta=(b.get("zeta", 0.02),), gravity=b.get("gravity", 9.81))
        kw.update(overrides)
        params = FlexibleBeamParameters(beam=beam, **kw)
        link = linkage_from_dict(lk, beam_length=beam.length, stroke=machine.cylinder.stroke)
        return cls(params, link, x0=x0, compiled=compiled)

    @staticmethod
    def default_external(machine) -> float:
        """No external moment: a machine file's ``load.F_ext`` is a force on a rigid load."""
        return 0.0

    # -------------------------------------------------------------- physics
    def derivatives(self, t: float, y: np.ndarray, F_cyl: float, external: float = 0.0) -> np.ndarray:
        """dy/dt for state y (pure: uses no internal state; the kernel of :func:`_beam_functions`)."""
        y = np.ascontiguousarray(y, dtype=float)  # the kernels read arrays as C-contiguous
        dy = np.empty(y.shape[0])
        self._deriv_k(self._bs, self._lk, self._modes, y, float(F_cyl), float(external), dy)
        return dy

    def static_force(self, theta: float, external: float = 0.0) -> tuple[float, np.ndarray]:
        """Cylinder force F and modal coordinates q holding the beam at rest at angle theta.

        Solves the equations of motion of the class doc with all velocities and
        accelerations zero (eq. 7.5, 7.7 at rest), n + 1 equations in (F, q)::

            0 = F dx/dtheta(theta, w_a) - g (S1 cos(theta) - sin(theta) Gamma.q) - M_ext
            0 = F cos(gamma) phi_i(L_a) - g cos(theta) Gamma_i [- M_ext phi_i(L)/L] - w_i^2 q_i

        (w_a = phi(L_a).q; the dependence of dx/dtheta on w_a makes it
        nonlinear) with scipy's fsolve, from the rigid estimate
        F0 = (g S1 cos(theta) + M_ext) / (L_a cos(gamma)), q = 0.
        """
        n = self.n
        theta = require_finite("theta", theta)
        external = require_finite("external", external)
        scale = np.concatenate(([self.modal.J / 1e4], np.ones(n)))

        def res(u):
            y = np.zeros(2 * n + 2)
            y[0] = theta
            y[1:n + 1] = u[1:]
            d = self.derivatives(0.0, y, u[0] * 1e4, external)
            return d[n + 1:] * scale

        arm = self.linkage.moment_arm(theta)
        F0 = (self.params.gravity * self.modal.S1 * math.cos(theta) + external) / arm
        sol, _, ier, msg = fsolve(res, np.concatenate(([F0 / 1e4], np.zeros(n))), full_output=True, xtol=1e-13)
        if ier != 1 and np.abs(res(sol)).max() > 1e-9:  # (fsolve may stall at machine precision)
            raise ParameterError(f"no static equilibrium of the beam at theta = {theta!r}: {msg}")
        return float(sol[0] * 1e4), sol[1:].copy()

    def static_hold(self, x0: float, external: float = 0.0) -> tuple[np.ndarray, float]:
        """The beam at rest in static equilibrium under gravity and the external
        moment, statically deflected, with the piston exactly at x0.

        Returns (y, F_hold): the state (theta, q, omega = 0, dq/dt = 0) and the
        cylinder force that holds it.  The deflection w_a moves the rod eye
        (x = l(theta) - l_min + cos(gamma) w_a, eq. 7.18), so the angle is not
        the rigid one: Newton on theta for x(theta, q(theta)) = x0, with
        :meth:`static_force` at each angle and the rigid-q derivative
        dx/dtheta as the slope (converges linearly at the rate
        |dx/dq dq/dtheta| / |dx/dtheta|, small for a stiff boom), from the
        rigid-beam angle ``linkage.theta_of_x(x0)``.
        """
        x0 = require_finite("x0", x0)
        n = self.n
        y = np.zeros(2 * n + 2)
        y[0] = self.linkage.theta_of_x(x0)
        tol = 1e-12 * max(1.0, abs(x0), getattr(self.linkage, "stroke", 1.0))
        for _ in range(30):
            F, q = self.static_force(y[0], external)
            y[1:n + 1] = q
            x_now = self.outputs(y)[0]
            if abs(x_now - x0) < tol:
                return y, F
            w_a = float(self._phi_a @ q) if n else 0.0
            _, dx_dth, _ = self.linkage.jacobian(y[0], w_a)
            y[0] += (x0 - x_now) / dx_dth
        raise ParameterError(f"no static hold position of the beam at x0 = {x0!r} m")

    def reset_hold(self, x0: float, external: float = 0.0) -> float:
        """Start in the :meth:`static_hold` state (time kept); returns F_hold [N]."""
        y, F = self.static_hold(x0, external)
        self._y = y
        return F

    def outputs(self, y: np.ndarray | None = None) -> tuple[float, float]:
        """Piston (x, v) for state y (default: now; eq. 7.18)."""
        y = self._y if y is None else np.ascontiguousarray(y, dtype=float)
        return self._xv_k(self._bs, self._lk, self._modes, y)

    def named_outputs(self, y: np.ndarray) -> dict[str, float]:
        """theta, omega, the tip deflection w_tip (= tip_deflection), and per mode i q_i, qd_i and
        its tip deflection w_tip_i = phi_i(L) q_i, at state y."""
        n = self.n
        res = {"theta": float(y[0]), "omega": float(y[n + 1])}
        w_tip = float(self._phi_L @ y[1:n + 1]) if n else 0.0
        res["w_tip"] = res["tip_deflection"] = w_tip
        for i in range(n):
            res[f"q_{i + 1}"] = float(y[1 + i])
            res[f"qd_{i + 1}"] = float(y[n + 2 + i])
            res[f"w_tip_{i + 1}"] = float(self._phi_L[i] * y[1 + i])
        return res

    def power(self, y: np.ndarray, external: float) -> tuple[float, float]:
        """(P_damp, P_ext) at state y: the modal damping's dissipation sum 2 zeta_i w_i qd_i^2
        (eq. 7.7) and the external moment's power M_ext d(theta)/dt, or M_ext d(w(L)/L)/dt
        added when it acts at the tip (the virtual work of the class doc)."""
        n = self.n
        om, qd = float(y[n + 1]), np.asarray(y[n + 2:], dtype=float)
        if not n:
            return 0.0, external * om
        rate = om + (float(self._phi_L @ qd) / self.params.beam.length if self._bs.tip else 0.0)
        return float(self._2zw @ (qd * qd)), external * rate

    def rest_state(self, x0: float) -> np.ndarray:
        """Undeformed, at rest, at the rigid angle of x0."""
        y = np.zeros(2 * self.n + 2)
        y[0] = self.linkage.theta_of_x(require_finite("x0", x0))
        return y

    def pin_impedance(self, external: float = 0.0, y: np.ndarray | None = None) -> tuple[float, float]:
        """(M_eff, F_load): the beam as the piston feels it at state y (default: now) under the
        external moment, M_eff a = F_cyl - F_load with a the piston's acceleration.

        The equations of motion (class doc, eq. 7.5, 7.7) are affine in F, and the piston
        velocity v = dx/dtheta omega + dx/dw_a w_a' (eq. 7.18) is linear in the velocities, so
        a = dv/dt is affine in F: a = F / M_eff + a_0 with the mobility
        1 / M_eff = (dx/dtheta)^2 / J + (dx/dw_a)^2 sum_i phi_i(L_a)^2 (the flexural modes make
        the piston's effective mass far smaller than the rigid J / (dx/dtheta)^2) and a_0 the
        acceleration with F = 0 (gravity, the modal springs and damping, the external moment and
        the linkage's curvature terms): the derivative of v along the state's motion, a central
        difference over 1e-6 s (exact to ~1e-12).  F_load = -M_eff a_0 (= F_hold at rest in the
        static hold; the kernel of :func:`_beam_functions`)."""
        y = self._y if y is None else np.ascontiguousarray(y, dtype=float)
        M, F = self._imp_k(self._bs, self._lk, self._modes, y, float(require_finite("external", external)))
        return float(M), float(F)

    def energy(self, y: np.ndarray | None = None) -> float:
        """Kinetic + elastic + gravitational energy [J] (zero of gravity at theta = 0)."""
        y = self._y if y is None else y
        n = self.n
        q, qd = y[1:n + 1], y[n + 2:]
        om = y[n + 1]
        T = 0.5 * self.modal.J * om * om + 0.5 * float(qd @ qd)
        V = 0.5 * float(self._w2 @ (q * q))
        g = self.params.gravity
        V += g * (self.modal.S1 * math.sin(y[0]) + math.cos(y[0]) * float(self._gamma @ q))
        return T + V

    def step(self, dt: float, F_cyl: float, external: float = 0.0, *, dF_dx: float = 0.0, dF_dv: float = 0.0,
             dF_dt: float = 0.0) -> None:
        """Advance by dt with F_cyl and the external moment held (classical RK4,
        sub-stepped so that h * omega_max <= h_omega for the highest mode).  The beam takes the
        cylinder force held over its step: the interface terms of :class:`PistonLoad` must be 0
        (the beam's coarse-step coupling is the impedance coupling, docs/architecture.md).
        With F_cyl held, the step's int F_cyl v dt is F_cyl times the piston's displacement
        (``W_port``; x of eq. 7.18, flexure included)."""
        require_positive("dt", dt)
        F_cyl = require_finite("F_cyl", F_cyl)
        external = require_finite("external", external)
        for name, val in (("dF_dx", dF_dx), ("dF_dv", dF_dv), ("dF_dt", dF_dt)):
            if val != 0.0:
                raise ParameterError(f"FlexibleBeamLoad.step takes the cylinder force held over the step: "
                                     f"{name} must be 0, got {val!r}")
        nsub = max(1, math.ceil(dt / self._h_max)) if self.n else 1
        y = self._y.copy()
        if not self._step_k(self._bs, self._lk, self._modes, y, F_cyl, external, dt, nsub):
            raise FloatingPointError(f"beam state became non-finite at t = {self._t + dt!r} (F_cyl = {F_cyl!r})")
        y0 = self._y
        x0 = self._xv[1][0] if self._xv[0] is y0 else self.outputs(y0)[0]
        self._y = y
        self._t = self._t + dt
        xv = self.outputs(y)
        self._xv = (y, xv)  # (x, v) of this state: the properties and the next step read it
        self.W_port += F_cyl * (xv[0] - x0)

    # ------------------------------------------------------------- outputs
    @property
    def t(self) -> float:
        return self._t

    @property
    def y(self) -> np.ndarray:
        return self._y.copy()

    @property
    def x(self) -> float:
        return (self._xv[1] if self._xv[0] is self._y else self.outputs(self._y))[0]

    @property
    def v(self) -> float:
        return (self._xv[1] if self._xv[0] is self._y else self.outputs(self._y))[1]

    @property
    def theta(self) -> float:
        return float(self._y[0])

    @property
    def omega(self) -> float:
        return float(self._y[self.n + 1])

    @property
    def q(self) -> np.ndarray:
        return self._y[1:self.n + 1].copy()

    @property
    def q_dot(self) -> np.ndarray:
        return self._y[self.n + 2:].copy()

    @property
    def tip_deflection(self) -> float:
        """w(L) = sum phi_i(L) q_i [m], relative to the rigid-rotation line."""
        return float(self._phi_L @ self._y[1:self.n + 1]) if self.n else 0.0

    @property
    def modal_tip_deflections(self) -> np.ndarray:
        """Contribution phi_i(L) q_i of each flexural mode to the tip deflection [m]."""
        return self._phi_L * self._y[1:self.n + 1] if self.n else np.zeros(0)

    def get_state(self) -> np.ndarray:
        """(y, W_port, t): the state (``state_names``), the port work, time last."""
        return np.concatenate([self._y, [self.W_port, self._t]])

    def set_state(self, s) -> None:
        s = np.array(s, dtype=float)
        if s.shape != (2 * self.n + 4,) or not np.all(np.isfinite(s)):
            raise ParameterError(
                f"FlexibleBeamLoad state must be {2 * self.n + 4} finite numbers (y, W_port, t), got shape {s.shape}")
        self._y, self.W_port, self._t = s[:-2].copy(), float(s[-2]), float(s[-1])
