"""Interface-Jacobian coupling (issue 9 item 3): the Actuator publishes dF_cyl/dx and dF_cyl/dv,
the RigidMass uses them within its step (exactly, models.beam.RigidMass.step), the load steps
first.  crowd_air then runs at a 5 ms communication step, where the plain zero-order hold does not
resolve the end-cap impact."""
from __future__ import annotations

import numpy as np

from cosim.errors import DivergenceError
import pytest

from cosim.runs import run
from models.hydraulics import FourValveActuator
from models.hydraulics.chamber import hydraulic_stiffness
from models.machines import load_machine


def test_the_actuator_sensitivity_is_the_chamber_spring():
    # against a finite difference of the actuator itself: displace the piston by dx with the
    # valves closed over a short step; F_cyl changes by dF_dx dx (both chambers compressed/expanded)
    m = load_machine("backhoe_crowd")
    a = FourValveActuator(m, mechanics=False, x0=0.4)
    a.reset(x0=0.4, p_a=8e6, p_b=5e6)
    o0 = a.outputs()
    s0 = a.get_state()
    dt, v = 1e-4, 0.01  # 1 um in 0.1 ms
    o1 = a.step(dt, {"x": 0.4, "v": v, "p_s_cmd": 3e6})
    fd = (o1["F_hyd"] - o0["F_hyd"]) / (v * dt)
    assert o0["dF_dx"] == pytest.approx(fd, rel=2e-3)
    assert o0["dF_dx"] == pytest.approx(-hydraulic_stiffness(m.cylinder, o0["B_a"], o0["B_b"], o0["V_a"], o0["V_b"]))
    assert o0["dF_dv"] < 0  # friction opposes a faster piston
    a.set_state(s0)


def test_crowd_air_at_5_ms(fmu_dir):
    ref = run("crowd_air", fmu_dir=fmu_dir, progress=False)  # 1 ms, zero-order hold
    # zero-order hold at 5 ms: the end-cap impact (contact stiffness 1e8 N/m on 2000 kg: a 28 ms
    # period, 5.6 steps) is not resolved: the piston bounces back from the cap (7.8 cm before issue
    # 13's controller changes) and, with the pressure the controller then builds against the cap,
    # the bounce grows until the run diverges at 6.9 s (measured with today's controllers; which of
    # the two happens varies with round-off); the 1 ms run stays within 2 mm, the interface-Jacobian
    # run at 5 ms too
    def after_arrival(res):  # the piston's positions from its first arrival at the cap on
        x = res.result["load.x"]
        return x[int(np.argmax(x >= ref.metrics["x_end"] - 1e-3)):]
    try:
        zoh = run("crowd_air", fmu_dir=fmu_dir, progress=False, step_size=5e-3)
    except DivergenceError as exc:
        assert exc.time > 6.0  # after the impact
    else:
        assert ref.metrics["x_end"] - np.min(after_arrival(zoh)) > 5e-3
    assert ref.metrics["x_end"] - np.min(after_arrival(ref)) < 2e-3  # 1 ms: held
    r = run("crowd_air", fmu_dir=fmu_dir, progress=False, step_size=5e-3, jacobian=True)
    assert abs(r.metrics["x_end"] - ref.metrics["x_end"]) < 2e-3  # held at the cap
    assert [c.name for c in r.system.components] == ["duty", "controller", "load", "actuator"]
    t = ref.result.time
    sel = t < 5.8  # the stroke (the end-cap impact at 6 s is a sharp event both resolve differently)
    v = np.interp(t, r.result.time, r.result["load.v"])
    err = np.sqrt(np.mean((v - ref.result["load.v"])[sel] ** 2)) / np.max(np.abs(ref.result["load.v"]))
    # measured 0.72 % against this 1 ms run before issue 13's controllers; 1.39 % now: the
    # anti-cavitation follow-up (models/control/discrete.py) acts in the 5 ms run's start-up
    # transient (the piston 5 % faster than the ramping reference with the head chamber near
    # p_cav) and not in the 1 ms run's; 0.77 % without it
    assert err < 0.02
    assert r.metrics["E_pump_stroke"] == pytest.approx(ref.metrics["E_pump_stroke"], rel=0.005)
    assert r.metrics["stroke_time"] == pytest.approx(ref.metrics["stroke_time"], abs=0.01)


def test_jacobian_coupling_needs_a_rigid_load(fmu_dir):
    from cosim.errors import InputError

    with pytest.raises(InputError, match="rigid load"):
        run("boom_switch", fmu_dir=fmu_dir, progress=False, jacobian=True, stop_time=0.1)
