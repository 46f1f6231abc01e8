"""Units conversions and machine files (issue 2, items 2-3)."""
import math
import tomllib

import pytest
from hypothesis import given, strategies as st

from machine_toml import dump_machine_toml as _dump
from models import units
from models.machines import (
    MACHINE_DIR,
    SOURCES,
    ParameterError,
    available,
    load_machine,
    machine_from_dict,
)


# Golden values and where they come from.  "seed X" is a section, table, figure or equation of
# the thesis text (/work/shared/seed/000_056286545e2f68a8.txt, guide: shared/seed/README.md);
# values that are not in the text say how they were obtained.


def test_conductance_conversion_golden():
    # 8000 LPH/sqrt(MPa): seed chapter 8 at fig 8.13/8.14 ("8000 LpH MPa, which is the maximum
    # physical value"; also the axis range of fig 2.8 in 2.4); K = Q / sqrt(dp) (eq 5.12), so at
    # 1 MPa it passes 8000 L/h.
    k = units.k_thesis_to_si(8000.0)
    q = k * math.sqrt(1.0e6)
    assert q == pytest.approx(8000.0 / 3600.0 / 1000.0, rel=1e-12)
    # the same by hand: 1 LPH/sqrt(MPa) = 1e-3/3600 / 1e3 m^3/(s sqrt(Pa))
    assert units.LPH_PER_SQRT_MPA == pytest.approx(2.7777777777e-10, rel=1e-9)


def test_golden_machine_conversions():
    # 5520 L/h: seed 6.3.1 ("The maximum pump flow is 5520 L/h", before eq 6.26); A_a = 3848 mm^2:
    # seed Table 5.1 (extender head area); the quotient is the PE speed limit "0.4 m/s" of seed 6.3
    # ("Remarks on Mode Capability", fig 6.4), which the thesis rounds: 0.3985 m/s is computed here.
    v = units.lph_to_m3s(5520) / units.mm2_to_m2(3848)
    assert v == pytest.approx(0.3985, abs=1e-4)
    assert units.to_si(25, "MPa") == 25e6  # seed 9.2: the crowd's pump "between 3 MPa and 25 MPa"
    # seed 9.2: speed command "0.5 Kph" (km/h); 0.5 / 3.6 = 0.13889 m/s by hand
    assert units.to_si(0.5, "km/h") == pytest.approx(0.13889, rel=1e-4)
    assert units.to_si(1500, "mm/s^2") == pytest.approx(1.5, rel=1e-15) and units.to_si(2, "m/s^2") == 2.0
    # seed 9.2: "40 GPM capacity EHPVs" (extracted as "a40GP M"); the US gallon 3.785411784 L is
    # exact by definition (231 in^3; NIST SP 811), not from the thesis
    assert units.to_si(40, "GPM") == pytest.approx(40 * 3.785411784e-3 / 60)
    assert units.to_si(40, "gpm") == units.to_si(40, "GPM")  # the other common spelling
    # US datasheets give loads in lbf and weights in lb: exact by definition (NIST SP 811)
    assert units.to_si(1000, "lbf") == pytest.approx(4448.2216152605, rel=1e-13)
    assert units.to_si(2000, "lb") == pytest.approx(907.18474, rel=1e-13)


@given(st.floats(min_value=-1e9, max_value=1e9, allow_nan=False))
def test_round_trips(x):
    assert units.pa_to_mpa(units.mpa_to_pa(x)) == pytest.approx(x, rel=1e-12, abs=1e-300)
    assert units.m2_to_mm2(units.mm2_to_m2(x)) == pytest.approx(x, rel=1e-12, abs=1e-300)
    assert units.m3s_to_lph(units.lph_to_m3s(x)) == pytest.approx(x, rel=1e-12, abs=1e-300)
    assert units.k_si_to_thesis(units.k_thesis_to_si(x)) == pytest.approx(x, rel=1e-12, abs=1e-300)
    for u in ("MPa", "mm^2", "L/h", "LPH/sqrt(MPa)", "deg", "mA"):
        assert units.from_si(units.to_si(x, u), u) == pytest.approx(x, rel=1e-12, abs=1e-300)


