"""A controller FMU in Python for the imhydraulics controller contract v2 (a template to copy).

Build it into an FMU (pythonfmu, through the project's build path) and check it:

    python build_fmu.py --source fmu_src/templates/controller_py/vendor_pe_controller.py --out build/vendor
    python -m cosim check-controller build/vendor/VendorPEController.fmu

Copy this file, rename the module (it must be unique among the FMUs loaded in
one process: pythonfmu imports it by its bare name) and the class (the class
name is the FMU's model name and file name), then change ``step``.  The
contract's variables are listed in :data:`VARIABLES` with the units the
contract requires (docs/interfaces.md, "Controller FMUs"); keep them, add
tuning parameters after them.  The module may import ``fmu_src.fmubase`` and
the ``models`` package (both travel inside the FMU); nothing else of this
folder does.

Control law (the same as the C template, fmu_src/templates/controller_c):
proportional powered extension / retraction.  The meter-in and meter-out
valves of the commanded direction open in proportion to v_cmd,

    u = clamp(v_cmd / v_full, -1, 1),   i = I_OPEN + (I_FULL - I_OPEN) |u|  (0 when u = 0)
    u > 0: K_sa, K_bt at i, mode 1 (PE);   u < 0: K_sb, K_at at i, mode 2 (PR)
    p_s_cmd = p_supply, p_r_cmd = p_return, fault = 0

sampled every ``sample_time`` and held in between.  A NaN/inf measurement
gives the safe output (currents 0, p_s_cmd standby, p_r_cmd = p_return,
mode 0, fault = 1) and a logged warning, never an error status (the FMU base
class screens the inputs: ``bad_input_policy = "safe"``).  I_OPEN and I_FULL
are the dead-band end and the saturation of the backhoe crowd's valve map
(models/machines/backhoe_crowd.toml); this controller has no ``machine``
parameter (optional in the contract): it is made for one machine.
"""
from __future__ import annotations

import math

from fmu_src.fmubase import ModelFmu, Var

I_OPEN = 0.25  # A: end of the valve map's dead band
I_FULL = 1.6  # A: saturation current of the valve map
P_STANDBY = 3.0e6  # Pa: pump standby request of the safe output

#: the contract's inputs and outputs (names, causality, units: docs/interfaces.md), then parameters
VARIABLES = (
    Var("v_cmd", "input", "continuous", 0.0, "m/s", "commanded piston velocity (operator joystick), + = extension"),
    Var("p_a", "input", "continuous", 0.0, "Pa", "head chamber pressure (gauge)"),
    Var("p_b", "input", "continuous", 0.0, "Pa", "rod chamber pressure (gauge)"),
    Var("p_s", "input", "continuous", 0.0, "Pa", "supply pressure at the valve block (gauge)"),
    Var("p_r", "input", "continuous", 0.0, "Pa", "return line pressure (gauge)"),
    Var("x", "input", "continuous", 0.0, "m", "piston position (0 = retracted)"),
    Var("v", "input", "continuous", 0.0, "m/s", "piston velocity, + = extension"),
    Var("i_sa", "output", "discrete", None, "A", "solenoid current of K_sa"),
    Var("i_sb", "output", "discrete", None, "A", "solenoid current of K_sb"),
    Var("i_at", "output", "discrete", None, "A", "solenoid current of K_at"),
    Var("i_bt", "output", "discrete", None, "A", "solenoid current of K_bt"),
    Var("p_s_cmd", "output", "discrete", None, "Pa", "pump pressure request"),
    Var("p_r_cmd", "output", "discrete", None, "Pa", "return-line pressure request"),
    Var("mode", "output", "discrete", None, None, "0 off, 1 PE, 2 PR", type="Integer"),
    Var("fault", "output", "discrete", None, None, "0 normal, 1 bad measurement: safe output", type="Integer"),
    # contract parameter (optional): the sample period
    Var("sample_time", "parameter", "fixed", 0.01, "s", "controller sample period"),
    # tuning parameters of this controller
    Var("v_full", "parameter", "fixed", 0.5, "m/s", "commanded velocity at full valve current"),
    Var("p_supply", "parameter", "fixed", 10.0e6, "Pa", "pump pressure request while moving"),
    Var("p_return", "parameter", "fixed", 0.7e6, "Pa", "return-line pressure request (the check's cracking pressure)"),
)


class VendorPEController(ModelFmu):
    description = "Proportional powered-extension controller in Python (imhydraulics controller template)"
    author = "vendor"
    version = "1.0"
    variables = VARIABLES
    bad_input_policy = "safe"  # NaN/inf inputs: safe_output() and a warning, no error status

    def build(self):
        """exit_initialization_mode: check the parameters, set the initial (idle) outputs."""
        for name in ("sample_time", "v_full"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"parameter {name} = {value!r} must be > 0")
        self.last_sample = -1  # index k of the last sample taken
        self._outputs(0.0, 0.0, 0.0, 0.0, P_STANDBY, 0, 0)

    def _outputs(self, i_sa, i_sb, i_at, i_bt, p_s_cmd, mode, fault):
        self.i_sa, self.i_sb, self.i_at, self.i_bt = i_sa, i_sb, i_at, i_bt
        self.p_s_cmd, self.p_r_cmd = float(p_s_cmd), float(self.p_return)
        self.mode, self.fault = int(mode), int(fault)

    def step(self, t, dt):
        k = int(math.floor(t / self.sample_time + 1.0e-6))
        if k <= self.last_sample:
            return  # between samples: hold the outputs
        self.last_sample = k
        u = min(max(self.v_cmd / self.v_full, -1.0), 1.0)
        i = I_OPEN + (I_FULL - I_OPEN) * abs(u) if u != 0.0 else 0.0
        if u >= 0.0:
            self._outputs(i, 0.0, 0.0, i, self.p_supply, 1, 0)
        else:
            self._outputs(0.0, i, i, 0.0, self.p_supply, 2, 0)

    def safe_output(self):
        self._outputs(0.0, 0.0, 0.0, 0.0, P_STANDBY, 0, 1)

    # FMU state (fmi2Get/SetFMUstate): the variables travel by themselves, the sample index here
    def get_internal_state(self):
        return [float(self.last_sample)]

    def set_internal_state(self, state):
        self.last_sample = int(state[0]) if state else -1
