"""Machine files written from a datasheet (issue 13, item 1): bore/rod, pump flow in L/min or
displacement x speed, valve size as nominal flow at a pressure drop; ``python -m cosim machine
new`` and ``machine check``; the shipped example models/machines/datasheet_63mm.toml."""
import copy
import math
import tomllib

import numpy as np
import pytest

from models import units
from models.machines import (
    MACHINE_DIR, SOURCES, ParameterError, load_machine, machine_from_dict, machine_problems,
)
from models.machines.derived import hydraulic_natural_frequency, summary

from machine_toml import dump_machine_toml as _dump

EXAMPLE = MACHINE_DIR / "datasheet_63mm.toml"


def _data(name="datasheet_63mm"):
    with open(MACHINE_DIR / f"{name}.toml", "rb") as fh:
        return tomllib.load(fh)


def _entry(value, unit, note="test value"):
    return {"value": value, "unit": unit, "source": "assumed", "note": note}




def _write(tmp_path, d, name="m.toml"):
    p = tmp_path / name
    p.write_text(_dump(d))
    return p


def _load_mutated(tmp_path, mutate, name="datasheet_63mm"):
    d = copy.deepcopy(_data(name))
    mutate(d)
    return load_machine(_write(tmp_path, d))


# --------------------------------------------------------------------------- datasheet forms
def test_bore_rod_gives_the_areas_of_the_equivalent_area_file():
    bore_rod = load_machine("datasheet_63mm")
    d = _data()
    for k in ("bore", "rod"):
        del d["cylinder"][k]
    # the same cylinder written in areas, computed by hand in mm^2: pi 63^2/4, pi (63^2 - 36^2)/4
    d["cylinder"]["A_a"] = _entry(math.pi * 63.0 ** 2 / 4.0, "mm^2")
    d["cylinder"]["A_b"] = _entry(math.pi * (63.0 ** 2 - 36.0 ** 2) / 4.0, "mm^2")
    areas = machine_from_dict(d)
    for k in ("A_a", "A_b"):
        assert getattr(bore_rod.cylinder, k) == pytest.approx(getattr(areas.cylinder, k), rel=1e-12, abs=0.0)
    assert bore_rod.cylinder.A_a == pytest.approx(3117.2453105244723e-6, rel=1e-12)  # pi 0.063^2 / 4
    assert bore_rod.cylinder.A_b == pytest.approx(2099.3692907613795e-6, rel=1e-12)  # pi 2673e-6 / 4
    assert bore_rod.R == pytest.approx(3969.0 / 2673.0, rel=1e-12)  # R = bore^2 / (bore^2 - rod^2)
    # everything else is the same machine
    assert bore_rod.cylinder.stroke == areas.cylinder.stroke and bore_rod.pump == areas.pump


def test_pump_flow_in_litres_per_minute_and_as_displacement_times_speed():
    assert units.to_si(40.0, "L/min") == pytest.approx(40e-3 / 60.0, rel=1e-15)  # 6.667e-4 m^3/s
    assert load_machine("datasheet_63mm").pump.q_max == pytest.approx(40e-3 / 60.0, rel=1e-15)
    assert units.to_si(1.0, "rpm") == pytest.approx(2 * math.pi / 60, rel=1e-15)
    # 40 cm^3/rev x 1500 rpm = 60,000 cm^3/min = 60 L/min = 1e-3 m^3/s (by hand)
    d = _data()
    del d["pump"]["q_max"]
    d["pump"]["displacement"] = _entry(40, "cm^3/rev")
    d["pump"]["speed"] = _entry(1500, "rpm")
    m = machine_from_dict(d)
    assert m.pump.q_max == pytest.approx(1e-3, rel=1e-12)
    src = m.source("pump.q_max")
    assert src.kind == "reconstructed" and src.raw == pytest.approx(60.0, rel=1e-12) and src.unit == "L/min"
    assert "pump.displacement = 40 cm^3/rev" in src.note and "pump.speed = 1500 rpm" in src.note
    assert src.derived_from == ("pump.displacement", "pump.speed")
    # with a volumetric efficiency of 0.9: 54 L/min = 9e-4 m^3/s
    d["pump"]["volumetric_efficiency"] = _entry(0.9, "1")
    assert machine_from_dict(d).pump.q_max == pytest.approx(9e-4, rel=1e-12)
    # US units: 2 in^3/rev x 1800 rpm = 3600 in^3/min = 3600 x 16.387064 cm^3/min = 58.99343 L/min
    d = _data()
    del d["pump"]["q_max"]
    d["pump"]["displacement"] = _entry(2, "in^3/rev")
    d["pump"]["speed"] = _entry(1800, "rpm")
    assert machine_from_dict(d).pump.q_max == pytest.approx(3600 * 16.387064e-6 / 60, rel=1e-12)


