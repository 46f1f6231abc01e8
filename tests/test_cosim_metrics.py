"""Signal statistics of cosim.metrics on synthetic signals with known answers."""
import math

import numpy as np
import pytest

from cosim.master import RunResult
from cosim.metrics import actuator_metrics, count_changes, first_crossing, tracking_error
from cosim.system import Component, System


def test_first_crossing_interpolates():
    t = np.array([0.0, 1.0, 2.0])
    assert first_crossing(t, np.array([0.0, 1.0, 3.0]), 2.0) == pytest.approx(1.5)
    assert math.isnan(first_crossing(t, np.zeros(3), 1.0))
    assert first_crossing(t, np.array([5.0, 1.0, 0.0]), 0.5, rising=False) == pytest.approx(1.5)


def test_count_changes_and_tracking():
    assert count_changes(np.array([0, 1, 1, 3, 3, 1])) == 3
    v = np.array([0.0, 0.1, 0.1, 0.1])
    vc = np.array([0.0, 0.1, 0.2, 0.1])
    assert tracking_error(v, vc) == pytest.approx(math.sqrt(0.01 / 3))


def test_stroke_metrics_stop_at_the_stroke_end(tmp_path):
    # a piston moving at 0.1 m/s for 1 s, then standing at the stop while the command stays on
    t = np.linspace(0.0, 2.0, 2001)
    x = np.minimum(0.1 * t, 0.1)
    v = np.where(t < 1.0, 0.1, 0.0)
    E = 1000.0 * t  # pump energy grows linearly, also while holding at the stop
    res = RunResult(System("s", (Component("a", tmp_path / "a.fmu"),), ()), t,
                    {"load.x": x, "load.v": v, "duty.v_cmd": np.full_like(t, 0.1),
                     "actuator.E_pump": E, "controller.mode": np.where(t < 0.5, 1, 3)})
    m = actuator_metrics(res, stroke=0.1)
    assert m["stroke_time"] == pytest.approx(0.98, abs=1e-3)
    assert m["E_pump_stroke"] == pytest.approx(980.0, rel=1e-3)
    assert m["E_pump"] == pytest.approx(2000.0)
    assert m["v_tracking_rms"] == pytest.approx(0.0, abs=1e-12)
    assert m["mode_changes"] == 1


def test_stroke_time_of_a_retraction():
    # x from 0.7 m down at 0.1 m/s on a 1 m stroke: 2 % of the stroke (0.02 m) is reached at 6.8 s
    import numpy as np

    from cosim.metrics import actuator_metrics
    from cosim.results import RunResult
    from cosim.system import System

    t = np.linspace(0.0, 8.0, 801)
    x = np.maximum(0.7 - 0.1 * t, 0.0)
    res = RunResult(System("r", (), ()), t, {"load.x": x, "duty.v_cmd": -0.1 * np.ones_like(t),
                                             "load.v": np.where(x > 0, -0.1, 0.0)})
    m = actuator_metrics(res, stroke=1.0)
    assert abs(m["stroke_time"] - 6.8) < 1e-9
    ext = RunResult(System("e", (), ()), t, {"load.x": 0.1 * t, "duty.v_cmd": 0.1 * np.ones_like(t)})
    assert abs(actuator_metrics(ext, stroke=0.5)["stroke_time"] - 4.9) < 1e-9  # 0.98 * 0.5 m
