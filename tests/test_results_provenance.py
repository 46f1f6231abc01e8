"""Results that explain themselves (issue 14 item 8): metrics.json carries units and provenance
(format 2, format 1 still read), plots have titles that fit and axes labelled with units,
result folders get the user's umask, and the docs' links resolve inside the repository."""
from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import InputError
from cosim.metrics import UNITS, actuator_metrics, unit_of
from cosim.results import FORMAT_VERSION, RunResult, read_metrics
from cosim.system import Component, System

ROOT = Path(__file__).resolve().parents[1]
STOP = 0.3  # s: short runs, the item is about what is written, not the physics
SI = {"J", "s", "m", "m/s", "Pa", "W", "1", "J/m", "m^3/s"}


def _sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _cli_run(fmu_dir, out: Path, *args, umask: int | None = None) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, "-m", "cosim", "run", "crowd_air", "--stop-time", str(STOP), "--out", str(out),
                        "--fmu-dir", str(fmu_dir), "-q", *args], cwd=ROOT, capture_output=True, text=True,
                       timeout=300, preexec_fn=None if umask is None else (lambda: os.umask(umask)))
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def cli_folder(fmu_dir, tmp_path_factory):
    """One real `python -m cosim run crowd_air` (umask 027) and its result folder."""
    out = tmp_path_factory.mktemp("cli") / "crowd_air"
    _cli_run(fmu_dir, out, umask=0o027)
    return out


@pytest.fixture(scope="module")
def crowd_run(fmu_dir):
    from cosim import run

    return run("crowd_air", stop_time=STOP, fmu_dir=fmu_dir, progress=False)


# ----------------------------------------------------------------------------- units
def _full_result() -> RunResult:
    """A synthetic run with every signal actuator_metrics reads, so it computes every metric it has."""
    t = np.linspace(0.0, 2.0, 201)
    x = 0.1 + 0.5 * t
    data = {"load.x": x, "load.v": np.full_like(t, 0.5), "duty.v_cmd": np.full_like(t, 0.5),
            "actuator.E_pump": 100 * t, "actuator.E_throttle": 10 * t, "actuator.t_cav": 0.0 * t,
            "actuator.P_pump": np.full_like(t, 100.0), "load.w_tip": 1e-3 * np.sin(t),
            "actuator.over_rated": (t > 1).astype(float), "controller.mode": (t > 0.5).astype(float),
            "controller.fault": 0 * t}
    for p in ("p_a", "p_b", "p_s"):
        data[f"actuator.{p}"] = 1e6 * (1 + t)
    return RunResult(System("synthetic", (), ()), t, data)


def test_every_metric_of_actuator_metrics_has_an_si_unit():
    m = actuator_metrics(_full_result(), stroke=1.0)
    assert len(m) >= 24, sorted(m)  # the synthetic run reaches every branch (stroke done, beam, flags)
    missing = sorted(k for k in m if unit_of(k) is None)
    assert not missing, f"metrics without a unit in cosim.metrics.UNITS: {missing}"
    assert {unit_of(k) for k in m} <= SI


def test_every_metric_of_the_two_function_run_has_a_unit():
    from cosim import multi

    full = _full_result()
    rename = {"load": "load_{f}", "actuator": "act_{f}", "controller": "ctrl_{f}", "duty": "duty_{f}"}
    t, data = full.time, {}
    for f, slot, _ in multi.FUNCTIONS:
        for key, y in full.data.items():
            inst, var = key.split(".", 1)
            data[f"{rename[inst].format(f=f)}.{var}"] = y
        data[f"pump.E_prv_{slot}"] = t
    for k in ("E_pump", "E_prv", "E_relief", "E_compression", "p_sys", "Q_total"):
        data[f"pump.{k}"] = 1.0 + t
    m = multi.metrics(RunResult(System("multi", (), ()), t, data))
    missing = sorted(k for k in m if unit_of(k) is None)
    assert not missing, f"metrics without a unit in cosim.metrics.UNITS: {missing}"
    assert set(UNITS.values()) <= SI


