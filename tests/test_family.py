"""The family test (issue 13 item 3, docs/family.md): the machine generator's properties, the
checks on synthetic signals, and the family run through the FMUs.

The run: IMHYD_FAMILY_N machines (default 50, the CI tier: about 2 minutes on 2 cores) of seed
IMHYD_FAMILY_SEED (default 0) x every shipped controller x two loads.  It prints the table and
fails for every failing (controller, check) that is not in :data:`KNOWN_FAILURES`: the list of
what the shipped controllers, tuned on the four thesis machines, fail today (measured with
``python -m cosim family --n 50 --seed 0``).  Making the controllers derive their tuning from
the machine (issue 13 item 2) must shrink it; the test prints the entries that pass now.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.machines import ParameterError, load_machine
from models.machines.family import (
    RANGES, FamilyMachine, cavitation_speed, generate, generate_one, machine_toml, mode_capability,
    must_cavitate, problems, to_machine, write_machine,
)
from models.modes.core import Mode

seeds = st.integers(0, 2 ** 31 - 1)
indices = st.integers(0, 10_000)


# ----------------------------------------------------------------------------- the generator
@settings(max_examples=30)
@given(seeds, indices)
def test_every_draw_is_in_range_and_plausible(seed, index):
    fm = generate_one(seed, index)
    for k, (lo, hi, _, res) in RANGES.items():
        x = getattr(fm, k)
        assert lo <= x <= hi, (k, x)
        assert abs(x / res - round(x / res)) < 1e-6, (k, x, res)  # rounded to its resolution
    assert 0.0 < fm.rod < fm.bore
    assert problems(fm) == []
    m = to_machine(fm)
    assert m.cylinder.A_a / m.cylinder.A_b == pytest.approx(fm.R, rel=1e-12)
    # valves sized to the pump: K_max = Q_nom / sqrt(dp_nom), Q_nom = margin x the flow the valve passes
    K = fm.valve_margin * fm.q_max / math.sqrt(1e6)
    assert m.valves.sa.K_max == pytest.approx(K, rel=1e-9)
    assert m.valves.at.K_max == pytest.approx(fm.R * K, rel=1e-9)
    assert all(src.kind in ("assumed", "reconstructed", "seed") for src in m.sources.values())


@settings(max_examples=15)
@given(seeds, indices)
def test_reproducible_by_seed_and_index(seed, index):
    assert generate_one(seed, index) == generate_one(seed, index)
    assert generate(3, seed)[2] == generate_one(seed, 2)  # machine i does not depend on n


def test_different_seeds_give_different_machines():
    a, b = generate(5, 1), generate(5, 2)
    assert all(x.bore != y.bore for x, y in zip(a, b))


@settings(max_examples=15)
@given(seeds, indices)
def test_written_file_round_trips_through_the_loader(tmp_path_factory, seed, index):
    fm = generate_one(seed, index)
    path = write_machine(fm, tmp_path_factory.mktemp("fam") / "m.toml")
    m, ref = load_machine(path), to_machine(fm)
    for sec, key in (("cylinder", "A_a"), ("cylinder", "A_b"), ("cylinder", "stroke"), ("pump", "q_max"),
                     ("pump", "p_max"), ("load", "mass"), ("load", "F_ext"), ("return_line", "K_check")):
        assert getattr(getattr(m, sec), key) == pytest.approx(getattr(getattr(ref, sec), key), rel=1e-9), key
    for v, w in zip(m.valves.as_tuple(), ref.valves.as_tuple()):
        assert v.K_max == pytest.approx(w.K_max, rel=1e-9)
    assert machine_toml(fm) == path.read_text()


def test_each_plausibility_rule_rejects():
    base = dict(seed=0, index=0, bore=0.08, R=1.6, stroke=1.0, mass=2000.0, p_max=20e6, q_max=60 / 60000,
                valve_margin=1.2)
    assert problems(FamilyMachine(**base)) == []
    # rule 2: 20 t on a 40 mm bore at 10 MPa (12.6 kN of PE force against 2 M g = 392 kN)
    assert any(p.startswith("rule 2") for p in problems(FamilyMachine(**{**base, "bore": 0.04, "mass": 20000.0,
                                                                          "p_max": 10e6})))
    # rule 3: 100 kg on a 160 mm bore: far above 40 Hz
    assert any(p.startswith("rule 3") for p in problems(FamilyMachine(**{**base, "bore": 0.16, "mass": 100.0})))
    # rule 4: 300 L/min into a 40 mm bore strokes 0.3 m in 0.075 s
    assert any(p.startswith("rule 4") for p in problems(FamilyMachine(**{**base, "bore": 0.04, "stroke": 0.3,
                                                                          "q_max": 300 / 60000, "mass": 200.0})))


def test_bad_seed_and_n_are_refused():
    with pytest.raises(ParameterError, match="seed"):
        generate_one(-1, 0)
    with pytest.raises(ParameterError, match="n must"):
        generate(0)


def test_generated_file_passes_machine_check(tmp_path, capsys):
    from cosim.cli import main

    path = write_machine(generate_one(0, 7), tmp_path / "m7.toml")
    assert main(["machine", "check", str(path)]) == 0
    assert "ok:" in capsys.readouterr().out


# ----------------------------------------------------------------------------- mode limits
def test_capability_and_cavitation_speed_golden():
    """Hand-computed for machine (0, 0): PE at F = 0 is flow limited, q/A_a (eq. 4.66); LSRE's
    inlet is the return node through K_at fully open, K_at sqrt(p_crack)/A_a (p_a = 0 boundary
    of eq. 3.37); PR's pump-fed inlet q/A_b; HSRE's pump flow q/(A_a - A_b) (eq. 4.67)."""
    m = to_machine(generate_one(0, 0))
    A_a, A_b, q = m.cylinder.A_a, m.cylinder.A_b, m.pump.q_max
    K = min(v.K_max for v in m.valves.as_tuple())
    assert mode_capability(m, Mode.PE, 1, 0.0) == pytest.approx(q / A_a, rel=1e-6)
    assert mode_capability(m, Mode.PE, -1, 0.0) == 0.0  # PE does not retract
    assert mode_capability(m, Mode.OFF, 1, 0.0) == 0.0
    assert cavitation_speed(m, Mode.LSRE, 1) == pytest.approx(min(K * math.sqrt(0.7e6) / A_a, math.inf))
    assert cavitation_speed(m, Mode.PR, -1) == pytest.approx(min(K * math.sqrt(m.pump.p_max) / A_b, q / A_b))
    assert cavitation_speed(m, Mode.HSRE, 1) == pytest.approx(min(K * math.sqrt(m.pump.p_max) / A_a, q / (A_a - A_b)))
    # a CVM: the better of the two modes it spans
    assert cavitation_speed(m, Mode.PLSRE, 1) == max(cavitation_speed(m, Mode.PE, 1), cavitation_speed(m, Mode.LSRE, 1))
    assert cavitation_speed(m, Mode.PE, -1) == math.inf
    v = cavitation_speed(m, Mode.PE, 1)
    assert must_cavitate(m, Mode.PE, 1, 1.01 * v, -1e3)
    assert not must_cavitate(m, Mode.PE, 1, 0.99 * v, -1e3)
    assert not must_cavitate(m, Mode.PE, 1, 10 * v, +1e3)  # a resisting load keeps the inlet filled


# ----------------------------------------------------------------------------- checks on synthetic signals
from cosim.family import AC_MAX, OVERSHOOT_MAX, STEADY_TOL, ac_power_ratio, cavitation_outside, overshoot, steady_error  # noqa: E402


def test_spectral_check_fails_an_oscillation_and_passes_a_clean_signal():
    t = np.arange(0.0, 0.35, 0.002)
    rng = np.random.default_rng(1)
    clean = 0.2 * (1.0 + 0.005 * rng.standard_normal(len(t)))  # 0.5 % noise
    osc = 0.2 * (1.0 + 0.1 * np.sin(2 * np.pi * 11.0 * t))  # 10 % at 11 Hz: AC power 0.5 % of the mean square
    r_clean, _ = ac_power_ratio(clean, 0.2)
    r_osc, f = ac_power_ratio(osc, 0.2)
    assert r_clean <= AC_MAX < r_osc
    assert f / 0.002 == pytest.approx(11.0, abs=1 / 0.35)  # the dominant bin
    # Parseval: the spectral ratio is the variance over the mean square
    assert r_osc == pytest.approx(np.var(osc) / np.mean(osc ** 2), rel=1e-9)
    # a piston that hardly moves: its noise is measured against the expected speed
    assert ac_power_ratio(1e-4 * rng.standard_normal(200), 0.2)[0] < 1e-6


def test_overshoot_check_on_second_order_steps():
    """Unit step of a second-order system: overshoot exp(-pi zeta / sqrt(1 - zeta^2))."""
    wn, t = 30.0, np.arange(0.0, 1.0, 0.001)

    def step(z):
        wd = wn * math.sqrt(1 - z * z)
        return 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))

    assert overshoot(step(0.3), 1.0) == pytest.approx(math.exp(-math.pi * 0.3 / math.sqrt(1 - 0.09)), rel=1e-3)
    assert overshoot(step(0.3), 1.0) > OVERSHOOT_MAX  # 37 %
    assert overshoot(step(0.8), 1.0) <= OVERSHOOT_MAX  # 1.5 %
    assert steady_error(step(0.8)[-300:], 1.0) < STEADY_TOL
    assert steady_error(0.9 * step(0.8)[-300:], 1.0) > STEADY_TOL


def test_cavitation_outside_counts_only_unpermitted_steps():
    t = np.arange(0.0, 0.1, 0.01)  # 10 samples
    flag = np.array([0, 1, 1, 0, 0, 1, 1, 1, 0, 0])
    permitted = np.array([0, 0, 0, 0, 0, 1, 1, 1, 0, 0], bool)
    assert cavitation_outside(t, flag, permitted) == pytest.approx(0.02)
    assert cavitation_outside(t, flag, np.ones(10, bool)) == 0.0
    # an episode that reaches a permitted sample stays permitted until the flag clears (the void
    # collapses later); its part before the permitted sample, and a later episode, count
    flag = np.array([1, 1, 1, 1, 0, 0, 1, 1, 0, 0])
    permitted = np.array([0, 1, 0, 0, 0, 0, 0, 0, 0, 0], bool)
    assert cavitation_outside(t, flag, permitted) == pytest.approx(0.03)


# ----------------------------------------------------------------------------- the family run
ALL = ("steady", "overshoot", "oscillation", "cavitation")
#: (controller, check) failing on some machine of seed 0, n = 50, today (docs/family.md has the
#: table); issue 13 item 2 (docs/tuning.md) shrank the pass-rate gap, not yet the set of checks.
KNOWN_FAILURES = {
    "pe": ALL, "discrete_rt": ALL, "position_switch": ALL,
    "load_switch": ALL, "ch9_3": ALL,
    "plsre": ALL,
    "phsre": ("steady", "oscillation", "cavitation"), "plsrr": ALL, "pcls": ALL,
}
#: pass-rate floor per controller (seed 0, n = 50): today's rate (docs/family.md) less 5 points
MIN_PASS = {
    "pe": 0.88, "discrete_rt": 0.72, "position_switch": 0.86, "load_switch": 0.82,
    "ch9_3": 0.82, "plsre": 0.80, "phsre": 0.89, "plsrr": 0.86, "pcls": 0.59,
}


def test_family_run_through_the_fmus(fmu_dir, tmp_path, capsys):
    from cosim.family import CHECKS, run_family, write_family

    n = int(os.environ.get("IMHYD_FAMILY_N", "50"))
    seed = int(os.environ.get("IMHYD_FAMILY_SEED", "0"))
    fam = run_family(n, seed, workers=2, out=tmp_path, fmu_dir=fmu_dir)
    write_family(fam, tmp_path)
    rates = fam.rates()
    unexpected, now_passing = [], []
    for c, r in rates.items():
        for k in CHECKS:
            known = k in KNOWN_FAILURES.get(c, ())
            if r["failures"][k] and not known:
                bad = [x for x in fam.cases if x["controller"] == c and k in x["checks"]
                       and not x["checks"][k]["passed"]]
                unexpected.append(f"{c} {k}: {len(bad)} runs, e.g. {bad[0]['machine']} {bad[0]['load']}: "
                                  f"{bad[0]['checks'][k]['detail']} (rerun: {bad[0].get('rerun')})")
            if known and not r["failures"][k]:
                now_passing.append(f"{c} {k}")
        rate = r["rate"]
        if (n, seed) == (50, 0) and rate < MIN_PASS.get(c, 0.0):
            unexpected.append(f"{c}: pass rate {rate:.0%} below its floor {MIN_PASS[c]:.0%} (MIN_PASS)")
    with capsys.disabled():
        print("\n" + fam.table())
        print("known failures (KNOWN_FAILURES, to be removed by the tuning work): "
              + "; ".join(f"{c}: {', '.join(ks)}" for c, ks in KNOWN_FAILURES.items()))
        if now_passing:
            print("known failures that pass now (remove them from KNOWN_FAILURES): " + ", ".join(now_passing))
    assert len(fam.cases) == n * len(fam.controllers) * 2
    assert (tmp_path / "results.json").is_file() and len(list((tmp_path / "machines").glob("*.toml"))) == n
    for r in fam.failed:  # every failure can be rerun
        assert (tmp_path / "failures" / f"{r['machine']}_{r['controller']}_{r['load']}" / "scenario.toml").is_file()
    assert not unexpected, "\n".join(unexpected)


def test_family_command_and_rerun(fmu_dir, tmp_path, capsys):
    import json

    from cosim.cli import main

    out = tmp_path / "fam"
    rc = main(["family", "--n", "2", "--controller", "pe", "--workers", "2", "--out", str(out),
               "--fmu-dir", str(fmu_dir), "-q"])
    res = json.loads((out / "results.json").read_text())
    failing = [c for c in res["cases"] if not all(ch["passed"] for ch in c["checks"].values())]
    assert rc == (1 if failing else 0)
    text = capsys.readouterr().out
    assert "| pe |" in text
    assert main(["family", "--n", "0", "--out", str(tmp_path / "x")]) == 2
    if failing:  # the printed command reruns the case from its folder
        case = failing[0]
        cmd = case["rerun"].split()
        assert cmd[:4] == ["python", "-m", "cosim", "run"]
        assert main(cmd[3:-2] + ["--out", str(tmp_path / "rerun"), "--fmu-dir", str(fmu_dir), "--no-plots",
                                 "-q"]) == 0


#: (controller, load) runs of the 63 mm machine that fail the family checks today (docs/tuning.md)
M63_KNOWN = {("discrete_rt", "opposing")}


def test_the_63mm_datasheet_machine(fmu_dir, capsys):
    """Issue 13's done-when: the 63 mm / 36 mm / 500 mm, 20 MPa / 40 L/min machine written from its
    datasheet numbers, through the FMUs with every shipped controller, the family's duty cycle
    and checks, both loads.  Every run not in M63_KNOWN passes; a listed run that passes is
    printed (remove it)."""
    from cosim.family import duty_cycle, evaluate, run_cycle, scenario_for
    from cosim.scenarios import SHIPPED_CONTROLLERS
    from models.machines import MACHINE_DIR

    mfile = str(MACHINE_DIR / "datasheet_63mm.toml")
    m = load_machine(mfile)
    bad, fixed = [], []
    for kind in SHIPPED_CONTROLLERS:
        for load in ("opposing", "assisting"):
            cyc = duty_cycle(m, load)
            sc = scenario_for(mfile, cyc, f"m63_{load}")
            r = run_cycle(sc, kind, fmu_dir)
            failed = {k: c["detail"] for k, c in evaluate(m, cyc, r.result.time, r.result.data).items()
                      if not c["passed"]}
            if failed and (kind, load) not in M63_KNOWN:
                bad.append(f"{kind} {load}: {failed}")
            if not failed and (kind, load) in M63_KNOWN:
                fixed.append(f"{kind} {load}")
    with capsys.disabled():
        if fixed:
            print("\n63 mm machine: runs in M63_KNOWN that pass now: " + ", ".join(fixed))
    assert not bad, "\n".join(bad)


def test_accumulated_energy_balance_names_what_is_missing():
    from models.machines.family import ACCUMULATORS, accumulated_energy_balance

    acc = {k: np.array([0.0, 1.0]) for k in ACCUMULATORS}
    acc["E_pump"] = np.array([0.0, 8.0])  # eight terms of 1 J each
    eb = accumulated_energy_balance(**acc)
    assert eb["residual"] == 0.0 and eb["scale"] == 8.0
    acc["E_pump"] = np.array([0.0, 9.0])
    assert accumulated_energy_balance(**acc)["rel_residual"] == pytest.approx(1.0 / 9.0)
    del acc["W_hyd"]
    with pytest.raises(ParameterError, match="missing \\['W_hyd'\\]"):
        accumulated_energy_balance(**acc)


def test_the_actuator_fmu_publishes_a_closing_energy_balance(fmu_dir):
    """Through the FMUs (crowd_air, 3 s): the Actuator's published accumulators close its balance to
    rounding, and the balance reconstructed independently from its pressures and flows
    (published_energy_balance: no makeup or relief flows in this run) agrees within the family's
    0.5 %, with the same back-pressure check loss within 1 %."""
    from cosim.family import record_extra
    from cosim.runs import run
    from cosim.scenarios import SCENARIOS, default_record
    from models.machines.family import ACCUMULATORS, accumulated_energy_balance, published_energy_balance

    sc = SCENARIOS["crowd_air"]
    r = run(sc, controller="pe", progress=False, fmu_dir=fmu_dir, stop_time=3.0,
            record=default_record(sc) + record_extra())
    d, t = r.result.data, r.result.time
    acc = accumulated_energy_balance(**{k: d[f"actuator.{k}"] for k in ACCUMULATORS})
    assert acc["E_pump"] > 1e3 and abs(acc["rel_residual"]) < 1e-9
    rec = published_energy_balance(load_machine(sc.machine), t, p_a=d["actuator.p_a"], p_b=d["actuator.p_b"],
                                   p_s=d["actuator.p_s"], p_r=d["actuator.p_r"], x=d["load.x"], v=d["load.v"],
                                   Q_pump=d["actuator.Q_pump"], Q_s=d["actuator.Q_s"], Q_r=d["actuator.Q_r"],
                                   E_pump=d["actuator.E_pump"], E_throttle=d["actuator.E_throttle"])
    assert abs(rec["rel_residual"]) < 5e-3
    assert rec["E_check"] == pytest.approx(acc["E_check"], rel=1e-2)
    assert rec["W_hyd"] == pytest.approx(acc["W_hyd"], rel=1e-2)
