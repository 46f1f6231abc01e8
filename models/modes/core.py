"""Discrete metering modes: switching functions, K_eq / P_eq, velocity, valve control.

Quasi-static model of chapter II (section 2.3-2.5) and the unified switching-function
form of section 5.2.  Everything is SI (Pa, m^2, m/s, m^3/(s sqrt(Pa))), pressures gauge.

Derivation (re-done here because the extraction lost squares and roots)
-----------------------------------------------------------------------
Each open valve obeys the turbulent orifice law q = K sqrt(dp) (eq. 5.12).  Let branch a
connect the head chamber to the node p_na (p_s if S_a = +1, p_r if S_a = -1) and branch
b connect the rod chamber to p_nb (p_s if S_b = +1, p_r if S_b = -1), with openings K_a,
K_b (eq. 5.3-5.4).  Continuity with the positive flow directions of fig. 5.2 gives
q_a = A_a v (into A) and q_b = A_b v (out of B).  Steady force balance (eq. 3.2):

    p_a A_a - p_b A_b = F + F_f sign(v)        (F > 0 resists extension)

so R p_a - p_b = F_eff / A_b with R = A_a / A_b.  The valve drops along the flow are
dP1 = D (p_na - p_a) = (A_a v / K_a)^2 and dP2 = D (p_b - p_nb) = (A_b v / K_b)^2
(eq. 5.6-5.7, D = +1 extending, -1 retracting).  Weighting dP1 by R and adding:

    P_eq = R dP1 + dP2 = D (R p_na - p_nb - F_eff / A_b)              (eq. 5.8)
         = (A_b v)^2 (R^3 / K_a^2 + 1 / K_b^2)

hence A_b |v| = K_eq sqrt(P_eq) with

    K_eq = K_a K_b / sqrt(K_a^2 + R^3 K_b^2)                          (eq. 2.28, 5.5)

which reproduces eq. 2.12/2.13 (PE), 2.15/2.16 (PR), 2.18/2.19 (HSRE), 2.21/2.22
(LSRE) and 2.24/2.25 (LSRR).  With a signed orifice law the same algebra gives
A_b v = sign(X) K_eq sqrt(|X|), X = R p_na - p_nb - F_eff/A_b, i.e. the flow reverses
through the same valves when the mode cannot drive the load (P_eq < 0).

On a valve-ratio line K_a = alpha K_b the chamber pressures do not depend on the speed:
dP2 / dP1 = (alpha / R)^2, so dP1 = P_eq / (R + u), dP2 = P_eq u / (R + u) with
u = (alpha/R)^2.  The opening thresholds of eq. 2.32-2.35 therefore become bounds on
alpha, which :func:`valve_openings` uses to apply the priorities of section 2.4.
"""
from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

from models.compiled import jitable
from models.machines import ParameterError, require_finite, require_nonnegative, require_positive

__all__ = [
    "Mode", "MODE_LABELS", "mode_legend", "DISCRETE_MODES", "CVM_MODES", "EXTENSION_MODES", "RETRACTION_MODES",
    "switching", "open_valves", "alpha_opt", "alpha_etpl", "k_eq", "k_eq_gradient_norm",
    "p_eq", "p_eq_measured", "p_eq_min", "velocity", "chamber_pressures", "ValveOpening", "valve_openings",
    "supply_setpoint", "return_setpoint", "check_positive", "check_finite",
    "switching_of", "p_eq_core", "p_eq_measured_core", "valve_openings_core", "supply_setpoint_core",
    "return_setpoint_core", "LIMIT_BIT", "limit_names", "pow2",
]


class Mode(IntEnum):
    """Metering modes; the integer values are the controller FMU ``mode`` output."""

    OFF = 0
    PE = 1  #: powered extension (K_sa, K_bt)
    PR = 2  #: powered retraction (K_sb, K_at)
    HSRE = 3  #: high side regeneration extension (K_sa, K_sb)
    LSRE = 4  #: low side regeneration extension (K_at, K_bt)
    LSRR = 5  #: low side regeneration retraction (K_at, K_bt)
    PHSRE = 6  #: powered-high side regeneration extension CVM (K_sa, K_sb, K_bt)
    PLSRR = 7  #: powered-low side regeneration retraction CVM (K_at, K_sb, K_bt)
    PLSRE = 8  #: powered-low side regeneration extension CVM (K_sa, K_at, K_bt)
    SPOOL = 9  #: conventional spool valve (PCLS reference), not a four-valve mode

    # ---- switching functions (eq. 5.1-5.9), discrete modes only
    @property
    def S_a(self) -> int:
        """+1 when K_sa is the open head-side valve, -1 when K_at is (section 5.2)."""
        return switching(self)[0]

    @property
    def S_b(self) -> int:
        """+1 when K_sb is the open rod-side valve, -1 when K_bt is (section 5.2)."""
        return switching(self)[1]

    @property
    def D(self) -> int:
        """Direction of motion: +1 extension, -1 retraction (section 5.2)."""
        if self in EXTENSION_MODES:
            return 1
        if self in RETRACTION_MODES:
            return -1
        raise ParameterError(f"mode {self.name} has no direction of motion")

    @property
    def valves(self) -> tuple[str, ...]:
        """Names of the valves this mode opens ("sa", "sb", "at", "bt")."""
        return open_valves(self)

    @property
    def label(self) -> str:
        """The mode's name in plots, logs and the FMUs' descriptions: the member name, but "off"
        and "spool" (the two that are not metering modes)."""
        return {0: "off", 9: "spool"}.get(int(self), self.name)