def test_valve_size_from_nominal_flow_at_a_pressure_drop():
    d = _data()
    for vn, q in (("sa", 60), ("sb", 60), ("at", 90), ("bt", 90)):
        d["valve"]["Q_nom"][vn] = _entry(q, "L/min")
    # 60 L/min = 1e-3 m^3/s at 10 bar = 1e6 Pa: K_max = 1e-3 / 1e3 = 1e-6 m^3/(s sqrt(Pa)) (by hand)
    m = machine_from_dict(d)
    assert m.valves.sa.K_max == pytest.approx(1e-6, rel=1e-12)
    assert m.valves.at.K_max == pytest.approx(1.5e-6, rel=1e-12)
    src = m.source("valve.K_max.sa")
    assert src.kind == "reconstructed" and src.unit == "LPH/sqrt(MPa)" and src.raw == pytest.approx(3600.0)
    assert "valve.Q_nom.sa = 60 L/min" in src.note and "valve.dp_nom = 10 bar" in src.note
    # the example's valves are the crowd's: 8000 L/h at 10 bar is K_max = 8000 LPH/sqrt(MPa)
    crowd, ex = load_machine("backhoe_crowd"), load_machine("datasheet_63mm")
    for a, b in zip(ex.valves.as_tuple(), crowd.valves.as_tuple()):
        assert a.K_max == pytest.approx(b.K_max, rel=1e-12)
        assert (a.omega_n, a.zeta, a.p_laminar, a.map) == (b.omega_n, b.zeta, b.p_laminar, b.map)
    # K_max and Q_nom may be mixed valve by valve
    d = _data()
    del d["valve"]["Q_nom"]["bt"]
    d["valve"]["K_max"] = {"bt": _entry(4000, "LPH/sqrt(MPa)")}
    m = machine_from_dict(d)
    assert m.valves.bt.K_max == pytest.approx(units.k_thesis_to_si(4000))
    assert m.source("valve.K_max.bt").kind == "assumed"


