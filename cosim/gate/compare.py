"""The controller-comparison gate: a matrix of scenarios x candidates, run in isolation, judged by rules.

    gate = compare(matrix, ["vendor.fmu"], out=Path("results/gate"))
    gate.exit_code        # 0 pass, 1 a rule failed, 4 a run is unusable

Every run (each baseline, each candidate on each scenario) is one process of
:func:`cosim.gate.isolate.run_isolated`, on a pool of ``workers`` (default:
the machine's cores).  A stored baseline (``--save-baseline DIR`` writes one,
``--baseline-dir DIR`` reads it) replaces the baseline runs, so that every
given controller is a candidate.  Exit code: 4 when any run is unusable (the
baseline's included: then nothing can be judged), else 1 when any rule
failed, else 0.
"""
from __future__ import annotations

import json
import math
import os
import shutil
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import EXIT_OK, EXIT_REGRESSION, EXIT_UNUSABLE, InputError
from cosim.gate.isolate import RunOutcome, RunSpec, run_isolated
from cosim.gate.rules import Entry, Matrix, MetricRule, Outcome, SignalRule

BASELINE_FORMAT = "imhyd-baseline-1"


@dataclass
class Judged:
    """One candidate on one scenario: its run and the rules' outcomes."""

    entry: Entry
    candidate: str
    run: RunOutcome
    baseline: "RunOutcome | StoredRun"
    outcomes: list[Outcome] = field(default_factory=list)

    @property
    def usable(self) -> bool:
        return self.run.ok and self.baseline.ok

    @property
    def passed(self) -> bool:
        return self.usable and all(o.passed for o in self.outcomes)

    @property
    def reason(self) -> str:
        if not self.baseline.ok:
            return f"baseline {self.baseline.spec.controller or 'default'}: {self.baseline.status}: " \
                   f"{self.baseline.message}"
        if not self.run.ok:
            return f"{self.run.status}: {self.run.message}"
        return ""


@dataclass
class StoredRun:
    """A baseline run read from a stored baseline folder (``--save-baseline``)."""

    spec: RunSpec
    metrics: dict
    time: object = None
    data: dict = field(default_factory=dict)
    status: str = "ok"
    message: str = ""
    wall_time: float = 0.0
    note: str = ""
    notes: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return True


@dataclass
class Gate:
    matrix: Matrix
    candidates: list[str]
    judged: list[Judged]
    baselines: dict[str, object]
    out: Path
    wall_time: float = 0.0
    workers: int = 1

    @property
    def exit_code(self) -> int:
        if any(not j.usable for j in self.judged) or any(not b.ok for b in self.baselines.values()):
            return EXIT_UNUSABLE
        if any(not j.passed for j in self.judged):
            return EXIT_REGRESSION
        return EXIT_OK


def judge(entry: Entry, cand: RunOutcome, base) -> list[Outcome]:
    out = []
    for rule in entry.rules:
        if isinstance(rule, MetricRule):
            out.append(rule.check(cand.metrics, base.metrics))
        elif isinstance(rule, SignalRule):
            if rule.signal not in cand.data or base.data is None or rule.signal not in base.data:
                out.append(Outcome(rule.name, False, math.nan, math.nan, rule.max_outside, math.nan,
                                   f"signal {rule.signal!r} not recorded in both runs"))
            else:
                out.append(rule.check_signals(cand.time, cand.data[rule.signal], base.time, base.data[rule.signal]))
    return out


def _label(controller: str) -> str:
    p = Path(controller)
    return p.stem if p.suffix == ".fmu" else controller


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def load_baseline(folder: Path) -> dict[str, StoredRun]:
    from cosim.results import read_csv

    folder = Path(folder)
    try:
        head = json.loads((folder / "baseline.json").read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"stored baseline {str(folder)!r}: no readable baseline.json ({exc})") from None
    if head.get("format") != BASELINE_FORMAT:
        raise InputError(f"stored baseline {str(folder)!r}: unknown format {head.get('format')!r}")
    runs = {}
    for label, e in head["entries"].items():
        t, data = None, {}
        csv = folder / e["run"] / "results.csv"
        if csv.is_file():
            t, data = read_csv(csv)
        runs[label] = StoredRun(RunSpec(label, e["source"], e["controller"], str(folder / e["run"])),
                                e["metrics"], t, data)
    return runs


def baseline_from_metrics(path: Path, entries) -> dict[str, StoredRun]:
    """A metrics.json of one run (``python -m cosim run``) as the stored baseline of every entry."""
    try:
        m = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"--baseline-metrics {str(path)!r}: not a readable JSON file ({exc})") from None
    if not isinstance(m, dict):
        raise InputError(f"--baseline-metrics {str(path)!r}: expected a JSON object")
    m = m.get("metrics", m)
    if not isinstance(m, dict) or not m:
        raise InputError(f"--baseline-metrics {str(path)!r}: no metrics in it")
    return {e.name: StoredRun(RunSpec(e.name, e.source, "stored", str(path)), m) for e in entries}


