"""Force-speed capability (chapter VI, 8.5), PE/HSRE switch point and schedule, and the
plot command."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from models.machines import ParameterError, load_machine
from models.modes import (
    Mode, capability_curve, capability_point, k_eq, max_force, max_speed, pe_hsre_switch_point,
    pe_hsre_switch_point_printed, r_mode, r_switch, schedule_pe_hsre,
)
from models.modes.plots import main as plots_main
from test_modes_reference import MPA, raw_solve

EXT = load_machine("telehandler_extender")
CYL = EXT.cylinder
KW = dict(A_a=CYL.A_a, A_b=CYL.A_b, p_s=EXT.pump.p_max, p_r=EXT.return_line.p_crack,
          Q_max=EXT.pump.q_max, K_max=EXT.valves.sa.K_max)


def test_extender_capability_maxima_against_section_6_3():
    """6.3: PE about 97 kN / 0.4 m/s, HSRE about 50.3 kN / 0.8 m/s.  The machine file's
    p_max (25.85 MPa) is calibrated to these two forces (least squares, p_r = 0.7 MPa):
    this is a calibration check, residuals PE +1.16 %, HSRE -1.14 %.  The speeds are not
    calibrated (q_max is the seed value): 0.3985 and 0.7971 m/s.  The two forces cannot
    both be met with one p_s (their ratio 1.93 vs A_a/(A_a - A_b) = 2.0)."""
    f_pe, v_pe = capability_curve(Mode.PE, EXT, 60, F_min=0.0)
    f_hs, v_hs = capability_curve(Mode.HSRE, EXT, 60, F_min=0.0)
    assert f_pe.max() == pytest.approx(97e3, rel=0.013)
    assert f_hs.max() == pytest.approx(50.3e3, rel=0.013)
    assert v_pe.max() == pytest.approx(0.4, rel=0.01)
    assert v_hs.max() == pytest.approx(0.8, rel=0.01)
    # closed forms (eq. 6.48-6.49, 4.66-4.67) agree with the curves
    assert f_pe.max() == pytest.approx(KW["p_s"] * CYL.A_a - KW["p_r"] * CYL.A_b, rel=1e-12)
    assert f_hs.max() == pytest.approx(KW["p_s"] * (CYL.A_a - CYL.A_b), rel=1e-12)
    assert v_pe.max() == pytest.approx(max_speed(Mode.PE, A_a=CYL.A_a, A_b=CYL.A_b, Q_max=KW["Q_max"]), rel=1e-6)
    assert v_hs.max() == pytest.approx(max_speed(Mode.HSRE, A_a=CYL.A_a, A_b=CYL.A_b, Q_max=KW["Q_max"]), rel=1e-6)
    # the speed at the stall force is zero
    assert v_pe[-1] == pytest.approx(0.0, abs=1e-6) and v_hs[-1] == pytest.approx(0.0, abs=1e-6)


def test_lsre_capability_1_4_kN():
    """6.3.4: 'LSRE can push a maximum load of about 1.4 kN' = p_r (A_a - A_b) at 0.7 MPa."""
    f, v = capability_curve(Mode.LSRE, EXT, 40)
    assert f.max() == pytest.approx(1.4e3, rel=0.05)
    assert v[f < 0].min() > 0.0  # overrunning loads: LSRE moves without pump flow


@settings(max_examples=30)
@given(m=st.sampled_from([Mode.PE, Mode.HSRE, Mode.PR]), Fx=st.floats(0.0, 0.99))
def test_capability_point_matches_closed_form(m, Fx):
    """Valve-limited branch = K_eq sqrt(P_eq)/A_b (eq. 6.21, 6.28); flow-limited branch =
    Q_max / (pump-fed area) (eq. 6.25, 6.31)."""
    Fs = max_force(m, A_a=CYL.A_a, A_b=CYL.A_b, p_s=KW["p_s"], p_r=KW["p_r"])
    F = Fx * Fs
    v = capability_point(m, F, **KW)
    R = CYL.R
    K = KW["K_max"]
    peq = (Fs - F) / CYL.A_b
    v_valve = k_eq(m, K, K, R) * math.sqrt(peq) / CYL.A_b
    v_flow = max_speed(m, A_a=CYL.A_a, A_b=CYL.A_b, Q_max=KW["Q_max"])
    assert v == pytest.approx(min(v_valve, v_flow), rel=1e-6)


def test_pe_hsre_switch_point_is_the_curve_intersection():
    """The numerical intersection lies on PE's flow limit (v = Q_max/A_a) at the force
    HSRE pushes there; eq. 6.43 as printed gives a load above HSRE's own limit."""
    F, v = pe_hsre_switch_point(EXT, n=120)
    v_pe_max = max_speed(Mode.PE, A_a=CYL.A_a, A_b=CYL.A_b, Q_max=KW["Q_max"])
    assert v == pytest.approx(v_pe_max, rel=1e-6)
    # independent check: HSRE valve-limited speed at this force equals v_pe_max
    R, K = CYL.R, KW["K_max"]
    peq = (R - 1) * KW["p_s"] - F / CYL.A_b
    assert k_eq(Mode.HSRE, K, K, R) * math.sqrt(peq) / CYL.A_b == pytest.approx(v_pe_max, rel=1e-6)
    assert 40e3 < F < max_force(Mode.HSRE, A_a=CYL.A_a, A_b=CYL.A_b, p_s=KW["p_s"], p_r=KW["p_r"])
    printed = pe_hsre_switch_point_printed(R, p_s=KW["p_s"], A_b=CYL.A_b)
    assert printed > max_force(Mode.HSRE, A_a=CYL.A_a, A_b=CYL.A_b, p_s=KW["p_s"], p_r=KW["p_r"])