def test_unknown_unit_is_named():
    with pytest.raises(ValueError, match="furlong"):
        units.to_si(1.0, "furlong")


def test_all_four_machines_load():
    names = available()
    for n in ("backhoe_crowd", "backhoe_bucket", "telehandler_extender", "telehandler_boom"):
        assert n in names
        m = load_machine(n)
        assert m.name == n
        assert m.cylinder.A_a > m.cylinder.A_b > 0


def test_seed_values():
    crowd = load_machine("backhoe_crowd")
    # seed 9.2 (test setup of the chapter 9 crowd): "A a = 7854 mm 2", "A b = 4737 mm 2"
    assert crowd.cylinder.A_a == pytest.approx(7854e-6)
    assert crowd.cylinder.A_b == pytest.approx(4737e-6)
    # 7854 / 4737 = 1.6580; printed as "R =1.6580" in seed 3.2 (fig 3.2 example, again 3.3-3.6)
    assert crowd.R == pytest.approx(1.658, abs=5e-4)
    assert crowd.cylinder.stroke == pytest.approx(0.810)  # seed 9.2: "stroke ... is 810 mm"
    assert crowd.pump.q_max == pytest.approx(8316 / 3.6e6)  # seed 9.2: "maximum pump flow is 8316 lph"
    # seed 9.2: "The pump can supply a pressure between 3 MPa and 25 MPa"
    assert crowd.pump.p_min == pytest.approx(3e6) and crowd.pump.p_max == pytest.approx(25e6)
    ext = load_machine("telehandler_extender")
    # not in the seed as such: Table 5.1 prints the extender's rod area as "9444" mm^2 (> A_a,
    # impossible); A_b = 1924.4 mm^2 (R = 2.0) is reconstructed from seed 6.3's PE 0.4 m/s and
    # HSRE 0.8 m/s at 5520 L/h (Q/A_a and Q/(A_a - A_b)); telehandler_extender.toml says so
    assert ext.R == pytest.approx(2.0, abs=1e-3)
    # seed 5.3, the text right after eq 5.11: "omega n =72.05 rad/sec and damping ratio ... zeta =1.25"
    assert ext.valves.sa.omega_n == pytest.approx(72.05) and ext.valves.sa.zeta == pytest.approx(1.25)
    # seed 3.2 (fig 3.2 example, again 3.3-3.6): "P r =0.7 MPa", the return pressure; the thesis gives
    # no cracking pressure as such (2.4: "through check valve with a small cracking pressure"): the
    # machine files read 0.7 MPa as the back-pressure check's cracking pressure (assumption)
    assert ext.return_line.p_crack == pytest.approx(0.7e6)


def test_every_value_has_a_source():
    for n in available():
        m = load_machine(n)
        with open(MACHINE_DIR / f"{n}.toml", "rb") as fh:
            data = tomllib.load(fh)

        def count(d):
            c = 0
            for v in d.values():
                if isinstance(v, dict):
                    c += 1 if "value" in v else count(v)
            return c

        # one source per entry of the file; values derived from datasheet forms (bore/rod -> areas,
        # Q_nom/dp_nom -> K_max) add theirs, marked derived_from
        assert len([s for s in m.sources.values() if not s.derived_from]) == count(data)
        for key, src in m.sources.items():
            assert src.kind in SOURCES, key
            if src.kind in ("seed", "datasheet", "measured"):
                assert src.ref, key
            else:
                assert src.note, key


def _data(name="backhoe_crowd"):
    with open(MACHINE_DIR / f"{name}.toml", "rb") as fh:
        return tomllib.load(fh)


@pytest.mark.parametrize(
    "section,key,value",
    [
        ("cylinder", "A_a", 0.0),
        ("cylinder", "A_b", -10.0),
        ("cylinder", "stroke", -1.0),
        ("cylinder", "V0_a", 0.0),
        ("fluid", "bulk_modulus", 0.0),
        ("fluid", "bulk_modulus", float("nan")),
        ("pump", "q_max", -5.0),
        ("pump", "tau", 0.0),
    ],
)
def test_bad_values_named(section, key, value):
    d = _data()
    d[section][key]["value"] = value
    with pytest.raises(ParameterError) as exc:
        machine_from_dict(d)
    assert f"{section}.{key}" in str(exc.value)
    assert repr(value) in str(exc.value) or str(value) in str(exc.value)


