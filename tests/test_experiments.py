"""Thesis experiments through the co-simulation (cosim.experiments).

FMUs: the session's build (tests/conftest.py fmu_dir), from the working tree.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim import experiments as ex

def test_stroke_stats_golden_ramp():
    # x = 0.5 t, E = 1000 t: 0.98 * 2.0 m (cosim.metrics.STROKE_END, the one definition of the
    # stroke time) is reached at t = 3.92 s exactly, E = 3920 J
    from cosim.metrics import STROKE_END

    assert ex.STROKE_END == STROKE_END == 0.98
    t = np.linspace(0.0, 5.0, 501)
    s = ex.stroke_stats(t, 0.5 * t, 1000.0 * t, stroke=2.0)
    assert s["stroke_time"] == pytest.approx(3.92, abs=1e-9)
    assert s["energy"] == pytest.approx(3920.0, rel=1e-9)
    s = ex.stroke_stats(t, 0.1 * t, t, stroke=2.0)  # never reaches the end
    assert math.isnan(s["stroke_time"]) and math.isnan(s["energy"])


def test_table_rows_follow_the_thesis_text():
    # 6.4.2: "transition ... after three quarters of the stroke is performed in PE", ...
    fr = [r.params.get("switch_fraction") for r in ex.TABLE_6_1]
    assert fr == [None, 0.75, 0.5, 0.25, 0.0]
    assert ex.TABLE_6_1[0].kind == "pe"
    # all-PE energy from the text: 30.7 % saving against all-HSRE
    assert ex.TABLE_6_1[0].E_thesis == pytest.approx(ex.TABLE_6_1[-1].E_thesis * (1 - 0.307), rel=2e-3)


def test_cli_missing_fmus_exit_code(tmp_path):
    from cosim.cli import main

    assert main(["--fmu-dir", str(tmp_path / "none"), "table61", "--out", str(tmp_path / "o")]) == 3
    assert main(["table61", "--fmu-dir", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 3
    assert main(["boom"]) == 2  # --out is required


@pytest.mark.slow
def test_table61_switching_earlier_is_faster_and_costs_more(fmu_dir):
    rows = (ex.TABLE_6_1[1], ex.TABLE_6_1[3])  # HSRE from 3/4 and from 1/4 of the stroke
    res = ex.table_6_1(fmu_dir, rows, stop_time=7.0, keep_runs=True)
    late, early = res
    for r in res:
        assert math.isfinite(r["stroke_time"]), r["label"]
        assert r["fault_samples"] == 0
        assert r["mode_changes"] == 2  # off -> PE -> HSRE
        run = r["run"]
        x, mode = run["load.x"], run["controller.mode"]
        i = int(np.nonzero(mode == 3)[0][0])  # first HSRE sample
        frac = r["params"]["switch_fraction"]
        # the controller samples every 10 ms: the switch is within 10 ms of travel after frac * stroke
        assert frac * 2.35 <= x[i] <= frac * 2.35 + 0.012, (frac, x[i])
    # Table 6.1's ordering: switching earlier to HSRE shortens the stroke and costs more energy
    assert early["stroke_time"] < late["stroke_time"] - 0.5
    assert early["energy"] > late["energy"] * 1.05
    # the co-simulation of the FMUs and the plain models agree (calibration used the latter)
    plain = ex.plain_stroke("telehandler_extender", rows[0])
    # measured -0.024 % and -0.030 % (docs/experiments.md quotes this test); since the controllers'
    # start-up search (models.control.base) lift-off depends on the sample at which each model's
    # piston first moves (load-side vs actuator-side end stop): stroke time -0.13 %, within a sample
    assert late["stroke_time"] == pytest.approx(plain["stroke_time"], rel=2e-3)
    assert late["energy"] == pytest.approx(plain["energy"], rel=6e-4)


@pytest.mark.slow
def test_boom_phsre_has_no_velocity_dip_and_less_tip_oscillation(fmu_dir):
    res = {r["controller"]: r for r in ex.boom_switch(fmu_dir)}
    ab, ph = res["abrupt"], res["phsre"]
    assert 3 in ab["modes"] and 1 in ab["modes"] and 6 not in ab["modes"]
    assert set(ph["modes"]) <= {0, 6}
    for r in (ab, ph):
        assert math.isfinite(r["t_switch"]) and r["fault_samples"] == 0
        # hold start (FlexibleBeam hold, F_hold bound to the Actuator): still until the command
        assert r["F_hold"] > 5e4 and r["w_tip_0"] < -0.01
        assert r["w_tip_rest_change"] < 1e-4 and r["x_rest_drift"] < 1e-4
    # fig 7.3: the abrupt PE -> HSRE change makes the motion dip; the CVM (fig 8.18) does not
    assert ab["v_dip_rel"] > 0.5
    assert ph["v_dip_rel"] < 0.5 * ab["v_dip_rel"]
    # ... and the tip oscillates after the abrupt switch: peak to peak and the flexural band
    # (> 3.5 Hz, first flexural mode 4.5 Hz) over 1 s after passing 400 mm; PHSRE smaller
    assert ph["w_tip_osc_p2p"] < ab["w_tip_osc_p2p"]
    assert ph["w_tip_flex_rms"] < 0.2 * ab["w_tip_flex_rms"]
    # the switch is what excites it: the abrupt run's oscillation grows several-fold at the event,
    # PHSRE's (left over from its own start of motion) stays small: measured p2p 2.8 mm against the
    # abrupt run's 14 mm, growth 1.55 over a start-of-motion oscillation that the PE-end set point
    # (issue 13: eq. 8.37 only while K_sb regenerates) made 4x smaller than before (then 12 mm, 0.8)
    assert ab["w_tip_osc_growth"] > 3.0 and ab["w_tip_flex_rms"] > 5 * ab["w_tip_flex_rms_before"]
    assert ph["w_tip_osc_p2p"] < 0.3 * ab["w_tip_osc_p2p"]
    assert ph["w_tip_osc_growth"] < 2.0
