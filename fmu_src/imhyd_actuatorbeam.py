"""ActuatorBeam FMU: the monolithic actuator + flexible beam (accuracy reference for co-simulation).

No equations here: models.plant.ActuatorLoadPlant with load="beam" integrates the
four-valve hydraulics (as in the Actuator FMU) and the flexible beam (as in the
FlexibleBeam FMU) in one implicit TR-BDF2, so F_cyl and the piston motion are
consistent inside every internal step - what the split co-simulation exchanges
only once per communication step.
"""
from fmu_src.fmubase import ModelFmu, Var
from fmu_src.plantvars import ACTUATOR_OUTPUTS as _ACT_OUT, BEAM_OUTPUTS, N_Q, publish_actuator_outputs
from fmu_src.resources import check_x0, machine_for
from models.machines import ParameterError
from models.plant import ActuatorLoadPlant


_CURRENT = {"i_sa": "K_sa", "i_sb": "K_sb", "i_at": "K_at", "i_bt": "K_bt"}


class ActuatorBeam(ModelFmu):
    description = ("Monolithic four-valve actuator and flexible boom (thesis eq 5.12-5.22 and ch 7, "
                   "eq 7.1-7.20) in one implicit integrator: pump, four EHPVs, cylinder chambers, "
                   "return line with back-pressure and makeup reducing valves, pin linkage and a "
                   "hinged-free flexible beam with tip mass. Reference for the split "
                   "Actuator + FlexibleBeam co-simulation.")
    build_reads_inputs = False  # build() reads parameters only
    variables = (
        Var("machine", "parameter", "fixed", "telehandler_boom", None,
            "machine file with [beam] and [linkage] sections (name in models/machines or path)"),
        Var("n_modes", "parameter", "fixed", 2, None, "retained flexural modes (0 = rigid beam)", type="Integer"),
        Var("x0", "parameter", "fixed", 0.0, "m", "initial piston position"),
        Var("hold", "parameter", "fixed", True, None,
            "start in static equilibrium (chamber pressure carrying the beam, static deflection, piston "
            "at x0); false: all gauge pressures 0 and the beam undeformed at the rigid angle of x0, "
            "as the Actuator and FlexibleBeam FMUs start"),
    ) + tuple(Var(n, "input", "continuous", 0.0, "A", f"solenoid current of {k}") for n, k in _CURRENT.items()) + (
        Var("p_s_cmd", "input", "continuous", 0.0, "Pa", "pump pressure request"),
        Var("p_r_cmd", "input", "continuous", 0.0, "Pa",
            "return-line pressure request (contract v2); 0 = plain check valve"),
        Var("M_ext", "input", "continuous", 0.0, "N.m", "external moment about the hinge, + opposes raising"),
    ) + tuple(Var(n, "output", "continuous", None, u, d) for n, u, d in _ACT_OUT) + (
        Var("cavitation", "output", "discrete", None, None, "1 while a chamber is at the vapour floor",
            type="Integer"),
    ) + tuple(Var(n, "output", "continuous", None, u, d) for n, u, d in BEAM_OUTPUTS) + (
        # appended: value references of the older variables unchanged
        Var("over_rated", "output", "discrete", None, None,
            "1 while a chamber pressure is above the cylinder's rated pressure (machine control.p_chamber_max)",
            type="Integer"),
    )

    def build(self):
        m = machine_for(self)
        if self.n_modes < 0 or self.n_modes > 8:
            raise ParameterError(f"n_modes must be in 0..8, got {self.n_modes!r}")
        check_x0(m, self.x0)
        self.model = ActuatorLoadPlant(m, load="beam", n_modes=int(self.n_modes), x0=self.x0,
                                       hold=bool(self.hold), ext0=0.0)
        self._publish(self.model.outputs())

    def _publish(self, o):
        publish_actuator_outputs(self, o)
        for n in ("x", "v", "theta", "omega", "w_tip"):
            setattr(self, n, float(o[n]))
        for i in range(N_Q):
            setattr(self, f"w_tip_{i + 1}", float(o.get(f"w_tip_{i + 1}", 0.0)))

    def step(self, t, dt):
        o = self.model.step(dt, dict(i_sa=self.i_sa, i_sb=self.i_sb, i_at=self.i_at, i_bt=self.i_bt,
                                     p_s_cmd=self.p_s_cmd, p_r_cmd=self.p_r_cmd, M_ext=self.M_ext))
        self._publish(o)