def test_metrics_json_has_units_for_every_metric(cli_folder):
    meta = json.loads((cli_folder / "metrics.json").read_text())
    assert meta["format_version"] == FORMAT_VERSION == 2
    assert set(meta["units"]) == set(meta["metrics"]) and len(meta["metrics"]) > 10
    assert meta["units"]["E_pump"] == "J" and meta["units"]["p_a_max"] == "Pa"
    assert meta["units"]["v_peak"] == "m/s" and meta["units"]["mode_changes"] == "1"
    assert None not in meta["units"].values()


# ----------------------------------------------------------------------------- provenance
def test_provenance_names_and_hashes_what_ran(cli_folder, fmu_dir):
    meta = json.loads((cli_folder / "metrics.json").read_text())
    prov = meta["provenance"]
    assert set(prov["fmus"]) == {"duty", "controller", "actuator", "load"}
    for inst, e in prov["fmus"].items():
        assert e["sha256"] == _sha(Path(fmu_dir) / e["file"]), inst
    assert prov["fmus"]["actuator"]["file"] == "Actuator.fmu"
    ctrl = prov["controllers"]["controller"]
    assert ctrl["kind"] == "ch9_1" and Path(ctrl["fmu"]).name == "ControllerPE.fmu"
    assert ctrl["sha256"] == _sha(ctrl["fmu"])
    (mach,) = prov["machines"]  # three components name it: one entry, hashed once
    assert mach["name"] == "backhoe_crowd" and sorted(mach["used_by"]) == ["actuator", "controller", "load"]
    assert Path(mach["file"]) == ROOT / "models" / "machines" / "backhoe_crowd.toml"
    assert mach["sha256"] == _sha(mach["file"])
    assert prov["project"]["version"] == metadata.version("imhydraulics")
    if (ROOT / ".git").exists():
        want = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True,
                              text=True).stdout.strip()
        assert prov["project"]["git"] == want
    else:
        assert "git" not in prov["project"]
    assert prov["run"] == {"scheme": "gauss-seidel", "step_size": meta["step_size"], "stop_time": STOP,
                           "multirate": True}
    assert prov["source"] == {"scenario": "crowd_air"}


def test_provenance_of_a_vendor_controller_and_a_machine_path(fmu_dir, tmp_path):
    from cosim import run

    machine = tmp_path / "my_crowd.toml"
    machine.write_bytes((ROOT / "models" / "machines" / "backhoe_crowd.toml").read_bytes() + b"\n# mine\n")
    vendor = tmp_path / "Vendor.fmu"
    vendor.write_bytes((Path(fmu_dir) / "ControllerPLSRE.fmu").read_bytes())
    r = run("crowd_air", controller=str(vendor), machine=str(machine), stop_time=0.05, fmu_dir=fmu_dir,
            progress=False, multirate=False)
    prov = r.result.provenance
    assert prov["controllers"]["controller"] == {"kind": None, "fmu": str(vendor), "sha256": _sha(vendor)}
    assert [m["file"] for m in prov["machines"]] == [str(machine.resolve())]
    assert prov["machines"][0]["sha256"] == _sha(machine)
    assert prov["run"]["multirate"] is False