#: mode number -> label, every mode: the one table that plots, logs and FMU texts use
MODE_LABELS = {int(m): m.label for m in Mode}


def mode_legend() -> str:
    """"0 off, 1 PE, ..., 9 spool": the ``mode`` variable's description in the FMUs."""
    return ", ".join(f"{n} {label}" for n, label in MODE_LABELS.items())


@jitable
def switching_of(mode: int) -> tuple[int, int, int]:
    """(S_a, S_b, D) of discrete mode number ``mode`` (1-5; unchecked, for compiled callers),
    section 5.2 (signs reconstructed from eq. 5.1-5.7: Q_s = q_a for PE, q_a - q_b for HSRE,
    -q_b for PR with q_b = A_b v)."""
    if mode == 1:  # PE
        return 1, -1, 1
    if mode == 2:  # PR
        return -1, 1, -1
    if mode == 3:  # HSRE
        return 1, 1, 1
    if mode == 4:  # LSRE
        return -1, -1, 1
    return -1, -1, -1  # LSRR


#: (S_a, S_b, D) per discrete mode (:func:`switching_of`)
_SWITCHING = {m: switching_of(int(m)) for m in (Mode.PE, Mode.PR, Mode.HSRE, Mode.LSRE, Mode.LSRR)}
_VALVES = {
    Mode.OFF: (),
    Mode.PE: ("sa", "bt"),
    Mode.PR: ("at", "sb"),
    Mode.HSRE: ("sa", "sb"),
    Mode.LSRE: ("at", "bt"),
    Mode.LSRR: ("at", "bt"),
    Mode.PHSRE: ("sa", "sb", "bt"),
    Mode.PLSRR: ("at", "sb", "bt"),
    Mode.PLSRE: ("sa", "at", "bt"),
    Mode.SPOOL: ("sa", "bt", "sb", "at"),
}
DISCRETE_MODES = (Mode.PE, Mode.PR, Mode.HSRE, Mode.LSRE, Mode.LSRR)
CVM_MODES = (Mode.PHSRE, Mode.PLSRR, Mode.PLSRE)
EXTENSION_MODES = frozenset({Mode.PE, Mode.HSRE, Mode.LSRE, Mode.PHSRE, Mode.PLSRE})
RETRACTION_MODES = frozenset({Mode.PR, Mode.LSRR, Mode.PLSRR})


def _mode(mode) -> Mode:
    try:
        return Mode(mode)
    except ValueError:
        raise ParameterError(f"mode must be one of {[m.name for m in Mode]}, got {mode!r}") from None


def _discrete(mode) -> Mode:
    m = _mode(mode)
    if m not in _SWITCHING:
        raise ParameterError(f"mode must be a discrete mode (PE, PR, HSRE, LSRE, LSRR), got {m.name}")
    return m


def switching(mode) -> tuple[int, int, int]:
    """(S_a, S_b, D) of a discrete mode (section 5.2)."""
    return _SWITCHING[_discrete(mode)]


def open_valves(mode) -> tuple[str, ...]:
    """Valves opened by ``mode``; for a discrete mode (K_a valve, K_b valve), head side first."""
    return _VALVES[_mode(mode)]


# ------------------------------------------------------------------ validation
# the project's validators (models.machines), under the names this package uses
check_positive = require_positive
check_nonneg = require_nonnegative
check_finite = require_finite


def _check_areas(A_a, A_b) -> tuple[float, float]:
    A_a = check_positive("A_a", A_a)
    A_b = check_positive("A_b", A_b)
    if A_b >= A_a:
        raise ParameterError(f"A_b must be smaller than A_a (single-rod cylinder), got A_b={A_b!r} >= A_a={A_a!r}")
    return A_a, A_b


