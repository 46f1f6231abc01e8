"""TR-BDF2 (L-stable ESDIRK, order 2 with an embedded order-3 estimate) with adaptive sub-steps.

The system is split into *dynamic* states z (they feed back into the
right-hand side) and *quadrature* states q (energy, volume and cavitation
accumulators: q' = g(z), nothing depends on q).  Both use the same Butcher
tableau, so accumulators are integrated consistently with the dynamics (the
energy balance then closes to the integration error of the same scheme).

Tableau (Hosea & Shampine, Appl. Numer. Math. 20, 1996; the scheme of
MATLAB's ode23tb), gamma = 2 - sqrt(2), d = gamma/2, w = sqrt(2)/4::

    0     | 0  0  0
    gamma | d  d  0
    1     | w  w  d
    ------+---------
    b     | w  w  d                      (stiffly accurate, L-stable)
    bhat  | (1-w)/3  (3w+1)/3  d/3       (order 3, for the error estimate)

Each implicit stage is solved by a simplified Newton iteration with the
iteration matrix ``I - h d J``; J is a finite-difference Jacobian kept across
steps and refreshed only when Newton converges slowly or fails.  The local
error estimate ``h sum (b - bhat) f_i`` is filtered by ``(I - h d J)^-1``
(Shampine's stiff filter) before the step-size control.

Memory and bit-exact restarts.  Between two calls of :meth:`TRBDF2.integrate`
the stepper remembers the next step-size proposal ``h`` and the Jacobian J.
J is a pure function of the point where it was evaluated: the dynamic state
``z_J`` and the client's context ``tag_J`` (for the actuator: the inputs that
fix the right-hand side).  :meth:`TRBDF2.memory` returns
``[h, J valid (0/1), z_J..., tag_J...]`` and :meth:`TRBDF2.set_memory`
re-evaluates J at (z_J, tag_J) - the same floating-point operations on the
same numbers, so the restored J (and the iteration matrix, a pure function of
J and h) equal the saved ones bit for bit, and a restored run continues
exactly as the original one.  Saving costs ``2 + n + n_tag`` numbers instead
of the ``n^2`` of J, restoring one Jacobian evaluation.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from models.compiled import jitable
from models.machines import ParameterError

__all__ = ["TRBDF2", "IntegrationError", "KernelStepper", "make_integrator", "lu_factor", "lu_solve",
           "memory_layout", "OK", "NEWTON_UNDERFLOW", "ERROR_UNDERFLOW"]

_G = 2.0 - math.sqrt(2.0)
_D = _G / 2.0
_W = math.sqrt(2.0) / 4.0
_B = (_W, _W, _D)
_BH = ((1.0 - _W) / 3.0, (3.0 * _W + 1.0) / 3.0, _D / 3.0)
_E0, _E1, _E2 = (b - bh for b, bh in zip(_B, _BH))

# step-size control (the names of scipy.integrate's rk.py where they mean the same)
SAFETY = 0.9  #: factor on the optimal step-size ratio en^(-1/3)
MIN_FACTOR = 0.3  #: smallest growth factor after an accepted step
MAX_FACTOR = 4.0  #: largest growth factor after an accepted step
MIN_REJECT_FACTOR = 0.2  #: smallest shrink factor after a rejected step (error too large)
NEWTON_FAIL_FACTOR = 0.25  #: shrink factor after a Newton failure with a fresh Jacobian
EN_FLOOR = 1e-10  #: added to the error norm before en^(-1/3) (a zero error gives MAX_FACTOR)
EN_NONFINITE = 1e10  #: error norm taken for a non-finite error estimate (the step is rejected)
# simplified Newton iteration on each implicit stage
NEWTON_TOL = 1e-3  #: converged when the scaled update norm is below this
NEWTON_TOL_CONTRACTING = 0.03  #: ... or below this while contracting by at least NEWTON_CONTRACTION
NEWTON_CONTRACTION = 0.5  #: required contraction for NEWTON_TOL_CONTRACTING
NEWTON_DIVERGENCE = 2.0  #: failed when an update norm grows by more than this factor
FD_REL = 1e-7  #: forward-difference increment of the Jacobian, relative to max(|z_j|, fd_scale_j)
T_END_REL = 1e-12  #: the last sub-step lands on T when within T_END_REL T of it

# status codes of integrate()
OK = 0
NEWTON_UNDERFLOW = 1  #: step size below h_min after Newton failures
ERROR_UNDERFLOW = 2  #: step size below h_min after error-test failures

# layout of the scalar memory S of integrate() (a float array of length _NS)
S_H = 0  #: next step-size proposal [s]
S_JAC = 1  #: 1 if J holds a valid Jacobian
S_LU_H = 2  #: step size the LU factors of I - h d J belong to (-1: none)
S_NF = 3  #: counters: right-hand-side evaluations,
S_NJAC = 4  #: Jacobian evaluations,
S_NSTEP = 5  #: accepted sub-steps,
S_NREJ = 6  #: rejected sub-steps
S_HFAIL = 7  #: the step size at a failure (for the message)
S_NEWJ = 8  #: set to 1 when integrate() evaluated a new Jacobian (the caller records its context)
_NS = 9


def memory_layout(n: int) -> dict:
    """Shapes of the arrays integrate() keeps between calls for n dynamic states."""
    return {"S": _NS, "J": (n, n), "LU": (n, n), "piv": n, "zJ": n}


@jitable
def lu_factor(A, LU, piv):
    """LU factors with partial pivoting of the square matrix A into LU (in place), row swaps in piv."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            LU[i, j] = A[i, j]
    for k in range(n):
        p = k
        big = abs(LU[k, k])
        for i in range(k + 1, n):
            a = abs(LU[i, k])
            if a > big:
                big = a
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = LU[k, j]
                LU[k, j] = LU[p, j]
                LU[p, j] = tmp
        d = LU[k, k]
        if d != 0.0:
            for i in range(k + 1, n):
                LU[i, k] /= d
                lik = LU[i, k]
                if lik != 0.0:
                    for j in range(k + 1, n):
                        LU[i, j] -= lik * LU[k, j]


