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
