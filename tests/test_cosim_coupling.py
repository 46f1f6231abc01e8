"""Coupling that survives coarse steps (issue 9 item 3).

Interface-Jacobian coupling: the Actuator publishes dF_cyl/dx and dF_cyl/dv, the RigidMass uses
them within its step (exactly, models.beam.RigidMass.step), the load steps first.  crowd_air then
runs at a 5 ms communication step, where the plain zero-order hold does not resolve the end-cap
impact.

Impedance coupling (docs/architecture.md, change 7): the load publishes its interface impedance
at the piston (M_eff, F_load: RigidMass / FlexibleBeamLoad.pin_impedance), the Actuator
integrates the piston motion with it in its implicit stepper (stiff chambers, friction, end stops
and the load's inertia in one integrator), restarted every step from the load's x, v with the
chambers' fluid conserved, and publishes the force with the impulse and first moment of F_cyl
over the step (F_mean, dF_dt), with which the load integrates its own motion.  Measured against
the references of benchmarks/coupling_table.py: within 0.5 % at 5 ms on crowd_air (over the
stroke) and on boom_switch."""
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


def test_rigid_mass_force_rate():
    # F(s) = F_cyl + dF_dt (s - dt/2) against RK4 on M x'' = F(s) - F_const - F_ext, with and without
    # the interface sensitivities (F(s) + dF_dx e + dF_dv e', e = x - x0 - v0 s; closed form; matrix
    # exponential)
    from models.beam import RigidMass, RigidMassParameters

    P = RigidMassParameters(2000.0, 500.0)
    dt, F, Fd, ext = 5e-3, 3.0e4, 2.0e6, 1.0e3
    x0, v0 = 0.3, 0.1
    for k, c in ((0.0, 0.0), (-7e7, -1.5e4)):
        a = RigidMass(P, x0=x0, v0=v0)
        a.step(dt, F, ext, k, c, Fd)

        def f(s, y):
            Fs = F + Fd * (s - dt / 2) + k * (y[0] - x0 - v0 * s) + c * (y[1] - v0)
            return np.array([y[1], (Fs - P.F_const - ext) / P.mass])
        y, n = np.array([x0, v0]), 1000
        h = dt / n
        for i in range(n):
            s = i * h
            k1 = f(s, y)
            k2 = f(s + h / 2, y + h / 2 * k1)
            k3 = f(s + h / 2, y + h / 2 * k2)
            k4 = f(s + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        assert a.x == pytest.approx(y[0], abs=1e-13)
        assert a.v == pytest.approx(y[1], abs=1e-11)
    # no rate: bit for bit the held force
    a, b = RigidMass(P, x0=0.3, v0=0.1), RigidMass(P, x0=0.3, v0=0.1)
    a.step(dt, F, ext)
    b.step(dt, F, ext, 0.0, 0.0, 0.0)
    assert (a.x, a.v) == (b.x, b.v)


def test_beam_pin_impedance():
    # the piston's acceleration is (F - F_load) / M_eff for any cylinder force F: against the derivative
    # of the piston velocity along the beam's motion; F_load is the holding force at rest in the hold
    from models.beam import FlexibleBeamLoad

    b = FlexibleBeamLoad.from_machine(load_machine("telehandler_boom"), x0=0.4, n_modes=2)
    F_hold = b.reset_hold(0.4, 1.0e4)
    M, F_load = b.pin_impedance(1.0e4)
    assert F_load == pytest.approx(F_hold, rel=1e-9)
    assert 1000.0 < M < 1500.0  # the flexural modes: far below the rigid boom's ~49 t at the piston
    y = b.y
    y[b.n + 1:] = (0.2, 0.4, -0.3)  # moving: omega, dq/dt
    M, F_load = b.pin_impedance(1.0e4, y)
    for F in (0.0, 6.0e4, 1.2e5):
        dy = b.derivatives(0.0, y, F, 1.0e4)
        eps = 1e-7
        a = (b.outputs(y + eps * dy)[1] - b.outputs(y - eps * dy)[1]) / (2 * eps)
        assert a == pytest.approx((F - F_load) / M, rel=1e-6, abs=1e-6)


def test_impedance_step_moves_a_rigid_load_as_the_actuator():
    # the load driven by (F_mean, dF_dt) ends where the actuator's piston ended; restarting from a
    # displaced position keeps the chambers' fluid (the same pressures as a slow trapped compression)
    from models.beam import RigidMass, RigidMassParameters

    m = load_machine("backhoe_crowd")
    a = FourValveActuator(m, mechanics=True, x0=0.4)
    a.reset(x0=0.4, p_a=8e6, p_b=5e6)
    load = RigidMass(RigidMassParameters(2000.0, 1000.0), x0=0.4, v0=0.05)
    cmd = dict(i_sa=0.9, i_bt=0.8, p_s_cmd=12e6)
    for _ in range(20):
        M, F_load = load.pin_impedance(2.0e3)
        F_mean, F_rate = a.impedance_step(5e-3, cmd, load.x, load.v, M, F_load)
        load.step(5e-3, F_mean, 2.0e3, dF_dt=F_rate)
        assert load.x == pytest.approx(a.y[0], abs=1e-12)
        assert load.v == pytest.approx(a.y[1], abs=1e-10)
    # conserve: the node states after a jump of 0.1 mm equal a 0.1 ms trapped compression by it
    b = FourValveActuator(m, mechanics=False, x0=0.4)
    b.reset(x0=0.4, p_a=8e6, p_b=5e6)
    c = FourValveActuator(m, mechanics=True, x0=0.4)
    c.reset(x0=0.4, p_a=8e6, p_b=5e6)
    b.step(1e-4, {"x": 0.4, "v": 1.0, "p_s_cmd": 3e6})  # valves closed
    c.set_motion(0.4001, 0.0, conserve=True)
    assert c.y[2] == pytest.approx(b.y[2], rel=1e-6)
    assert c.y[3] == pytest.approx(b.y[3], rel=1e-6)


def test_crowd_air_at_5_ms(fmu_dir):
    ref = run("crowd_air", fmu_dir=fmu_dir, progress=False)  # 1 ms, zero-order hold
    # zero-order hold at 5 ms: the end-cap impact (contact stiffness 1e8 N/m on 2000 kg: a 28 ms
    # period, 5.6 steps) is not resolved.  What follows varies with round-off and with every change
    # of the controllers: the piston bounced back from the cap (7.8 cm before issue 13's controller
    # changes), the bounce grew until the run diverged (6.9 s; 6.8 s by the coupling-energy guard
    # on 2026-12-24 before the follow-up change), or, today, the cap holds it and the impact's
    # coupling creates 558 J (8.8 % of the work through the bond, the 1 ms run 3e-4).  What does not
    # vary: the coupling energy is far above the interface-Jacobian run's at the same step (7 J,
    # 1.2e-3); the 1 ms run stays within 2 mm of the cap, the interface-Jacobian run at 5 ms too
    def after_arrival(res):  # the piston's positions from its first arrival at the cap on
        x = res.result["load.x"]
        return x[int(np.argmax(x >= ref.metrics["x_end"] - 1e-3)):]
    r = run("crowd_air", fmu_dir=fmu_dir, progress=False, step_size=5e-3, jacobian=True)
    try:
        zoh = run("crowd_air", fmu_dir=fmu_dir, progress=False, step_size=5e-3)
    except DivergenceError as exc:
        assert exc.time > 6.0  # after the impact
    else:
        bounced = ref.metrics["x_end"] - np.min(after_arrival(zoh)) > 5e-3
        assert bounced or zoh.metrics["coupling_energy_rel"] > 10 * r.metrics["coupling_energy_rel"]
    assert ref.metrics["x_end"] - np.min(after_arrival(ref)) < 2e-3  # 1 ms: held
    assert abs(r.metrics["x_end"] - ref.metrics["x_end"]) < 2e-3  # held at the cap
    assert [c.name for c in r.system.components] == ["duty", "controller", "load", "actuator"]
    t = ref.result.time
    sel = t < 5.8  # the stroke (the end-cap impact at 6 s is a sharp event both resolve differently)
    v = np.interp(t, r.result.time, r.result["load.v"])
    err = np.sqrt(np.mean((v - ref.result["load.v"])[sel] ** 2)) / np.max(np.abs(ref.result["load.v"]))
    # measured 0.72 % against this 1 ms run before issue 13's controllers; 1.40 % now, of which the
    # 1 ms zero-order-hold run is the larger part: it is itself 1.26 % off the same system at 0.1 ms
    # over the stroke (this run 0.88 %).  Both errors sit in the first 0.5 s: the head chamber at the
    # vapour floor, the rod chamber's pressure the compression of the coupling's piston displacement
    # (1 ms hold: -4 % at 0.02 s, this run +12 %), which the controller samples every 10 ms
    # (docs/architecture.md, "Coupling against the step size")
    assert err < 0.02
    assert r.metrics["E_pump_stroke"] == pytest.approx(ref.metrics["E_pump_stroke"], rel=0.005)
    assert r.metrics["stroke_time"] == pytest.approx(ref.metrics["stroke_time"], abs=0.01)


def test_jacobian_coupling_needs_a_rigid_load(fmu_dir):
    from cosim.errors import InputError

    with pytest.raises(InputError, match="rigid load"):
        run("boom_switch", fmu_dir=fmu_dir, progress=False, jacobian=True, stop_time=0.1)
    with pytest.raises(InputError, match="choose one coupling"):
        run("crowd_air", fmu_dir=fmu_dir, progress=False, jacobian=True, impedance=True, stop_time=0.1)


def _rms(ref, res, t_end=np.inf):
    t = ref.result.time
    v = np.interp(t, res.result.time, res.result["load.v"])
    sel = t < t_end
    return np.sqrt(np.mean((v - ref.result["load.v"])[sel] ** 2)) / np.max(np.abs(ref.result["load.v"]))


def test_impedance_coupling_crowd_air_at_5_ms(fmu_dir):
    # against the same system at 0.1 ms (the reference of benchmarks/coupling_table.py), over the
    # stroke (until 0.98 of its stroke time): measured 0.143 % in velocity, -0.006 % pump energy,
    # stroke time +1 ms (0.458 %, +0.038 % and 2 ms while the duty cycle stepped first and the
    # controller saw its command one step early: docs/architecture.md, change 12); the zero-order
    # hold at 1 ms 1.26 %, at 5 ms it fails (the end-cap bounce: the coupling-energy guard)
    ref = run("crowd_air", fmu_dir=fmu_dir, progress=False, step_size=1e-4)
    r = run("crowd_air", fmu_dir=fmu_dir, progress=False, step_size=5e-3, impedance=True)
    assert [c.name for c in r.system.components] == ["duty", "controller", "actuator", "load"]
    assert r.system.component("actuator").parameters["mechanics"] is True
    t_s = 0.98 * ref.metrics["stroke_time"]
    assert _rms(ref, r, t_s) < 0.003
    E = [np.interp(t_s, x.result.time, x.result["actuator.E_pump"]) for x in (ref, r)]
    assert E[1] / E[0] - 1 == pytest.approx(0.0, abs=2e-4)
    assert r.metrics["stroke_time"] == pytest.approx(ref.metrics["stroke_time"], abs=3e-3)  # measured 1 ms
    # the end-cap impact resolved inside the actuator's step: held at the cap (no bounce)
    x = r.result["load.x"]
    after = x[int(np.argmax(x >= ref.metrics["x_end"] - 1e-3)):]
    assert ref.metrics["x_end"] - np.min(after) < 2e-3
    assert abs(r.metrics["x_end"] - ref.metrics["x_end"]) < 1e-3


def test_impedance_coupling_boom_switch_at_5_ms(fmu_dir):
    # against the monolithic ActuatorBeam FMU (benchmarks/coupling_table.py): measured 0.137 % in velocity
    # over the run, -0.008 % pump energy, the PE -> HSRE switch 4 ms after the reference's (2.531 s since
    # the sources step last, 2.52 s before; the zero-order hold at 1 to 5 ms switches a sample early,
    # 3.0-3.6 % then)
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from coupling_table import event_time, monolithic_boom

    ref = run(monolithic_boom(fmu_dir), fmu_dir=fmu_dir, progress=False,
              record=["load.v", "load.E_pump", "load.x", "controller.mode"])
    r = run("boom_switch", fmu_dir=fmu_dir, progress=False, step_size=5e-3, impedance=True)
    assert _rms(ref, r) < 0.003
    assert r.result.final("actuator.E_pump") / ref.result.final("load.E_pump") - 1 == pytest.approx(0.0, abs=2e-4)
    stroke = load_machine("telehandler_boom").cylinder.stroke
    t_ref = event_time("boom_switch", ref.result, stroke)
    assert t_ref - 1e-3 < event_time("boom_switch", r.result, stroke) <= t_ref + 5e-3