def test_format_1_is_still_read(tmp_path, cli_folder):
    v1 = {"format_version": 1, "system": "crowd_air", "step_size": 0.001, "stop_time": 1.0, "wall_time_s": 1.0,
          "startup_time_s": 0.1, "scheme": "gauss-seidel", "steps": {"accepted": 1000, "rejected": 0},
          "metrics": {"E_pump": 1.5}}
    (tmp_path / "v1.json").write_text(json.dumps(v1))
    got = read_metrics(tmp_path / "v1.json")
    assert got["metrics"] == {"E_pump": 1.5} and got["units"] == {} and got["provenance"] == {}
    v2 = read_metrics(cli_folder / "metrics.json")
    assert v2["units"]["E_pump"] == "J" and v2["provenance"]["fmus"]
    # the compare gate's reader of a stored run (--baseline-metrics) takes both
    from cosim.gate.compare import baseline_from_metrics

    entry = type("E", (), {"name": "crowd_air", "source": "crowd_air"})
    for path in (tmp_path / "v1.json", cli_folder / "metrics.json"):
        stored = baseline_from_metrics(path, [entry])
        assert stored["crowd_air"].metrics["E_pump"] == json.loads(path.read_text())["metrics"]["E_pump"]
    (tmp_path / "v3.json").write_text(json.dumps(dict(v1, format_version=3)))
    with pytest.raises(InputError, match="format_version 3"):
        read_metrics(tmp_path / "v3.json")
    (tmp_path / "bad.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="not a metrics.json"):
        read_metrics(tmp_path / "bad.json")


# ----------------------------------------------------------------------------- umask
def _modes(folder: Path) -> dict[str, int]:
    out = {".": os.stat(folder).st_mode & 0o777}
    for p in folder.rglob("*"):
        out[str(p.relative_to(folder))] = os.stat(p).st_mode & 0o777
    return out


def test_cli_result_folder_has_the_users_umask(cli_folder):
    modes = _modes(cli_folder)  # written under umask 027
    assert modes.pop(".") == 0o750
    assert "SystemStructure.ssd" in modes and "overview.png" in modes
    assert modes == dict.fromkeys(modes, 0o640), modes


@pytest.mark.parametrize("mask", [0o022, 0o027])
def test_saved_folder_has_the_users_umask(crowd_run, tmp_path, mask):
    old = os.umask(mask)
    try:
        out = crowd_run.save(tmp_path / "r", plots=False)
    finally:
        os.umask(old)
    modes = _modes(out)
    assert modes.pop(".") == 0o777 & ~mask
    assert set(modes) == {".imhyd-result", "SystemStructure.ssd", "metrics.json", "results.csv"}
    assert modes == dict.fromkeys(modes, 0o666 & ~mask), modes


# ----------------------------------------------------------------------------- plots
@pytest.fixture
def figures(monkeypatch):
    """The figures cosim.plots makes, kept open (plt.close is deferred to the test's end)."""
    import matplotlib.pyplot as plt

    import cosim.plots

    close, kept = plt.close, []
    monkeypatch.setattr(cosim.plots.plt, "close", kept.append)
    yield kept
    for f in kept:
        close(f)


def _check_figure(fig, name):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    title = fig._suptitle
    assert title is not None and title.get_text().strip(), f"{name}: no title"
    ext = title.get_window_extent(renderer)
    assert box.x0 <= ext.x0 and ext.x1 <= box.x1 and box.y0 <= ext.y0 and ext.y1 <= box.y1, \
        f"{name}: title {ext} outside the figure {box}"
    axes = fig.get_axes()
    for ax in axes:
        label = ax.get_ylabel()
        assert label.strip(), f"{name}: an axis without a y label"
        named_ticks = any(t.get_text() and not re.fullmatch(r"[−\-\d.]+", t.get_text())
                          for t in ax.get_yticklabels())
        assert "[" in label or named_ticks, f"{name}: y label {label!r} has no unit"
    assert axes[-1].get_xlabel() == "time [s]", name


def test_plots_have_titles_that_fit_and_axes_with_units(fmu_dir, tmp_path, figures, crowd_run):
    from cosim import run
    from cosim.plots import plot_compare
    from cosim.scenarios import SCENARIOS

    boom = run("boom_switch", stop_time=0.1, fmu_dir=fmu_dir, progress=False)
    assert len(boom.title) > 150  # the long description whose title was cut at both edges
    paths = boom.plotter(tmp_path, boom.result)
    assert [p.name for p in paths] == ["overview.png", "beam.png"]
    assert boom.title == SCENARIOS["boom_switch"].description
    vendor = str(Path(fmu_dir) / "ControllerPLSRE.fmu")
    plot_compare(tmp_path / "comparison.png", {"ch9_1": crowd_run.result, vendor: crowd_run.result})
    assert len(figures) == 3 and all(p.is_file() for p in (*paths, tmp_path / "comparison.png"))
    for fig, name in zip(figures, ("overview", "beam", "comparison")):
        _check_figure(fig, name)
    assert len(figures[0]._suptitle.get_text().splitlines()) > 1  # wrapped, not cut
    labels = [t.get_text() for t in figures[2].get_axes()[0].get_legend().get_texts()]
    assert labels == ["ch9_1", "ControllerPLSRE.fmu"]  # the FMU's file name, not its path


def test_fit_title_wraps_to_a_narrow_figure(figures):
    import matplotlib.pyplot as plt

    from cosim.plots import fit_title

    fig = plt.figure(figsize=(3, 2))
    fig.add_subplot().set_ylabel("y [m]")
    fig.axes[0].set_xlabel("time [s]")
    fit_title(fig, "word " * 40)
    figures.append(fig)
    _check_figure(fig, "narrow")


# ----------------------------------------------------------------------------- docs links
_LINK = re.compile(r"(?<!!)\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)|^\s*\[[^\]]+\]:\s*(\S+)", re.M)
_IMAGE = re.compile(r"!\[[^\]]*\]\(\s*<?([^)\s>]+)")
_PATH_SPAN = re.compile(r"`((?:\.\.?/)?[\w.-]+(?:/[\w.-]+)+\.md)`")  # a repository file named in backticks


def _targets(text: str) -> list[tuple[str, bool]]:
    """(target, named in backticks) of every link and file reference that is not a URL or an anchor."""
    text = re.sub(r"^(```|~~~).*?^\1", "", text, flags=re.M | re.S)  # fenced code is not prose
    out = [(a or b, False) for a, b in _LINK.findall(text)] + [(t, False) for t in _IMAGE.findall(text)]
    out += [(t, True) for t in _PATH_SPAN.findall(text)]
    return [(t, span) for t, span in out if not re.match(r"[a-z][a-z0-9+.-]*:|#", t)]  # http:, mailto:, #x


def _broken(doc: Path, root: Path = ROOT) -> list[str]:
    bad = []
    for target, span in _targets(doc.read_text()):
        path = target.split("#", 1)[0]  # anchors are not checked
        if not path:
            continue
        # a link is relative to its page; a path in backticks may also be from the repository's root
        found = [p.resolve() for p in ([doc.parent / path] + ([root / path] if span else [])) if p.exists()]
        if not any(p.is_relative_to(root) for p in found):
            bad.append(target)
    return bad


def test_link_checker_finds_a_broken_link(tmp_path):
    doc = tmp_path / "x.md"
    doc.write_text("[ok](x.md) [gone](nothere.md#a) [web](https://example.org) [top](#x)\n"
                   "see `shared/design/ARCHITECTURE.md`\n```\n[in code](ignored.md)\n```\n")
    assert [t for t, _ in _targets(doc.read_text())] == ["x.md", "nothere.md#a", "shared/design/ARCHITECTURE.md"]
    assert _broken(doc, tmp_path) == ["nothere.md#a", "shared/design/ARCHITECTURE.md"]
    (tmp_path / "up.md").write_text("[outside](../../etc/passwd)\n")
    assert _broken(tmp_path / "up.md", tmp_path) == ["../../etc/passwd"]


def test_docs_links_resolve_inside_the_repository():
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    assert len(docs) > 10
    assert ("docs/results.md", False) in _targets((ROOT / "README.md").read_text())
    broken = {str(d.relative_to(ROOT)): b for d in docs if (b := _broken(d))}
    assert not broken, f"links to files that are not in the repository: {broken}"


@pytest.mark.parametrize("mask", [0o022, 0o027])
def test_single_files_have_the_users_umask(crowd_run, tmp_path, mask):
    """export-ssp's .ssp and .ssd and `machine new`'s file: written atomically through a temporary
    file (mkstemp makes 0600), then given the umask's modes (cosim.fileio.atomic_write)."""
    from cosim.fileio import atomic_write
    from cosim.system.ssp import write_ssd, write_ssp
    from models.machines.template import TEMPLATE

    old = os.umask(mask)
    try:
        files = [write_ssp(crowd_run.system, tmp_path / "a.ssp", resolve_bindings=False),
                 write_ssd(crowd_run.system, tmp_path / "a.ssd"),
                 atomic_write(tmp_path / "m.toml", TEMPLATE)]
    finally:
        os.umask(old)
    assert {p.name: os.stat(p).st_mode & 0o777 for p in files} == dict.fromkeys(("a.ssp", "a.ssd", "m.toml"),
                                                                               0o666 & ~mask)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.ssd", "a.ssp", "m.toml"]  # no temporary left


def test_atomic_write_leaves_nothing_when_the_writer_fails(tmp_path):
    from cosim.fileio import atomic_write

    (tmp_path / "x.ssp").write_bytes(b"old")

    def broken(tmp):
        Path(tmp).write_bytes(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(tmp_path / "x.ssp", writer=broken)
    assert [p.name for p in tmp_path.iterdir()] == ["x.ssp"] and (tmp_path / "x.ssp").read_bytes() == b"old"
