"""The gate's rules and matrix files (cosim/gate/rules.py): golden cases, validation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.errors import InputError
from cosim.gate.rules import (DEFAULT_MATRIX, MetricRule, SignalRule, funnel, load_matrix, make_rule,
                              matrix_from_dict)


def test_metric_rule_relative_absolute_and_ceiling():
    r = MetricRule("E_pump_stroke", max_increase=0.02)
    assert r.check({"E_pump_stroke": 1020.0}, {"E_pump_stroke": 1000.0}).passed  # exactly at the limit
    o = r.check({"E_pump_stroke": 1020.5}, {"E_pump_stroke": 1000.0})
    assert not o.passed and o.limit == pytest.approx(1020.0) and o.margin == pytest.approx(-0.5)
    # the larger of relative and absolute allowance
    r = MetricRule("v_dip", max_increase=0.25, max_increase_abs=0.01)
    assert r.check({"v_dip": 0.0109}, {"v_dip": 0.001}).passed and not r.check({"v_dip": 0.0111}, {"v_dip": 0.001}).passed
    # a candidate that never reaches the stroke end (NaN) fails where the baseline has a value
    o = MetricRule("stroke_time", max_increase=0.05).check({"stroke_time": math.nan}, {"stroke_time": 5.0})
    assert not o.passed and "no value" in o.detail
    # no value in the baseline: not applicable, passes with a note
    o = MetricRule("w_tip_peak", max_increase=0.1).check({}, {})
    assert o.passed and "not checked" in o.detail
    # an absolute ceiling needs no baseline
    assert not MetricRule("fault_samples", max=0).check({"fault_samples": 3}, None).passed
    # a negative baseline (e.g. an energy recovered) widens by |b|
    assert MetricRule("x", max_increase=0.1).check({"x": -0.95}, {"x": -1.0}).passed


def test_funnel_golden():
    t = np.linspace(0, 1, 1001)
    pulse = lambda t: np.exp(-(((t - 0.5) / 0.1) ** 2))  # noqa: E731 - flat (0) at both ends
    y = pulse(t)
    # identical: nothing outside
    assert funnel(t, y, t, y, 0.0, 0.0, 0.0)[0] == 0.0
    # shifted by 5 ms: outside a pure value band of 1e-3, inside with a 10 ms time tolerance
    ys = pulse(t - 0.005)
    share, first, _, worst = funnel(t, y, t, ys, 1e-3, 0.0, 0.0)
    slope = np.max(np.abs(np.gradient(y, t)))  # the largest value error of a 5 ms shift
    assert 0.3 < share < 0.6 and worst == pytest.approx(slope * 0.005 - 1e-3, rel=0.05)
    assert funnel(t, y, t, ys, 1e-3, 0.0, 0.01)[0] == 0.0
    y = np.sin(2 * np.pi * t)
    # a step of 0.2 over 0.1 s in the middle: 10 % of the samples outside an abs band of 0.1
    yb = y.copy()
    yb[(t >= 0.45) & (t < 0.55)] += 0.2
    share, first, wt, worst = funnel(t, y, t, yb, 0.1, 0.0, 0.0)
    assert share == pytest.approx(0.1, abs=0.002) and first == pytest.approx(0.45) and worst == pytest.approx(0.1)
    # a candidate that stops early is not "outside" where it has no samples; one running past the
    # reference is outside there
    assert funnel(t[:500], y[:500], t, y, 0.1, 0, 0)[0] == pytest.approx(0.5, abs=0.002)
    ok = SignalRule("load.v", abs_tol=0.1, max_outside=0.11).check_signals(t, yb, t, y)
    assert ok.passed and "outside" in ok.detail
    assert not SignalRule("load.v", abs_tol=0.1, max_outside=0.05).check_signals(t, yb, t, y).passed


@pytest.mark.parametrize("spec, msg", [
    ({"metric": "E_pump_stroke", "max_increase": float("nan")}, "finite"),
    ({"metric": "E_pump_stroke", "max_increase": -0.1}, ">= 0"),
    ({"metric": "E_pump_stroke", "max_increase": "2 %"}, "number"),
    ({"metric": "E_pump_stroke", "max_increase": True}, "number"),
    ({"metric": "E_pump_stroke"}, "needs max_increase"),
    ({"metric": "E_pump_stroke", "max_incr": 0.1}, "unknown key"),
    ({"signal": "v", "abs_tol": 0.1}, "instance.variable"),
    ({"signal": "load.v", "max_outside": 2}, r"\[0, 1\]"),
    ({"limit": 3}, "needs 'metric' or 'signal'"),
])
def test_bad_rules_are_refused_naming_the_problem(spec, msg):
    with pytest.raises(InputError, match=msg):
        make_rule(spec)


def test_matrix_files(tmp_path):
    m = load_matrix("default")
    from cosim.scenarios import SCENARIOS

    assert [e.name for e in m.entries] == ["crowd_air", "crowd_retract", "crowd_dig", "extender_full", "boom_switch"]
    assert {e.name for e in m.entries} == set(SCENARIOS)  # every single-actuator scenario
    assert DEFAULT_MATRIX.is_file() and all(len(e.rules) >= 8 for e in m.entries)
    p = tmp_path / "m.toml"
    p.write_text('[defaults]\nrules = [{metric = "E_pump_stroke", max_increase = 0.01}]\ntimeout = 30\n'
                 '[[scenario]]\nname = "crowd_air"\nbaseline = "ch9_1"\nstop_time = 2.0\n'
                 'extra_rules = [{signal = "load.v", abs_tol = 0.01, time_tol = 0.02}]\n'
                 '[[scenario]]\nfile = "sys.ssp"\nlabel = "mine"\n')
    m = load_matrix(p)
    assert m.timeout == 30 and m.entries[0].stop_time == 2.0 and len(m.entries[0].rules) == 2
    assert m.entries[1].source == str((tmp_path / "sys.ssp").resolve()) and m.entries[1].baseline is None
    for bad, msg in [({"scenario": []}, "at least one"),
                     ({"scenario": [{"name": "nope"}]}, "unknown scenario 'nope'"),
                     ({"scenario": [{"name": "crowd_air", "file": "x.ssp"}]}, "either name"),
                     ({"scenario": [{"name": "crowd_air", "colour": 1}]}, "unknown key"),
                     ({"defaults": {"timeout": float("inf")}, "scenario": [{"name": "crowd_air"}]}, "finite"),
                     ({"scenario": [{"name": "crowd_air"}, {"name": "crowd_air"}]}, "unique"),
                     ({"scenarios": []}, "unknown section")]:
        with pytest.raises(InputError, match=msg):
            matrix_from_dict(bad)
    (tmp_path / "broken.toml").write_text("[[scenario]\nname=")
    with pytest.raises(InputError, match="not valid TOML"):
        load_matrix(tmp_path / "broken.toml")
    with pytest.raises(InputError, match="cannot be read"):
        load_matrix(tmp_path / "absent.toml")
