"""Other SSP engines on our exported systems: ``ecos`` (native, from the ecospy wheel) and libcosim
(PyPI ``libcosimpy``).  Used by the tests and by hand::

    python -m cosim export-ssp crowd_air crowd.ssp
    python -m cosim.system.engines ecos crowd.ssp --out results/ecos       # -> results/ecos/crowd.csv
    python -m cosim.system.engines libcosim crowd.ssp --out crowd_libcosim.csv
    python -m cosim.system.engines ecos-path                                # the ecos executable

ecos: ecospy ships the ``ecos`` program (and ``proxyfmu``) without the executable bit and puts no
``ecos`` command on PATH; :func:`ecos_executable` copies both into a cache folder
(``$XDG_CACHE_HOME/imhydraulics/ecos-<version>``, default ``~/.cache``) with the bit set.  ecos
needs ``libtbb12`` (``apt-get install -y libtbb12``).  It takes the stop time and step size on its
command line (its default stop time is 1 s, whatever the SSD says): :func:`run_ecos` passes the
SSD's DefaultExperiment stopTime and our step size, and ``--parameterSet initialValues``.

libcosim: runs the FMUs inside the Python process that loads ``libcosimpy`` (its C library is loaded
with ctypes).  Our FMUs are pythonfmu FMUs: in a process that already has a Python interpreter
their shim uses that interpreter (docs/fmu.md), so *that* interpreter must import numpy and scipy
(the FMUs carry the project's ``models`` package in their resources).  Run it with the project's
venv (``.venv/bin/python``), or, from another CPython of the same version as the one the FMUs were
built with, put the venv's site-packages on ``PYTHONPATH``
(``PYTHONPATH=.venv/lib/python3.11/site-packages python3 ...``).  Without them fmi2Instantiate
fails with "ModuleNotFoundError: No module named 'numpy'" in libcosim's log and
``CosimExecution.from_ssp_file`` with "Unable to create execution from path".
:func:`run_libcosim` runs it in a child process of ``sys.executable`` with this interpreter's
site-packages on PYTHONPATH (a crash of the engine does not take the caller down).  libcosim takes the step size from the SSD's
``com.opensimulationplatform`` annotation (written by :mod:`cosim.system.ssp`) and applies each
component's first parameter set.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import stat
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

from cosim.errors import ImhydError

class EngineUnavailable(ImhydError):
    """The engine is not installed or does not start here (the reason is the message)."""


# ----------------------------------------------------------------------------- the SSD's experiment
def experiment(path: Path | str) -> tuple[float, float, float]:
    """``(start, stop, step)`` of an .ssp/.ssd: DefaultExperiment and our (or OSP's) step size."""
    from cosim.system import ssp, xmlsafe

    path = Path(path)
    if path.suffix.lower() == ".ssp":
        with zipfile.ZipFile(path) as zf:
            data = zf.read("SystemStructure.ssd")
    else:
        data = path.read_bytes()
    root = xmlsafe.parse(data, str(path))
    de = root.find("ssd:DefaultExperiment", xmlsafe.NS)
    start = float(de.get("startTime", "0")) if de is not None else 0.0
    stop = float(de.get("stopTime", "1")) if de is not None and de.get("stopTime") else 1.0
    step = ssp._step_size(root, ssp._legacy(root), ssp._Ctx(str(path), None))
    return start, stop, step


# ----------------------------------------------------------------------------- ecos
def _ecospy_binaries() -> Path:
    import importlib.util

    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise EngineUnavailable("ecospy is not installed (pip install ecospy; it needs apt-get install -y libtbb12)")
    d = Path(list(spec.submodule_search_locations)[0]) / "binaries"
    if not (d / "ecos").is_file():
        raise EngineUnavailable(f"ecospy has no Linux ecos binary in {d}")
    return d


def ecos_executable(cache_dir: Path | str | None = None) -> Path:
    """An executable copy of ecospy's ``ecos`` (with ``proxyfmu`` beside it); checks that it starts."""
    src = _ecospy_binaries()
    if cache_dir is None:
        try:
            from importlib.metadata import version

            ver = version("ecospy")
        except Exception:  # noqa: BLE001
            ver = "unknown"
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        cache_dir = base / "imhydraulics" / f"ecos-{ver}"
    d = Path(cache_dir)
    d.mkdir(parents=True, exist_ok=True)
    for name in ("ecos", "proxyfmu"):
        s, t = src / name, d / name
        if not s.is_file():
            continue
        if not t.is_file() or t.stat().st_size != s.stat().st_size or t.stat().st_mtime < s.stat().st_mtime:
            tmp = d / f".{name}.{os.getpid()}"
            shutil.copyfile(s, tmp)
            os.chmod(tmp, os.stat(tmp).st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
            os.replace(tmp, t)
    exe = d / "ecos"
    try:
        res = subprocess.run([str(exe), "--version"], capture_output=True, text=True, timeout=60)
    except OSError as exc:
        raise EngineUnavailable(f"ecos does not start: {exc}") from None
    if res.returncode != 0:
        raise EngineUnavailable(f"ecos does not start (libtbb12 missing? apt-get install -y libtbb12): "
                                f"{res.stderr.strip() or res.stdout.strip()}")
    return exe


def ecos_command(ssp_path: Path | str, *, stop_time: float | None = None, step_size: float | None = None,
                 parameter_set: str | None = "initialValues", executable: Path | None = None) -> list[str]:
    """The ecos command line that runs an exported system as the SSD describes it."""
    start, stop, step = experiment(ssp_path)
    cmd = [str(executable or ecos_executable()), "simulate", "--path", str(ssp_path),
           "--startTime", repr(start), "--stopTime", repr(stop_time if stop_time is not None else stop),
           "--stepSize", repr(step_size if step_size is not None else step), "--noParallel", "-l", "warn"]
    if parameter_set:  # ecos applies no parameter set unless named
        cmd += ["--parameterSet", parameter_set]
    return cmd


def _native_env() -> dict:
    env = dict(os.environ)
    env.pop("LD_PRELOAD", None)  # the point of a native host: nothing preloaded
    return env


def run_ecos(ssp_path: Path | str, out_dir: Path | str, *, stop_time: float | None = None,
             step_size: float | None = None, parameter_set: str | None = "initialValues",
             executable: Path | None = None, timeout: float = 1800) -> Path:
    """Run ``ecos simulate`` in ``out_dir``; the CSV it writes there."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cmd = ecos_command(Path(ssp_path).resolve(), stop_time=stop_time, step_size=step_size,
                       parameter_set=parameter_set, executable=executable)
    res = subprocess.run(cmd, cwd=out, capture_output=True, text=True, timeout=timeout, env=_native_env())
    if res.returncode != 0:
        raise ImhydError(f"ecos exit {res.returncode}: {res.stdout[-2000:]}{res.stderr[-2000:]}")
    csvs = sorted(out.glob("*.csv"), key=lambda p: p.stat().st_mtime)
    if not csvs:
        raise ImhydError(f"ecos wrote no CSV in {out}")
    return csvs[-1]


def read_ecos_csv(path: Path | str) -> dict[str, list[float]]:
    """ecos's CSV as ``{"time": [...], "instance.variable": [...]}`` (Real columns)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head = [h.strip() for h in rows[0]]
    out = {}
    for j, h in enumerate(head):
        if h == "time" or "[REAL]" in h:
            key = h.replace("[REAL]", "").replace("::", ".") if "::" in h else h
            out[key] = [float(r[j]) for r in rows[1:]]
    return out


# ----------------------------------------------------------------------------- libcosim
def libcosim_available() -> str | None:
    """None when libcosimpy can be imported here, else the reason."""
    try:
        import libcosimpy.CosimExecution  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - a missing shared library raises OSError
        return f"libcosimpy cannot be imported ({type(exc).__name__}: {exc}); pip install libcosimpy"
    return None


def child_env() -> dict:
    """Environment for a Python process that hosts our FMUs: this interpreter's site-packages on
    PYTHONPATH (numpy and scipy importable even from another CPython of the same version)."""
    env = _native_env()
    paths = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    if env.get("PYTHONPATH"):
        paths.append(env["PYTHONPATH"])
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
    return env


_LIBCOSIM_CHILD = r"""
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimEnums import CosimVariableType
args = json.loads(sys.argv[1])
log_output_level(CosimLogLevel.WARNING)
ex = CosimExecution.from_ssp_file(args["path"])
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
want = {}
for name in args["variables"]:
    inst, var = name.split(".", 1)
    if inst not in slaves:
        raise SystemExit(f"libcosim: no instance {inst!r} (has {sorted(slaves)})")
    idx = slaves[inst]
    refs = {v.name.decode(): v for v in ex.slave_variables(idx)}
    if var not in refs or CosimVariableType(refs[var].type) != CosimVariableType.REAL:
        raise SystemExit(f"libcosim: {name} is not a Real variable")
    want.setdefault(idx, []).append((name, refs[var].reference))
out = {"time": []}
out.update({n: [] for n in args["variables"]})
h = args["step"]
n = int(round(args["stop"] / h))
for k in range(1, n + 1):
    if not ex.step(1):
        raise SystemExit(f"libcosim: step {k} failed")
    out["time"].append(k * h)
    for idx, pairs in want.items():
        vals = obs.last_real_values(idx, [r for _, r in pairs])
        for (name, _), v in zip(pairs, vals):
            out[name].append(v)
with open(args["out"], "w") as f:
    json.dump(out, f)
"""


def run_libcosim(ssp_path: Path | str, variables: list[str], *, stop_time: float | None = None,
                 python: str | None = None, timeout: float = 1800) -> dict[str, list[float]]:
    """Run an .ssp/.ssd in libcosim (a child process of ``python``, default this interpreter) and
    return ``{"time": [h, 2h, ...], "instance.variable": [...]}``, the values after each step."""
    reason = libcosim_available() if python is None else None
    if reason:
        raise EngineUnavailable(reason)
    _, stop, step = experiment(ssp_path)
    with tempfile.TemporaryDirectory(prefix="imhyd-libcosim-") as tmp:
        out = Path(tmp) / "out.json"
        args = {"path": str(Path(ssp_path).resolve()), "variables": list(variables),
                "stop": float(stop_time if stop_time is not None else stop), "step": step, "out": str(out)}
        res = subprocess.run([python or sys.executable, "-c", _LIBCOSIM_CHILD, json.dumps(args)], cwd=tmp,
                             capture_output=True, text=True, timeout=timeout, env=child_env())
        if res.returncode != 0 or not out.is_file():
            raise ImhydError(f"libcosim exit {res.returncode}: {res.stdout[-2000:]}{res.stderr[-2000:]}")
        return json.loads(out.read_text())


# ----------------------------------------------------------------------------- command line
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cosim.system.engines", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("ecos-path", help="print the path of an executable ecos (copied from ecospy)")
    e = sub.add_parser("ecos", help="run an .ssp/.ssd in ecos as its SSD describes it")
    e.add_argument("ssp")
    e.add_argument("--out", default=".", help="folder for ecos's CSV (default: here)")
    e.add_argument("--stop-time", type=float)
    e.add_argument("--print-command", action="store_true", help="print the command instead of running it")
    lc = sub.add_parser("libcosim", help="run an .ssp/.ssd in libcosim, write the Real outputs as CSV")
    lc.add_argument("ssp")
    lc.add_argument("--out", required=True, help="CSV file")
    lc.add_argument("--stop-time", type=float)
    lc.add_argument("--var", action="append", help="instance.variable (default: every connected output)")
    a = p.parse_args(argv)
    try:
        if a.cmd == "ecos-path":
            print(ecos_executable())
        elif a.cmd == "ecos":
            if a.print_command:
                print(" ".join(ecos_command(a.ssp, stop_time=a.stop_time)))
            else:
                print(f"wrote {run_ecos(a.ssp, a.out, stop_time=a.stop_time)}")
        else:
            variables = a.var or _connected_outputs(a.ssp)
            data = run_libcosim(a.ssp, variables, stop_time=a.stop_time)
            keys = ["time"] + variables
            with open(a.out, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(keys)
                w.writerows(zip(*(data[k] for k in keys)))
            print(f"wrote {a.out}")
    except ImhydError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


def _connected_outputs(path) -> list[str]:
    from cosim.system import ssp

    with tempfile.TemporaryDirectory() as tmp:
        s = ssp.read_ssp(path, tmp) if str(path).lower().endswith(".ssp") else ssp.read_ssd(path)
    return sorted({c.src for c in s.connections})


if __name__ == "__main__":
    raise SystemExit(main())
