"""RigidMass FMU: translational rigid load on the piston; F_cyl in, x, v out.

No equations here: models.beam.RigidMass (holding force: RigidMass.static_hold).
"""
import math

from fmu_src.fmubase import ModelFmu, Var
from models.beam import RigidMass as _RigidMass
from models.beam import RigidMassParameters
from fmu_src.plantvars import port_work_var
from fmu_src.resources import check_x0, machine_for
from models.machines import require_finite, require_nonnegative


class RigidMass(ModelFmu):
    description = ("Rigid mass on the piston (thesis eq 5.18): M dv/dt = F_cyl - F_const - F_ext; "
                   "the mass defaults to the machine file's load.mass")
    build_reads_inputs = ("F_ext",)  # build() reads this input (hold start), no other
    variables = (
        Var("machine", "parameter", "fixed", "backhoe_crowd", None,
            "machine file: name in models/machines or path to a TOML file"),
        Var("mass", "parameter", "fixed", 0.0, "kg", "moving mass referred to the piston (0: machine file's)"),
        Var("F_const", "parameter", "fixed", 0.0, "N", "constant force opposing extension (e.g. weight)"),
        Var("x0", "parameter", "fixed", 0.0, "m", "initial piston position"),
        Var("F_cyl", "input", "continuous", 0.0, "N", "cylinder force on the load, + extends"),
        Var("F_ext", "input", "continuous", 0.0, "N", "external force, + opposes extension"),
        Var("x", "output", "continuous", None, "m", "piston position"),
        Var("v", "output", "continuous", None, "m/s", "piston velocity"),
        Var("a", "output", "continuous", None, "m/s2", "piston acceleration"),
        # appended: value references of the older variables unchanged
        Var("hold", "parameter", "fixed", False, None,
            "start at rest at x0 held by F_hold (for symmetry with FlexibleBeam: a rigid mass at rest "
            "has no deflection, so the state is the same either way)"),
        Var("F_hold", "output", "discrete", None, "N",
            "cylinder force holding the mass at rest: F_const + the initial F_ext (constant)"),
        Var("dF_dx", "input", "continuous", 0.0, "N/m",
            "interface sensitivity of F_cyl to x (the Actuator's dF_dx; 0: F_cyl held over the step)"),
        Var("dF_dv", "input", "continuous", 0.0, "N.s/m",
            "interface sensitivity of F_cyl to v (the Actuator's dF_dv; 0: F_cyl held over the step)"),
        Var("v_mean", "output", "continuous", None, "m/s",
            "mean piston velocity over the last step (displacement / step): what the Actuator's chambers "
            "must see to conserve volume when it steps after the load"),
        Var("dF_dt", "input", "continuous", 0.0, "N/s",
            "rate of F_cyl within the step about its middle, F_cyl + dF_dt (s - step/2): the Actuator's dF_dt "
            "(impedance coupling, with its F_mean as F_cyl); 0: F_cyl held over the step"),
        Var("M_eff", "output", "continuous", None, "kg",
            "interface impedance: the mass the piston moves, M_eff dv/dt = F_cyl - F_load (the Actuator's M_eff)"),
        Var("F_load", "output", "continuous", None, "N",
            "interface impedance: F_const + F_ext of the last step, the force opposing extension (the Actuator's F_load)"),
        port_work_var("on the mass"),
    )

    def build(self):
        m = machine_for(self)
        mass = require_nonnegative("mass", self.mass) or m.load.mass
        check_x0(m, self.x0)
        self.model = _RigidMass(RigidMassParameters(mass, require_finite("F_const", self.F_const)), x0=self.x0)
        if self.hold or math.isfinite(self.F_ext):
            self.F_hold = float(self.model.reset_hold(self.x0, self.F_ext))
        else:  # no hold asked for: a bad initial input is reported by the first do_step
            self.F_hold = math.nan
        self.x, self.v, self.a = self.model.x, self.model.v, 0.0
        self.v_mean = self.model.v
        self.W_port = self.model.W_port
        self.M_eff = mass
        self.F_load = self.model.pin_impedance(self.F_ext)[1] if math.isfinite(self.F_ext) else math.nan

    def step(self, t, dt):
        self.model.step(dt, self.F_cyl, self.F_ext, self.dF_dx, self.dF_dv, self.dF_dt)
        self.x, self.v, self.v_mean, self.W_port = self.model.x, self.model.v, self.model.v_mean, self.model.W_port
        self.F_load = self.model.pin_impedance(self.F_ext)[1]
        # (x, v) just published: the values of get_state()[:2], without building that array
        self.a = float(self.model.derivatives(t + dt, (self.x, self.v), self.F_cyl, self.F_ext)[1])
