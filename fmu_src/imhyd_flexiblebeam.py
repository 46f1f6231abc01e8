"""FlexibleBeam FMU: hinged-free flexible beam (boom, arm) driven through the cylinder linkage.

No equations here: models.beam.FlexibleBeamLoad built from the machine file's
[beam] and [linkage] sections; the hold start is FlexibleBeamLoad.reset_hold.
"""
import math

from fmu_src.fmubase import ModelFmu, Var
from models.beam import FlexibleBeamLoad
from fmu_src.plantvars import BEAM_OUTPUTS, N_Q, port_work_var
from fmu_src.resources import check_x0, machine_for
from models.machines import ParameterError



_W_TIP = tuple(f"w_tip_{i + 1}" for i in range(N_Q))


class FlexibleBeam(ModelFmu):
    description = ("Flexible rotating hinged-free Euler-Bernoulli beam with tip mass (thesis ch 7, "
                   "eq 7.1-7.20): rigid rotation plus n flexural modes, gravity, external moment, "
                   "pin linkage converting rotation (and flexure) into piston stroke")
    build_reads_inputs = ("M_ext",)  # build() reads this input (hold start), no other
    variables = (
        Var("machine", "parameter", "fixed", "telehandler_boom", None,
            "machine file with [beam] and [linkage] sections"),
        Var("n_modes", "parameter", "fixed", 2, None, "retained flexural modes (0 = rigid beam)", type="Integer"),
        Var("x0", "parameter", "fixed", 0.0, "m", "initial piston position"),
        Var("F_cyl", "input", "continuous", 0.0, "N", "cylinder force, + extends"),
        Var("M_ext", "input", "continuous", 0.0, "N.m", "external moment about the hinge, + opposes raising"),
    ) + tuple(Var(n, "output", "continuous", None, u, d) for n, u, d in BEAM_OUTPUTS) + (
        # appended: value references of the older variables unchanged
        Var("hold", "parameter", "fixed", False, None,
            "start in static equilibrium: beam statically deflected under gravity and the initial "
            "M_ext, piston exactly at x0, at rest (pair with the Actuator's F_hold = this F_hold); "
            "false: undeformed at the rigid angle of x0"),
        Var("F_hold", "output", "discrete", None, "N",
            "cylinder force holding the beam at rest in static equilibrium with the piston at x0 under "
            "gravity and the initial M_ext (constant; computed also when hold is false)"),
        Var("M_eff", "output", "continuous", None, "kg",
            "interface impedance: effective mass at the piston, M_eff a = F_cyl - F_load (a: piston acceleration; "
            "the flexural modes make it far smaller than the rigid beam's; the Actuator's M_eff)"),
        Var("F_load", "output", "continuous", None, "N",
            "interface impedance: the cylinder force at which the piston would not accelerate now (gravity, modal "
            "springs and damping, M_ext of the last step, linkage; F_hold at rest in the hold; the Actuator's F_load)"),
        port_work_var("on the beam (the piston's speed through the linkage, flexure included)"),
    )

    def build(self):
        m = machine_for(self)
        if self.n_modes < 0 or self.n_modes > 8:
            raise ParameterError(f"n_modes must be in 0..8, got {self.n_modes!r}")
        check_x0(m, self.x0)
        self.model = FlexibleBeamLoad.from_machine(m, x0=self.x0, n_modes=int(self.n_modes))
        if self.hold:
            self.F_hold = float(self.model.reset_hold(self.x0, self.M_ext))
        elif math.isfinite(self.M_ext):
            self.F_hold = float(self.model.static_hold(self.x0, self.M_ext)[1])
        else:  # no hold asked for: a bad initial input is reported by the first do_step
            self.F_hold = math.nan
        self._publish()
        self._impedance()

    def _impedance(self):
        if math.isfinite(self.M_ext):
            self.M_eff, self.F_load = self.model.pin_impedance(self.M_ext)
        else:
            self.M_eff, self.F_load = self.model.pin_impedance(0.0)[0], math.nan

    def _publish(self):
        b = self.model
        self.x, self.v, self.W_port = b.x, b.v, b.W_port
        self.theta, self.omega, self.w_tip = b.theta, b.omega, b.tip_deflection
        w = b.modal_tip_deflections
        n = len(w)
        for i, name in enumerate(_W_TIP):
            setattr(self, name, float(w[i]) if i < n else 0.0)

    def step(self, t, dt):
        self.model.step(dt, self.F_cyl, self.M_ext)
        self._publish()
        self.M_eff, self.F_load = self.model.pin_impedance(self.M_ext)
