"""Scenarios as data (cosim/scenario_files/*.toml, a user's own .toml) and their variations."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import InputError
from cosim.scenarios import SCENARIO_DIR, SCENARIOS, load_scenario, scenario


def test_shipped_scenarios_are_the_files():
    assert sorted(SCENARIOS) == sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
    b = SCENARIOS["boom_switch"]
    assert b.controller_params["switch_fraction"] == 0.400 / 0.845  # exactly, as the Python literal was
    assert b.load == "beam" and b.load_params == {"x0": 0.1, "hold": True} and b.actuator_params == {"x0": 0.1}
    assert SCENARIOS["crowd_dig"].pump_hold == 24.5e6 and SCENARIOS["crowd_air"].pump_hold is None


def test_a_users_scenario_file_runs_like_the_shipped_one(tmp_path, fmu_dir):
    from cosim.runs import run

    text = (SCENARIO_DIR / "crowd_air.toml").read_text().replace('name = "crowd_air"', 'name = "mine"')
    (tmp_path / "mine.toml").write_text(text)
    a = run(str(tmp_path / "mine.toml"), stop_time=0.3, progress=False,
            fmu_dir=fmu_dir)
    b = run("crowd_air", stop_time=0.3, progress=False, fmu_dir=fmu_dir)
    assert a.system.name == "mine"
    assert np.array_equal(a.result["load.x"], b.result["load.x"])
    # a varied table reaches the duty cycle; a varied machine reaches every component
    c = run("crowd_air", stop_time=0.3, progress=False, fmu_dir=fmu_dir, table="0 0 0; 0.1 0.05 0; 9 0.05 0",
            machine="backhoe_bucket")
    assert c.system.component("duty").parameters["table"].startswith("0 0 0; 0.1 0.05")
    assert {c.system.component(n).parameters["machine"] for n in ("controller", "actuator", "load")} == \
        {"backhoe_bucket"}


@pytest.mark.parametrize("text, msg", [
    ('machine = "backhoe_crowd"\nload = "rigid"\ntable = "0 0 0"\nstop_time = 1\ncolour = 1', "unknown key"),
    ('machine = "backhoe_crowd"\nload = "rigid"\nstop_time = 1', "missing key 'table'"),
    ('machine = "backhoe_crowd"\nload = "spring"\ntable = "0 0 0"\nstop_time = 1', "rigid' or 'beam"),
    ('machine = "backhoe_crowd"\nload = "rigid"\ntable = "0 0 0"\nstop_time = -1', "stop_time must be"),
    ('machine = "backhoe_crowd"\nload = "rigid"\ntable = "0 0 0"\nstop_time = "7"', "stop_time must be"),
    ('machine = 3\nload = "rigid"\ntable = "0 0 0"\nstop_time = 1', "machine must be a string"),
    ('machine = "backhoe_crowd"\nload = "rigid"\ntable = "0 0 0"\nstop_time = 1\nload_params = 3', "must be a table"),
    ("machine = [", "not valid TOML"),
])
def test_bad_scenario_files_name_file_and_key(tmp_path, text, msg):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=msg) as exc:
        load_scenario(p)
    assert "bad.toml" in str(exc.value)
    with pytest.raises(InputError, match="unknown scenario 'nope'"):
        scenario("nope")


def test_machine_on_the_command_line(tmp_path, fmu_dir, capsys):
    args = ["run", "crowd_air", "--fmu-dir", str(fmu_dir), "-q", "--no-plots", "--stop-time", "0.1"]
    assert main(args + ["--machine", "/etc/passwd", "--out", str(tmp_path / "a")]) == 2
    assert "is not a machine file" in capsys.readouterr().err  # the file exists: say what is wrong with it
    assert main(args + ["--machine", "no_such", "--out", str(tmp_path / "a")]) == 2
    assert "not found" in capsys.readouterr().err
    # --param machine=... goes to every component (never a controller on another machine than the plant)
    assert main(args + ["--param", "machine=telehandler_extender", "--out", str(tmp_path / "b")]) == 0
    assert "applies to every component" in capsys.readouterr().err
    ssd = (tmp_path / "b" / "SystemStructure.ssd").read_text()
    assert ssd.count("telehandler_extender") == 3 and "backhoe_crowd" not in ssd