def test_derived_values_are_in_sources_and_sources_are_complete():
    m = load_machine("datasheet_63mm")
    for key in ("cylinder.A_a", "cylinder.A_b", "valve.K_max.sa", "valve.K_max.sb", "valve.K_max.at",
                "valve.K_max.bt"):
        src = m.source(key)
        assert src.kind == "reconstructed" and src.note.startswith("derived from ") and src.derived_from, key
    assert m.source("cylinder.A_b").derived_from == ("cylinder.bore", "cylinder.rod")
    assert m.source("cylinder.bore").kind == "datasheet" and "issue 13" in m.source("cylinder.bore").ref
    # every value the models read has a source, and every entry of the file too
    from dataclasses import fields

    for part in ("cylinder", "fluid", "friction", "end_stop", "pump", "return_line", "load", "control"):
        for f in fields(getattr(m, part)):
            if getattr(getattr(m, part), f.name) is None:  # an optional entry the file leaves out
                assert f"{part}.{f.name}" not in m.sources, (part, f.name)
                continue
            assert f"{part}.{f.name}" in m.sources, (part, f.name)
    for vn in ("sa", "sb", "at", "bt"):
        assert f"valve.K_max.{vn}" in m.sources
    written = [f"{s}.{k}" for s, t in _data().items() if s != "machine"
               for k, v in t.items() if "value" in v]
    written += [f"valve.{sub}.{k}" for sub in ("Q_nom", "map") for k in _data()["valve"][sub]]
    assert set(written) <= set(m.sources)
    for key, src in m.sources.items():
        assert src.kind in SOURCES, key
        assert src.ref if src.kind in ("seed", "datasheet", "measured") else src.note, key
        assert bool(src.derived_from) == (key not in written), key


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize("mutate, words", [
    # both forms of one value: each named with its value
    (lambda d: d["cylinder"].update(A_a=_entry(3117, "mm^2")),
     ["[cylinder] gives both forms", "cylinder.A_a = 3117 mm^2", "cylinder.bore = 63 mm", "cylinder.rod = 36 mm"]),
    (lambda d: d["pump"].update(displacement=_entry(26.7, "cm^3/rev"), speed=_entry(1500, "rpm")),
     ["[pump] gives both forms", "pump.q_max = 40 L/min", "pump.displacement = 26.7 cm^3/rev",
      "pump.speed = 1500 rpm"]),
    (lambda d: d["valve"].update(K_max={"sa": _entry(8000, "LPH/sqrt(MPa)")}),
     ["valve sa gives both forms", "valve.K_max.sa = 8000 LPH/sqrt(MPa)", "valve.Q_nom.sa = 8000 L/h"]),
    # rod >= bore
    (lambda d: d["cylinder"]["rod"].update(value=70),
     ["cylinder.rod must be smaller than cylinder.bore", "cylinder.rod = 70 mm", "cylinder.bore = 63 mm"]),
    (lambda d: d["cylinder"]["rod"].update(value=63),
     ["cylinder.rod must be smaller than cylinder.bore", "cylinder.rod = 63 mm >= cylinder.bore = 63 mm"]),
    # unknown unit: entry, value and unit
    (lambda d: d["cylinder"]["bore"].update(unit="inch", value=2.5),
     ["cylinder.bore: unit 'inch' is an unknown unit", "cylinder.bore = 2.5 inch", "'in'"]),
    (lambda d: d["pump"]["q_max"].update(unit="lpm"), ["pump.q_max: unit 'lpm' is an unknown unit",
                                                       "pump.q_max = 40 lpm", "'L/min'"]),
    (lambda d: d["valve"]["dp_nom"].update(unit="L/min"), ["valve.dp_nom: unit 'L/min' is not a unit of pressure",
                                                           "valve.dp_nom = 10 L/min"]),
    # incomplete datasheet forms
    (lambda d: d["cylinder"].pop("rod"), ["cylinder.bore = 63 mm needs cylinder.rod"]),
    (lambda d: (d["pump"].pop("q_max"), d["pump"].update(speed=_entry(1500, "rpm"))),
     ["pump.speed = 1500 rpm needs pump.displacement"]),
    (lambda d: d["valve"].pop("dp_nom"), ["valve.Q_nom.sa = 8000 L/h needs valve.dp_nom"]),
    (lambda d: (d["valve"].pop("Q_nom"), d["valve"].update(K_max={vn: _entry(8000, "LPH/sqrt(MPa)")
                                                                     for vn in ("sa", "sb", "at", "bt")})),
     ["valve.dp_nom = 10 bar is given but no [valve.Q_nom] uses it"]),
    (lambda d: d["valve"]["Q_nom"].pop("at"), ["[valve.K_max] lacks at", "valve.Q_nom.at"]),
    (lambda d: d["valve"].update(Qnom={"sa": _entry(1, "L/min")}), ["unknown section [valve.Qnom]"]),
    # a derived value outside its plausible range names what it was derived from
    (lambda d: d["valve"]["dp_nom"].update(value=1e-3, unit="bar"), ["valve.dp_nom: 0.001 bar is outside"]),
    (lambda d: (d["valve"]["Q_nom"]["sa"].update(value=0.5, unit="m^3/s"), d["valve"]["dp_nom"].update(value=1e-2)),
     ["valve.K_max.sa = ", "derived from valve.Q_nom.sa = 0.5 m^3/s at valve.dp_nom = 0.01 bar",
      "outside the plausible range"]),
])
def test_errors_name_the_file_the_entry_and_the_value(tmp_path, mutate, words):
    with pytest.raises(ParameterError) as exc:
        _load_mutated(tmp_path, mutate)
    msg = str(exc.value)
    assert "m.toml" in msg, msg
    for w in words:
        assert w in msg, (w, msg)