def _check_R(R) -> float:
    R = check_positive("R", R)
    if R <= 1.0:
        raise ParameterError(f"R = A_a/A_b must be > 1 for a single-rod cylinder, got {R!r}")
    return R


def _check_pressures(m: Mode, p_s, p_r) -> tuple[float, float]:
    p_s = check_finite("p_s", p_s)
    p_r = check_finite("p_r", p_r)
    if m in (Mode.LSRE, Mode.LSRR):
        return p_s, p_r
    if p_s < p_r:
        raise ParameterError(
            f"p_s must be >= p_r for the powered mode {m.name}, got p_s={p_s!r} < p_r={p_r!r}")
    return p_s, p_r


@jitable
def pow2(x: float) -> float:
    """``x ** 2`` as CPython evaluates it (libm's ``pow``), in compiled code too: numba turns a
    constant exponent 2 into ``x * x``, which differs from ``pow`` in the last bit for ~0.1 % of
    the arguments; the opaque exponent ``2 + 0 x`` (= 2 for every finite x) keeps the ``pow``
    call, so a function compiled here gives the bits it gave as plain Python."""
    return x ** (2.0 + 0.0 * x)


# ------------------------------------------------------------------ closed forms
def alpha_opt(R) -> float:
    """Minimum-sensitivity valve ratio alpha_opt = K_a / K_b = R^(3/4) (eq. 2.30-2.31)."""
    return _check_R(R) ** 0.75


def alpha_etpl(R) -> float:
    """Equal-throttling-power-loss ratio alpha_ETPL = R^(3/2) = alpha_opt^2 (eq. 4.87-4.88)."""
    return _check_R(R) ** 1.5


def k_eq(mode, K_a, K_b, R) -> float:
    """Equivalent conductance K_eq = K_a K_b / sqrt(K_a^2 + R^3 K_b^2) (eq. 2.12, 2.15, 2.18,
    2.21, 2.24, 2.28, 5.5).

    K_a is the open head-side valve (K_sa or K_at), K_b the open rod-side one (K_sb or K_bt)
    of the discrete ``mode``; A_b |v| = K_eq sqrt(P_eq).  Zero if either valve is closed.
    """
    _discrete(mode)
    K_a = check_nonneg("K_a", K_a)
    K_b = check_nonneg("K_b", K_b)
    R = _check_R(R)
    if K_a == 0.0 or K_b == 0.0:
        return 0.0
    return K_a * K_b / math.sqrt(K_a * K_a + R * R * R * K_b * K_b)


def k_eq_gradient_norm(K_a, K_b, R) -> float:
    """|grad K_eq| w.r.t. (K_a, K_b), the sensitivity measure of eq. 2.29.

    dK_eq/dK_a = R^3 K_b^3 / s^3 and dK_eq/dK_b = K_a^3 / s^3 with s^2 = K_a^2 + R^3 K_b^2,
    so |grad K_eq| = sqrt(K_a^6 + R^6 K_b^6) / (K_a^2 + R^3 K_b^2)^(3/2).
    """
    K_a = check_positive("K_a", K_a)
    K_b = check_positive("K_b", K_b)
    R = _check_R(R)
    s2 = K_a * K_a + R ** 3 * K_b * K_b
    return math.sqrt(K_a ** 6 + R ** 6 * K_b ** 6) / s2 ** 1.5


def _nodes(m: Mode, p_s: float, p_r: float) -> tuple[float, float]:
    S_a, S_b, _ = _SWITCHING[m]
    return (p_s if S_a > 0 else p_r), (p_s if S_b > 0 else p_r)


def p_eq(mode, *, F, A_a, A_b, p_s, p_r, friction=0.0) -> float:
    """Equivalent pressure P_eq = D (R p_na - p_nb - (F + D F_f) / A_b) (eq. 2.13, 2.16,
    2.19, 2.22, 2.25 and 5.8).

    ``F`` is the external load force on the rod, positive when it resists extension (so
    that at steady state p_a A_a - p_b A_b = F + F_f sign(v)); ``friction`` is the Coulomb
    friction magnitude F_f >= 0 opposing the mode's direction of motion.  P_eq > 0 means
    the mode can drive the load in its direction; A_b |v| = K_eq sqrt(P_eq).
    """
    m = _discrete(mode)
    A_a, A_b = _check_areas(A_a, A_b)
    p_s, p_r = _check_pressures(m, p_s, p_r)
    F = check_finite("F", F)
    friction = check_nonneg("friction", friction)
    return p_eq_core(int(m), F, A_a, A_b, p_s, p_r, friction)


