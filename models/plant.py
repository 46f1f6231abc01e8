"""Monolithic actuator + load plant: hydraulics and mechanics in ONE implicit integrator.

The four-valve hydraulics of eq. 5.22 (pump, four EHPVs of eq. 5.11,
chambers eq. 5.13-5.17 with the cavitation floor, friction eq. 5.20, end
stops, return line; :class:`models.hydraulics.FourValveActuator` with
``mechanics=False`` supplies the right-hand side) and a load from
:mod:`models.beam` - a :class:`~models.beam.RigidMass` (eq. 5.18) or a
:class:`~models.beam.FlexibleBeamLoad` (eq. 7.5-7.7 with the linkage of
eq. 7.18) - are integrated together by one TR-BDF2 stepper on the combined
state, without operator splitting:

    y_load' = f_load(y_load, F_cyl(x, v, p, K), external)     (x, v = linkage(y_load))
    p', K', K'' = f_hyd(x, v, p, K, K', inputs)

so F_cyl and the piston motion are consistent at every stage of every
internal step.  This is the accuracy reference for the co-simulation of the
Actuator FMU with a load FMU (which exchanges F_cyl and x, v once per
communication step), and the physics of the monolithic ActuatorBeam FMU.

Combined state (``get_state()``; names in :attr:`ActuatorLoadPlant.state_names`)
------------------------------------------------------------------------------
* load states: rigid ``x, v``; beam ``theta, q_1..q_n, omega, qd_1..qd_n``
  (q_i mass-normalised modal coordinates [sqrt(kg) m], models.beam.loads);
* hydraulic states ``w_a, w_b, w_s, w_r`` (pressure states, cavitation floor as
  in :mod:`models.hydraulics.chamber`), ``K_*``, ``Kd_*``;
* the 22 accumulators of :mod:`models.hydraulics.actuator` (``E_pump`` ...
  ``t_cav_b``; ``W_load`` = int F_cyl v dt, the work delivered to the load),
  then ``E_damp`` (modal damping loss int sum 2 zeta_i w_i qd_i^2 dt, beam) and
  ``W_ext`` (work done against the external load: rigid int F_ext v dt; beam
  int M_ext (omega + phi(L).qd / L) dt with the tip application of
  models.beam.loads, or int M_ext omega dt), and ``t``;
* the held inputs ``i_sa, i_sb, i_at, i_bt, p_s_cmd, p_r_cmd, ext`` and the TR-BDF2
  memory (models/hydraulics/integrator.py): a restored state continues
  bit for bit, in this or a fresh instance.

Energy balance (:meth:`ActuatorLoadPlant.energy_balance`): the hydraulic
balance of :mod:`models.energy` gives ``E_pump = losses + E_compression +
W_friction + W_stop + W_load``, and the load receives
``W_load = dE_mech + E_damp + W_ext`` with ``E_mech`` kinetic + elastic +
gravitational energy (``FlexibleBeamLoad.energy``; rigid: M v^2/2), so

    E_pump = losses + E_compression + W_friction + W_stop + dE_mech + E_damp + W_ext.

Sign conventions as in models.beam.loads: F_cyl > 0 extends; the external
load (``F_ext`` [N] on the rigid mass, ``M_ext`` [N m] about the beam hinge)
resists extension when positive.  The rigid load here has no constant force
of its own: ``F_ext`` is the whole external force, as for
``FourValveActuator(mechanics=True)`` (default ``machine.load.F_ext``).
"""
from __future__ import annotations

import math
from typing import Callable, Mapping

import numpy as np

from models.beam import FlexibleBeamLoad, PistonLoad, RigidMass, RigidMassParameters
from models.energy import energy_balance as _hyd_energy_balance
from models.hydraulics.actuator import (C_V, C_X, IDX, INPUT_NAMES, N_DYN, N_ODE, N_PHYS, STATE_NAMES,
                                       FourValveActuator)
from models.hydraulics.integrator import IntegrationError, TRBDF2
from models.hydraulics.reference import radau_zero_order_hold
from models.machines import Machine, ParameterError, require_finite

__all__ = ["ActuatorLoadPlant", "PLANT_INPUT_NAMES", "simulate_plant_reference"]

