"""Reports of a gate: for a person (report.html, summary.md) and for a CI system (junit.xml,
comparison.json), plus each run's own result folder under runs/.

report.html is self-contained: CSS inline, plots as inline PNG (data: URIs),
no external reference, so that a CI artifact opens anywhere.
"""
from __future__ import annotations

import base64
import html
import io
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from cosim.gate.compare import Gate, Judged, _label
from cosim.gate.isolate import RunOutcome
from cosim.metrics import unit_of
from cosim.results import FORMAT_VERSION, _jsonable, project_version, sha256_of, write_csv_columns

#: signals overlaid per scenario (what is plotted when present), with scale and unit
PLOT_SIGNALS = (
    ("load.v", 1e3, "piston velocity [mm/s]"),
    ("actuator.p_a", 1e-6, "head pressure p_a [MPa]"),
    ("actuator.p_b", 1e-6, "rod pressure p_b [MPa]"),
    ("actuator.P_pump", 1e-3, "pump power [kW]"),
    ("actuator.E_pump", 1e-3, "pump energy [kJ]"),
    ("controller.mode", 1.0, "mode"),
)


def _fmt(v, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, float):
        s = f"{v:.5g}"
    else:
        s = str(v)
    return f"{s} {unit}".strip()


def _controller_provenance(controller, fmu_dir) -> dict | None:
    """{"kind" or "path", "sha256"} of a run's controller FMU (None for none)."""
    if controller is None:
        return None
    from cosim.scenarios import CONTROLLER_FMUS, controller_fmu
    from cosim.execution import DEFAULT_FMU_DIR

    if controller in CONTROLLER_FMUS:
        path = controller_fmu(controller, fmu_dir or DEFAULT_FMU_DIR)
        return {"kind": controller, "path": str(path), "sha256": sha256_of(path)}
    return {"path": str(controller), "sha256": sha256_of(controller)}


def write_run_folder(folder: Path, run, *, plots: bool = True) -> Path:
    """results.csv (possibly partial), metrics.json with the run's status, overview.png."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if run.time is not None and len(run.time):
        write_csv_columns(folder / "results.csv", run.time, run.data)
    meta = {"format_version": FORMAT_VERSION, "label": run.spec.label, "source": run.spec.source,
            "controller": run.spec.controller, "status": run.status, "message": run.message,
            "wall_time_s": run.wall_time, "stop_time": float(run.time[-1]) if run.time is not None and len(run.time)
            else None, "note": run.note, "notes": run.notes, "metrics": run.metrics,
            "units": {k: unit_of(k) for k in (run.metrics or {})},
            # what was compared: the controller FMU file by its hash (a kind: the shipped one), the project
            "provenance": {"controller": _controller_provenance(run.spec.controller, run.spec.fmu_dir),
                           "project": project_version()}}
    (folder / "metrics.json").write_text(json.dumps(_jsonable(meta), indent=2, sort_keys=True, default=str) + "\n")
    if plots and run.time is not None and len(run.time) > 1:
        from cosim.plots import plot_run
        from cosim.results import RunResult
        from cosim.system import System

        plot_run(folder, RunResult(System(run.spec.label.split(" ")[0] or "run", (), ()), run.time, run.data),
                 f"{run.spec.label} ({run.status})")
    return folder


def _overlay_png(entry_name: str, base, runs: list[Judged]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sigs = [s for s in PLOT_SIGNALS
            if (base.data is not None and s[0] in base.data) or any(s[0] in j.run.data for j in runs)]
    if not sigs:
        return ""
    fig, axes = plt.subplots(len(sigs), 1, figsize=(9, 1.9 * len(sigs) + 0.8), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (key, scale, label) in zip(axes, sigs):
        if base.data is not None and key in base.data and base.time is not None:
            ax.plot(base.time, np.asarray(base.data[key]) * scale, color="k", lw=1.6,
                    label=base.spec.label.split(" / ", 1)[-1],
                    drawstyle="steps-post" if key.endswith("mode") else "default")
        for j in runs:
            if key in j.run.data and j.run.time is not None:
                ax.plot(j.run.time, np.asarray(j.run.data[key]) * scale, lw=1.0,
                        label=f"{_label(j.candidate)}" + ("" if j.run.ok else f" ({j.run.status})"),
                        drawstyle="steps-post" if key.endswith("mode") else "default")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{entry_name}: candidate(s) against the baseline", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em;color:#222;max-width:1100px}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:0.5em 0 1em 0;font-size:0.9em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}th{background:#f3f3f3}
td.num{text-align:right;font-variant-numeric:tabular-nums}
.pass{color:#11691f;font-weight:600}.fail{color:#b00020;font-weight:600}.unusable{color:#8a4b00;font-weight:600}
.verdict{font-size:1.1em;padding:0.6em 1em;border-radius:4px;display:inline-block}
.v0{background:#e3f4e6}.v1{background:#fde7ea}.v4{background:#fff1dc}
img{max-width:100%;border:1px solid #ddd}
"""

