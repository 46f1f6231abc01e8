"""The controller-comparison gate through the command line (cosim/gate/, `python -m cosim compare`):
exit codes, stored baselines, output folders, reports (junit, HTML in a headless browser)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from cosim.cli import main


def _compare(fmu_dir, *args):
    return main(["compare", "--fmu-dir", str(fmu_dir), "-q", "--no-plots", *map(str, args)])


@pytest.mark.parametrize("flag, value", [("--max-energy-increase", "nan"), ("--max-energy-increase", "-0.1"),
                                         ("--max-stroke-time-increase", "inf"), ("--timeout", "0"),
                                         ("--workers", "0")])
def test_bad_tolerances_are_usage_errors_before_any_run(fmu_dir, tmp_path, flag, value, capsys):
    rc = _compare(fmu_dir, "crowd_air", "--controller", "ch9_1", "--controller", "ch9_4", flag, value,
                  "--out", tmp_path / "o")
    assert rc == 2 and flag in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_stored_baseline_metrics_gate_the_single_controller(fmu_dir, tmp_path):
    # before: one --controller with --baseline-metrics was taken as the baseline itself and never failed
    base = tmp_path / "metrics.json"
    base.write_text(json.dumps({"metrics": {"E_pump_stroke": 8000.0, "stroke_time": 5.9, "fault_samples": 0}}))
    rc = _compare(fmu_dir, "crowd_air", "--controller", "ch9_1", "--baseline-metrics", base, "--out", tmp_path / "g")
    assert rc == 1  # ch9_1 spends 18.7 kJ to the stroke end: a regression against 8 kJ
    rep = json.loads((tmp_path / "g" / "comparison.json").read_text())
    (res,) = rep["results"]
    failed = [r["rule"] for r in res["rules"] if not r["passed"]]
    assert res["candidate"] == "ch9_1" and failed == ["E_pump_stroke +2 %"], failed
    suite = ET.parse(tmp_path / "g" / "junit.xml").getroot().find("testsuite")
    fails = [tc.get("name") for tc in suite.iter("testcase") if tc.find("failure") is not None]
    assert fails == ["E_pump_stroke +2 %"] and suite.get("failures") == "1"
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert _compare(fmu_dir, "crowd_air", "--controller", "ch9_1", "--baseline-metrics", bad,
                    "--out", tmp_path / "h") == 2


def test_save_and_reuse_a_baseline_folder_with_a_trajectory_rule(fmu_dir, tmp_path):
    m = tmp_path / "m.toml"
    m.write_text('[defaults]\nrules = [{metric = "E_pump", max_increase = 0.001}, '
                 '{signal = "load.v", abs_tol = 1e-6, max_outside = 0}]\n'
                 '[[scenario]]\nname = "crowd_air"\nbaseline = "ch9_1"\nstop_time = 0.6\n')
    store = tmp_path / "store"
    rc = _compare(fmu_dir, "--matrix", m, "--controller", "ch9_4", "--save-baseline", store, "--out", tmp_path / "a")
    assert rc == 1  # ch9_4's velocity differs from ch9_1's: outside a 1 um/s funnel
    head = json.loads((store / "baseline.json").read_text())
    assert head["entries"]["crowd_air"]["controller"] == "ch9_1" and (store / "runs" / "crowd_air" / "results.csv").is_file()
    # the same controller against its stored self: every rule passes, trajectory included
    assert _compare(fmu_dir, "--matrix", m, "--controller", "ch9_1", "--baseline-dir", store,
                    "--out", tmp_path / "b") == 0
    rep = json.loads((tmp_path / "b" / "comparison.json").read_text())
    assert [r["passed"] for r in rep["results"][0]["rules"]] == [True, True]


def test_output_folder_rules(fmu_dir, tmp_path, capsys):
    other = tmp_path / "mine"
    other.mkdir()
    (other / "keep").write_text("x")
    args = ["crowd_air", "--controller", "ch9_1", "--controller", "pe", "--stop-time", "0.2"]
    assert _compare(fmu_dir, *args, "--out", other) == 2  # not a result folder: refused before any run
    assert (other / "keep").read_text() == "x" and "not a result folder" in capsys.readouterr().err
    out = tmp_path / "g"
    assert _compare(fmu_dir, *args, "--out", out) == 0
    assert _compare(fmu_dir, *args, "--out", out) == 0  # our own earlier result: replaced, said so
    assert "replaced" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g", "mine"]  # no hidden leftovers


def test_report_html_in_a_headless_browser(fmu_dir, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if chromium is None:
        if os.environ.get("IMHYD_REQUIRE_BROWSER"):  # .ci/run installs it
            pytest.fail("a headless browser is required here (IMHYD_REQUIRE_BROWSER=1) but chromium is missing")
        pytest.skip("no headless browser (Debian: apt-get install chromium)")
    out = tmp_path / "g"
    rc = main(["compare", "--fmu-dir", str(fmu_dir), "-q", "crowd_air", "--controller", "ch9_1", "--controller",
               "ch9_4", "--stop-time", "1.0", "--out", str(out)])
    assert rc == 0
    page = out / "report.html"
    text = page.read_text()
    assert "http://" not in text and "https://" not in text and "<link" not in text  # self-contained
    shot = tmp_path / "shot.png"
    base = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--allow-file-access-from-files",
            "--virtual-time-budget=5000", "--window-size=1200,2000"]
    dom = subprocess.run(base + ["--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    html = dom.stdout
    assert 'id="verdict"' in html and 'id="overview"' in html and 'class="rules"' in html
    total = int(html.split('data-images-total="')[1].split('"')[0])
    loaded = int(html.split('data-images-loaded="')[1].split('"')[0])
    assert total >= 1 and loaded == total  # every plot decoded
    r = subprocess.run(base + [f"--screenshot={shot}", page.as_uri()], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and shot.stat().st_size > 20_000, r.stderr[-2000:]
