"""The gate runs each candidate in its own process: a crash, a hang or an FMI error ends that run
only, with its data up to the last completed step; the others and the verdict go on; no
temporary folder survives.  The crashing and hanging controllers are C FMUs built here
(tests/cfmu); they are only ever loaded by the gate's child processes."""
from __future__ import annotations

import json
import os
import tempfile

import numpy as np
import pytest

from cfmu import build_c_controller
from cosim.cli import main
from cosim.results import read_csv


@pytest.fixture(scope="module")
def cfmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("cfmu")
    return {v: build_c_controller(d, v, at=0.3) for v in ("ok", "segfault", "hang")}


def test_crash_and_hang_end_their_runs_only(fmu_dir, cfmus, tmp_path, monkeypatch, capsys):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    out = tmp_path / "gate"
    rc = main(["compare", "crowd_air", "--fmu-dir", str(fmu_dir), "-q", "--no-plots", "--stop-time", "1.0",
               "--timeout", "15", "--controller", "ch9_1", "--controller", str(cfmus["segfault"]),
               "--controller", str(cfmus["hang"]), "--controller", str(cfmus["ok"]), "--out", str(out)])
    assert rc == 4  # a candidate is unusable
    rep = json.loads((out / "comparison.json").read_text())
    by = {r["candidate"]: r for r in rep["results"]}
    seg, hang, ok = (by[str(cfmus[v])] for v in ("segfault", "hang", "ok"))
    assert seg["status"] == "crashed" and "crashed with SIGSEGV at t = 0.3 s" in seg["reason"]
    assert hang["status"] == "timeout" and "no answer for 15 s" in hang["reason"]
    assert ok["status"] == "ok" and ok["usable"] and len(ok["rules"]) >= 8  # judged despite the others
    # the data up to the last completed communication step are kept for the failed runs
    for r in (seg, hang):
        t, data = read_csv(out / r["run_folder"] / "results.csv")
        assert t[-1] == pytest.approx(0.3) and np.all(np.isfinite(data["load.x"]))
        meta = json.loads((out / r["run_folder"] / "metrics.json").read_text())
        assert meta["status"] == r["status"] and meta["message"]
    # junit: one error per unusable run
    junit = (out / "junit.xml").read_text()
    assert junit.count("<error") == 2 and "SIGSEGV" in junit
    assert "UNUSABLE" in (out / "summary.md").read_text()
    # nothing left behind: no scratch folder in the report, no extracted FMUs in the temp dir
    assert not (out / ".work").exists()
    assert os.listdir(tmp) == []
    assert not any(p.name.startswith(".gate") for p in tmp_path.iterdir())


def test_an_fmi_error_is_reported_with_its_log(fmu_dir, tmp_path):
    # a controller parameter the FMU refuses (our PE controller, bad sample_time): fmi2Error
    out = tmp_path / "g"
    rc = main(["compare", "crowd_air", "--fmu-dir", str(fmu_dir), "-q", "--no-plots", "--stop-time", "0.2",
               "--controller", "ch9_1", "--controller", str(fmu_dir / "ControllerPE.fmu"),
               "--param", "sample_time=-1", "--out", str(out)])
    assert rc == 4
    (res,) = json.loads((out / "comparison.json").read_text())["results"]
    assert res["status"] in ("failed", "input") and "sample_time" in res["reason"], res["reason"]


def test_check_controller_survives_a_crashing_candidate(cfmus, fmu_dir, tmp_path, capsys):
    seg = build_c_controller(tmp_path, "segfault", at=0.0)
    rc = main(["check-controller", str(seg), "--fmu-dir", str(fmu_dir)])
    out = capsys.readouterr().out
    assert rc == 4 and "crashed with SIGSEGV" in out, out
    assert main(["check-controller", str(cfmus["ok"]), "--fmu-dir", str(fmu_dir)]) == 0
