"""Actuator FMU: pump, four EHPVs and the cylinder chambers; x, v in, F_cyl out.

No equations here: the plant is models.hydraulics.FourValveActuator with
mechanics=False (the load FMU integrates the motion) or, with the parameter
``mechanics`` (impedance coupling), mechanics=True stepped by
FourValveActuator.impedance_step; the hold start is FourValveActuator.reset_hold.
"""
import math

from fmu_src.fmubase import ModelFmu, Var
from models.hydraulics.actuator import ENERGY_OUTPUTS, OUTPUT_NAMES, FourValveActuator
from fmu_src.plantvars import ACTUATOR_OUTPUTS as _OUT, array_publisher, port_work_var, publish_actuator_outputs
from fmu_src.resources import check_x0, machine_for
from models.machines import ParameterError

class Actuator(ModelFmu):
    description = ("Four-valve independent-metering actuator (thesis eq 5.12-5.22): "
                   "pressure-controlled pump, four EHPVs with second-order dynamics, "
                   "cylinder chambers with compressibility and cavitation floor, return "
                   "line with an electro-proportional back-pressure valve and makeup reducing valve "
                   "(return pressure request p_r_cmd). Piston motion x, v is an input.")
    build_reads_inputs = False  # build() reads parameters only (it sets x = x0)
    variables = (
        Var("machine", "parameter", "fixed", "backhoe_crowd", None,
            "machine file: name in models/machines or path to a TOML file"),
        Var("x0", "parameter", "fixed", 0.0, "m", "initial piston position"),
        Var("p_a0", "parameter", "fixed", 0.0, "Pa", "initial head chamber pressure"),
        Var("p_b0", "parameter", "fixed", 0.0, "Pa", "initial rod chamber pressure"),
        Var("i_sa", "input", "continuous", 0.0, "A", "solenoid current of K_sa"),
        Var("i_sb", "input", "continuous", 0.0, "A", "solenoid current of K_sb"),
        Var("i_at", "input", "continuous", 0.0, "A", "solenoid current of K_at"),
        Var("i_bt", "input", "continuous", 0.0, "A", "solenoid current of K_bt"),
        Var("p_s_cmd", "input", "continuous", 0.0, "Pa", "pump pressure request"),
        Var("p_r_cmd", "input", "continuous", 0.0, "Pa",
            "return-line pressure request (contract v2): back-pressure valve at max(p_crack, p_r_cmd), "
            "makeup from the pump through a reducing valve set to p_r_cmd; 0 = plain check valve"),
        Var("x", "input", "continuous", 0.0, "m", "piston position"),
        Var("v", "input", "continuous", 0.0, "m/s", "piston velocity"),
    ) + tuple(Var(n, "output", "continuous", None, u, d) for n, u, d in _OUT) + (
        Var("cavitation", "output", "discrete", None, None, "1 while a chamber is at the vapour floor",
            type="Integer"),
        # appended: value references of the older variables unchanged
        Var("F_hold", "parameter", "fixed", math.nan, "N",
            "hold start: NaN (default) = no hold, chambers at p_a0/p_b0; finite = start at rest with "
            "closed valves and the chamber pressures that give F_cyl = F_hold exactly (bind the load's "
            "F_hold output to it; p_a0/p_b0 must then stay 0)"),
        Var("over_rated", "output", "discrete", None, None,
            "1 while a chamber pressure is above the cylinder's rated pressure (machine control.p_chamber_max)",
            type="Integer"),
        Var("dF_dx", "output", "continuous", None, "N/m",
            "interface sensitivity dF_cyl/dx: minus the hydraulic stiffness of the chambers (coupling: the "
            "load uses it within its step)"),
        Var("dF_dv", "output", "continuous", None, "N.s/m",
            "interface sensitivity dF_cyl/dv: minus the friction slope (coupling: the load uses it within its step)"),
        Var("mechanics", "parameter", "fixed", False, None,
            "impedance coupling: integrate the piston motion here, M_eff dv/dt = F_cyl - F_load with the load's "
            "interface impedance (inputs M_eff, F_load), restarted from the inputs x, v (the load's) at every "
            "step; the load then steps after this FMU with F_mean, dF_dt. false: x, v are the motion (v held)"),
        Var("M_eff", "input", "continuous", 0.0, "kg",
            "mechanics: the load's effective mass at the piston (its M_eff output); 0: the machine file's load.mass"),
        Var("F_load", "input", "continuous", 0.0, "N",
            "mechanics: the force the load opposes extension with at the piston (its F_load output), held over the step"),
        Var("F_mean", "output", "continuous", None, "N",
            "mechanics: mean cylinder force over the last step (impulse / step: the load's F_cyl); else F_cyl"),
        Var("dF_dt", "output", "continuous", None, "N/s",
            "mechanics: rate of the force F_mean + dF_dt (s - step/2) with F_cyl's impulse and first moment over "
            "the last step (a rigid load driven by it moves as the piston here); else 0"),
    ) + tuple(Var(n, "output", "continuous", None, "J", d) for n, d in (
        ("E_check", "cumulative loss in the back-pressure check (return line to tank)"),
        ("E_makeup", "cumulative loss in the makeup check (tank to return line)"),
        ("E_reducer", "cumulative loss in the makeup reducing valve (supply to return line)"),
        ("E_relief", "cumulative loss in the pump relief and the chamber port reliefs"),
        ("E_tank", "cumulative energy of the return flow at tank pressure"),
        ("W_hyd", "cumulative work of the chamber pressures on the piston, int (p_a A_a - p_b A_b) v dt"),
        ("E_compression", "cumulative energy stored by compressing the oil in the four nodes (path integral); "
         "E_pump = E_throttle + E_check + E_makeup + E_reducer + E_relief + E_tank + W_hyd + E_compression"),
    )) + (port_work_var("through the rod (= W_hyd - friction - end stops)"),)

    def build(self):
        m = machine_for(self)
        check_x0(m, self.x0)
        self.mechanics = bool(self.mechanics)
        self._mass = m.load.mass
        self.model = FourValveActuator(m, mechanics=self.mechanics, x0=self.x0)
        if math.isnan(self.F_hold):
            self.model.reset(x0=self.x0, p_a=self.p_a0, p_b=self.p_b0)
        else:
            if self.p_a0 != 0.0 or self.p_b0 != 0.0:
                raise ParameterError(f"F_hold = {self.F_hold!r} sets the chamber pressures; p_a0 = "
                                     f"{self.p_a0!r} and p_b0 = {self.p_b0!r} must be 0 with it")
            self.model.reset_hold(self.x0, self.F_hold)
        self.x = self.x0
        self._publish(self.model.outputs())
        self.F_mean, self.dF_dt = self.F_cyl, 0.0

    def _publish(self, o):
        publish_actuator_outputs(self, o)
        self.dF_dx, self.dF_dv = float(o["dF_dx"]), float(o["dF_dv"])
        for n in _PUBLISHED_WORK:
            setattr(self, n, float(o[n]))

    def step(self, t, dt):
        if self.mechanics:
            self.F_mean, self.dF_dt = self.model.impedance_step(
                dt, dict(i_sa=self.i_sa, i_sb=self.i_sb, i_at=self.i_at, i_bt=self.i_bt, p_s_cmd=self.p_s_cmd,
                         p_r_cmd=self.p_r_cmd), self.x, self.v, self.M_eff or self._mass, self.F_load)
            _publish_array(self, self.model.output_array())
            return
        # advance() + output_array() is step() without its outputs dict: the same values, published
        # by one compiled assignment list
        self.model.advance(dt, dict(i_sa=self.i_sa, i_sb=self.i_sb, i_at=self.i_at, i_bt=self.i_bt,
                                    p_s_cmd=self.p_s_cmd, p_r_cmd=self.p_r_cmd, x=self.x, v=self.v))
        _publish_array(self, self.model.output_array())
        self.F_mean = self.F_cyl


#: the cumulative energies published besides the actuator outputs: the balance terms and the port work
_PUBLISHED_WORK = ENERGY_OUTPUTS + ("W_port",)
_publish_array = array_publisher(OUTPUT_NAMES, extra=("dF_dx", "dF_dv") + _PUBLISHED_WORK)
