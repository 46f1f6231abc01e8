"""Pump FMU: several actuators on one pressure-controlled pump (thesis 5.4.x, fig. 5.10).

No equations here: the model is models.hydraulics.multi.PumpStation (system
pressure = largest request, one ideal reducing valve per actuator, pump power
p_sys x pump flow).  FMI variables are static, so the FMU declares
``N_SLOTS`` = 4 actuator slots and uses the first ``n_actuators`` of them;
inputs of unused slots are ignored (not even checked for NaN) and their
outputs stay 0.

Wiring (see docs/interfaces.md, "Two actuators on one pump"): controller k's
``p_s_cmd`` -> ``p_s_cmd_k``; actuator k's ``Q_pump`` (what its supply draws)
-> ``Q_s_k``; ``p_s_k`` (pressure after actuator k's reducing valve) ->
actuator k's ``p_s_cmd``.
"""
from fmu_src.fmubase import ModelFmu, Var, _compiled, _tuple_getter
from fmu_src.resources import machine_for
from models.hydraulics.multi import PumpStation
from models.machines import ParameterError

N_SLOTS = 4  #: actuator slots declared in the modelDescription

_SLOT_IN = (
    ("p_s_cmd", "Pa", "pump pressure request of actuator {k} (its controller's p_s_cmd)"),
    ("Q_s", "m3/s", "flow actuator {k} draws from the system node (its Actuator FMU's Q_pump)"),
)
_SLOT_OUT = (
    ("p_s", "Pa", "pressure delivered to actuator {k} after its reducing valve (to its p_s_cmd)"),
    ("P_prv", "W", "throttling loss of actuator {k}'s reducing valve (p_sys - p_s_{k}) Q_s_{k}"),
    ("E_prv", "J", "cumulative throttling loss of actuator {k}'s reducing valve"),
)
#: scalar outputs: FMU name, PumpStation.outputs() key, unit, description
_OUT = (
    ("p_sys", "p_sys", "Pa", "system pressure at the pump outlet (gauge)"),
    ("p_set", "p_set", "Pa", "system pressure set point: largest clipped request"),
    ("Q_total", "Q_total", "m3/s", "total flow drawn by the actuators"),
    ("Q_pump", "Q_pump", "m3/s", "pump delivery"),
    ("Q_relief", "Q_relief", "m3/s", "relief valve flow to tank"),
    ("P_pump", "P_pump", "W", "pump hydraulic power p_sys Q_pump"),
    ("P_prv_total", "P_prv_total", "W", "throttling loss of all reducing valves"),
    ("E_pump", "E_pump", "J", "cumulative pump energy"),
    ("E_prv", "E_prv_total", "J", "cumulative throttling loss of all reducing valves"),
    ("E_relief", "E_relief", "J", "cumulative relief valve loss"),
    ("E_compression", "E_compression", "J", "cumulative compression work on the system node"),
)


class Pump(ModelFmu):
    description = ("Several actuators on one pressure-controlled pump (thesis 5.4.x, fig. 5.10): "
                   "system pressure follows the largest request, an ideal pressure-reducing valve "
                   "per actuator delivers that actuator's own request, pump power p_sys x flow. "
                   f"{N_SLOTS} actuator slots, the first n_actuators used.")
    build_reads_inputs = False  # build() reads parameters only
    variables = (
        Var("machine", "parameter", "fixed", "telehandler_extender", None,
            "machine file with the pump data: name in models/machines or path to a TOML file"),
        Var("n_actuators", "parameter", "fixed", 2, None,
            f"number of actuators on the pump (1..{N_SLOTS}); slots above are ignored", type="Integer"),
        Var("V_system", "parameter", "fixed", 0.0, "m3",
            "system node volume (0: the machine file's pump.V_supply)"),
    ) + tuple(Var(f"{n}_{k}", "input", "continuous", 0.0, u, d.format(k=k))
              for k in range(1, N_SLOTS + 1) for n, u, d in _SLOT_IN) + tuple(
        Var(n, "output", "continuous", None, u, d) for n, _, u, d in _OUT) + tuple(
        Var(f"{n}_{k}", "output", "continuous", None, u, d.format(k=k))
        for k in range(1, N_SLOTS + 1) for n, u, d in _SLOT_OUT)

    def build(self):
        n = self.n_actuators
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= N_SLOTS:
            raise ParameterError(f"n_actuators must be an integer in 1..{N_SLOTS}, got {n!r}")
        if not self.V_system >= 0.0:  # also rejects NaN
            raise ParameterError(f"V_system must be >= 0 (0: machine file's), got {self.V_system!r}")
        m = machine_for(self)
        self._names = tuple(str(k) for k in range(1, n + 1))
        kw = {"V_system": self.V_system} if self.V_system > 0.0 else {}
        self.model = PumpStation.from_machine(m, names=self._names, **kw)
        # only the used slots are inputs that matter (NaN checks in ModelFmu.do_step)
        self._real_inputs = [f"{p}_{k}" for k in self._names for p, _, _ in _SLOT_IN]
        # the FMI call path, made once: the used slots' inputs read per step, and one compiled
        # assignment list publishing the model's output array (unused slots' outputs stay 0)
        self._p_in = _tuple_getter([f"p_s_cmd_{k}" for k in self._names])
        self._q_in = _tuple_getter([f"Q_s_{k}" for k in self._names])
        index = {key: j for j, key in enumerate(self.model.output_names)}
        pub = [(name, index[key]) for name, key, _, _ in _OUT]
        pub += [(f"{n}_{k}", index[f"{n}_{k}"]) for k in self._names for n, _, _ in _SLOT_OUT]
        self._publish = _compiled("def publish(f, a):\n    L = a.tolist()\n"
                                  + "".join(f"    f.{name} = L[{j}]\n" for name, j in pub), "publish")
        for k in range(n + 1, N_SLOTS + 1):
            for name, _, _ in _SLOT_OUT:
                setattr(self, f"{name}_{k}", 0.0)
        self._publish(self, self.model.output_array())

    def step(self, t, dt):
        self.model.advance(dt, self._p_in(self), self._q_in(self))
        self._publish(self, self.model.output_array())