def test_every_problem_at_once():
    d = _data()
    d["cylinder"]["rod"]["value"] = 70  # rod >= bore (between entries)
    d["cylinder"]["stroke"]["unit"] = "furlong"  # unknown unit (an entry)
    d["pump"]["displacement"] = _entry(26.7, "cm^3/rev")  # both forms of the pump flow ...
    d["pump"]["speed"] = _entry(1500, "rpm")
    d["load"]["mass"]["value"] = "2000"  # a string
    del d["fluid"]["density"]  # missing
    d["valve"]["Q_nom"]["sa"]["source"] = "guess"  # bad provenance: no K_max.sa either, but no second message
    d["beem"] = {"EI": _entry(1.0, "N*m^2")}
    m, problems = machine_problems(d)
    assert m is None
    text = "\n".join(problems)
    for w in ("cylinder.rod = 70 mm >= cylinder.bore", "cylinder.stroke: unit 'furlong'", "[pump] gives both forms",
              "load.mass: value must be a number",
              "[fluid] lacks ['density']", "valve.Q_nom.sa: source must be one of", "unknown section [beem]"):
        assert w in text, (w, text)
    assert len(problems) == 7, problems  # one each, nothing reported twice or as a consequence
    assert machine_problems(_data())[1] == []


# --------------------------------------------------------------------------- the example machine
def test_the_63mm_example_loads_and_its_datasheet_numbers():
    m = load_machine("datasheet_63mm")
    assert m.name == "datasheet_63mm"
    assert m.cylinder.stroke == pytest.approx(0.5) and m.load.F_ext == pytest.approx(20e3)
    assert m.pump.p_max == pytest.approx(20e6) and m.pump.q_max == pytest.approx(40 / 6e4)
    for key in ("cylinder.bore", "cylinder.rod", "cylinder.stroke", "pump.p_max", "pump.q_max", "load.F_ext",
                "valve.dp_nom", "valve.Q_nom.sa"):
        assert m.source(key).kind == "datasheet" and "issue 13 example datasheet" in m.source(key).ref, key
    for key in ("cylinder.V0_a", "friction.C", "end_stop.stiffness", "fluid.bulk_modulus", "load.mass"):
        assert m.source(key).kind == "assumed" and m.source(key).note, key


def _eig_natural_frequency(bore, rod, stroke, V0_a, V0_b, B, M, x):
    """Independent check: the linearised chamber-mass system with closed valves,
    state (x, v, p_a, p_b):  x' = v,  M v' = A_a p_a - A_b p_b,
    p_a' = -B A_a v / V_a,  p_b' = B A_b v / V_b  (eq. 5.16-5.18); omega = the largest |Im| eigenvalue."""
    A_a = math.pi * bore ** 2 / 4
    A_b = math.pi * (bore ** 2 - rod ** 2) / 4
    V_a, V_b = V0_a + A_a * x, V0_b + A_b * (stroke - x)
    J = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, 0.0, A_a / M, -A_b / M],
                  [0.0, -B * A_a / V_a, 0.0, 0.0],
                  [0.0, B * A_b / V_b, 0.0, 0.0]])
    lam = np.linalg.eigvals(J)
    assert np.max(np.abs(lam.real)) < 1e-6 * np.max(np.abs(lam.imag))  # undamped: +-i omega, 0, 0
    return float(np.max(np.abs(lam.imag)))


def test_natural_frequency_matches_the_eigenvalues_of_the_linearised_system():
    m = load_machine("datasheet_63mm")
    # from the file's own numbers, in the file's units, without models.hydraulics
    ref = _eig_natural_frequency(0.063, 0.036, 0.5, 0.15e-3, 0.15e-3, 700e6, 2000.0, 0.25)
    assert hydraulic_natural_frequency(m) == pytest.approx(ref, rel=1e-9)
    assert summary(m).omega_h == pytest.approx(ref, rel=1e-9)
    assert ref == pytest.approx(77.107, abs=1e-3)
    for x in (0.05, 0.4, 0.5):
        assert hydraulic_natural_frequency(m, x) == pytest.approx(
            _eig_natural_frequency(0.063, 0.036, 0.5, 0.15e-3, 0.15e-3, 700e6, 2000.0, x), rel=1e-9)
    with pytest.raises(ParameterError, match="x must be within the stroke"):
        hydraulic_natural_frequency(m, 0.6)