def test_rod_area_must_be_smaller():
    d = _data()
    d["cylinder"]["A_b"]["value"] = 9444  # the misprint of Table 5.1, for the extender
    with pytest.raises(ParameterError, match="A_b"):
        machine_from_dict(d)


def test_missing_source_rejected():
    d = _data()
    del d["pump"]["tau"]["source"]
    with pytest.raises(ParameterError, match="pump.tau"):
        machine_from_dict(d)
    d = _data()
    d["pump"]["tau"]["note"] = ""
    with pytest.raises(ParameterError, match="pump.tau"):
        machine_from_dict(d)


def test_parameters_frozen():
    m = load_machine("backhoe_crowd")
    with pytest.raises(Exception):
        m.cylinder.A_a = 1.0  # type: ignore[misc]


# ---------------------------------------------------------------- what a machine-file entry must be
def _load_text(tmp_path, mutate):
    import copy

    from models.machines import load_machine

    d = copy.deepcopy(_data())
    mutate(d)
    p = tmp_path / "m.toml"
    p.write_text(_dump(d))
    return load_machine(p)




@pytest.mark.parametrize("mutate, words", [
    # item 7: a value without unit was taken as SI (A_a = 7854 -> 7854 m^2, x = -7.7 m)
    (lambda d: d["cylinder"]["A_a"].pop("unit"), "cylinder.A_a: needs a unit (area"),
    (lambda d: d["cylinder"]["A_a"].update(unit="kg"), "unit 'kg' is not a unit of area"),
    (lambda d: d["fluid"]["air_fraction"].pop("unit"), 'dimensionless values write unit = "1"'),
    # item 8: strings, Booleans, absurd values, unknown keys and sections
    (lambda d: d["cylinder"]["A_a"].update(value="7854"), "value must be a number, got '7854' (a string)"),
    (lambda d: d["load"]["F_ext"].update(value="5000"), "value must be a number, got '5000' (a string)"),
    (lambda d: d["cylinder"]["A_a"].update(value=True), "value must be a number, got True"),
    (lambda d: d["cylinder"]["A_a"].update(value=1e300), "outside the plausible range [1, 1e+06] mm^2"),
    (lambda d: d["fluid"]["bulk_modulus"].update(value=1.4e9), "outside the plausible range"),  # Pa written as MPa
    (lambda d: d["cylinder"].update(bores={"value": 100, "unit": "mm", "source": "assumed", "note": "x"}),
     "cylinder.bores: unknown entry"),
    (lambda d: d.update(beem={"EI": {"value": 1.0, "unit": "N*m^2", "source": "assumed", "note": "x"}}),
     "unknown section [beem]"),
    (lambda d: d["cylinder"]["A_a"].update(colour="red"), "unknown field(s) ['colour']"),
    (lambda d: d["cylinder"]["A_a"].update(source="datasheet", ref=""), "a datasheet value must name"),
])
def test_bad_machine_entries_name_file_entry_and_value(tmp_path, mutate, words):
    from models.machines import ParameterError

    with pytest.raises(ParameterError) as exc:
        _load_text(tmp_path, mutate)
    msg = str(exc.value)
    assert words in msg, msg
    assert "m.toml" in msg  # the file


def test_datasheet_and_measured_sources(tmp_path):
    m = _load_text(tmp_path, lambda d: (d["cylinder"]["A_a"].update(source="datasheet", ref="Bosch CDT3 63/36"),
                                        d["pump"]["q_max"].update(source="measured", ref="test bench 2026-11")))
    assert m.source("cylinder.A_a").kind == "datasheet" and m.source("pump.q_max").ref == "test bench 2026-11"
    # the same values as before: only the provenance changed
    from models.machines import load_machine

    assert m.cylinder == load_machine("backhoe_crowd").cylinder