def test_phsre_cannot_leave_the_pe_hsre_envelope():
    """Physics check of 8.5: regeneration through K_sb needs p_b >= p_s, so then
    F <= p_s (A_a - A_b) and Q_s >= (A_a - A_b) v; without it Q_s >= A_a v.  Hence every
    PHSRE point lies in the union of the PE and HSRE rectangles: the text's claim that
    PHSRE pushes 50.3 kN at 0.7 m/s (beyond both) does not survive the raw equations."""
    F_hs = max_force(Mode.HSRE, A_a=CYL.A_a, A_b=CYL.A_b, p_s=KW["p_s"], p_r=KW["p_r"])
    v_pe = max_speed(Mode.PE, A_a=CYL.A_a, A_b=CYL.A_b, Q_max=KW["Q_max"])
    v_hs = max_speed(Mode.HSRE, A_a=CYL.A_a, A_b=CYL.A_b, Q_max=KW["Q_max"])
    for ratio in (0.0, 0.05, 0.2, 0.5, 0.8, 1.0):
        for F in np.linspace(0.0, 95e3, 25):
            v = capability_point(Mode.PHSRE, float(F), **KW, ratio=ratio)
            assert v <= (v_pe if F > F_hs else v_hs) * (1 + 1e-6)
    assert capability_point(Mode.PHSRE, 50.3e3, **KW, ratio=0.05) < 0.7
    # ratio 0 / 1 are HSRE / PE
    for F in (10e3, 30e3):
        assert capability_point(Mode.PHSRE, F, **KW, ratio=0.0) == pytest.approx(capability_point(Mode.HSRE, F, **KW), rel=1e-6)
        assert capability_point(Mode.PHSRE, F, **KW, ratio=1.0) == pytest.approx(capability_point(Mode.PE, F, **KW), rel=1e-6)


def test_capability_flow_limit_uses_raw_supply_flow():
    """At a flow-limited PHSRE point the raw equations at the reduced pump pressure draw
    exactly Q_max from the supply."""
    from models.modes.cvm import cvm_openings

    ks = cvm_openings(Mode.PHSRE, 0.3, KW["K_max"])
    v = capability_point(Mode.PHSRE, 5e3, **KW, ratio=0.3)
    # find the pump pressure at which the raw solution has this speed and check its flow
    lo, hi = 0.0, KW["p_s"]
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        vm = raw_solve(**ks, F=5e3, A_a=CYL.A_a, A_b=CYL.A_b, p_s=mid, p_r=KW["p_r"])[0]
        lo, hi = (mid, hi) if vm < v else (lo, mid)
    Q_s = raw_solve(**ks, F=5e3, A_a=CYL.A_a, A_b=CYL.A_b, p_s=0.5 * (lo + hi), p_r=KW["p_r"])[3]
    assert hi < KW["p_s"] and Q_s == pytest.approx(KW["Q_max"], rel=1e-5)