def test_natural_frequency_of_the_crowd_by_hand():
    # backhoe_crowd at mid stroke: V_a = 0.3 L + 7854 mm^2 x 405 mm = 3.48087 L,
    # V_b = 0.3 L + 4737 mm^2 x 405 mm = 2.218485 L; B = 700 MPa, M = 2000 kg
    k = 700e6 * (7854e-6 ** 2 / 3.48087e-3 + 4737e-6 ** 2 / 2.218485e-3)
    assert hydraulic_natural_frequency(load_machine("backhoe_crowd")) == pytest.approx(math.sqrt(k / 2000), rel=1e-9)


def test_capability_of_the_63mm_example():
    m = load_machine("datasheet_63mm")
    s = summary(m)
    c = {x.mode.name: x for x in s.modes}
    A_a, A_b = m.cylinder.A_a, m.cylinder.A_b
    # PE: Q_max/A_a (eq 4.66) and p_s A_a - p_r A_b (6.48); HSRE: Q_max/(A_a - A_b) (4.67), p_s (A_a - A_b) (6.49)
    assert c["PE"].v_flow == pytest.approx(40 / 6e4 / A_a) and c["PE"].F_max == pytest.approx(20e6 * A_a - 0.7e6 * A_b)
    assert c["HSRE"].v_flow == pytest.approx(40 / 6e4 / (A_a - A_b))
    assert c["HSRE"].F_max == pytest.approx(20e6 * (A_a - A_b))
    # 20 kN: PE at its flow limit, HSRE just able to push it (its limit is 20.36 kN)
    assert c["PE"].v_load == pytest.approx(c["PE"].v_flow, rel=1e-6)
    assert 0.0 < c["HSRE"].v_load < c["HSRE"].v_flow
    assert s.warnings == ()


def test_the_63mm_example_runs_the_actuator_in_pe():
    from models.hydraulics import FourValveActuator

    m = load_machine("datasheet_63mm")
    act = FourValveActuator(m, x0=0.05)
    act.reset_hold(0.05, m.load.F_ext)
    i = m.valves.sa.map.i_max
    for _ in range(500):  # 0.5 s at 1 ms, PE: K_sa and K_bt fully open, the pump at its limit
        out = act.step(1e-3, {"i_sa": i, "i_bt": i, "p_s_cmd": m.pump.p_max})
    v_mean = (out["x"] - 0.05) / 0.5
    v_pe = m.pump.q_max / m.cylinder.A_a  # 0.214 m/s, flow limited
    assert out["t"] == pytest.approx(0.5)
    assert 0.7 * v_pe < v_mean < 1.05 * v_pe, v_mean
    assert all(math.isfinite(v) for v in out.values())


# --------------------------------------------------------------------------- the commands
def test_machine_new_writes_a_template_that_loads(tmp_path, capsys):
    from cosim.cli import main

    p = tmp_path / "mine.toml"
    assert main(["machine", "new", str(p)]) == 0
    m = load_machine(p)
    text = p.read_text()
    d = tomllib.loads(text)
    # the datasheet forms, and every entry explained in its note (or ref)
    assert {"bore", "rod"} <= set(d["cylinder"]) and not {"A_a", "A_b"} & set(d["cylinder"])
    assert {"displacement", "speed"} <= set(d["pump"]) and "q_max" not in d["pump"]
    assert "Q_nom" in d["valve"] and "K_max" not in d["valve"] and "dp_nom" in d["valve"]
    for key, src in m.sources.items():
        assert len(src.note or src.ref) > 20, key
    assert m.pump.q_max == pytest.approx(25e-6 * 1800 / 60 * 0.95)  # 25 cm^3/rev x 1800 rpm x 0.95
    assert m.valves.sa.K_max == pytest.approx(1e-6)  # 60 L/min at 10 bar
    # stdout without FILE, the same text
    capsys.readouterr()
    assert main(["machine", "new"]) == 0
    assert capsys.readouterr().out == text
    # an existing file is not replaced without --force
    assert main(["machine", "new", str(p)]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["machine", "new", str(p), "--force"]) == 0
    assert main(["machine", "new", str(tmp_path / "mine.txt")]) == 2
    assert main(["machine", "new", str(tmp_path / "no" / "such" / "dir.toml")]) == 2


