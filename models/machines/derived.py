"""Quantities derived from a machine file: what ``python -m cosim machine check`` prints.

Pure functions of a :class:`models.machines.Machine` (SI in, SI out).  The physics is the
models' own: chamber volumes and hydraulic stiffness from :mod:`models.hydraulics.chamber`
(eq. 5.13-5.17), mode forces and speeds from :mod:`models.modes.capability` (eq. 4.64-4.67,
6.19-6.31, 6.48-6.49); this module only chooses the operating point (pump pressure
limit ``pump.p_max``, pump flow ``pump.q_max``, return pressure ``return_line.p_crack``,
the smallest valve ``K_max``, as :func:`models.modes.capability.capability_curve` does)
and collects the results.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from models.hydraulics.chamber import bulk_modulus, chamber_volumes, hydraulic_stiffness
from models.machines import Machine, ParameterError, require_finite
from models.modes.capability import capability_point, max_force, max_speed, pe_hsre_switch_point
from models.modes.core import Mode

__all__ = ["hydraulic_natural_frequency", "ModeCapability", "Summary", "summary", "CAPABILITY_MODES"]

#: the discrete modes whose capability is reported, extension first
CAPABILITY_MODES = (Mode.PE, Mode.HSRE, Mode.LSRE, Mode.PR, Mode.LSRR)
_EXTENDING = (Mode.PE, Mode.HSRE, Mode.LSRE)


def hydraulic_natural_frequency(machine: Machine, x: float | None = None, p_a: float | None = None,
                                p_b: float | None = None) -> float:
    """Hydraulic natural frequency [rad/s] of the load mass on the two trapped chambers at
    piston position ``x`` [m] (default mid stroke):

        omega_h = sqrt((B_a A_a^2 / V_a + B_b A_b^2 / V_b) / M),
        V_a = V0_a + A_a x,  V_b = V0_b + A_b (stroke - x)      (eq. 5.13-5.14)

    Linearising the chamber compressibility of eq. 5.16-5.17 (dp/dt = B/V (Q - dV/dt)) with
    the valves closed (Q = 0) about rest makes each chamber a spring on the piston
    (-dF/dx = B A^2/V, :func:`models.hydraulics.chamber.hydraulic_stiffness`, the two in
    parallel), and eq. 5.18 (M dv/dt = p_a A_a - p_b A_b - ...) adds the mass
    M = ``load.mass``; friction and the load force do not change the stiffness.

    ``p_a``, ``p_b``: chamber pressures [Pa gauge] at which the effective bulk modulus is
    taken (:func:`models.hydraulics.chamber.bulk_modulus`; it depends on pressure only with
    entrained air, ``fluid.air_fraction > 0``); default None: ``fluid.bulk_modulus``, the
    thesis's constant effective bulk modulus (assumption 5 of chapter 5).
    """
    cyl = machine.cylinder
    x = 0.5 * cyl.stroke if x is None else require_finite("x", x)
    if not 0.0 <= x <= cyl.stroke:
        raise ParameterError(f"x must be within the stroke [0, {cyl.stroke!r}] m, got {x!r}")
    V_a, V_b, _, _ = chamber_volumes(cyl, x, 0.0)
    fl = machine.fluid
    B_a = fl.bulk_modulus if p_a is None else bulk_modulus(fl, require_finite("p_a", p_a))
    B_b = fl.bulk_modulus if p_b is None else bulk_modulus(fl, require_finite("p_b", p_b))
    return math.sqrt(hydraulic_stiffness(cyl, B_a, B_b, V_a, V_b) / machine.load.mass)


@dataclass(frozen=True)
class ModeCapability:
    """One discrete mode at the pump's pressure and flow limits."""

    mode: Mode
    F_max: float  #: largest load the mode holds at zero speed [N], in its own direction (eq. 6.48-6.49)
    v_flow: float  #: flow-limited speed [m/s] (eq. 4.66-4.67; inf: the mode takes no pump flow)
    v_free: float  #: speed against no load [m/s] (capability curve at F = 0)
    F_load: float  #: the file's load resisting this mode's motion [N] (load.F_ext, opposite for retraction)
    v_load: float  #: speed against F_load [m/s] (0: the mode cannot move it)

    @property
    def overrun(self) -> bool:
        """The load drives the mode faster than its flow-limited speed: the pump cannot keep
        the fed chamber filled (it cavitates unless the outlet valve meters the motion)."""
        return self.v_load > self.v_flow * (1.0 + 1e-6)