@jitable
def lu_solve(LU, piv, b):
    """Solve (LU) x = b in place in b (factors from :func:`lu_factor`)."""
    n = b.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(1, n):
        s = b[i]
        for j in range(i):
            s -= LU[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= LU[i, j] * b[j]
        b[i] = s / LU[i, i]


@jitable
def _rms(a, scale):
    n = a.shape[0]
    s = 0.0
    for i in range(n):
        r = a[i] / scale[i]
        s += r * r
    return math.sqrt(s / n)


def make_integrator(fun, post):
    """The TR-BDF2 integrator (module docstring) for one right-hand side.

    ``fun(P, ctx, z, f, g)`` writes z' into f and q' into g (P: parameters,
    ctx: per-step context, both opaque here); ``post(P, ctx, z)`` may project z
    in place after an accepted sub-step and returns True if it changed it.
    Returns ``(integrate, jacobian)``: ``integrate(P, ctx, z, q, T, atol, rtol,
    fd, h_init, h_min, max_newton, S, J, LU, piv, zJ) -> status`` advances z, q
    (in place) by T; S, J, LU, piv, zJ are the memory kept between calls
    (:func:`memory_layout`); ``jacobian(P, ctx, z, f0, fd, S, J)`` evaluates the
    forward-difference Jacobian at z into J (g: scratch of the size of q).  Compiled where a compiled entry
    calls them.
    """

    @jitable
    def jacobian(P, ctx, z, f0, fd, S, J, g):
        """Forward-difference Jacobian of f at z (f0 = f(z)) into J (g: scratch for q')."""
        n = z.shape[0]
        zz = z.copy()
        fz = np.empty(n)
        for j in range(n):
            dz = FD_REL * max(abs(z[j]), fd[j])
            zz[j] = z[j] + dz
            _call(P, ctx, zz, fz, g, S)
            for i in range(n):
                J[i, j] = (fz[i] - f0[i]) / dz
            zz[j] = z[j]
        S[S_NJAC] += 1.0

    @jitable
    def _call(P, ctx, z, f, g, S):
        S[S_NF] += 1.0
        fun(P, ctx, z, f, g)

    @jitable
    def new_jacobian(P, ctx, z, f0, fd, S, J, zJ, g):
        jacobian(P, ctx, z, f0, fd, S, J, g)
        S[S_JAC] = 1.0
        S[S_LU_H] = -1.0
        S[S_NEWJ] = 1.0
        for i in range(z.shape[0]):
            zJ[i] = z[i]

    @jitable
    def iteration_matrix(h, S, J, LU, piv):
        if S[S_LU_H] != h:
            n = J.shape[0]
            M = np.empty((n, n))
            hd = h * _D
            for i in range(n):
                for j in range(n):
                    M[i, j] = -hd * J[i, j]
                M[i, i] += 1.0
            lu_factor(M, LU, piv)
            S[S_LU_H] = h

    @jitable
    def solve_stage(P, ctx, base, Y, f, g, dY, h, scale, max_newton, S, J, LU, piv):
        """Y = base + h d f(Y) by simplified Newton from the guess in Y; f, g at the solution.
        Returns True if converged."""
        iteration_matrix(h, S, J, LU, piv)
        n = Y.shape[0]
        hd = h * _D
        prev = math.inf
        for _ in range(max_newton):
            _call(P, ctx, Y, f, g, S)
            for i in range(n):
                dY[i] = -(Y[i] - base[i] - hd * f[i])
            lu_solve(LU, piv, dY)
            for i in range(n):
                Y[i] += dY[i]
            nrm = _rms(dY, scale)
            if not math.isfinite(nrm):
                return False
            if nrm < NEWTON_TOL or (nrm < NEWTON_TOL_CONTRACTING and nrm < NEWTON_CONTRACTION * prev):
                _call(P, ctx, Y, f, g, S)
                return True
            if nrm > NEWTON_DIVERGENCE * prev:
                return False
            prev = nrm
        return False

    @jitable
    def integrate(P, ctx, z, q, T, atol, rtol, fd, h_init, h_min, max_newton, S, J, LU, piv, zJ):
        n = z.shape[0]
        nq = q.shape[0]
        f1 = np.empty(n)
        f2 = np.empty(n)
        f3 = np.empty(n)
        g1 = np.empty(nq)
        g2 = np.empty(nq)
        g3 = np.empty(nq)
        gs = np.empty(nq)
        scale = np.empty(n)
        base = np.empty(n)
        Y2 = np.empty(n)
        Y3 = np.empty(n)
        err = np.empty(n)
        _call(P, ctx, z, f1, g1, S)
        if S[S_JAC] == 0.0:
            new_jacobian(P, ctx, z, f1, fd, S, J, zJ, gs)
        fresh = True
        h = min(S[S_H], T)
        t = 0.0
        while t < T * (1.0 - T_END_REL):
            last = h >= T - t
            h_prop = h
            if last:
                h = T - t
            for i in range(n):
                scale[i] = atol[i] + rtol * abs(z[i])
            # stage 2 (trapezoidal to t + gamma h)
            for i in range(n):
                base[i] = z[i] + (h * _D) * f1[i]
                Y2[i] = z[i] + (_G * h) * f1[i]
            ok = solve_stage(P, ctx, base, Y2, f2, g2, err, h, scale, max_newton, S, J, LU, piv)
            ok3 = False
            if ok:
                for i in range(n):
                    base[i] = z[i] + (h * _W) * (f1[i] + f2[i])
                    Y3[i] = z[i] + (Y2[i] - z[i]) / _G
                ok3 = solve_stage(P, ctx, base, Y3, f3, g3, err, h, scale, max_newton, S, J, LU, piv)
            if not ok3:
                # Newton failure: refresh the Jacobian once, then shrink h
                if not fresh:
                    new_jacobian(P, ctx, z, f1, fd, S, J, zJ, gs)
                    fresh = True
                else:
                    h *= NEWTON_FAIL_FACTOR
                    S[S_NREJ] += 1.0
                if h < h_min:
                    S[S_HFAIL] = h
                    return NEWTON_UNDERFLOW
                continue
            for i in range(n):
                err[i] = h * (_E0 * f1[i] + _E1 * f2[i] + _E2 * f3[i])
            iteration_matrix(h, S, J, LU, piv)
            lu_solve(LU, piv, err)
            for i in range(n):
                scale[i] = atol[i] + rtol * max(abs(z[i]), abs(Y3[i]))
            en = _rms(err, scale)
            if not math.isfinite(en):
                en = EN_NONFINITE
            if en <= 1.0:
                for i in range(nq):
                    q[i] += h * (_W * (g1[i] + g2[i]) + _D * g3[i])
                for i in range(n):
                    z[i] = Y3[i]
                    f1[i] = f3[i]
                for i in range(nq):
                    g1[i] = g3[i]
                if post(P, ctx, z):
                    _call(P, ctx, z, f1, g1, S)
                t += h
                S[S_NSTEP] += 1.0
                fresh = False
                fac = min(MAX_FACTOR, max(MIN_FACTOR, SAFETY * (en + EN_FLOOR) ** (-1.0 / 3.0)))
                h = h * fac
                # a step cut short to land on T does not shrink the next proposal
                S[S_H] = max(h_prop, h) if last else h
            else:
                S[S_NREJ] += 1.0
                h *= max(MIN_REJECT_FACTOR, SAFETY * en ** (-1.0 / 3.0))
                if h < h_min:
                    S[S_HFAIL] = h
                    return ERROR_UNDERFLOW
        return OK

    return integrate, jacobian


def _fun_adapter(fun, post, z, f, g):
    fz, gz = fun(z)
    f[:] = fz
    g[:] = gz


def _post_adapter(fun, post, z):
    if post is None:
        return False
    zp = post(z.copy())
    if np.array_equal(zp, z):
        return False
    z[:] = zp
    return True


_callback_integrate, _callback_jacobian = make_integrator(_fun_adapter, _post_adapter)


class IntegrationError(RuntimeError):
    """The implicit stepper could not advance (step size underflow or non-finite state)."""


def failure_message(status: int, S) -> str:
    """The IntegrationError message for a non-OK status of integrate()."""
    what = " in Newton" if status == NEWTON_UNDERFLOW else ""
    return f"step size underflow (h = {S[S_HFAIL]:.3g} s){what}"


class KernelStepper:
    """The Python side of a model stepped by a compiled step entry of :func:`make_integrator`
    (the actuator, the pump station): one step through ``self._step_k`` with the stepper memory,
    the state buffers swapped on success, :class:`IntegrationError` on failure (the model words a
    non-finite state in :meth:`_nonfinite_message`), and the outputs through ``self._outputs_k``,
    kept until a step or an input change invalidates them.  The model binds the kernels and owns
    the arrays (``P``, ``_u``, ``_y``, ``_ynew``, ``_S``, ...)."""

    def _kernel_step(self, dt: float) -> None:
        u = self._u
        status = self._step_k(self.P, u, self._y, self._ynew, dt, self._atol, self.rtol, self._fd, self.H_INIT,
                              self.H_MIN, self.MAX_NEWTON, self._S, self._J, self._LU, self._piv, self._zJ,
                              self._ctx, self._uc, self._out)
        if self._S[S_NEWJ]:
            self._uJ[:] = u  # the Jacobian's context, for the saved stepper memory
            self._S[S_NEWJ] = 0.0
        if status != OK:
            self._out_valid = False
            if status < 0:
                raise IntegrationError(self._nonfinite_message(-1 - status))
            raise IntegrationError(failure_message(status, self._S))
        self._y, self._ynew = self._ynew, self._y
        self._out_valid = True

    def _nonfinite_message(self, j: int) -> str:
        return f"non-finite state {j} = {self._ynew[j]!r} at t = {self._ynew[-1]:.6g} s"

    def output_array(self) -> np.ndarray:
        """The outputs at the current state and held inputs, in the model's output order (a view:
        copy it to keep it)."""
        if not self._out_valid:
            self._outputs_k(self.P, self._u, self._y, self._ctx, self._uc, self._out)
            self._out_valid = True
        return self._out

    @property
    def t(self) -> float:
        return float(self._y[-1])

    # the held inputs and the physical state: read-only snapshots (the stepper reuses its buffers);
    # assigning a whole array (models.plant sets inputs this way) invalidates the cached outputs and
    # keeps the arrays C-contiguous for the kernels; set_inputs / set_state validate the values
    @property
    def u(self) -> np.ndarray:
        """The held inputs (the model's input names): a read-only snapshot; assign a whole array to change them."""
        return _snapshot(self._u)

    @u.setter
    def u(self, value) -> None:
        self._u = _buffer(value, len(self._u), "u")
        self._out_valid = False

    @property
    def y(self) -> np.ndarray:
        """The physical state (the model's state names): a read-only snapshot; assign a whole array to change it."""
        return _snapshot(self._y)

    @y.setter
    def y(self, value) -> None:
        self._y = _buffer(value, len(self._y), "y")
        self._out_valid = False


def _snapshot(a: np.ndarray) -> np.ndarray:
    c = a.copy()
    c.flags.writeable = False
    return c


def _buffer(value, n: int, name: str) -> np.ndarray:
    """A fresh C-contiguous float64 array of n entries (what the kernels read)."""
    a = np.array(value, dtype=float)
    if a.shape != (n,):
        raise ParameterError(f"{name} must have shape ({n},), got {a.shape}")
    return a


class TRBDF2:
    """The TR-BDF2 integrator of this module for a Python callback ``fun(z) -> (f, g)``.

    The same algorithm as a compiled entry's (:func:`make_integrator`), run by
    the interpreter: for right-hand sides assembled in Python
    (:class:`models.plant.ActuatorLoadPlant`, :mod:`models.hydraulics.multi`).
    ``atol`` is a vector over z.  Memory (module docstring): :meth:`memory`,
    :meth:`set_memory`, :meth:`reset_memory`.
    """

    def __init__(self, fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                 atol: np.ndarray, rtol: float, fd_scale: np.ndarray,
                 h_init: float = 1e-4, h_min: float = 1e-10, max_newton: int = 6,
                 n_tag: int = 0):
        self.fun = fun
        self.atol = np.asarray(atol, dtype=float)
        self.rtol = float(rtol)
        self.fd_scale = np.asarray(fd_scale, dtype=float)
        self.h_init = float(h_init)
        self.h_min = float(h_min)
        self.max_newton = int(max_newton)
        self.n = self.atol.size
        self.n_tag = int(n_tag)
        self.tag = np.zeros(self.n_tag)  #: client context of the next integrate() (see memory())
        self.tag_J = np.zeros(self.n_tag)
        self.S = np.zeros(_NS)
        self.J = np.zeros((self.n, self.n))
        self.LU = np.zeros((self.n, self.n))
        self.piv = np.zeros(self.n, dtype=np.int64)
        self.z_J = np.zeros(self.n)
        self.reset_memory()

    @property
    def n_f(self) -> int:
        return int(self.S[S_NF])

    @property
    def n_jac(self) -> int:
        return int(self.S[S_NJAC])

    @property
    def n_steps(self) -> int:
        return int(self.S[S_NSTEP])

    @property
    def n_rejected(self) -> int:
        return int(self.S[S_NREJ])

    @property
    def h(self) -> float:
        return float(self.S[S_H])

    # ---------------------------------------------------------------- memory
    @property
    def memory_size(self) -> int:
        return 2 + self.n + self.n_tag

    def reset_memory(self) -> None:
        """Forget J and restart from the initial step-size proposal."""
        reset_memory(self.S, self.h_init)

    def memory(self) -> np.ndarray:
        """``[h, J valid, z_J (n), tag_J (n_tag)]`` (see module docstring)."""
        return pack_memory(self.S, self.z_J, self.tag_J)

    def set_memory(self, mem, set_context: Callable[[np.ndarray], None] | None = None) -> None:
        """Restore :meth:`memory`; ``set_context(tag_J)`` must make ``fun`` the
        right-hand side that was in force when J was evaluated (it is called
        before J is re-evaluated; the caller restores its own context after)."""
        z, tag = unpack_memory(mem, self.n, self.n_tag, self.S, self.h_init)
        if z is None:
            return
        if set_context is not None:
            set_context(tag)
        f0 = np.empty(self.n)
        f0[:], g0 = self.fun(z)
        _callback_jacobian(self.fun, None, z, f0, self.fd_scale, self.S, self.J, np.empty(np.size(g0)))
        self.S[S_JAC] = 1.0
        self.z_J, self.tag_J = z, tag

    # ------------------------------------------------------------------- step
    def integrate(self, z: np.ndarray, q: np.ndarray, T: float,
                  post: Callable[[np.ndarray], np.ndarray] | None = None):
        """Advance (z, q) by T. ``post`` may project z after each sub-step (e.g. clamps)."""
        z = np.array(z, dtype=float)
        q = np.array(q, dtype=float)
        self.S[S_NEWJ] = 0.0
        status = _callback_integrate(self.fun, post, z, q, float(T), self.atol, self.rtol, self.fd_scale,
                                     self.h_init, self.h_min, self.max_newton, self.S, self.J, self.LU,
                                     self.piv, self.z_J)
        if self.S[S_NEWJ]:
            self.tag_J = np.array(self.tag, dtype=float).copy()
        if status != OK:
            raise IntegrationError(failure_message(status, self.S))
        return z, q


def reset_memory(S, h_init: float) -> None:
    """Memory S of integrate() as at a fresh start: no Jacobian, step proposal h_init."""
    S[:] = 0.0
    S[S_H] = h_init
    S[S_LU_H] = -1.0


def pack_memory(S, z_J, tag_J) -> np.ndarray:
    """The saved stepper memory ``[h, J valid, z_J, tag_J]`` (module docstring)."""
    m = np.zeros(2 + z_J.size + tag_J.size)
    m[0] = S[S_H]
    if S[S_JAC]:
        m[1] = 1.0
        m[2:2 + z_J.size] = z_J
        m[2 + z_J.size:] = tag_J
    return m


def unpack_memory(mem, n: int, n_tag: int, S, h_init: float):
    """Validate a saved memory, reset S to it; returns (z_J, tag_J) to re-evaluate J at, or (None, None)."""
    mem = np.asarray(mem, dtype=float)
    if mem.shape != (2 + n + n_tag,):
        raise ValueError(f"stepper memory must have shape ({2 + n + n_tag},), got {mem.shape}")
    if not (math.isfinite(mem[0]) and mem[0] > 0.0):
        raise ValueError(f"stepper memory: step size h must be finite and > 0, got {mem[0]!r}")
    reset_memory(S, h_init)
    S[S_H] = float(mem[0])
    if mem[1] == 0.0:
        return None, None
    return mem[2:2 + n].copy(), mem[2 + n:].copy()