@jitable
def p_eq_core(mode, F, A_a, A_b, p_s, p_r, friction):
    """:func:`p_eq` on checked floats (``mode`` a discrete mode number; for compiled callers)."""
    S_a, S_b, D = switching_of(mode)
    p_na = p_s if S_a > 0 else p_r
    p_nb = p_s if S_b > 0 else p_r
    R = A_a / A_b
    return D * (R * p_na - p_nb - (F + friction * D) / A_b)


def p_eq_measured(mode, *, p_a, p_b, p_s, p_r, R) -> float:
    """P_eq from measured chamber pressures, as printed in eq. 2.13, 2.16, 2.19, 2.22,
    2.25: D (R p_na - p_nb) - D (R p_a - p_b).  Equal to :func:`p_eq` with
    F = p_a A_a - p_b A_b (the hydraulic force a controller can compute)."""
    m = _discrete(mode)
    R = _check_R(R)
    p_s, p_r = _check_pressures(m, p_s, p_r)
    p_a = check_finite("p_a", p_a)
    p_b = check_finite("p_b", p_b)
    return p_eq_measured_core(int(m), p_a, p_b, p_s, p_r, R)


@jitable
def p_eq_measured_core(mode, p_a, p_b, p_s, p_r, R):
    """:func:`p_eq_measured` on checked floats (for compiled callers)."""
    S_a, S_b, D = switching_of(mode)
    p_na = p_s if S_a > 0 else p_r
    p_nb = p_s if S_b > 0 else p_r
    return D * (R * p_na - p_nb) - D * (R * p_a - p_b)


def p_eq_min(R, P_min) -> float:
    """Minimum P_eq that keeps P_min across both open valves: (R + 1) P_min (eq. 2.37)."""
    return (_check_R(R) + 1.0) * check_positive("P_min", P_min)


def velocity(mode, K_a, K_b, *, F, A_a, A_b, p_s, p_r, friction=0.0) -> float:
    """Steady piston velocity [m/s] of a discrete mode for openings (K_a, K_b) (eq. 2.14,
    2.17, 2.20, 2.23, 2.26 solved for the velocity).

    v = D K_eq sqrt(P_eq) / A_b when P_eq > 0.  If the mode cannot drive the load
    (P_eq < 0) the flow reverses through the same two valves (signed orifice law) and the
    piston moves against the mode's direction, v = -D K_eq sqrt(-P_eq') / A_b where P_eq'
    is computed with friction acting the other way; inside the friction dead band v = 0.
    """
    m = _discrete(mode)
    A_a, A_b = _check_areas(A_a, A_b)
    p_s, p_r = _check_pressures(m, p_s, p_r)
    F = check_finite("F", F)
    friction = check_nonneg("friction", friction)
    K_a = check_nonneg("K_a", K_a)
    K_b = check_nonneg("K_b", K_b)
    if K_a == 0.0 or K_b == 0.0:
        return 0.0
    R = A_a / A_b
    keq = K_a * K_b / math.sqrt(K_a * K_a + R * R * R * K_b * K_b)
    p_na, p_nb = _nodes(m, p_s, p_r)
    X = R * p_na - p_nb - F / A_b  # A_b v |A_b v| / K_eq^2 without friction
    f = friction / A_b
    if X > f:
        return keq * math.sqrt(X - f) / A_b
    if X < -f:
        return -keq * math.sqrt(-X - f) / A_b
    return 0.0


def chamber_pressures(mode, alpha, *, F, A_a, A_b, p_s, p_r, friction=0.0) -> tuple[float, float]:
    """Steady chamber pressures (p_a, p_b) of a moving discrete mode on the line
    K_a = alpha K_b.

    From dP2/dP1 = (alpha/R)^2 and R dP1 + dP2 = P_eq: dP1 = P_eq / (R + u),
    dP2 = u P_eq / (R + u), u = (alpha/R)^2; p_a = p_na - D dP1, p_b = p_nb + D dP2
    (this is eq. 3.14, 3.25, 3.35, 3.45, 3.54 in general form).  Requires P_eq > 0.
    """
    m = _discrete(mode)
    alpha = check_positive("alpha", alpha)
    peq = p_eq(m, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r, friction=friction)
    if not peq > 0.0:
        raise ParameterError(
            f"mode {m.name} cannot move load F={F!r} N with p_s={p_s!r}, p_r={p_r!r} (P_eq={peq!r} <= 0)")
    R = A_a / A_b
    u = (alpha / R) ** 2
    d1 = peq / (R + u)
    d2 = u * d1
    D = _SWITCHING[m][2]
    p_na, p_nb = _nodes(m, float(p_s), float(p_r))
    return p_na - D * d1, p_nb + D * d2