@dataclass(frozen=True)
class Summary:
    R: float  #: area ratio A_a/A_b
    x_mid: float  #: mid stroke [m]
    V_a: float  #: head chamber volume at mid stroke [m^3]
    V_b: float  #: rod chamber volume at mid stroke [m^3]
    k_h: float  #: hydraulic stiffness at mid stroke [N/m]
    omega_h: float  #: hydraulic natural frequency at mid stroke [rad/s]
    p_s: float  #: supply pressure of the capability figures [Pa]
    p_r: float  #: return pressure [Pa]
    Q_max: float  #: pump flow [m^3/s]
    K_max: float  #: valve size used (the smallest valve's K_max) [m^3/(s sqrt(Pa))]
    modes: tuple[ModeCapability, ...]
    #: PE -> HSRE switching point (force [N], speed [m/s]) of chapter VI, or None
    switch: tuple[float, float] | None
    switch_note: str  #: why there is no switching point ("" when there is one)
    warnings: tuple[str, ...] = field(default=())  #: values that load but will not work together


def summary(machine: Machine) -> Summary:
    """The derived quantities of ``machine`` (see the module docstring for the operating point)."""
    cyl, pump = machine.cylinder, machine.pump
    A_a, A_b = cyl.A_a, cyl.A_b
    p_s, p_r, Q = pump.p_max, machine.return_line.p_crack, pump.q_max
    K = min(v.K_max for v in machine.valves.as_tuple())
    x_mid = 0.5 * cyl.stroke
    V_a, V_b, _, _ = chamber_volumes(cyl, x_mid, 0.0)
    B = machine.fluid.bulk_modulus
    k_h = hydraulic_stiffness(cyl, B, B, V_a, V_b)
    kw = dict(A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r, Q_max=Q, K_max=K)
    modes = []
    for m in CAPABILITY_MODES:
        F_load = machine.load.F_ext if m in _EXTENDING else -machine.load.F_ext
        modes.append(ModeCapability(
            mode=m,
            F_max=max_force(m, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r),
            v_flow=max_speed(m, A_a=A_a, A_b=A_b, Q_max=Q),
            v_free=capability_point(m, 0.0, **kw),
            F_load=F_load,
            v_load=capability_point(m, F_load, **kw),
        ))
    try:
        F_sw, v_sw = pe_hsre_switch_point(machine)
        switch, note = (float(F_sw), float(v_sw)), ""
    except ParameterError as exc:
        switch, note = None, str(exc)
    return Summary(R=cyl.R, x_mid=x_mid, V_a=V_a, V_b=V_b, k_h=k_h,
                   omega_h=hydraulic_natural_frequency(machine), p_s=p_s, p_r=p_r, Q_max=Q, K_max=K,
                   modes=tuple(modes), switch=switch, switch_note=note,
                   warnings=tuple(_warnings(machine, modes)))


def _warnings(machine: Machine, modes: list[ModeCapability]) -> list[str]:
    """Values that load but do not work together (kept to what the capability figures show)."""
    out = []
    by = {c.mode: c for c in modes}
    F = machine.load.F_ext
    if F > 0.0 and by[Mode.PE].v_load == 0.0:
        out.append(f"load.F_ext = {F / 1e3:.4g} kN is more than PE can push at pump.p_max "
                   f"({by[Mode.PE].F_max / 1e3:.4g} kN): no mode extends against it")
    if F < 0.0 and by[Mode.PR].v_load == 0.0:
        out.append(f"load.F_ext = {F / 1e3:.4g} kN pulls harder than PR can retract at pump.p_max "
                   f"({by[Mode.PR].F_max / 1e3:.4g} kN): no mode retracts against it")
    if machine.control.p_chamber_max < machine.pump.p_max:
        out.append(f"control.p_chamber_max = {machine.control.p_chamber_max / 1e6:.4g} MPa is below "
                   f"pump.p_max = {machine.pump.p_max / 1e6:.4g} MPa: the controllers will not use the pump's range")
    v_pumped = max(by[Mode.PE].v_flow, by[Mode.HSRE].v_flow)
    if machine.control.v_max > v_pumped * 1.05:
        out.append(f"control.v_max = {machine.control.v_max:.4g} m/s is above the fastest pumped extension "
                   f"(HSRE, {v_pumped:.4g} m/s at pump.q_max): commands above that saturate")
    return out
