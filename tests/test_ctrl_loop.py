"""models.control.loop.closed_loop: the plain-model closed loop behind the Table 6.1 calibration and
chapter 6's settled mode inputs."""
import pytest

from models.control import make_controller
from models.control.loop import closed_loop
from models.hydraulics.actuator import FourValveActuator
from models.machines import ParameterError, load_machine


def test_closed_loop_reaches_the_command_and_holds_the_samples():
    m = load_machine("backhoe_crowd")
    act = FourValveActuator(m, mechanics=True, x0=0.1)
    ctrl = make_controller("pe", m)
    steps = list(closed_loop(ctrl, act, 0.1, 0.01, 150))
    assert [k for k, _, _ in steps] == list(range(150))
    k, out, o = steps[-1]
    assert o["t"] == pytest.approx(1.5) and o["v"] == pytest.approx(0.1, rel=0.02)
    assert out.mode == 1 and out.currents[0] > 0.0  # PE: K_sa open


def test_closed_loop_bad_input_is_named():
    m = load_machine("backhoe_crowd")
    act, ctrl = FourValveActuator(m, mechanics=True, x0=0.1), make_controller("pe", m)
    for kw, name in ((dict(dt=0.0), "dt"), (dict(v_cmd=float("nan")), "v_cmd"), (dict(F_ext=float("inf")), "F_ext")):
        args = dict(v_cmd=0.1, dt=0.01, n=3) | kw
        with pytest.raises(ParameterError, match=name):
            list(closed_loop(ctrl, act, args.pop("v_cmd"), args.pop("dt"), args.pop("n"), **args))