# ------------------------------------------------------------------ valve control
class ValveOpening(NamedTuple):
    """Result of :func:`valve_openings`."""

    K_a: float  #: head-side valve opening [m^3/(s sqrt(Pa))]
    K_b: float  #: rod-side valve opening
    v: float  #: achieved steady velocity [m/s]
    limit: str  #: highest-priority active limit ("none" if the command is met freely)
    limits: tuple  #: all active limits, highest priority first
    alpha: float  #: chosen ratio K_a / K_b (nan if the valves are closed)
    K_eq: float  #: equivalent conductance of the chosen openings
    p_a: float  #: predicted head pressure [Pa] (nan if not moving)
    p_b: float  #: predicted rod pressure [Pa]


#: limit names, in the priority order of section 2.4 (highest first)
LIMIT_ORDER = ("no_drive", "opening", "cavitation", "max_pressure", "speed", "sensitivity")


#: bit of each limit in the limit set of :func:`valve_openings_core`: 1 << its index in LIMIT_ORDER
LIMIT_BIT = {name: 1 << i for i, name in enumerate(LIMIT_ORDER)}
_NO_DRIVE, _OPENING, _CAVITATION, _MAX_PRESSURE, _SPEED, _SENSITIVITY = (LIMIT_BIT[n] for n in LIMIT_ORDER)
_RANGE = 0  #: "set by the search range", not a limit


def limit_names(bits: int) -> tuple[str, ...]:
    """The limits of a bit set of :func:`valve_openings_core`, highest priority first."""
    return tuple(name for i, name in enumerate(LIMIT_ORDER) if bits >> i & 1)


@jitable
def _u_bounds_for(le, which, c, peq, R):
    """Interval of u = (alpha/R)^2 for dP1(u) <= c (``le``, which 1), dP1 >= c, dP2 <= c or
    dP2 >= c.

    dP1 = peq/(R+u) falls and dP2 = peq u/(R+u) rises with u.  A condition that no u
    meets returns the degenerate interval at the end it is approached from: (inf, inf)
    or (0, 0).
    """
    inf = math.inf
    if which == 1:
        if le:  # peq/(R+u) <= c  <=>  u >= peq/c - R
            return (max(0.0, peq / c - R), inf) if c > 0.0 else (inf, inf)
        if c <= 0.0:  # peq/(R+u) >= c always
            return 0.0, inf
        hi = peq / c - R
        return (0.0, hi) if hi > 0.0 else (0.0, 0.0)
    if le:  # peq u/(R+u) <= c <=> u (peq - c) <= c R
        if c <= 0.0:
            return 0.0, 0.0
        return (0.0, inf) if c >= peq else (0.0, c * R / (peq - c))
    if c <= 0.0:
        return 0.0, inf
    return (c * R / (peq - c), inf) if c < peq else (inf, inf)


@jitable
def _intersect(lo, hi, clo, chi, bit, bits, name_lo, name_hi):
    """Intersect [lo, hi] with [clo, chi]; ``name_lo``, ``name_hi``: the limit bits that set lo
    and hi.  If disjoint, flag ``bit`` in ``bits`` and return the point of [lo, hi] closest to
    [clo, chi].  Returns (lo, hi, bits, name_lo, name_hi)."""
    if clo > hi or chi < lo:
        p = hi if clo > hi else lo
        n = name_hi if clo > hi else name_lo
        return p, p, bits | bit, n, n
    if clo > lo:
        lo, name_lo = clo, bit
    if chi < hi:
        hi, name_hi = chi, bit
    return lo, hi, bits, name_lo, name_hi


@jitable
def _alpha_bounds(u_bounds, R):
    """The interval of alpha = R sqrt(u) of an interval of u."""
    ulo, uhi = u_bounds
    return (R * math.sqrt(ulo) if ulo < math.inf else math.inf,
            R * math.sqrt(uhi) if uhi < math.inf else math.inf)