def test_machine_check_prints_the_derived_quantities(capsys):
    from cosim.cli import main

    assert main(["machine", "check", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    m = load_machine(EXAMPLE)
    assert f"R = A_a/A_b = {m.R:.4f}" in out and "R = A_a/A_b = 1.4848" in out
    assert f"omega_h = {hydraulic_natural_frequency(m):.4f} rad/s" in out and "omega_h = 77.1074 rad/s" in out
    for w in ("cylinder.A_a = 3117.25 mm^2", "derived from cylinder.bore = 63 mm", "valve.K_max.sa = 8000",
              "PE ", "HSRE", "LSRR", "PE -> HSRE switching point", "11 datasheet", "ok: "):
        assert w in out, (w, out)
    # a shipped machine by name, and the four thesis machines: exit 0
    for name in ("backhoe_crowd", "telehandler_extender", "telehandler_boom", "backhoe_bucket"):
        assert main(["machine", "check", name]) == 0


def test_machine_check_exit_2_lists_every_problem(tmp_path, capsys):
    from cosim.cli import main

    d = copy.deepcopy(_data())
    d["cylinder"]["rod"]["value"] = 70
    d["pump"]["q_max"]["unit"] = "lpm"
    p = _write(tmp_path, d, "bad.toml")
    assert main(["machine", "check", str(p)]) == 2
    err = capsys.readouterr().err
    for w in ("bad.toml", "cylinder.rod = 70 mm >= cylinder.bore = 63 mm", "pump.q_max = 40 lpm", "2 problems"):
        assert w in err, (w, err)
    assert "Traceback" not in err
    assert main(["machine", "check", str(tmp_path / "none.toml")]) == 2
    assert "not found" in capsys.readouterr().err
    (tmp_path / "junk.toml").write_text("[cylinder\n")
    assert main(["machine", "check", str(tmp_path / "junk.toml")]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert main(["machine"]) == 2 and main(["machine", "check"]) == 2


def test_machine_check_load_bandwidth_rule_and_flexible_load(tmp_path, capsys):
    """control.load_bandwidth is optional for a rigid load (the rule, printed as such) and required
    with a [beam] section (exit 2 naming it, no traceback)."""
    from cosim.cli import main
    from models.machines import MACHINE_DIR

    def without(name):
        text = (MACHINE_DIR / f"{name}.toml").read_text()
        p = tmp_path / f"{name}.toml"
        p.write_text("\n".join(line for line in text.splitlines() if not line.startswith("load_bandwidth")) + "\n")
        return p

    assert main(["machine", "check", str(without("backhoe_crowd"))]) == 0
    assert "load_bandwidth 30 rad/s (rule)" in capsys.readouterr().out
    assert main(["machine", "check", str(without("telehandler_boom"))]) == 2
    err = capsys.readouterr().err
    assert "control.load_bandwidth must be stated for a flexible load" in err and "Traceback" not in err


def test_a_machine_file_is_parsed_once_per_name_and_content(tmp_path):
    """load_machine keeps what it parsed by (file name, bytes): the repository's file and an FMU's
    resources copy of it give the same Machine object; an edited file is parsed again."""
    from models.machines import MACHINE_DIR

    a = load_machine("backhoe_crowd")
    copy = tmp_path / "res" / "backhoe_crowd.toml"
    copy.parent.mkdir()
    copy.write_bytes((MACHINE_DIR / "backhoe_crowd.toml").read_bytes())
    assert load_machine(copy) is a and load_machine("backhoe_crowd", search=[copy.parent]) is a
    text = copy.read_text().replace('mass = { value = 2000,', 'mass = { value = 2100,')
    assert text != copy.read_text()
    copy.write_text(text)
    b = load_machine(copy)
    assert b is not a and b.load.mass == 2100.0 and a.load.mass == 2000.0
    assert load_machine(copy) is b  # and kept again
