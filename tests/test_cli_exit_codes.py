"""One mapping from failure to exit code and message, for every command (cosim/errors.py):
each case of the bad-input probe, with the exit code and the words of its one line."""
from __future__ import annotations

import pytest

from cosim.cli import main


def _run(fmu_dir, tmp_path, *args):
    return main(["run", "crowd_air", "--fmu-dir", str(fmu_dir), "-q", "--no-plots", *map(str, args)])


@pytest.mark.parametrize("args, code, words", [
    (["--stop-time", "0"], 2, "stop_time must be finite and > 0"),
    (["--stop-time", "-1"], 2, "stop_time must be finite and > 0"),
    (["--stop-time", "nan"], 2, "stop_time must be finite and > 0"),
    (["--stop-time", "inf"], 2, "stop_time must be finite and > 0"),
    (["--step", "0"], 2, "step_size must be finite and > 0"),
    (["--controller", "ch9_2", "--param", "switch_load=abc"], 2, "'abc' is not a valid Real value"),
    (["--param", "nosuch=3"], 2, "has no variable 'nosuch'; its parameters: keq_margin, machine, sample_time"),
    (["--param", "oops"], 2, "--param must be name=value"),
    (["--controller", "no_such_kind"], 2, "controller must be a kind"),
    (["--controller", "/tmp/imhyd_no_such_vendor.fmu"], 3, "not found"),
    (["--scheme", "runge"], 2, "invalid choice"),
    # a value the FMU itself refuses at fmi2ExitInitializationMode (log category logParameterError)
    (["--param", "sample_time=-1"], 2, "bad parameter: controller: refused its parameters"),
    (["--machine", "no_such_machine"], 2, "no_such_machine"),
])
def test_run_bad_input(fmu_dir, tmp_path, capsys, args, code, words):
    out = tmp_path / "o"
    short = [] if "--stop-time" in args else ["--stop-time", "0.1"]
    rc = _run(fmu_dir, tmp_path, *args, *short, "--out", out)
    err = capsys.readouterr().err
    assert rc == code, err
    assert words in err, err
    assert "Traceback" not in err and "build_fmu" not in err
    assert not out.exists()


def test_machine_refused_by_the_fmus_is_bad_input(fmu_dir, tmp_path, capsys):
    """A flexible-load machine file without control.load_bandwidth passes the scenario's checks (a
    pcls run on it is valid) but the load-estimating controller FMU refuses it at
    fmi2ExitInitializationMode: bad input (exit 2, the parameter named), not an unusable run (4)."""
    from models.machines import MACHINE_DIR

    text = (MACHINE_DIR / "telehandler_boom.toml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("load_bandwidth")]
    assert len(lines) == len(text.splitlines()) - 1
    m = tmp_path / "boom_nobw.toml"
    m.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o"
    rc = main(["run", "boom_switch", "--fmu-dir", str(fmu_dir), "-q", "--no-plots", "--machine", str(m),
               "--stop-time", "0.1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "control.load_bandwidth must be stated for a flexible load" in err and "bad parameter" in err, err
    assert not out.exists()


def test_the_gate_reports_a_refused_parameter_as_bad_input():
    from cosim.errors import FMIError, ParameterRefused
    from cosim.gate.isolate import _kind_of

    assert _kind_of(ParameterRefused("controller: refused its parameters")) == "input"
    assert _kind_of(FMIError("controller: fmi2DoStep returned Error")) == "failed"


def test_only_a_refused_parameter_is_bad_input():
    """FmuSlave.exit_initialization: an error logged in the category logParameterError is
    ParameterRefused (exit 2); any other error at the same call stays an FMIError (exit 4)."""
    from cosim.errors import FMIError, ParameterRefused, exit_code_of
    from cosim.execution import PARAMETER_CATEGORY, FmuSlave, LogLine, LogStore

    def slave(category):
        sl = FmuSlave.__new__(FmuSlave)
        sl.name, sl.log, sl._c = "ctrl", LogStore([LogLine("[OK] earlier")]), None
        sl.log.appended = 1

        def exit_init(_c):
            line = LogLine("[Error] x must be finite and > 0, got -1.0")
            line.category = category
            sl.log.append(line)
            sl.log.appended += 1
            return 3
        sl.fns = {"fmi2ExitInitializationMode": exit_init}
        return sl

    with pytest.raises(ParameterRefused) as exc:
        slave(PARAMETER_CATEGORY).exit_initialization()
    assert exit_code_of(exc.value) == 2 and "x must be finite and > 0, got -1.0" in str(exc.value)
    assert "earlier" not in str(exc.value)  # only what this call logged
    for other in ("logStatusError", ""):
        with pytest.raises(FMIError) as exc:
            slave(other).exit_initialization()
        assert not isinstance(exc.value, ParameterRefused) and exit_code_of(exc.value) == 4


def test_out_that_cannot_be_written_is_refused_before_the_run(fmu_dir, tmp_path, capsys):
    for bad in ("/proc/imhyd_x", "/sys/imhyd_x"):
        assert _run(fmu_dir, tmp_path, "--stop-time", "0.1", "--out", bad) == 2
        assert "cannot write there" in capsys.readouterr().err


def test_unreadable_fmus_name_the_file(fmu_dir, tmp_path, capsys):
    for name, content in (("empty.fmu", b""), ("junk.fmu", b"not a zip")):
        p = tmp_path / name
        p.write_bytes(content)
        rc = _run(fmu_dir, tmp_path, "--controller", p, "--stop-time", "0.1", "--out", tmp_path / "o")
        err = capsys.readouterr().err
        assert rc == 4 and str(p) in err and "not a zip" in err, err  # a vendor controller: unusable


def test_export_and_compare_outputs(fmu_dir, tmp_path, capsys):
    (tmp_path / "d").mkdir()
    assert main(["export-ssp", "crowd_air", str(tmp_path / "d"), "--fmu-dir", str(fmu_dir)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["d"] and not list((tmp_path / "d").iterdir())
    f = tmp_path / "f.txt"
    f.write_text("x")
    assert main(["compare", "crowd_air", "--controller", "ch9_1", "--controller", "pe", "--stop-time", "0.1",
                 "--fmu-dir", str(fmu_dir), "-q", "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err and f.read_text() == "x"
