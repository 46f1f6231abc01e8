"""Every shipped scenario is consistent with the FMUs it names, and runs."""
import pytest
from fmpy import read_model_description

from cosim.master import simulate
from cosim.scenarios import CONTROLLER_FMUS, SCENARIOS, build_system, default_record


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_scenario_parameters_and_connections_exist(name, fmu_dir):
    sc = SCENARIOS[name]
    system = build_system(sc, fmu_dir=fmu_dir)
    variables = {}
    for c in system.components:
        md = read_model_description(str(c.fmu))
        variables[c.name] = {v.name: v for v in md.modelVariables}
        for p in c.parameters:
            assert p in variables[c.name], f"{name}: {c.name} ({c.fmu.name}) has no parameter {p!r}"
    for con in system.connections:
        src = variables[con.src_component].get(con.src_variable)
        dst = variables[con.dst_component].get(con.dst_variable)
        assert src is not None and src.causality == "output", con.src
        assert dst is not None and dst.causality == "input", con.dst
    for rec in default_record(sc):
        inst, var = rec.split(".", 1)
        assert var in variables[inst], rec


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_scenario_runs_briefly(name, fmu_dir):
    sc = SCENARIOS[name]
    res = simulate(build_system(sc, fmu_dir=fmu_dir), default_record(sc), stop_time=0.3, progress=False)
    assert len(res.time) == 301
    assert res.data["controller.fault"].max() == 0


def test_every_controller_kind_has_an_fmu(built_fmus):
    for kind, stem in CONTROLLER_FMUS.items():
        assert stem in built_fmus, f"controller kind {kind!r}: no FMU {stem}"
