"""The sweep file (TOML): a base system and the varied parameters; validation and expansion.

    [sweep]
    name = "table61_fraction"          # default: the file's stem
    base = "extender_full"             # scenario name, scenario .toml, or .ssp/.ssd (relative to this file)
    controller = "position_switch"     # optional: controller kind or FMU for every point
    stop_time = 8.0                    # optional: run settings of every point
    step_size = 0.001
    timeout = 300                      # wall-clock limit per point [s]
    isolation = "worker"               # "worker" (the Dask worker runs the point) or "process" (a child each)
    machine_scope = "all"              # machine values reach every component; "plant": not the controller
                                       # (it keeps the base machine file: a robustness study of its calibration)

    [fixed]                            # set on every point (same names as below)
    "scenario.table" = "0 0 16900; 0.1 0.8 16900; 1000 0.8 16900"

    [grid]                             # Cartesian product
    "controller.switch_fraction" = { start = 0.0, stop = 1.0, step = 0.05 }
    controller = ["ch9_1", "ch9_4"]

    [list]                             # zipped: equal lengths, one point per position
    "load_scale" = [0.8, 1.0, 1.2]

    [lhs]                              # Latin hypercube: samples x ranges, seeded
    samples = 20
    seed = 1
    "machine.fluid.bulk_modulus" = { range = [400, 1400], unit = "MPa" }
    "machine.pump.q_max" = { range = [0.7, 1.2], scale = true }

The points are the product of the grid, the list's rows and the LHS samples (each section
optional).  Parameter names (the one list, :data:`TARGETS` and :func:`classify`):

``controller``               controller kind (``python -m cosim list``) or a controller FMU path
``stop_time``, ``step_size`` run settings [s]
``load_scale``               factor on the duty cycle's load columns (F_ext, M_ext of its table)
``scenario.FIELD``           a field of the scenario (scenario bases): table, machine, pump_hold, load
``machine.SECTION.KEY``      a value of the machine file every component uses (``machine.valve.K_max.sa``);
                             in the file's unit unless ``unit`` is given; ``scale = true``: a factor
                             on the base value
``COMPONENT.PARAMETER``      a parameter of a component's FMU (``controller.switch_fraction``,
                             ``actuator.x0``): checked against the FMU's model description

Every problem is an :class:`cosim.errors.InputError` naming the file, the key and the value.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import InputError, MissingFMUError
from cosim.execution import DEFAULT_FMU_DIR

__all__ = ["Sweep", "Param", "Point", "load_sweep", "parse_sweep", "expand", "lhs_unit", "grid_values",
           "SWEEP_DIR", "sweep_path", "point_id", "classify"]

#: folder of the shipped sweep files
SWEEP_DIR = Path(__file__).resolve().parent.parent / "sweeps"
#: the run settings a point may vary
RUN_SETTINGS = ("stop_time", "step_size")
SCENARIO_FIELDS = ("table", "machine", "pump_hold", "load")
ISOLATIONS = ("worker", "process")
_SWEEP_KEYS = {"name", "description", "base", "controller", "stop_time", "step_size", "timeout", "isolation",
               "metrics", "machine_scope"}
MACHINE_SCOPES = ("all", "plant")
_SECTIONS = {"sweep", "fixed", "grid", "list", "lhs", "plot"}
_PLOT_KINDS = ("pareto", "scatter")
_REFERENCES = ("table61",)


@dataclass(frozen=True)
class Param:
    """One varied (or fixed) name: where it goes and how its values are given."""

    name: str
    target: str  #: "controller" | "run" | "load_scale" | "scenario" | "machine" | "component"
    unit: str | None = None  #: machine values: the unit of the given numbers (default: the file's)
    scale: bool = False  #: machine values: the numbers are factors on the base value
    log: bool = False  #: lhs: sample log-uniformly


@dataclass(frozen=True)
class Point:
    index: int
    id: str  #: hash of the parameter values (stable across runs: what --resume matches)
    params: dict


@dataclass
class Sweep:
    name: str
    path: Path | None
    base: str  #: scenario name or absolute path of a scenario .toml / .ssp / .ssd
    description: str = ""
    controller: str | None = None
    stop_time: float | None = None
    step_size: float | None = None
    timeout: float = 600.0
    isolation: str = "worker"
    machine_scope: str = "all"  #: "plant": varied machine values do not reach the controller
    metrics: tuple[str, ...] | None = None  #: columns to keep (default: every metric)
    fixed: dict = field(default_factory=dict)
    params: dict[str, Param] = field(default_factory=dict)  #: every varied and fixed name
    grid: dict[str, list] = field(default_factory=dict)
    zipped: dict[str, list] = field(default_factory=dict)
    lhs: dict[str, tuple[float, float]] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    plots: list[dict] = field(default_factory=list)
    fmu_dir: Path = DEFAULT_FMU_DIR

    @property
    def varied(self) -> list[str]:
        return [*self.grid, *self.zipped, *self.lhs]

    def points(self) -> list[Point]:
        return expand(self)

    def digest(self) -> str:
        """What --resume checks: the base, the settings, the fixed values and every point."""
        d = {"base": self.base, "controller": self.controller, "stop_time": self.stop_time,
             "step_size": self.step_size, "isolation": self.isolation, "machine_scope": self.machine_scope, "fixed": self.fixed,
             "params": {k: dataclasses.asdict(p) for k, p in sorted(self.params.items())},
             "points": [p.id for p in self.points()]}
        return hashlib.sha1(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()


def sweep_path(name_or_path: str | Path) -> Path:
    """A shipped sweep by name (cosim/sweeps/NAME.toml) or a sweep file by path."""
    p = Path(str(name_or_path))
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise InputError(f"sweep file {str(p)!r} not found")
        return p
    shipped = SWEEP_DIR / f"{name_or_path}.toml"
    if shipped.is_file():
        return shipped
    known = sorted(q.stem for q in SWEEP_DIR.glob("*.toml"))
    raise InputError(f"unknown sweep {str(name_or_path)!r}: not a file; shipped sweeps: {known}")


def load_sweep(path: str | Path, fmu_dir: Path | str = DEFAULT_FMU_DIR, *, check_fmus: bool = True) -> Sweep:
    """Read and validate a sweep file (or a shipped sweep by name)."""
    from cosim.errors import read_toml

    p = sweep_path(path)
    return parse_sweep(read_toml(p, "sweep file"), p, fmu_dir, check_fmus=check_fmus)


# ----------------------------------------------------------------------------- values
def _number(where: str, v, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where} must be a finite number, got {v!r}")
    if positive and not v > 0:
        raise InputError(f"{where} must be > 0, got {v!r}")
    return float(v)


def _clean(x: float) -> float:
    """0.30000000000000004 -> 0.3 (grid values as a user would write them: 12 significant digits)."""
    return float(f"{x:.12g}")


def grid_values(where: str, spec) -> list:
    """The values of one grid/list entry: a list, or {start, stop, step} (stop included when it is
    on the grid), or {start, stop, num} (``log = true``: geometric)."""
    if isinstance(spec, list):
        if not spec:
            raise InputError(f"{where}: an empty list of values")
        for i, v in enumerate(spec):
            if not isinstance(v, (int, float, str, bool)) or (isinstance(v, float) and not math.isfinite(v)):
                raise InputError(f"{where}[{i}]: a value must be a finite number, a string or a boolean, got {v!r}")
        return list(spec)
    if not isinstance(spec, dict):
        raise InputError(f"{where}: give a list of values or {{start, stop, step|num}}, got {spec!r}")
    unknown = set(spec) - {"start", "stop", "step", "num", "log", "unit", "scale"}
    if unknown:
        raise InputError(f"{where}: unknown key(s) {sorted(unknown)}; known: start, stop, step, num, log, unit, scale")
    if "start" not in spec or "stop" not in spec:
        raise InputError(f"{where}: a range needs start and stop, got {spec!r}")
    a, b = _number(f"{where}.start", spec["start"]), _number(f"{where}.stop", spec["stop"])
    if ("step" in spec) == ("num" in spec):
        raise InputError(f"{where}: give step or num (one of them), got {spec!r}")
    if "step" in spec:
        h = _number(f"{where}.step", spec["step"], positive=True)
        if spec.get("log"):
            raise InputError(f"{where}: log = true needs num, not step")
        if b < a:
            raise InputError(f"{where}: stop ({b!r}) < start ({a!r})")
        n = int(math.floor((b - a) / h * (1 + 1e-12) + 1e-9)) + 1
        if n > 1_000_000:
            raise InputError(f"{where}: {n} values; more than 1,000,000 in one range")
        return [_clean(a + i * h) for i in range(n)]
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise InputError(f"{where}.num must be an integer >= 1, got {num!r}")
    if spec.get("log"):
        if a <= 0 or b <= 0:
            raise InputError(f"{where}: log = true needs start and stop > 0, got {a!r}, {b!r}")
        return [_clean(x) for x in np.geomspace(a, b, num)]
    return [_clean(x) for x in np.linspace(a, b, num)]


def lhs_unit(samples: int, dims: int, seed: int) -> np.ndarray:
    """A Latin hypercube in [0, 1)^dims: ``samples`` rows, each column one point in each of the
    ``samples`` equal strata (a random permutation, uniform within its stratum); seeded."""
    rng = np.random.default_rng(seed)
    u = np.empty((samples, dims))
    for j in range(dims):
        u[:, j] = (rng.permutation(samples) + rng.random(samples)) / samples
    return u


def point_id(params: dict) -> str:
    return hashlib.sha1(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:12]


def expand(sw: Sweep) -> list[Point]:
    """Every point of the sweep: grid product x list rows x LHS samples, in that order of nesting."""
    grid = [dict(zip(sw.grid, combo)) for combo in itertools.product(*sw.grid.values())] if sw.grid else [{}]
    n_list = len(next(iter(sw.zipped.values()))) if sw.zipped else 0
    rows = [{k: v[i] for k, v in sw.zipped.items()} for i in range(n_list)] if sw.zipped else [{}]
    if sw.lhs:
        u = lhs_unit(sw.samples, len(sw.lhs), sw.seed)
        samples = []
        for i in range(sw.samples):
            s = {}
            for j, (k, (lo, hi)) in enumerate(sw.lhs.items()):
                x = math.exp(math.log(lo) + u[i, j] * (math.log(hi) - math.log(lo))) if sw.params[k].log \
                    else lo + u[i, j] * (hi - lo)
                s[k] = _clean(x)
            samples.append(s)
    else:
        samples = [{}]
    out, seen = [], {}
    for g in grid:
        for r in rows:
            for s in samples:
                params = {**g, **r, **s}
                pid = point_id(params)
                if pid in seen:
                    raise InputError(f"sweep {sw.name!r}: point {len(out)} {params} repeats point {seen[pid]}")
                seen[pid] = len(out)
                out.append(Point(len(out), pid, params))
    return out


# ----------------------------------------------------------------------------- names
def classify(name: str) -> str:
    """The target of a parameter name (module docstring)."""
    if name == "controller":
        return "controller"
    if name in RUN_SETTINGS:
        return "run"
    if name == "load_scale":
        return "load_scale"
    head, _, rest = name.partition(".")
    if not rest:
        raise InputError(f"parameter {name!r}: not a known name (controller, stop_time, step_size, load_scale) "
                         f"nor COMPONENT.PARAMETER, scenario.FIELD, machine.SECTION.KEY")
    if head == "scenario":
        return "scenario"
    if head == "machine":
        return "machine"
    return "component"


def _base_of(raw, where: str, path: Path | None) -> str:
    from cosim.scenarios import SCENARIOS

    if not isinstance(raw, str) or not raw:
        raise InputError(f"{where}: base must name a scenario, a scenario .toml or an .ssp/.ssd file, got {raw!r}")
    if raw in SCENARIOS and not raw.endswith((".toml", ".ssp", ".ssd")):
        return raw
    p = Path(raw)
    if not p.is_absolute() and path is not None:
        p = (path.parent / p).resolve()
    if p.suffix.lower() not in (".toml", ".ssp", ".ssd"):
        raise InputError(f"{where}: base {raw!r} is not a scenario (known: {sorted(SCENARIOS)}) nor a "
                         f".toml/.ssp/.ssd file")
    if not p.is_file():
        raise InputError(f"{where}: base {raw!r}: file {str(p)!r} not found")
    return str(p)


def _entry(where: str, name: str, raw, section: str) -> tuple[Param, object]:
    """The Param of one entry and its raw values (list/range spec, LHS range or fixed value)."""
    target = classify(name)
    opts = raw if isinstance(raw, dict) else {}
    unit, scale, log = opts.get("unit"), opts.get("scale", False), opts.get("log", False)
    if unit is not None and not isinstance(unit, str):
        raise InputError(f"{where}.unit must be a string, got {unit!r}")
    if not isinstance(scale, bool) or not isinstance(log, bool):
        raise InputError(f"{where}: scale and log must be true or false, got {scale!r}, {log!r}")
    if (unit is not None or scale) and target != "machine":
        raise InputError(f"{where}: unit/scale apply to machine values (machine.SECTION.KEY) only")
    if unit is not None and scale:
        raise InputError(f"{where}: a factor (scale = true) has no unit, got unit = {unit!r}")
    if section == "lhs":
        rng = opts.get("range") if isinstance(raw, dict) else raw
        unknown = set(opts) - {"range", "unit", "scale", "log"}
        if unknown:
            raise InputError(f"{where}: unknown key(s) {sorted(unknown)}; known: range, unit, scale, log")
        if not (isinstance(rng, list) and len(rng) == 2):
            raise InputError(f"{where}: a Latin-hypercube entry is [low, high] or {{range = [low, high]}}, got {raw!r}")
        lo, hi = _number(f"{where}[0]", rng[0]), _number(f"{where}[1]", rng[1])
        if not lo < hi:
            raise InputError(f"{where}: low ({lo!r}) must be < high ({hi!r})")
        if log and lo <= 0:
            raise InputError(f"{where}: log = true needs low > 0, got {lo!r}")
        if target == "controller":
            raise InputError(f"{where}: controller takes names, not a numeric range: put it in [grid] or [list]")
        return Param(name, target, unit, scale, log), (lo, hi)
    if section == "fixed":
        value = opts["value"] if isinstance(raw, dict) and "value" in raw else raw
        if isinstance(raw, dict) and set(raw) - {"value", "unit", "scale"}:
            raise InputError(f"{where}: a fixed value is a value or {{value, unit, scale}}, got {raw!r}")
        return Param(name, target, unit, scale), value
    if isinstance(raw, dict) and "values" in raw:
        if set(raw) - {"values", "unit", "scale"}:
            raise InputError(f"{where}: unknown key(s) {sorted(set(raw) - {'values', 'unit', 'scale'})}")
        values = grid_values(where, raw["values"])
    else:
        values = grid_values(where, raw)
    return Param(name, target, unit, scale, log), values


def _check_value(where: str, prm: Param, v) -> None:
    t = prm.target
    if t == "controller":
        if not isinstance(v, str):
            raise InputError(f"{where}: controller must be a kind or an .fmu path, got {v!r}")
        from cosim.scenarios import controller_fmu

        try:
            controller_fmu(v)
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
    elif t in ("run", "load_scale", "machine"):
        _number(where, v, positive=(t == "run"))
        if t == "load_scale" and v < 0:
            raise InputError(f"{where}: load_scale must be >= 0, got {v!r}")
    elif t == "scenario":
        fieldname = prm.name.split(".", 1)[1]
        if fieldname == "pump_hold":
            _number(where, v, positive=True)
        elif not isinstance(v, str):
            raise InputError(f"{where}: scenario.{fieldname} must be a string, got {v!r}")


def parse_sweep(data: dict, path: Path | None = None, fmu_dir: Path | str = DEFAULT_FMU_DIR, *,
                check_fmus: bool = True) -> Sweep:
    """A validated :class:`Sweep` from the parsed TOML ``data`` (``path``: for messages and relative
    bases).  ``check_fmus``: check component parameter names against the FMUs' model descriptions
    (MissingFMUError when an FMU is absent)."""
    where = f"sweep file {str(path)!r}" if path else "sweep"
    unknown = set(data) - _SECTIONS
    if unknown:
        raise InputError(f"{where}: unknown section(s) {sorted(unknown)}; known: {sorted(_SECTIONS)}")
    head = data.get("sweep")
    if not isinstance(head, dict):
        raise InputError(f"{where}: missing [sweep] table (base = SCENARIO|FILE, ...)")
    bad = set(head) - _SWEEP_KEYS
    if bad:
        raise InputError(f"{where}: [sweep] unknown key(s) {sorted(bad)}; known: {sorted(_SWEEP_KEYS)}")
    if "base" not in head:
        raise InputError(f"{where}: [sweep] needs base = a scenario name, scenario .toml, .ssp or .ssd")
    sw = Sweep(name=str(head.get("name") or (path.stem if path else "sweep")), path=path,
               base=_base_of(head["base"], f"{where}: [sweep]", path), description=str(head.get("description", "")),
               fmu_dir=Path(fmu_dir))
    for k in ("name", "description", "isolation", "machine_scope"):
        if k in head and not isinstance(head[k], str):
            raise InputError(f"{where}: [sweep] {k} must be a string, got {head[k]!r}")
    if "controller" in head:
        _check_value(f"{where}: [sweep] controller", Param("controller", "controller"), head["controller"])
        sw.controller = head["controller"]
    for k in ("stop_time", "step_size", "timeout"):
        if k in head:
            setattr(sw, k, _number(f"{where}: [sweep] {k}", head[k], positive=True))
    sw.isolation = head.get("isolation", "worker")
    if sw.isolation not in ISOLATIONS:
        raise InputError(f"{where}: [sweep] isolation must be one of {ISOLATIONS}, got {sw.isolation!r}")
    sw.machine_scope = head.get("machine_scope", "all")
    if sw.machine_scope not in MACHINE_SCOPES:
        raise InputError(f"{where}: [sweep] machine_scope must be one of {MACHINE_SCOPES}, got {sw.machine_scope!r}")
    if "metrics" in head:
        m = head["metrics"]
        if not (isinstance(m, list) and m and all(isinstance(x, str) for x in m)):
            raise InputError(f"{where}: [sweep] metrics must be a list of metric names, got {m!r}")
        sw.metrics = tuple(m)

    for section in ("fixed", "grid", "list", "lhs"):
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise InputError(f"{where}: [{section}] must be a table, got {table!r}")
        for name, raw in table.items():
            if section == "lhs" and name in ("samples", "seed"):
                continue
            w = f"{where}: [{section}] {name!r}"
            if name in sw.params:
                raise InputError(f"{w}: {name!r} is given twice (a name belongs to one of fixed, grid, list, lhs)")
            prm, values = _entry(w, name, raw, section)
            sw.params[name] = prm
            if section == "fixed":
                _check_value(w, prm, values)
                sw.fixed[name] = values
            elif section == "lhs":
                sw.lhs[name] = values
            else:
                for i, v in enumerate(values):
                    _check_value(f"{w}[{i}]", prm, v)
                (sw.grid if section == "grid" else sw.zipped)[name] = values
    lens = {k: len(v) for k, v in sw.zipped.items()}
    if len(set(lens.values())) > 1:
        raise InputError(f"{where}: [list] entries must have the same length (they are zipped), got {lens}")
    lhs = data.get("lhs", {})
    if sw.lhs or "samples" in lhs:
        n, seed = lhs.get("samples"), lhs.get("seed", 0)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise InputError(f"{where}: [lhs] samples must be an integer >= 1, got {n!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise InputError(f"{where}: [lhs] seed must be an integer >= 0, got {seed!r}")
        if not sw.lhs:
            raise InputError(f"{where}: [lhs] has samples but no parameter range")
        sw.samples, sw.seed = n, seed
    if not sw.varied:
        raise InputError(f"{where}: nothing is varied: give at least one entry in [grid], [list] or [lhs]")
    sw.plots = _plots(where, data.get("plot", []), sw)
    _check_targets(where, sw, check_fmus)
    expand(sw)  # repeated points are bad input, found here
    return sw


def _plots(where: str, raw, sw: Sweep) -> list[dict]:
    items = [raw] if isinstance(raw, dict) else raw
    if not isinstance(items, list):
        raise InputError(f"{where}: [[plot]] must be tables, got {raw!r}")
    out = []
    for i, p in enumerate(items):
        w = f"{where}: [[plot]] {i}"
        if not isinstance(p, dict):
            raise InputError(f"{w}: must be a table, got {p!r}")
        bad = set(p) - {"kind", "x", "y", "group", "label", "reference", "file", "title"}
        if bad:
            raise InputError(f"{w}: unknown key(s) {sorted(bad)}; known: kind, x, y, group, label, reference, "
                             f"file, title")
        kind = p.get("kind", "scatter")
        if kind not in _PLOT_KINDS:
            raise InputError(f"{w}: kind must be one of {_PLOT_KINDS}, got {kind!r}")
        for k in ("x", "y"):
            if not isinstance(p.get(k), str):
                raise InputError(f"{w}: {k} must name a metric or a parameter, got {p.get(k)!r}")
        for k in ("group", "label"):
            if k in p and p[k] not in sw.params:
                raise InputError(f"{w}: {k} = {p[k]!r} is not a parameter of the sweep ({sorted(sw.params)})")
        if "reference" in p and p["reference"] not in _REFERENCES:
            raise InputError(f"{w}: reference must be one of {_REFERENCES}, got {p['reference']!r}")
        f = p.get("file", f"{kind}_{i}.png" if len(items) > 1 else f"{kind}.png")
        if not isinstance(f, str) or "/" in f or not f.endswith(".png"):
            raise InputError(f"{w}: file must be a plain .png file name, got {f!r}")
        out.append({**p, "kind": kind, "file": f})
    return out


# ----------------------------------------------------------------------------- targets
def _machine_of(sw: Sweep) -> str | None:
    """The base system's machine (the scenario's, or the one every machine-carrying component shares)."""
    from cosim.scenarios import scenario

    if not sw.base.endswith((".ssp", ".ssd")):
        sc = scenario(sw.base)
        return str(sw.fixed.get("scenario.machine", sc.machine))
    machines = {c.parameters.get("machine") for c in _base_system(sw).components
                if isinstance(c.parameters.get("machine"), str)}
    return machines.pop() if len(machines) == 1 else None


def _base_system(sw: Sweep):
    from cosim.runs import load_source

    src = load_source(sw.base, controller=sw.controller, fmu_dir=sw.fmu_dir)
    src.cleanup()
    return src.system


def machine_entry(data: dict, name: str):
    """The machine-file entry of ``machine.SECTION.KEY[.SUB]`` in the parsed machine TOML ``data``
    (a dict with ``value``) or None."""
    node = data
    for part in name.split(".")[1:]:
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node if isinstance(node, dict) and "value" in node else None


def _check_targets(where: str, sw: Sweep, check_fmus: bool) -> None:
    kinds = {p.target for p in sw.params.values()}
    is_scenario = not sw.base.endswith((".ssp", ".ssd"))
    for prm in sw.params.values():
        if prm.target == "scenario":
            f = prm.name.split(".", 1)[1]
            if not is_scenario:
                raise InputError(f"{where}: {prm.name!r}: scenario fields apply to scenario bases, not {sw.base!r}")
            if f not in SCENARIO_FIELDS:
                raise InputError(f"{where}: {prm.name!r}: not a scenario field; known: "
                                 f"{['scenario.' + s for s in SCENARIO_FIELDS]}")
    if "machine" in kinds:
        if "scenario.machine" in sw.grid or "scenario.machine" in sw.zipped or "scenario.machine" in sw.lhs:
            raise InputError(f"{where}: machine values cannot be varied together with scenario.machine")
        machine = _machine_of(sw)
        if machine is None:
            raise InputError(f"{where}: machine values need one machine file shared by the base system's "
                             f"components; {sw.base!r} has none or several")
        from models.machines import ParameterError

        from cosim.sweep.machines import machine_file

        try:
            data = machine_file(machine)
        except ParameterError as exc:
            raise InputError(f"{where}: {exc}") from None
        for prm in sw.params.values():
            if prm.target == "machine" and machine_entry(data, prm.name) is None:
                raise InputError(f"{where}: {prm.name!r}: machine {machine!r} has no value "
                                 f"{prm.name.split('.', 1)[1]!r}")
    comps = [p for p in sw.params.values() if p.target == "component"]
    if comps or "load_scale" in kinds:
        system = _base_system(sw)
        names = {c.name: c for c in system.components}
        if "load_scale" in kinds and not isinstance(names.get("duty") and names["duty"].parameters.get("table"), str):
            raise InputError(f"{where}: load_scale needs a component 'duty' with a table parameter in {sw.base!r}")
        for prm in comps:
            comp, par = prm.name.split(".", 1)
            if comp not in names:
                raise InputError(f"{where}: {prm.name!r}: the base system has no component {comp!r}; "
                                 f"components: {sorted(names)}")
            if check_fmus:
                declared = _fmu_parameters(Path(names[comp].fmu))
                if par not in declared:
                    raise InputError(f"{where}: {prm.name!r}: {Path(names[comp].fmu).name} has no parameter "
                                     f"{par!r}; parameters: {sorted(declared)}")


def _fmu_parameters(fmu: Path) -> set[str]:
    if not fmu.is_file():
        raise MissingFMUError(f"FMU {str(fmu)!r} not found (build them: python build_fmu.py)")
    from fmpy import read_model_description

    try:
        md = read_model_description(str(fmu), validate=False)
    except Exception as exc:  # noqa: BLE001 - any unreadable FMU
        raise MissingFMUError(f"FMU {str(fmu)!r} cannot be read: {exc}") from None
    return {v.name for v in md.modelVariables if v.causality == "parameter"}