_VERDICT = {0: "PASS: every rule passed", 1: "REGRESSION: a rule failed", 4: "UNUSABLE: a run could not be judged"}


def write_report(gate: Gate, folder: Path, *, plots: bool = True) -> list[Path]:
    """Write report.html, junit.xml, summary.md, comparison.json and runs/*/ into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    # each run's own folder
    for j in gate.judged:
        write_run_folder(Path(j.run.spec.folder), j.run, plots=plots)
    for b in gate.baselines.values():
        if isinstance(b, RunOutcome):  # a stored baseline has its folder already
            write_run_folder(Path(b.spec.folder), b, plots=plots)
    paths = [_write_json(gate, folder), _write_junit(gate, folder), _write_md(gate, folder),
             _write_html(gate, folder, plots)]
    return paths


def _rel(gate: Gate, p: str) -> str:
    try:
        return str(Path(p).relative_to(gate.out))
    except ValueError:
        return p


def _write_json(gate: Gate, folder: Path) -> Path:
    rep = {"format": "imhyd-comparison-2", "exit_code": gate.exit_code, "verdict": _VERDICT[gate.exit_code],
           "matrix": gate.matrix.path, "candidates": gate.candidates, "wall_time_s": gate.wall_time,
           "workers": gate.workers,
           "baselines": {n: {"controller": b.spec.controller, "status": b.status, "message": b.message,
                             "metrics": b.metrics} for n, b in gate.baselines.items()},
           "results": [{"scenario": j.entry.name, "candidate": j.candidate, "status": j.run.status,
                        "usable": j.usable, "passed": j.passed, "reason": j.reason, "metrics": j.run.metrics,
                        "wall_time_s": j.run.wall_time, "run_folder": _rel(gate, j.run.spec.folder),
                        "rules": [{"rule": o.rule, "passed": o.passed, "candidate": o.candidate,
                                   "baseline": o.baseline, "limit": o.limit, "margin": o.margin,
                                   "unit": o.unit, "detail": o.detail} for o in j.outcomes]}
                       for j in gate.judged]}
    p = folder / "comparison.json"
    p.write_text(json.dumps(_jsonable(rep), indent=2, sort_keys=True, default=str) + "\n")
    return p


def _write_junit(gate: Gate, folder: Path) -> Path:
    cases = []
    for j in gate.judged:
        cls = f"{j.entry.name}.{_label(j.candidate)}"
        if not j.usable:
            cases.append((cls, "run", "error", j.reason, j.run.wall_time))
            continue
        cases.append((cls, "run", None, "", j.run.wall_time))
        for o in j.outcomes:
            msg = (f"candidate {_fmt(o.candidate, o.unit)}, baseline {_fmt(o.baseline, o.unit)}, "
                   f"limit {_fmt(o.limit, o.unit)}, margin {_fmt(o.margin, o.unit)}" + (f"; {o.detail}" if o.detail else ""))
            cases.append((cls, o.rule, None if o.passed else "failure", msg, 0.0))
    suite = ET.Element("testsuite", name="imhyd-controller-gate", tests=str(len(cases)),
                       failures=str(sum(1 for c in cases if c[2] == "failure")),
                       errors=str(sum(1 for c in cases if c[2] == "error")), time=f"{gate.wall_time:.3f}")
    for cls, name, kind, msg, t in cases:
        tc = ET.SubElement(suite, "testcase", classname=cls, name=name, time=f"{t:.3f}")
        if kind is not None:
            el = ET.SubElement(tc, kind, message=msg[:500], type=kind)
            el.text = msg
        elif msg:
            ET.SubElement(tc, "system-out").text = msg
    root = ET.Element("testsuites", name="imhyd compare", tests=suite.get("tests"), failures=suite.get("failures"),
                      errors=suite.get("errors"), time=suite.get("time"))
    root.append(suite)
    ET.indent(root)
    p = folder / "junit.xml"
    p.write_bytes(ET.tostring(root, encoding="UTF-8", xml_declaration=True))
    return p


def _write_md(gate: Gate, folder: Path) -> Path:
    lines = [f"# Controller comparison: {_VERDICT[gate.exit_code]} (exit {gate.exit_code})", "",
             f"Matrix: `{gate.matrix.path or 'command line'}`; candidates: "
             + ", ".join(f"`{_label(c)}`" for c in gate.candidates)
             + f"; {len(gate.judged)} run(s) judged in {gate.wall_time:.1f} s on {gate.workers} worker(s).", "",
             "| scenario | candidate | verdict | failed rules / reason |", "|---|---|---|---|"]
    for j in gate.judged:
        if not j.usable:
            v, why = "UNUSABLE", j.reason
        elif j.passed:
            v, why = "pass", ""
        else:
            v = "REGRESSION"
            why = "; ".join(f"{o.rule}: {_fmt(o.candidate, o.unit)} > limit {_fmt(o.limit, o.unit)}"
                            + (f" ({o.detail})" if o.detail else "") for o in j.outcomes if not o.passed)
        lines.append(f"| {j.entry.name} | {_label(j.candidate)} | {v} | {why.replace('|', '/')} |")
    lines += ["", "Details per rule: report.html, comparison.json, junit.xml; each run's data: runs/."]
    p = folder / "summary.md"
    p.write_text("\n".join(lines) + "\n")
    return p


def _write_html(gate: Gate, folder: Path, plots: bool) -> Path:
    e = html.escape
    code = gate.exit_code
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>Controller comparison</title>"
             f"<style>{_CSS}</style></head><body>",
             "<h1>Controller comparison</h1>",
             f"<p class='verdict v{code}' id='verdict'>{e(_VERDICT[code])} (exit code {code})</p>",
             f"<p>Matrix <code>{e(gate.matrix.path or 'command line')}</code>; candidates "
             + ", ".join(f"<code>{e(_label(c))}</code>" for c in gate.candidates)
             + f"; {len(gate.judged)} run(s) judged in {gate.wall_time:.1f} s on {gate.workers} worker(s).</p>",
             "<table id='overview'><tr><th>scenario</th><th>candidate</th><th>verdict</th><th>rules failed</th>"
             "<th>wall [s]</th></tr>"]
    for j in gate.judged:
        cls, v = ("unusable", "UNUSABLE") if not j.usable else (("pass", "pass") if j.passed else ("fail", "REGRESSION"))
        nfail = sum(1 for o in j.outcomes if not o.passed)
        parts.append(f"<tr><td>{e(j.entry.name)}</td><td>{e(_label(j.candidate))}</td><td class='{cls}'>{v}</td>"
                     f"<td class='num'>{nfail if j.usable else '-'}</td><td class='num'>{j.run.wall_time:.1f}</td></tr>")
    parts.append("</table>")
    for entry in gate.matrix.entries:
        runs = [j for j in gate.judged if j.entry.name == entry.name]
        base = gate.baselines.get(entry.name)
        parts.append(f"<h2 id='sc-{e(entry.name)}'>{e(entry.name)}</h2>")
        if base is not None:
            parts.append(f"<p>Baseline <code>{e(base.spec.label.split(' / ', 1)[-1])}</code>: "
                         + (f"<span class='pass'>ok</span>" if base.ok else
                            f"<span class='unusable'>{e(base.status)}: {e(base.message)}</span>") + "</p>")
        for j in runs:
            parts.append(f"<h3>{e(_label(j.candidate))}</h3>")
            if not j.usable:
                parts.append(f"<p class='unusable'>UNUSABLE: {e(j.reason)}</p>")
                if j.run.time is not None and len(j.run.time):
                    parts.append(f"<p>Data up to t = {j.run.t_reached:.4g} s kept in "
                                 f"<code>{e(_rel(gate, j.run.spec.folder))}</code>.</p>")
                continue
            parts.append("<table class='rules'><tr><th>rule</th><th>candidate</th><th>baseline</th><th>limit</th>"
                         "<th>margin</th><th>result</th><th>detail</th></tr>")
            for o in j.outcomes:
                parts.append(f"<tr><td>{e(o.rule)}</td><td class='num'>{e(_fmt(o.candidate, o.unit))}</td>"
                             f"<td class='num'>{e(_fmt(o.baseline, o.unit))}</td>"
                             f"<td class='num'>{e(_fmt(o.limit, o.unit))}</td>"
                             f"<td class='num'>{e(_fmt(o.margin, o.unit))}</td>"
                             f"<td class='{'pass' if o.passed else 'fail'}'>{'pass' if o.passed else 'FAIL'}</td>"
                             f"<td>{e(o.detail)}</td></tr>")
            parts.append("</table>")
            for n in j.run.notes:
                parts.append(f"<p>note: {e(str(n))}</p>")
        if plots and base is not None:
            png = _overlay_png(entry.name, base, runs)
            if png:
                parts.append(f"<p><img class='plot' alt='{e(entry.name)}: velocity, pressures, pump power, energy, "
                             f"mode' src='data:image/png;base64,{png}'></p>")
    # a reader's check (and the headless-browser test's): how many plots decoded
    parts.append("<script>window.addEventListener('load',function(){var im=Array.from(document.images);"
                 "document.body.dataset.imagesTotal=im.length;document.body.dataset.imagesLoaded="
                 "im.filter(function(i){return i.complete&&i.naturalWidth>0;}).length;});</script>")
    parts.append("</body></html>")
    p = folder / "report.html"
    p.write_text("\n".join(parts))
    return p