def test_r_switch_r_mode_and_schedule():
    R = CYL.R
    assert r_switch(0.8, 0.4) == 2.0 and r_switch(0.5, 0.0) == math.inf
    # gear-ratio reading: r_mode -> A_a / (A_a - A_b) when p_r -> 0
    assert r_mode(20e3, A_a=CYL.A_a, A_b=CYL.A_b, p_r=0.0, P_min=0.4 * MPA) == pytest.approx(R / (R - 1), rel=1e-12)
    rm = r_mode(20e3, A_a=CYL.A_a, A_b=CYL.A_b, p_r=0.7 * MPA, P_min=0.4 * MPA)
    assert 1.0 < rm < R / (R - 1)
    kw = dict(A_a=CYL.A_a, A_b=CYL.A_b, p_r=0.7 * MPA, P_min=0.4 * MPA, p_s_max=25 * MPA)
    assert schedule_pe_hsre(Mode.PE, 0.8, 0.0, 20e3, **kw) is Mode.PE  # at rest: PE
    assert schedule_pe_hsre(Mode.PE, 0.8, 0.39, 20e3, **kw) is Mode.PE
    assert schedule_pe_hsre(Mode.PE, 0.8, 0.8 / rm * 1.1, 20e3, **kw) is Mode.HSRE
    # hysteresis: just below the transition HSRE stays HSRE, PE stays PE
    v_mid = 0.8 / rm * 0.99
    assert schedule_pe_hsre(Mode.HSRE, 0.8, v_mid, 20e3, **kw) is Mode.HSRE
    assert schedule_pe_hsre(Mode.PE, 0.8, v_mid, 20e3, **kw) is Mode.PE
    # a load beyond HSRE's force limit forces PE
    assert schedule_pe_hsre(Mode.HSRE, 0.8, 0.8, 60e3, **kw) is Mode.PE


def test_capability_bad_input():
    with pytest.raises(ParameterError, match="n"):
        capability_curve(Mode.PE, EXT, 1)
    with pytest.raises(ParameterError, match="capability"):
        capability_point(Mode.OFF, 0.0, **KW)
    with pytest.raises(ParameterError, match="ratio"):
        capability_point(Mode.PHSRE, 0.0, **KW, ratio=1.5)
    with pytest.raises(ParameterError, match="p_s"):
        capability_curve(Mode.PE, EXT, 10, p_s=-1.0)


@pytest.mark.slow  # > 1 s: not in `make test-fast`
@pytest.mark.parametrize("machine", ["telehandler_extender", "backhoe_crowd"])
def test_plot_command_writes_pngs(tmp_path, machine):
    out = tmp_path / machine
    rc = plots_main(["--machine", machine, "--out", str(out), "--n", "30"])
    assert rc == 0
    names = ["valve_control_PE", "valve_control_PR", "valve_control_HSRE", "valve_control_LSRE",
             "valve_control_LSRR", "capability_pe_hsre", "capability_pe_lsre", "capability_phsre"]
    for n in names:
        p = out / f"{n}.png"
        assert p.is_file() and p.stat().st_size > 10_000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_command_bad_arguments(tmp_path):
    assert plots_main(["--machine", "no_such_machine", "--out", str(tmp_path)]) == 2
    assert plots_main(["--out", str(tmp_path)]) == 2
    assert plots_main(["--machine", "telehandler_extender", "--out", str(tmp_path), "--speed", "-1"]) == 2
    r = subprocess.run([sys.executable, "-m", "models.modes.plots", "--machine", "nope", "--out", str(tmp_path)],
                       cwd=Path(__file__).resolve().parents[1], capture_output=True, text=True)
    assert r.returncode == 2 and "nope" in r.stderr