def valve_openings(mode, v_cmd, *, F, p_s, p_r, A_a=None, A_b=None, K_a_max=None, K_b_max=None,
                   p_min=None, p_max=None, v_max=None, alpha=None, friction=0.0,
                   machine=None) -> ValveOpening:
    """Valve openings (K_a, K_b) that give the commanded velocity ``v_cmd`` in a discrete
    mode, with the prioritised limits of section 2.4 (eq. 2.27-2.35).

    Priorities, highest first: physically possible openings (K <= K_max, fig. 2.13);
    chamber pressures within [p_min, p_max] (cavitation threshold eq. 2.32/2.34 and design
    maximum eq. 2.33/2.35, figs. 2.14-2.16); the commanded speed (|v| <= v_max, then
    K_eq = A_b |v| / sqrt(P_eq), eq. 2.27); minimum sensitivity (K_a = alpha K_b on the
    line alpha_opt = R^(3/4), eq. 2.30-2.31, or the given ``alpha``).

    Because the chamber pressures depend on alpha only (see the module docstring), the
    pressure thresholds are an interval of admissible alpha; the speed then needs
    K_eq_req <= K_eq_max(alpha), which holds on an interval around the corner ratio
    K_a_max / K_b_max.  The chosen alpha is the admissible one closest to alpha_opt (in
    log); if no admissible alpha reaches the speed, the one that maximises K_eq is used
    and the velocity is reduced (limit "opening").  If the pressure interval is empty the
    cavitation bound wins over the maximum-pressure bound.

    Geometry and limits come from the keywords or, where omitted, from ``machine``
    (a :class:`models.machines.Machine`: cylinder areas, valve K_max of the mode's valves,
    control.p_cav, control.p_chamber_max, control.v_max).  ``p_min``/``p_max``/``v_max``
    None (and no machine) mean "no such limit".  ``F`` > 0 resists extension.

    The arguments are checked here; the algebra is :func:`valve_openings_core` (compiled
    callers call it directly).
    """
    m = _discrete(mode)
    if machine is not None:
        cyl = machine.cylinder
        A_a = cyl.A_a if A_a is None else A_a
        A_b = cyl.A_b if A_b is None else A_b
        va, vb = _VALVES[m][0], _VALVES[m][1]
        kmax = {"sa": machine.valves.sa.K_max, "sb": machine.valves.sb.K_max,
                "at": machine.valves.at.K_max, "bt": machine.valves.bt.K_max}
        # open_valves lists the head-side valve first for every discrete mode
        K_a_max = kmax[va] if K_a_max is None else K_a_max
        K_b_max = kmax[vb] if K_b_max is None else K_b_max
        p_min = machine.control.p_cav if p_min is None else p_min
        p_max = machine.control.p_chamber_max if p_max is None else p_max
        v_max = machine.control.v_max if v_max is None else v_max
    if A_a is None or A_b is None or K_a_max is None or K_b_max is None:
        raise ParameterError("valve_openings needs A_a, A_b, K_a_max, K_b_max (or machine=)")
    A_a, A_b = _check_areas(A_a, A_b)
    K_a_max = check_positive("K_a_max", K_a_max)
    K_b_max = check_positive("K_b_max", K_b_max)
    p_s, p_r = _check_pressures(m, p_s, p_r)
    F = check_finite("F", F)
    friction = check_nonneg("friction", friction)
    v_cmd = check_finite("v_cmd", v_cmd)
    p_min = -math.inf if p_min is None else check_finite("p_min", p_min)
    p_max = math.inf if p_max is None else check_finite("p_max", p_max)
    if p_max <= p_min:
        raise ParameterError(f"p_max must be > p_min, got p_max={p_max!r}, p_min={p_min!r}")
    v_max = math.inf if v_max is None else check_positive("v_max", v_max)
    alpha = math.nan if alpha is None else check_positive("alpha", alpha)
    D = _SWITCHING[m][2]
    if v_cmd * D < 0.0:
        raise ParameterError(
            f"v_cmd={v_cmd!r} m/s has the wrong sign for mode {m.name} (direction D={D})")
    if v_cmd == 0.0:
        return ValveOpening(0.0, 0.0, 0.0, "none", (), math.nan, 0.0, math.nan, math.nan)
    K_a, K_b, v, bits, a, keq, p_a, p_b = valve_openings_core(int(m), v_cmd, F, p_s, p_r, A_a, A_b, K_a_max,
                                                              K_b_max, p_min, p_max, v_max, alpha, friction)
    lim = limit_names(bits)
    return ValveOpening(K_a, K_b, v, lim[0] if lim else "none", lim, a, keq, p_a, p_b)


