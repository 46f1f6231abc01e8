"""Shared wrapper of the controller FMUs (contract: docs/interfaces.md, version 2).

Each module ``fmu_src/imhyd_ctrl_<name>.py`` declares one subclass of
:class:`ControllerFmu` that only names its controller ``kind`` (a kind of
:func:`models.control.make_controller`) and its extra tuning parameters::

    class ControllerLoadSwitch(ControllerFmu):
        kind = "load_switch"
        tuning = (("switch_load", "N", "LSRE -> PE at this load"), ...)

No equations here: every value moves between the FMU variables and a
:class:`models.control.Controller`:

* ``build`` (exit_initialization_mode): ``make_controller(kind, machine,
  sample_time=..., **tuning)``; a bad parameter raises ParameterError, which the
  base logs as an error naming the parameter (fmi2Error);
* ``step(t, dt)``: ``controller.step(t, inputs at t)``; the outputs (held by the
  controller between its samples) are visible at t + dt.  The controller samples
  at ``t_k = k sample_time`` with an integer index, so a 1 ms master and the
  10 ms controller meet exactly at every 10th communication point;
* bad measurements (NaN/inf, absolute pressure below zero, position outside the
  stroke) reach the controller's own fault logic: the base's NaN screen is
  switched off for this class (``bad_input_policy = "safe"`` and no screened
  inputs), the controller answers with its safe output (valves closed, p_s_cmd
  standby, p_r_cmd = p_crack, mode 0, fault 1) and its log callback sends the
  reason to the FMU logger as a *warning*; do_step returns fmi2OK;
* FMU state: the base stores every variable and ``controller.get_state()``
  (sample index, reference velocity, mode/policy memory, held output, fault).

The tuning parameters take their start values from the controller's parameter
dataclass (:func:`models.control.kind_defaults`), so FMU and library defaults
cannot drift.
"""
from __future__ import annotations

from typing import ClassVar, Sequence

from pythonfmu.enums import Fmi2Status

from fmu_src.fmubase import ModelFmu, Var
from fmu_src.resources import machine_for
from models.control import kind_defaults, make_controller
from models.modes.core import mode_legend

__all__ = ["ControllerFmu", "CONTRACT_VARIABLES", "INPUTS", "OUTPUTS"]

#: (name, unit, description) of the contract inputs, in value-reference order
INPUTS = (
    ("v_cmd", "m/s", "commanded piston velocity (operator joystick), + = extension"),
    ("p_a", "Pa", "head chamber pressure (gauge)"),
    ("p_b", "Pa", "rod chamber pressure (gauge)"),
    ("p_s", "Pa", "supply pressure at the valve block (gauge)"),
    ("p_r", "Pa", "return line pressure (gauge)"),
    ("x", "m", "piston position (0 = retracted)"),
    ("v", "m/s", "piston velocity, + = extension"),
)
#: (name, unit, description, FMI type) of the contract outputs
OUTPUTS = (
    ("i_sa", "A", "solenoid current of K_sa", "Real"),
    ("i_sb", "A", "solenoid current of K_sb", "Real"),
    ("i_at", "A", "solenoid current of K_at", "Real"),
    ("i_bt", "A", "solenoid current of K_bt", "Real"),
    ("p_s_cmd", "Pa", "pump pressure request", "Real"),
    ("p_r_cmd", "Pa", "return-line pressure request (back-pressure valve setting; makeup "
     "from the pump through a reducing valve at this pressure)", "Real"),
    ("mode", None, mode_legend(),
     "Integer"),
    ("fault", None, "0 normal, 1 bad measurement: safe output (currents 0, p_s_cmd standby, "
     "p_r_cmd = p_crack, mode 0)", "Integer"),
)

CONTRACT_VARIABLES: tuple[Var, ...] = (
    Var("machine", "parameter", "fixed", "backhoe_crowd", None,
        "machine file: name in models/machines or path to a TOML file"),
    Var("sample_time", "parameter", "fixed", 0.01, "s", "controller sample period"),
) + tuple(Var(n, "input", "continuous", 0.0, u, d) for n, u, d in INPUTS) + tuple(
    Var(n, "output", "discrete", None, u, d, type=t) for n, u, d, t in OUTPUTS)


class ControllerFmu(ModelFmu):
    """Base of the controller FMUs; subclasses set ``kind`` and ``tuning``."""

    #: controller kind of models.control.make_controller
    kind: ClassVar[str] = ""
    #: extra tuning parameters: (name, unit or None, description); start values
    #: come from the kind's parameter dataclass
    tuning: ClassVar[Sequence[tuple]] = ()
    #: tuning parameters whose value 0 means "derived from the machine" (their default is None)
    derived_when_zero: ClassVar[frozenset] = frozenset()
    bad_input_policy = "safe"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if not cls.kind:
            return
        defaults = kind_defaults(cls.kind)
        extra = []
        cls.derived_when_zero = frozenset(name for name, _, _ in cls.tuning if defaults.get(name, 0.0) is None)
        for name, unit, desc in cls.tuning:
            if name not in defaults:
                raise ValueError(f"{cls.__name__}: {name!r} is not a parameter of kind {cls.kind!r}")
            start = defaults[name]
            if start is None:  # derived from the machine (models.control.tuning): 0 says "derive"
                start, desc = 0.0, f"{desc}; 0 = derived from the machine (docs/tuning.md)"
            if isinstance(start, bool) or not isinstance(start, (int, float)):
                raise ValueError(f"{cls.__name__}: tuning parameter {name!r} must be a number")
            extra.append(Var(name, "parameter", "fixed", float(start) if unit else start, unit, desc))
        cls.variables = CONTRACT_VARIABLES + tuple(extra)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # no NaN screen in the base: bad measurements go to the controller's own
        # fault logic (safe output, fault flag, reason logged as a warning)
        self._real_inputs = []

    # ------------------------------------------------------------------ hooks
    def _on_fault(self, t: float, msg: str) -> None:
        self.log(f"{type(self).__name__} {self.instance_name}: {msg}", Fmi2Status.warning)

    def build(self):
        machine = machine_for(self)
        params = {name: getattr(self, name) for name, _, _ in self.tuning}
        for name in self.derived_when_zero:
            if params[name] == 0.0:
                params[name] = None
        self.model = make_controller(self.kind, machine, log=self._on_fault,
                                     sample_time=float(self.sample_time), **params)
        self._publish(self.model.output)

    def _publish(self, out) -> None:
        self.i_sa, self.i_sb, self.i_at, self.i_bt = (float(i) for i in out.currents)
        self.p_s_cmd = float(out.p_s_cmd)
        self.p_r_cmd = float(out.p_r_cmd)
        self.mode = int(out.mode)
        self.fault = int(bool(out.fault))

    def step(self, t, dt):
        meas = {name: getattr(self, name) for name, _, _ in INPUTS}
        self._publish(self.model.step(t, meas))

    def safe_output(self) -> None:
        """The controller's own safe output (used only if the base screens inputs)."""
        if self.model is not None:
            self._publish(self.model.safe_output(fault=True))
