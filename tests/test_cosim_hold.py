"""Hold start of the split boom (Actuator + FlexibleBeam FMUs) through an init binding.

The FlexibleBeam FMU with hold = true starts statically deflected with the
piston at x0 and publishes the holding force F_hold; the master binds it to the
Actuator FMU's parameter F_hold before the actuator leaves initialization mode,
so the chambers start at the pressure that carries the boom, valves closed.
"""
import numpy as np
import pytest

from cosim.errors import InputError
from cosim.master import CoSimError, simulate
from cosim.system import Component, Connection, System
from models.beam import FlexibleBeamLoad
from models.machines import load_machine

MACHINE = "telehandler_boom"
X0 = 0.1
REC = ["load.x", "load.v", "load.w_tip", "load.F_hold", "actuator.F_cyl", "actuator.p_a", "actuator.p_b"]


def _system(fmus, M_ext=0.0, bind=True, hold=True, t_end=1.0):
    comps = (
        Component("duty", fmus["DutyCycle"], {"table": f"0 0 0 {M_ext}; 10 0 0 {M_ext}"}),
        Component("actuator", fmus["Actuator"], {"machine": MACHINE, "x0": X0}),
        Component("load", fmus["FlexibleBeam"], {"machine": MACHINE, "x0": X0, "hold": hold}),
    )
    conns = (Connection("load.x", "actuator.x"), Connection("load.v", "actuator.v"),
             Connection("actuator.F_cyl", "load.F_cyl"), Connection("duty.M_ext", "load.M_ext"))
    binds = (Connection("load.F_hold", "actuator.F_hold"),) if bind else ()
    return System("hold", comps, conns, 1e-3, t_end, binds)


@pytest.mark.parametrize("M_ext", [0.0, 8.0e3])
def test_boom_at_hold_with_closed_valves_stays_still(built_fmus, M_ext):
    res = simulate(_system(built_fmus, M_ext), REC, progress=False)
    x, w = res["load.x"], res["load.w_tip"]
    # the start is the static hold of the plain model (initial M_ext from the duty cycle)
    b = FlexibleBeamLoad.from_machine(load_machine(MACHINE), x0=X0, n_modes=2)
    F = b.reset_hold(X0, M_ext)
    assert res["load.F_hold"][0] == F and res["actuator.F_cyl"][0] == pytest.approx(F, rel=1e-12)
    assert x[0] == pytest.approx(X0, abs=1e-11) and w[0] == pytest.approx(b.tip_deflection, rel=1e-12)
    assert w[0] < -0.01  # really deflected (tens of mm of sag)
    # over 1 s: tip deflection change < 0.1 mm, piston drift < 0.1 mm
    print(f"M_ext {M_ext}: F_hold {F:.1f} N, tip {1e3 * w[0]:.3f} mm, max tip change "
          f"{1e3 * np.abs(w - w[0]).max():.2e} mm, max piston drift {1e3 * np.abs(x - X0).max():.2e} mm")
    assert np.abs(w - w[0]).max() < 1e-4
    assert np.abs(x - X0).max() < 1e-4


def test_without_the_binding_the_boom_drops(built_fmus):
    # the same beam start, but the actuator starts at p_a0 = p_b0 = 0: nothing carries the boom
    res = simulate(_system(built_fmus, bind=False, t_end=0.3), REC, progress=False)
    assert np.abs(res["load.x"] - X0).max() > 1e-3
    # the old start (hold = false, no binding): undeformed, sags and rings at tens of mm
    res = simulate(_system(built_fmus, bind=False, hold=False, t_end=0.3), REC, progress=False)
    assert np.ptp(res["load.w_tip"]) > 0.01


def test_binding_into_an_input_is_refused(built_fmus):
    s = _system(built_fmus)
    bad = System(s.name, s.components, s.connections[:3], s.step_size, 0.01,
                 (Connection("load.F_hold", "actuator.F_hold"), Connection("duty.v_cmd", "load.M_ext")))
    with pytest.raises(InputError, match="not a fixed or tunable parameter"):
        simulate(bad, ["load.x"], progress=False)