@jitable
def valve_openings_core(mode, v_cmd, F, p_s, p_r, A_a, A_b, K_a_max, K_b_max, p_min, p_max, v_max, alpha,
                        friction):
    """The algebra of :func:`valve_openings` on checked floats (for compiled callers; ``mode``
    a discrete mode number, ``v_cmd`` of the mode's sign, ``p_min``/``p_max``/``v_max`` -inf/inf
    for none, ``alpha`` NaN for alpha_opt): ``(K_a, K_b, v, limits, alpha, K_eq, p_a, p_b)``
    with ``limits`` the bit set of the active limits (:data:`LIMIT_BIT`, :func:`limit_names`).
    """
    S_a, S_b, D = switching_of(mode)
    nan = math.nan
    if v_cmd == 0.0:
        return 0.0, 0.0, 0.0, 0, nan, 0.0, nan, nan
    R = A_a / A_b
    a_target = R ** 0.75 if math.isnan(alpha) else alpha
    limits = 0
    speed = abs(v_cmd)
    if speed > v_max:
        speed = v_max
        limits |= _SPEED
    p_na = p_s if S_a > 0 else p_r
    p_nb = p_s if S_b > 0 else p_r
    peq = D * (R * p_na - p_nb - (F + friction * D) / A_b)
    if not peq > 0.0:
        return 0.0, 0.0, 0.0, _NO_DRIVE, nan, 0.0, nan, nan

    # Each limit is an interval of alpha; intersect them in priority order.  A limit that
    # cannot be met together with the higher ones is flagged and the ratio is pushed as
    # close to it as the higher ones allow.  alpha stays within 1e-3..1e3 alpha_opt.
    # extension: p_a = p_na - dP1, p_b = p_nb + dP2 ; retraction: p_a = p_na + dP1, p_b = p_nb - dP2
    if D > 0:
        cav1, cav2 = _u_bounds_for(True, 1, p_na - p_min, peq, R), _u_bounds_for(False, 2, p_min - p_nb, peq, R)
        pmx1, pmx2 = _u_bounds_for(False, 1, p_na - p_max, peq, R), _u_bounds_for(True, 2, p_max - p_nb, peq, R)
    else:
        cav1, cav2 = _u_bounds_for(False, 1, p_min - p_na, peq, R), _u_bounds_for(True, 2, p_nb - p_min, peq, R)
        pmx1, pmx2 = _u_bounds_for(True, 1, p_max - p_na, peq, R), _u_bounds_for(False, 2, p_nb - p_max, peq, R)
    R3 = R * R * R
    a_opt = R ** 0.75
    lo, hi = a_opt * 1e-3, a_opt * 1e3
    name_lo = name_hi = _RANGE
    clo, chi = _alpha_bounds(cav1, R)
    lo, hi, limits, name_lo, name_hi = _intersect(lo, hi, clo, chi, _CAVITATION, limits, name_lo, name_hi)
    clo, chi = _alpha_bounds(cav2, R)
    lo, hi, limits, name_lo, name_hi = _intersect(lo, hi, clo, chi, _CAVITATION, limits, name_lo, name_hi)
    clo, chi = _alpha_bounds(pmx1, R)
    lo, hi, limits, name_lo, name_hi = _intersect(lo, hi, clo, chi, _MAX_PRESSURE, limits, name_lo, name_hi)
    clo, chi = _alpha_bounds(pmx2, R)
    lo, hi, limits, name_lo, name_hi = _intersect(lo, hi, clo, chi, _MAX_PRESSURE, limits, name_lo, name_hi)
    # speed: K_eq_req <= K_eq_max(alpha); K_eq_max peaks at the corner a_c = K_a_max/K_b_max
    # alpha <= a_c: K_eq = a K_b_max / sqrt(a^2 + R^3) >= keq_req <=> a >= a1
    # alpha >= a_c: K_eq = K_a_max / sqrt(a^2 + R^3) >= keq_req <=> a <= a2
    keq_req = A_b * speed / math.sqrt(peq)
    a_c = K_a_max / K_b_max
    keq_corner = K_a_max * K_b_max / math.sqrt(K_a_max * K_a_max + R3 * K_b_max * K_b_max)
    if keq_req < keq_corner:
        rr = keq_req / K_b_max
        a1 = rr * math.sqrt(R3 / (1.0 - rr * rr))
        a2 = math.sqrt(pow2(K_a_max / keq_req) - R3)
        a1, a2 = min(a1, a_c), max(a2, a_c)
    else:
        a1 = a2 = a_c
    lo, hi, limits, name_lo, name_hi = _intersect(lo, hi, a1, a2, _OPENING, limits, name_lo, name_hi)
    a = min(max(a_target, lo), hi)
    if a != a_target:
        limits |= _SENSITIVITY
        limits |= name_lo if a == lo else name_hi  # the bound that moved it (none: the range)
    keq_max = a * K_b_max / math.sqrt(a * a + R3) if a <= a_c else K_a_max / math.sqrt(a * a + R3)
    if keq_req > keq_max * (1.0 + 1e-12):
        keq = keq_max
        limits |= _OPENING
    else:
        keq = min(keq_req, keq_max)
    K_b = keq * math.sqrt(a * a + R3) / a
    K_a = a * K_b
    # guard rounding at the physical limit
    K_a = min(K_a, K_a_max)
    K_b = min(K_b, K_b_max)
    keq = K_a * K_b / math.sqrt(K_a * K_a + R3 * K_b * K_b)
    v = D * keq * math.sqrt(peq) / A_b
    u = pow2(K_a / (R * K_b))
    d1 = peq / (R + u)
    p_a = p_na - D * d1
    p_b = p_nb + D * u * d1
    return K_a, K_b, v, limits, K_a / K_b, keq, p_a, p_b