def compare(matrix: Matrix, candidates: list[str], *, out: Path, baseline: str | None = None,
            stored: dict[str, StoredRun] | None = None, save_baseline: Path | None = None,
            workers: int | None = None, timeout: float | None = None, params: dict | None = None,
            fmu_dir: Path | None = None, progress=None) -> Gate:
    """Run the matrix for every candidate; returns the :class:`Gate` (nothing written yet but the runs)."""
    import time as _time

    if not candidates and save_baseline is None:
        raise InputError("compare needs at least one candidate --controller (or --save-baseline DIR)")
    workers = max(1, int(workers or os.cpu_count() or 1))
    timeout = float(timeout if timeout is not None else matrix.timeout)
    out = Path(out)
    runs_dir = out / "runs"
    specs: list[RunSpec] = []
    base_specs: dict[str, RunSpec] = {}
    for e in matrix.entries:
        if stored is None or e.name not in stored:
            b = baseline or e.baseline  # None: the controller the scenario / system ships with
            lab = _label(b) if b else _own_controller(e.source)
            base_specs[e.name] = RunSpec(f"{e.name} / baseline {lab}", e.source, b,
                                         str(runs_dir / _safe(e.name) / f"baseline_{_safe(lab)}"),
                                         {}, e.stop_time, str(fmu_dir) if fmu_dir else None)
        for c in candidates:
            specs.append(RunSpec(f"{e.name} / {_label(c)}", e.source, c,
                                 str(runs_dir / _safe(e.name) / _safe(_label(c))), {**e.params, **(params or {})},
                                 e.stop_time, str(fmu_dir) if fmu_dir else None))
    all_specs = list(base_specs.values()) + specs
    t0 = _time.perf_counter()
    scratch = out / ".work"
    scratch.mkdir(parents=True, exist_ok=True)
    try:
        results: dict[int, RunOutcome] = {}
        # longest runs first (by simulated time): the pool then ends its workers at about the same time
        order = sorted(range(len(all_specs)), key=lambda i: -_expected_length(all_specs[i]))
        with ThreadPoolExecutor(max_workers=workers) as pool:
            futs = {pool.submit(run_isolated, all_specs[i], timeout=timeout, scratch=scratch): i for i in order}
            done = 0
            for f in as_completed(futs):
                results[futs[f]] = f.result()
                done += 1
                if progress is not None:
                    progress(done, len(all_specs), results[futs[f]])
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    outcomes = [results[i] for i in range(len(all_specs))]
    nb = len(base_specs)
    baselines: dict[str, object] = dict(zip(base_specs, outcomes[:nb]))
    if stored:
        for name, r in stored.items():
            baselines.setdefault(name, r)
    judged = []
    k = nb
    for e in matrix.entries:
        for c in candidates:
            run = outcomes[k]
            k += 1
            base = baselines[e.name]
            j = Judged(e, c, run, base)
            if j.usable:
                j.outcomes = judge(e, run, base)
            judged.append(j)
    gate = Gate(matrix, list(candidates), judged, baselines, out, _time.perf_counter() - t0, workers)
    if save_baseline is not None:
        write_baseline(gate, Path(save_baseline))
    return gate


def _own_controller(source: str) -> str:
    """The name of the controller a scenario ships with ("default" for a system file)."""
    from cosim.scenarios import SCENARIOS

    sc = SCENARIOS.get(source)
    return sc.controller if sc is not None else "default"


def _expected_length(spec: RunSpec) -> float:
    """Simulated time of a run (its stop time; a scenario's own, else 1 s): the pool's ordering key."""
    if spec.stop_time:
        return float(spec.stop_time)
    from cosim.scenarios import SCENARIOS

    sc = SCENARIOS.get(spec.source)
    return sc.stop_time if sc is not None else 1.0


def write_baseline(gate: Gate, folder: Path) -> Path:
    """Store the baseline runs (metrics + results.csv) for later ``--baseline-dir`` gates."""
    from cosim.gate.report import write_run_folder

    bad = {n: b for n, b in gate.baselines.items() if not b.ok}
    if bad:
        raise InputError("cannot store a baseline with unusable runs: " +
                         "; ".join(f"{n}: {b.status}: {b.message}" for n, b in bad.items()))
    tmp = folder.with_name(f".{folder.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    entries = {}
    for name, b in gate.baselines.items():
        sub = f"runs/{_safe(name)}"
        write_run_folder(tmp / sub, b, plots=False)
        entries[name] = {"source": b.spec.source, "controller": b.spec.controller, "metrics": b.metrics, "run": sub}
    from cosim.gate.isolate import _write_json

    _write_json(tmp / "baseline.json", {"format": BASELINE_FORMAT, "entries": entries})
    if folder.exists():
        if not (folder / "baseline.json").is_file():
            shutil.rmtree(tmp, ignore_errors=True)
            raise InputError(f"--save-baseline {str(folder)!r} exists and is not a stored baseline; not replaced")
        old = folder.with_name(f".{folder.name}.old-{os.getpid()}")
        os.replace(folder, old)
        os.replace(tmp, folder)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, folder)
    return folder