#: plant inputs: four solenoid currents [A], pump pressure request [Pa], return pressure
#: request [Pa] (contract v2; 0 = plain check valve), external load
#: (rigid: force [N]; beam: moment about the hinge [N m]; also accepted as F_ext / M_ext)
PLANT_INPUT_NAMES = ("i_sa", "i_sb", "i_at", "i_bt", "p_s_cmd", "p_r_cmd", "ext")
_N_HU = len(PLANT_INPUT_NAMES) - 1  #: hydraulic inputs: the first entries of INPUT_NAMES
_N_HYD = N_DYN - 2  #: hydraulic dynamic states (w_a..w_r, K_*, Kd_*)
_ACC_NAMES = STATE_NAMES[N_DYN:N_ODE]  #: the 22 actuator accumulators
_N_ACC = len(_ACC_NAMES)


class ActuatorLoadPlant:
    """Four-valve actuator and a rigid or flexible load integrated monolithically.

    Parameters
    ----------
    machine: machine parameters (:func:`models.machines.load_machine`); the beam
        needs its [beam] and [linkage] sections.
    load: ``"rigid"`` (mass ``machine.load.mass``), ``"beam"``
        (:meth:`FlexibleBeamLoad.from_machine`), or a ready RigidMass /
        FlexibleBeamLoad instance (its own state is not used: the plant's is).
    n_modes: flexural modes of the beam (default: the machine file's).
    x0: initial piston position [m] (default 0: fully retracted, as the Actuator, RigidMass
        and FlexibleBeam FMUs and the loads); with ``hold``
        the beam angle is chosen so that the statically deflected beam puts the
        piston exactly at x0 (without ``hold``: the rigid-beam angle at x0).
    hold: start in static equilibrium with closed valves: the chamber pressure
        that carries the initial external load (and gravity), and the beam's
        static deflection; False: all gauge pressures 0, beam undeformed.
    ext0: initial external load (default: machine.load.F_ext for the rigid
        load, 0 for the beam).
    rtol, clip_currents: as for :class:`FourValveActuator`.
    """

    def __init__(self, machine: Machine, load="rigid", n_modes: int | None = None,
                 x0: float | None = None, hold: bool = True, ext0: float | None = None,
                 rtol: float = 1e-5, clip_currents: bool = False):
        if not isinstance(machine, Machine):
            raise ParameterError(f"machine must be a models.machines.Machine, got {machine!r}")
        self.m = machine
        stroke = machine.cylinder.stroke
        x0 = 0.0 if x0 is None else require_finite("x0", x0)
        if not 0.0 <= x0 <= stroke:
            raise ParameterError(f"x0 must be within [0, stroke = {stroke}] m, got {x0!r}")
        self.act = FourValveActuator(machine, mechanics=False, x0=x0, rtol=rtol, clip_currents=clip_currents)
        if isinstance(load, str):
            if load == "rigid":
                if n_modes not in (None, 0):
                    raise ParameterError(f"n_modes applies to load='beam' only, got {n_modes!r}")
                load = RigidMass(RigidMassParameters(machine.load.mass, 0.0), x0=x0)
            elif load == "beam":
                load = FlexibleBeamLoad.from_machine(machine, x0=x0, n_modes=n_modes)
            else:
                raise ParameterError(f"load must be 'rigid', 'beam' or a load object, got {load!r}")
        if not isinstance(load, PistonLoad):
            raise ParameterError(f"load must be 'rigid', 'beam' or a load of the PistonLoad protocol "
                                 f"(models.beam.loads), got {load!r}")
        self.kind = load.kind
        self.n_modes = getattr(load, "n", 0)
        self.load_names = tuple(load.state_names)
        self.nL = len(self.load_names)
        self.load = load
        self.nz = self.nL + _N_HYD
        self._atol = np.concatenate([load.atol, self.act.atol[2:]])
        self._fd = np.concatenate([load.fd_scale, self.act.fd_scale[2:]])
        self._stepper = TRBDF2(self._fun, self._atol, self.act.rtol, self._fd, n_tag=len(PLANT_INPUT_NAMES))
        self.hyd_names = STATE_NAMES[2:N_DYN]
        self.state_names = (self.load_names + self.hyd_names + _ACC_NAMES + ("E_damp", "W_ext", "t"))
        self.n_phys = len(self.state_names)
        self.full_state_names = (self.state_names + tuple(f"u_{n}" for n in PLANT_INPUT_NAMES)
                                 + ("h_next", "jac_valid")
                                 + tuple(f"zJ_{n}" for n in self.load_names + self.hyd_names)
                                 + tuple(f"uJ_{n}" for n in PLANT_INPUT_NAMES))
        if ext0 is None:
            ext0 = load.default_external(machine)
        self.reset(x0=x0, hold=hold, ext0=ext0)

    # ------------------------------------------------------------------ state
    def reset(self, x0: float, hold: bool = True, ext0: float = 0.0) -> None:
        """Initial state at rest (valves closed, pump at standby); see the class doc for ``hold``."""
        x0 = require_finite("x0", x0)
        ext0 = require_finite("ext0", ext0)
        m = self.m
        self.act.reset(x0=x0)
        self.act.set_inputs(i_sa=0.0, i_sb=0.0, i_at=0.0, i_bt=0.0, p_s_cmd=m.pump.p_min, p_r_cmd=0.0)
        self.ext = ext0
        if hold:
            # static equilibrium with the piston at x0 (the beam: its static deflection, at the angle
            # at which the deflected beam puts the piston at x0) and the force that holds it
            yL, F = self.load.static_hold(x0, ext0)
        else:
            yL = self.load.rest_state(x0)
        w_a = w_b = 0.0
        if hold:
            # closed valves, F_cyl = F exactly at rest (FourValveActuator.reset_hold)
            self.act.reset_hold(x0, F)
            w_a, w_b = float(self.act.y[IDX["w_a"]]), float(self.act.y[IDX["w_b"]])
        y = np.zeros(self.n_phys)
        y[:self.nL] = yL
        y[self.nL:self.nL + 4] = (w_a, w_b, m.pump.p_min, 0.0)
        self.y = y
        self._stepper.reset_memory()

    @property
    def t(self) -> float:
        return float(self.y[-1])

    def _tag(self) -> np.ndarray:
        return np.concatenate([self.act.u[:_N_HU], [self.ext]])

    def _set_tag(self, tag) -> None:
        tag = np.asarray(tag, dtype=float)
        u = self.act.u.copy()
        u[:_N_HU] = tag[:_N_HU]
        self.act.u = u
        self.ext = float(tag[_N_HU])
        self._ctx = self.act.context()

    def get_state(self) -> np.ndarray:
        """Flat copy: physical state, held inputs, stepper memory (names: :attr:`full_state_names`)."""
        return np.concatenate([self.y, self._tag(), self._stepper.memory()])

    def set_state(self, arr) -> None:
        """Restore :meth:`get_state`; the continuation is bit-identical."""
        a = np.array(arr, dtype=float)
        n_full = len(self.full_state_names)
        if a.shape != (n_full,):
            raise ParameterError(f"plant state must have shape ({n_full},), got {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            j = int(np.nonzero(bad)[0][0])
            raise ParameterError(f"state[{j}] ({self.full_state_names[j]}) must be finite, got {a[j]!r}")
        y = a[:self.n_phys]
        tag = a[self.n_phys:self.n_phys + len(PLANT_INPUT_NAMES)]
        mem = a[self.n_phys + len(PLANT_INPUT_NAMES):]
        old_u, old_ext = self.act.u.copy(), self.ext
        try:
            for k, name in enumerate(INPUT_NAMES[:4]):  # validate (names the entry)
                self.act.set_inputs(**{name: tag[k]})
            self._stepper.set_memory(mem, self._set_tag)
        except (ParameterError, ValueError) as exc:
            self.act.u, self.ext = old_u, old_ext
            raise ParameterError(f"plant state: {exc}") from None
        self._set_tag(tag)
        self.y = y.copy()
        self._project(self.y[:self.nz])

    # ----------------------------------------------------------------- physics
    def _load_xv(self, yL) -> tuple[float, float]:
        return self.load.outputs(yL)

    def _eval(self, z, ctx, ext):
        """(dz, g) of the combined dynamic state z for hydraulic context ctx and external load."""
        nL = self.nL
        yL = z[:nL]
        x, v = self._load_xv(yL)
        zh = np.empty(N_DYN)
        zh[0], zh[1] = x, v
        zh[2:] = z[nL:]
        c = ctx.copy()
        c[C_X], c[C_V] = x, v
        f, g, Fcyl = self.act.hydraulic_rhs(zh, c)
        dyL = self.load.derivatives(0.0, yL, Fcyl, ext)
        return np.concatenate([dyL, f[2:]]), np.concatenate([g, self.load.power(yL, ext)])

    def _fun(self, z):
        return self._eval(z, self._ctx, self.ext)

    def derivatives(self, t: float, y, inputs) -> np.ndarray:
        """Pure d/dt of the ODE states (state without t) for an inputs array
        (:data:`PLANT_INPUT_NAMES` order); for the Radau reference."""
        y = np.asarray(y, dtype=float)
        u = np.asarray(inputs, dtype=float)
        u9 = np.zeros(len(INPUT_NAMES))
        u9[:_N_HU] = u[:_N_HU]
        ctx = self.act.context(u9)
        dz, g = self._eval(y[:self.nz], ctx, float(u[_N_HU]))
        return np.concatenate([dz, g])

    def _project(self, z: np.ndarray) -> np.ndarray:
        # valve anti-windup on the K, Kd entries: the actuator layout shifted by nL - 2
        self.act.project(z[self.nL - 2:])
        return z

    # -------------------------------------------------------------------- step
    def set_inputs(self, inputs: Mapping[str, float]) -> None:
        """Set some inputs (``i_sa``..``i_bt``, ``p_s_cmd``, ``p_r_cmd``, ``ext``/``F_ext``/``M_ext``); validates each."""
        kw = {}
        ext = None
        for k, val in inputs.items():
            if k in ("ext", "F_ext", "M_ext"):
                ext = require_finite(k, val)
            elif k in PLANT_INPUT_NAMES[:_N_HU]:
                kw[k] = val
            else:
                raise ParameterError(f"unknown plant input {k!r} (expected one of {PLANT_INPUT_NAMES}, "
                                     f"F_ext, M_ext)")
        self.act.set_inputs(**kw)
        if ext is not None:
            self.ext = ext

    def step(self, dt: float, inputs: Mapping[str, float] | None = None) -> dict:
        """Advance by dt [s] with the inputs held; returns :meth:`outputs`."""
        dt = require_finite("dt", dt)
        if dt <= 0.0:
            raise ParameterError(f"dt must be > 0, got {dt!r}")
        if inputs:
            self.set_inputs(inputs)
        self._ctx = self.act.context()
        self._stepper.tag = self._tag()
        z0 = self.y[:self.nz]
        q0 = self.y[self.nz:-1]
        z1, q1 = self._stepper.integrate(z0, q0, dt, post=self._project)
        ynew = np.concatenate([z1, q1, [self.y[-1] + dt]])
        if not np.all(np.isfinite(ynew)):
            j = int(np.nonzero(~np.isfinite(ynew))[0][0])
            raise IntegrationError(f"non-finite plant state {self.state_names[j]} = {ynew[j]!r} "
                                   f"at t = {ynew[-1]:.6g} s")
        self.y = ynew
        return self.outputs()

    # ----------------------------------------------------------------- outputs
    def actuator_state(self, y=None) -> np.ndarray:
        """The FourValveActuator physical state (N_PHYS entries; x, v from the load) of plant state y."""
        y = self.y if y is None else np.asarray(y, dtype=float)
        x, v = self._load_xv(y[:self.nL])
        s = np.empty(N_PHYS)
        s[0], s[1] = x, v
        s[2:N_DYN] = y[self.nL:self.nz]
        s[N_DYN:N_ODE] = y[self.nz:self.nz + _N_ACC]
        s[-1] = y[-1]
        return s

    def mechanical_energy(self, y=None) -> float:
        """Kinetic + elastic + gravitational energy of the load [J] (beam: FlexibleBeamLoad.energy)."""
        y = self.y if y is None else np.asarray(y, dtype=float)
        return float(self.load.energy(np.asarray(y[:self.nL], dtype=float)))

    def outputs(self) -> dict:
        """All actuator outputs (see FourValveActuator.outputs) plus the load's."""
        ya = self.actuator_state()
        ctx = self.act.context()
        x, v = float(ya[0]), float(ya[1])
        ctx[C_X], ctx[C_V] = x, v
        _, _, out = self.act.hydraulic_rhs(ya[:N_DYN], ctx, full=True)
        res = {"t": self.t, "x": x, "v": v}
        res.update(out)
        idx = {n: i for i, n in enumerate(self.state_names)}
        for n in ("E_pump", "t_cav_a", "t_cav_b", "W_load", "W_fric", "E_damp", "W_ext"):
            res[n] = float(self.y[idx[n]])
        thr = 0.0
        for n in ("sa", "sb", "at", "bt"):
            res[f"E_thr_{n}"] = float(self.y[idx[f"E_thr_{n}"]])
            thr += res[f"E_thr_{n}"]
        res["E_throttle"] = thr
        res["ext"] = self.ext
        res["E_mech"] = self.mechanical_energy()
        res.update(self.load.named_outputs(self.y[:self.nL]))
        return res

    def energy_balance(self, s0, s1) -> dict:
        """Energy terms [J] between two plant states (``get_state`` or the physical part).

        ``residual = E_pump - (losses + E_compression + W_friction + W_stop + dE_mech + E_damp + W_ext)``,
        ``rel_residual`` = residual / E_pump; ``load_residual = W_load - (dE_mech + E_damp + W_ext)``.
        """
        s0 = np.asarray(s0, dtype=float)[:self.n_phys]
        s1 = np.asarray(s1, dtype=float)[:self.n_phys]
        out = _hyd_energy_balance(self.act, self.actuator_state(s0), self.actuator_state(s1))
        idx = {n: i for i, n in enumerate(self.state_names)}
        d = s1 - s0
        out["dE_mech"] = self.mechanical_energy(s1) - self.mechanical_energy(s0)
        out["E_damp"] = float(d[idx["E_damp"]])
        out["W_ext"] = float(d[idx["W_ext"]])
        out["load_residual"] = out["W_useful"] - (out["dE_mech"] + out["E_damp"] + out["W_ext"])
        rhs = (out["losses"] + out["E_compression"] + out["W_friction"] + out["W_stop"]
               + out["dE_mech"] + out["E_damp"] + out["W_ext"])
        out["residual"] = out["E_pump"] - rhs
        out["rel_residual"] = out["residual"] / out["E_pump"] if out["E_pump"] != 0.0 else math.inf
        return out


def _inputs_array(plant: ActuatorLoadPlant, inputs: Mapping[str, float]) -> np.ndarray:
    u = plant._tag().copy()
    for k, val in inputs.items():
        key = "ext" if k in ("F_ext", "M_ext") else k
        u[PLANT_INPUT_NAMES.index(key)] = float(val)
    return u


def simulate_plant_reference(plant: ActuatorLoadPlant, schedule: Callable[[float], dict], t_end: float,
                             dt: float, rtol: float = 1e-9):
    """scipy Radau (rtol 1e-9) on the combined ODE from the plant's current state, inputs
    ``schedule(t_k)`` held over [t_k, t_k + dt) (a restart at every input change).

    Returns (t_grid, Y) with Y[k] the plant state without t.  The plant is not advanced.
    """
    n = int(round(t_end / dt))
    t_grid = plant.t + np.arange(n + 1) * dt
    y = plant.y[:-1].copy()
    Y = np.empty((n + 1, y.size))
    Y[0] = y
    atol = np.empty(y.size)
    atol[:plant.nz] = plant._atol * 1e-3
    atol[plant.nz:] = 1e-4
    names = plant.state_names
    for nm in ("Vin_a", "Vin_b"):
        atol[names.index(nm)] = 1e-10
    for nm in ("t_cav_a", "t_cav_b"):
        atol[names.index(nm)] = 1e-8
    base = plant._tag()
    radau_zero_order_hold(plant.derivatives, lambda k: _inputs_array(plant, schedule(k * dt)),
                          t_grid, Y, rtol, atol, "Radau plant reference")
    assert np.array_equal(plant._tag(), base)
    return t_grid, Y