# ------------------------------------------------------------------ set points
def _check_demand(F, v_cmd, K_eq, P_min) -> tuple[float, float, float, float]:
    """The load, speed command, equivalent opening and minimum valve drop that both set points
    take, checked in this order."""
    return (check_finite("F", F), check_finite("v_cmd", v_cmd), check_positive("K_eq", K_eq),
            check_nonneg("P_min", P_min))


def supply_setpoint(mode, v_cmd, *, F, A_a, A_b, p_r, K_eq, P_min, friction=0.0) -> float:
    """Supply pressure set point of a discrete mode (eq. 2.36-2.43, unified in eq. 5.9).

    Set point 1 gives the commanded speed with the equivalent opening ``K_eq``
    (typically the largest K_eq the valves can reach on the alpha_opt line):
    P_eq1 = (A_b v / K_eq)^2.  Set point 2 keeps P_min across both valves:
    P_eq2 = (R + 1) P_min (eq. 2.37).  The set point solves D (R p_na - p_nb - F_eff/A_b)
    = max(P_eq1, P_eq2) for p_s (eq. 2.39):

    * PE:   p_s = (P_eq + p_r + F_eff/A_b) / R               (eq. 2.36, 2.38)
    * PR:   p_s = P_eq + R p_r - F_eff/A_b                   (eq. 2.40, 2.41)
    * HSRE: p_s = (P_eq + F_eff/A_b) / (R - 1)               (eq. 2.42, 2.43)

    with F_eff / A_b = R p_a - p_b at steady state.  LSRE and LSRR need no supply
    pressure (they recirculate through the return line): 0.0 is returned, see
    :func:`return_setpoint`.
    """
    m = _discrete(mode)
    A_a, A_b = _check_areas(A_a, A_b)
    p_r = check_finite("p_r", p_r)
    F, v_cmd, K_eq, P_min = _check_demand(F, v_cmd, K_eq, P_min)
    friction = check_nonneg("friction", friction)
    return supply_setpoint_core(int(m), v_cmd, F, A_a, A_b, p_r, K_eq, P_min, friction)


@jitable
def supply_setpoint_core(mode, v_cmd, F, A_a, A_b, p_r, K_eq, P_min, friction):
    """:func:`supply_setpoint` on checked floats (``mode`` a discrete mode number; for compiled
    callers)."""
    S_a, S_b, D = switching_of(mode)
    if S_a < 0 and S_b < 0:
        return 0.0
    R = A_a / A_b
    peq = max(pow2(A_b * v_cmd / K_eq), (R + 1.0) * P_min)
    fa = (F + friction * D) / A_b
    if mode == 1:  # PE
        return (peq + p_r + fa) / R
    if mode == 2:  # PR
        return peq + R * p_r - fa
    return (peq + fa) / (R - 1.0)  # HSRE


def return_setpoint(mode, v_cmd, *, F, A_a, A_b, K_eq, P_min, p_r_min=0.0, friction=0.0) -> float:
    """Return pressure set point of the low-side regeneration modes (eq. 2.44-2.46).

    LSRE: (R - 1) p_r = max((A_b v/K_eq)^2, (R + 1) P_min) + F_eff/A_b, floored at
    ``p_r_min``.  LSRR: the return pressure is set to its minimum ``p_r_min`` (2.5.4:
    a higher p_r only lowers P_eq = F_eff/A_b - (R - 1) p_r).  Other modes: ``p_r_min``.
    """
    m = _discrete(mode)
    A_a, A_b = _check_areas(A_a, A_b)
    F, v_cmd, K_eq, P_min = _check_demand(F, v_cmd, K_eq, P_min)
    p_r_min = check_finite("p_r_min", p_r_min)
    friction = check_nonneg("friction", friction)
    return return_setpoint_core(int(m), v_cmd, F, A_a, A_b, K_eq, P_min, p_r_min, friction)


@jitable
def return_setpoint_core(mode, v_cmd, F, A_a, A_b, K_eq, P_min, p_r_min, friction):
    """:func:`return_setpoint` on checked floats (``mode`` a discrete mode number; for compiled
    callers)."""
    if mode != 4:  # not LSRE
        return p_r_min
    R = A_a / A_b
    peq = max(pow2(A_b * v_cmd / K_eq), (R + 1.0) * P_min)
    return max(p_r_min, (peq + (F + friction) / A_b) / (R - 1.0))
