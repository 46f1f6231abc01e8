"""Co-simulation master on the real FMUs: coupling accuracy and error reporting."""
import math

import numpy as np
import pytest

from cosim.master import CoSimError, simulate
from cosim.system import Component, Connection, System
from models.hydraulics.actuator import FourValveActuator
from models.machines import load_machine

DT = 1e-3
T_END = 1.0
CURRENTS = dict(i_sa=1.0, i_sb=0.0, i_at=0.0, i_bt=1.2)
P_S_CMD = 12e6
F_EXT = 5000.0
X0 = 0.1


def _open_loop_system(fmus, t_end=T_END):
    table = f"0 0 {F_EXT} 0; 10 0 {F_EXT} 0"
    comps = (
        Component("duty", fmus["DutyCycle"], {"table": table}),
        Component("actuator", fmus["Actuator"], {"machine": "backhoe_crowd", "x0": X0, **CURRENTS,
                                                  "p_s_cmd": P_S_CMD}),
        Component("load", fmus["RigidMass"], {"machine": "backhoe_crowd", "x0": X0}),
    )
    conns = (
        Connection("load.x", "actuator.x"), Connection("load.v", "actuator.v"),
        Connection("actuator.F_cyl", "load.F_cyl"), Connection("duty.F_ext", "load.F_ext"),
    )
    return System("open_loop", comps, conns, DT, t_end)


def _monolithic(t_end=T_END):
    m = load_machine("backhoe_crowd")
    # the RigidMass FMU's F_const is 0; the whole external force comes from the duty cycle
    act = FourValveActuator(m, mechanics=True, x0=X0)
    n = int(round(t_end / DT))
    xs, vs = [act.outputs()["x"]], [act.outputs()["v"]]
    for _ in range(n):
        o = act.step(DT, dict(CURRENTS, p_s_cmd=P_S_CMD, F_ext=F_EXT))
        xs.append(o["x"])
        vs.append(o["v"])
    return np.array(xs), np.array(vs)


def test_cosim_matches_monolithic_plant(built_fmus):
    """Splitting actuator and load into two FMUs (one-step-delayed x, v) costs little accuracy."""
    res = simulate(_open_loop_system(built_fmus), ["load.x", "load.v", "actuator.p_a", "actuator.E_pump"])
    x_ref, v_ref = _monolithic()
    v = res["load.v"]
    peak = np.max(np.abs(v_ref))
    assert peak > 0.05  # the stroke really moves
    err = np.sqrt(np.mean((v - v_ref) ** 2)) / peak
    print(f"co-simulation vs monolithic: velocity RMS error {100 * err:.3f} % of peak, "
          f"x_end {res['load.x'][-1]:.5f} vs {x_ref[-1]:.5f} m")
    # measured 0.230 % and 3.9e-4 (docs/architecture.md quotes this test); bounds about twice that
    assert err < 0.005
    assert res["load.x"][-1] == pytest.approx(x_ref[-1], rel=8e-4)


def test_parameter_error_names_instance_and_parameter(built_fmus):
    s = _open_loop_system(built_fmus).with_component("actuator", machine="no_such_machine")
    with pytest.raises(CoSimError) as exc:
        simulate(s, ["load.x"])
    msg = str(exc.value)
    assert "actuator" in msg and "no_such_machine" in msg and "fmi2ExitInitializationMode" in msg


def test_nan_input_stops_with_discard(built_fmus):
    base = _open_loop_system(built_fmus, t_end=0.05)
    # F_ext left unconnected, its start value NaN: the load must refuse the step
    s = System(base.name, base.components,
               tuple(c for c in base.connections if c.dst != "load.F_ext"), base.step_size, base.stop_time)
    s = s.with_component("load", F_ext=float("nan"))
    with pytest.raises(CoSimError) as exc:
        simulate(s, ["load.x"])
    assert "load" in str(exc.value) and "Discard" in str(exc.value)
    assert exc.value.partial is not None and len(exc.value.partial.time) >= 1


def test_log_messages_after_fmpy_simulate_fmu_do_not_crash(built_fmus, tmp_path):
    """fmpy's log formatting proxy keeps one target per process: whoever calls addLoggerProxy with
    a temporary logger (fmpy.simulate_fmu with debug logging, our own FMU tests) re-targets it at
    a function that is freed afterwards.  A master run after that must still capture its FMUs'
    messages (it used to segfault in ctypes when the Actuator logged its parameter error).
    Runs in a subprocess so that a regression cannot take the test session down."""
    import subprocess
    import sys
    import textwrap

    paths = {n: str(p) for n, p in built_fmus.items()}
    script = textwrap.dedent(f"""
        from cosim.master import CoSimError, simulate
        from cosim.system import Component, Connection, System
        fmus = {paths!r}
        def system(machine):
            return System("s", (Component("actuator", fmus["Actuator"], {{"machine": machine}}),
                                Component("load", fmus["RigidMass"], {{"machine": "backhoe_crowd"}})),
                          (Connection("load.x", "actuator.x"), Connection("actuator.F_cyl", "load.F_cyl")),
                          1e-3, 0.01)
        simulate(system("backhoe_crowd"), ["load.x"], progress=False)   # the master's callbacks exist
        def retarget():  # as fmpy.simulate_fmu(debug_logging=True) or a test's own callbacks do
            from ctypes import byref
            from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
            from fmpy.logging import addLoggerProxy
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(lambda *a: None)
            addLoggerProxy(byref(cb))
        retarget()
        import gc; gc.collect()  # the proxy's target is freed now
        try:
            simulate(system("no_such_machine"), ["load.x"], progress=False)
        except CoSimError as exc:
            assert "no_such_machine" in str(exc), str(exc)
            print("captured")
    """)
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                       cwd=tmp_path)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    assert "captured" in p.stdout


def test_a_non_finite_input_at_initialization_is_not_a_refused_parameter(built_fmus):
    """A held RigidMass whose F_ext start is NaN fails its build with a ParameterError, but the
    fault is an input (an upstream FMU's initial output), not the user's parameters: an FMI error
    (exit 4), not ParameterRefused (exit 2)."""
    from cosim.errors import FMIError, ParameterRefused, exit_code_of

    base = _open_loop_system(built_fmus, t_end=0.05)
    s = System(base.name, base.components,
               tuple(c for c in base.connections if c.dst != "load.F_ext"), base.step_size, base.stop_time)
    s = s.with_component("load", F_ext=float("nan"), hold=True)
    with pytest.raises(FMIError) as exc:
        simulate(s, ["load.x"])
    assert not isinstance(exc.value, ParameterRefused) and exit_code_of(exc.value) == 4
    assert "external" in str(exc.value) and "fmi2ExitInitializationMode" in str(exc.value)
