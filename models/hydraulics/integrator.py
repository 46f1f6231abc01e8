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

__all__ = ["TRBDF2", "IntegrationError"]

_G = 2.0 - math.sqrt(2.0)
_D = _G / 2.0
_W = math.sqrt(2.0) / 4.0
_B = (_W, _W, _D)
_BH = ((1.0 - _W) / 3.0, (3.0 * _W + 1.0) / 3.0, _D / 3.0)
_E = tuple(b - bh for b, bh in zip(_B, _BH))


class IntegrationError(RuntimeError):
    """The implicit stepper could not advance (step size underflow or non-finite state)."""


class TRBDF2:
    """Adaptive TR-BDF2 integrator for ``z' = f(z), q' = g(z)``.

    ``fun(z) -> (f, g)`` with numpy arrays.  ``atol`` is a vector over z.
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
        self.h = float(h_init)
        self.n_tag = int(n_tag)
        self.z_J = np.zeros(self.atol.size)
        self.tag_J = np.zeros(self.n_tag)
        self.tag = np.zeros(self.n_tag)  #: client context of the next integrate() (see memory())
        self.h_min = float(h_min)
        self.max_newton = int(max_newton)
        self.n = self.atol.size
        self.J: np.ndarray | None = None
        self._Minv: np.ndarray | None = None
        self._Mh = -1.0
        self.n_f = 0
        self.n_jac = 0
        self.n_steps = 0
        self.n_rejected = 0

    # ---------------------------------------------------------------- memory
    @property
    def memory_size(self) -> int:
        return 2 + self.n + self.n_tag

    def reset_memory(self) -> None:
        """Forget J and restart from the initial step-size proposal."""
        self.h = self.h_init
        self.J = None
        self._Minv = None
        self._Mh = -1.0

    def memory(self) -> np.ndarray:
        """``[h, J valid, z_J (n), tag_J (n_tag)]`` (see module docstring)."""
        m = np.zeros(self.memory_size)
        m[0] = self.h
        if self.J is not None:
            m[1] = 1.0
            m[2:2 + self.n] = self.z_J
            m[2 + self.n:] = self.tag_J
        return m

    def set_memory(self, mem, set_context: Callable[[np.ndarray], None] | None = None) -> None:
        """Restore :meth:`memory`; ``set_context(tag_J)`` must make ``fun`` the
        right-hand side that was in force when J was evaluated (it is called
        before J is re-evaluated; the caller restores its own context after)."""
        mem = np.asarray(mem, dtype=float)
        if mem.shape != (self.memory_size,):
            raise ValueError(f"stepper memory must have shape ({self.memory_size},), got {mem.shape}")
        if not (math.isfinite(mem[0]) and mem[0] > 0.0):
            raise ValueError(f"stepper memory: step size h must be finite and > 0, got {mem[0]!r}")
        self.reset_memory()
        self.h = float(mem[0])
        if mem[1] != 0.0:
            z = mem[2:2 + self.n].copy()
            tag = mem[2 + self.n:].copy()
            if set_context is not None:
                set_context(tag)
            self.J = self.jacobian(z, self._f(z)[0])
            self.z_J, self.tag_J = z, tag

    # ----------------------------------------------------------------- pieces
    def _f(self, z):
        self.n_f += 1
        return self.fun(z)

    def jacobian(self, z: np.ndarray, f0: np.ndarray) -> np.ndarray:
        """Forward-difference Jacobian of f at z."""
        n = self.n
        J = np.empty((n, n))
        for j in range(n):
            dz = 1e-7 * max(abs(z[j]), self.fd_scale[j])
            zz = z.copy()
            zz[j] += dz
            J[:, j] = (self._f(zz)[0] - f0) / dz
        self.n_jac += 1
        return J

    def _new_jacobian(self, z: np.ndarray, f0: np.ndarray) -> None:
        """Evaluate J at z (f0 = f(z)) and remember where, for :meth:`memory`."""
        self.J = self.jacobian(z, f0)
        self._Minv = None
        self.z_J = z.copy()
        self.tag_J = np.array(self.tag, dtype=float).copy()

    def _iteration_matrix(self, h: float) -> np.ndarray:
        if self._Minv is None or self._Mh != h:
            self._Minv = np.linalg.inv(np.eye(self.n) - (h * _D) * self.J)
            self._Mh = h
        return self._Minv

    def _solve_stage(self, base: np.ndarray, guess: np.ndarray, h: float, scale: np.ndarray):
        """Solve Y = base + h d f(Y); returns (Y, f(Y), g(Y)) or None if Newton fails."""
        Minv = self._iteration_matrix(h)
        Y = guess.copy()
        hd = h * _D
        prev = math.inf
        for _ in range(self.max_newton):
            f, g = self._f(Y)
            res = Y - base - hd * f
            dY = -(Minv @ res)
            Y = Y + dY
            nrm = math.sqrt(float(np.mean((dY / scale) ** 2)))
            if not math.isfinite(nrm):
                return None
            if nrm < 1e-3 or (nrm < 0.03 and nrm < 0.5 * prev):
                f, g = self._f(Y)
                return Y, f, g
            if nrm > 2.0 * prev:
                return None
            prev = nrm
        return None

    # ------------------------------------------------------------------- step
    def integrate(self, z: np.ndarray, q: np.ndarray, T: float,
                  post: Callable[[np.ndarray], np.ndarray] | None = None):
        """Advance (z, q) by T. ``post`` may project z after each sub-step (e.g. clamps)."""
        t = 0.0
        z = np.array(z, dtype=float)
        q = np.array(q, dtype=float)
        f1, g1 = self._f(z)
        if self.J is None:
            self._new_jacobian(z, f1)
        fresh = True
        h = min(self.h, T)
        while t < T * (1.0 - 1e-12):
            last = h >= T - t
            h_prop = h
            if last:
                h = T - t
            scale = self.atol + self.rtol * np.abs(z)
            # stage 2 (trapezoidal to t + gamma h)
            base2 = z + (h * _D) * f1
            st2 = self._solve_stage(base2, z + (_G * h) * f1, h, scale)
            st3 = None
            if st2 is not None:
                Y2, f2, g2 = st2
                base3 = z + (h * _W) * (f1 + f2)
                guess3 = z + (Y2 - z) / _G
                st3 = self._solve_stage(base3, guess3, h, scale)
            if st3 is None:
                # Newton failure: refresh the Jacobian once, then shrink h
                if not fresh:
                    self._new_jacobian(z, f1)
                    fresh = True
                else:
                    h *= 0.25
                    self.n_rejected += 1
                if h < self.h_min:
                    raise IntegrationError(f"step size underflow (h = {h:.3g} s) in Newton")
                continue
            Y3, f3, g3 = st3
            err = h * (_E[0] * f1 + _E[1] * f2 + _E[2] * f3)
            err = self._iteration_matrix(h) @ err
            sc = self.atol + self.rtol * np.maximum(np.abs(z), np.abs(Y3))
            en = math.sqrt(float(np.mean((err / sc) ** 2)))
            if not math.isfinite(en):
                en = 1e10
            if en <= 1.0:
                q = q + h * (_W * (g1 + g2) + _D * g3)
                z = Y3
                f1, g1 = f3, g3
                if post is not None:
                    zp = post(Y3.copy())
                    if not np.array_equal(zp, Y3):
                        z = zp
                        f1, g1 = self._f(z)
                t += h
                self.n_steps += 1
                fresh = False
                fac = min(4.0, max(0.3, 0.9 * (en + 1e-10) ** (-1.0 / 3.0)))
                h = h * fac
                # a step cut short to land on T does not shrink the next proposal
                self.h = max(h_prop, h) if last else h
            else:
                self.n_rejected += 1
                h *= max(0.2, 0.9 * en ** (-1.0 / 3.0))
                if h < self.h_min:
                    raise IntegrationError(f"step size underflow (h = {h:.3g} s)")
        return z, q
