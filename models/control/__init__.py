"""Controllers: sampled, stateful objects with one ``step(t, meas)`` method.

Contract: docs/interfaces.md, version 2 (inputs v_cmd, p_a, p_b, p_s, p_r, x, v;
outputs i_sa, i_sb, i_at, i_bt, p_s_cmd, p_r_cmd, mode, fault).  Common behaviour (sampling,
command rate limit and saturation, stop, safe output on bad measurements,
state save/restore) lives in :mod:`models.control.base`.

Use :func:`make_controller`::

    from models.control import make_controller
    ctrl = make_controller("ch9_2", "backhoe_crowd", switch_load=13.5e3)
    out = ctrl.step(t, dict(v_cmd=0.14, p_a=..., p_b=..., p_s=..., p_r=..., x=..., v=...))
"""
from __future__ import annotations

import dataclasses

from typing import Any

from models.control.base import (MODE_NAMES, MODE_PE, Controller, ControllerOutput, ControllerParams,  # noqa: F401
                                 Measurement, params_from_kwargs)
from models.control.chapter9 import InterpolatingController, InterpParams
from models.control.cvm import CVMParams, PHSREController, PLSREController, PLSRRController
from models.control.discrete import DiscreteController, DiscreteParams
from models.control.pcls import PCLSController, PCLSParams
from models.machines import Machine, ParameterError, load_machine

__all__ = ["make_controller", "KINDS", "ALIASES", "resolve_kind", "kind_defaults", "Controller", "ControllerOutput",
           "Measurement",
           "DiscreteController", "InterpolatingController", "PLSREController", "PHSREController",
           "PLSRRController", "PCLSController"]

#: kind -> (controller class, params class, fixed parameter values, description)
_KINDS: dict[str, tuple[type, type, dict, str]] = {
    "pe": (DiscreteController, DiscreteParams, {"policy": "fixed", "mode_extend": MODE_PE},
           "discrete modes, PE extension / PR retraction"),
    "discrete": (DiscreteController, DiscreteParams, {},
                 "discrete modes, policy and modes as parameters"),
    "discrete_rt": (DiscreteController, DiscreteParams, {"policy": "realtime"},
                    "real-time PE/HSRE switching schedule r_switch vs r_mode (6.5.1)"),
    "position_switch": (DiscreteController, DiscreteParams, {"policy": "position"},
                        "PE, HSRE from switch_fraction of the stroke (Table 6.1)"),
    "load_switch": (DiscreteController, DiscreteParams, {"policy": "load"},
                    "LSRE, PE from switch_load (chapter 9 controller 2)"),
    "ch9_3": (InterpolatingController, InterpParams, {},
              "chapter 9 controller 3: LSRE -> PE interpolated over [F_1, F_2]"),
    "phsre": (PHSREController, CVMParams, {}, "PHSRE CVM (HSRE <-> PE)"),
    "plsrr": (PLSRRController, CVMParams, {}, "PLSRR CVM (LSRR <-> PR, retraction)"),
    "plsre": (PLSREController, CVMParams, {}, "PLSRE CVM (LSRE <-> PE), section 8.6"),
    "pcls": (PCLSController, PCLSParams, {}, "PCLS spool baseline (chapter 4), mode 9"),
    "pcls_im": (PCLSController, PCLSParams, {"back_pressure": 0.0},
                "independent metering with PCLS pump logic and back pressure P_0 (4.2.2)"),
}

#: kinds that name another kind's controller: the thesis's chapter 9 numbering (9.3) of controllers
#: that are shipped under their own names; alias -> kind.  A literal: fmu_src/registry.py reads it
#: from this source (the controller FMUs serve their aliases too) without importing the models.
ALIASES = {"ch9_1": "pe", "ch9_2": "load_switch", "ch9_4": "plsre"}
_ALIAS_TEXT = {"ch9_1": "chapter 9 controller 1: all PE", "ch9_2": "chapter 9 controller 2: LSRE, abrupt switch to PE "
               "at 13.5 kN", "ch9_4": "chapter 9 controller 4: PLSRE CVM"}

#: available controller kinds with a one-line description (aliases included)
KINDS: dict[str, str] = {k: v[3] for k, v in _KINDS.items()}
KINDS.update({a: f"{_ALIAS_TEXT[a]} (alias of {k!r})" for a, k in ALIASES.items()})


def resolve_kind(kind: str) -> str:
    """The kind an alias names (the kind itself otherwise); ParameterError for an unknown kind."""
    k = ALIASES.get(kind, kind)
    if k not in _KINDS:
        raise ParameterError(f"controller kind must be one of {sorted(KINDS)}, got {kind!r}")
    return k


def kind_defaults(kind: str) -> dict[str, Any]:
    """Tunable parameters of ``kind`` with their default values (the fields of the
    kind's parameter dataclass that the kind does not fix)."""
    from dataclasses import MISSING, fields

    _, pcls, fixed, _ = _KINDS[resolve_kind(kind)]
    return {f.name: f.default for f in fields(pcls) if f.name not in fixed and f.default is not MISSING}


def make_controller(kind: str, machine: Machine | str, log=None, compiled: bool = True, **params: Any) -> Controller:
    """Build a controller of ``kind`` (see :data:`KINDS`) for ``machine`` (a Machine
    or a machine name/path).  ``params`` are the fields of the kind's parameter
    dataclass; unknown names or bad values raise ParameterError naming them.
    ``compiled=False`` runs the per-sample kernels as plain Python (the same source,
    :attr:`Controller.compiled`)."""
    if not isinstance(compiled, bool):
        raise ParameterError(f"compiled must be a bool, got {compiled!r}")
    kind = resolve_kind(kind)
    cls, pcls, fixed, _ = _KINDS[kind]
    if not isinstance(machine, Machine):
        machine = load_machine(machine)
    kw = dict(fixed)
    if kind == "pcls_im":
        kw["back_pressure"] = params.pop("back_pressure", 2.0 * machine.return_line.p_crack)
    for k in fixed:
        if k in params and params[k] != fixed[k] and kind != "pcls_im":
            raise ParameterError(f"kind {kind!r} fixes {k}={fixed[k]!r}, got {k}={params[k]!r}")
    from models.control.tuning import accel_limit, load_bandwidth

    if "open_omega" in {f.name for f in dataclasses.fields(pcls)}:
        # the openings' load-estimate bandwidth is a per-machine ECU calibration
        kw.setdefault("open_omega", load_bandwidth(machine))
    kw.setdefault("accel_limit", accel_limit(machine))  # the reference's rate limit, per machine
    kw.update(params)
    ctrl = cls(machine, params_from_kwargs(pcls, **kw), log=log)
    if not compiled:
        ctrl.compiled = False
    return ctrl
