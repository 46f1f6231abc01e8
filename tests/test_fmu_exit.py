"""Process exit after loading and freeing several of the project's FMUs: exit code 0.

A Python process that had loaded and freed several pythonfmu-based FMUs
(cosim.master.simulate, fmpy.simulate_fmu) sometimes died at interpreter exit,
after all its output, with glibc's "corrupted double-linked list" (SIGABRT,
exit code 134).  Root cause (docs/fmu.md, "Process exit"): pythonfmu 0.7's
library releases its static ``std::shared_ptr<PyState>`` in its ELF destructor
(``finalizePythonInterpreter``), which at exit() runs *after* the C++ static
destructor of that same shared_ptr has freed the control block: the use count
is decremented inside freed memory (the malloc ``bk`` pointer of a binned
chunk), and the next free that unlinks a neighbour aborts.  Every copy of
pythonfmu's library still mapped at exit does this once (each extracted FMU
brings its own copy, kept with RTLD_NODELETE by the shim).  The shim now
releases the pointer in an exit handler that runs first (imhyd_shim.c,
``release_pystate``).

Measured before the fix (same machine, FMUs built from the same tree with the
previous shim): ``python -m cosim boom`` aborted in 2 of 17 runs;
the reproducer below (:data:`REPRO`) in 1 of 40 runs (smaller variants: 5 of
80); valgrind reported
"Invalid read of size 4 at finalizePythonInterpreter ... 8 bytes inside a
block of size 128 free'd" once per loaded library copy in 100 % of the runs
(11 errors with 11 copies loaded).  After: 0 of 20 boom runs, 0 of 40 reproducer runs,
no such valgrind error.  The abort itself depends on the heap layout at exit
(a few % per run), so the repeated-run test only catches a regression with
some probability; the valgrind test catches it every time.

Stress from the command line (builds nothing; give a folder of built FMUs):

    .venv/bin/python tests/test_fmu_exit.py --fmu-dir build/fmu --runs 40
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: child process: the boom experiment's two systems through the master (each
#: simulate() extracts its four FMUs afresh: four more library copies), then
#: plain fmpy.simulate_fmu of several FMUs in sequence (one copy per call).
REPRO = r"""
import sys
from pathlib import Path

fmu_dir = Path(sys.argv[1])
from cosim.experiments import boom_systems
from cosim.master import simulate

for name, system in boom_systems(fmu_dir).items():
    res = simulate(system, stop_time=0.02, progress=False)
    assert len(res.time) == 21, (name, len(res.time))

import fmpy

for rep in range(2):
    for name in ("DutyCycle", "Pump", "RigidMass", "Actuator", "FlexibleBeam"):
        r = fmpy.simulate_fmu(str(fmu_dir / (name + ".fmu")), stop_time=0.002, step_size=1e-3,
                              output_interval=1e-3)
        assert len(r) == 3, (name, len(r))
print("REPRO DONE", flush=True)
"""

#: the smallest case for valgrind: one FMU, one fmpy run, one library copy
ONE_FMU = r"""
import sys
import fmpy

r = fmpy.simulate_fmu(sys.argv[1], stop_time=0.002, step_size=1e-3, output_interval=1e-3)
print("REPRO DONE", len(r), flush=True)
"""

#: ld.so's SSE strncmp reads 8 bytes at a time past short strdup'ed RPATH
#: strings (dlopen of extension modules): a known false positive, unrelated
VALGRIND_SUPP = """{
   ldso-rpath-strncmp
   Memcheck:Addr8
   fun:strncmp
   fun:is_dst
}
"""


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def run_repro(fmu_dir: Path, script: Path, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(script), str(fmu_dir)], capture_output=True, text=True,
                          cwd=ROOT, env=_env(), timeout=timeout)


@pytest.mark.slow
def test_repeated_runs_exit_zero(fmu_dir, tmp_path):
    """12 processes, each loading 18 FMU library copies: every one exits with 0."""
    script = tmp_path / "repro.py"
    script.write_text(REPRO)
    codes = []
    for i in range(12):
        res = run_repro(fmu_dir, script)
        assert "REPRO DONE" in res.stdout, res.stderr[-3000:]  # the work itself succeeded
        codes.append(res.returncode)
        assert res.returncode == 0, (f"run {i}: exit code {res.returncode} after the work was done "
                                     f"(134 = SIGABRT); stderr: {res.stderr[-1500:]}")
    assert codes == [0] * 12


@pytest.mark.slow
def test_no_use_after_free_at_exit_under_valgrind(fmu_dir, tmp_path):
    """Memcheck sees no invalid access at all (pythonfmu's exit path included).

    Before the fix: "Invalid read of size 4 at finalizePythonInterpreter (in
    .../binaries/linux64/pythonfmu-export.so) ... Address is 8 bytes inside a
    block of size 128 free'd ... by __run_exit_handlers" in every run.
    """
    if shutil.which("valgrind") is None:
        if os.environ.get("IMHYD_REQUIRE_VALGRIND"):  # .ci/run installs it: a silent skip would hide a regression
            pytest.fail("valgrind is required here (IMHYD_REQUIRE_VALGRIND=1) but not installed")
        pytest.skip("valgrind not installed (apt-get install valgrind)")
    script = tmp_path / "one.py"
    script.write_text(ONE_FMU)
    supp = tmp_path / "ldso.supp"
    supp.write_text(VALGRIND_SUPP)
    log = tmp_path / "valgrind.log"
    env = _env()
    env["PYTHONMALLOC"] = "malloc"  # every object through malloc: memcheck sees each block
    res = subprocess.run(["valgrind", "--error-exitcode=99", "--undef-value-errors=no", "--num-callers=16",
                          f"--suppressions={supp}", f"--log-file={log}",
                          sys.executable, str(script), str(fmu_dir / "DutyCycle.fmu")],
                         capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    text = log.read_text()
    assert "REPRO DONE" in res.stdout, res.stderr[-3000:]
    assert "finalizePythonInterpreter" not in text, text[-4000:]
    assert res.returncode == 0, f"exit code {res.returncode}; valgrind log:\n{text[-4000:]}"


DOUBLE_FREE_STATE = r"""
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

md = read_model_description(sys.argv[1])
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]),
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="st")
s.instantiate()
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
for i in range(200):
    state = s.getFMUstate()
    s.freeFMUstate(state)
    assert state.value is None, state      # the shim cleared the host's pointer
    s.freeFMUstate(state)                  # so a second free is a no-op, not a second Py_DECREF
s.doStep(0.0, 1e-3)
s.terminate()
s.freeInstance()
print("REPRO DONE", flush=True)
"""


def test_double_free_fmu_state_is_a_noop(fmu_dir, tmp_path):
    """fmi2FreeFMUstate nulls the state pointer: freeing the same variable twice is harmless.

    pythonfmu alone Py_DECREFs the state object again on the second call (a
    freed dict released twice); the shim turns the second call into the FMI
    2.0 no-op for a NULL state.
    """
    script = tmp_path / "state.py"
    script.write_text(DOUBLE_FREE_STATE)
    res = subprocess.run([sys.executable, str(script), str(fmu_dir / "Actuator.fmu")], capture_output=True,
                         text=True, cwd=ROOT, env=_env(), timeout=120)
    assert "REPRO DONE" in res.stdout and res.returncode == 0, (res.returncode, res.stderr[-3000:])


def main(argv=None) -> int:
    """Stress: run the reproducer N times against a folder of built FMUs, count bad exits."""
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmu"))
    ap.add_argument("--runs", type=int, default=40)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "repro.py"
        script.write_text(REPRO)
        bad = 0
        for i in range(args.runs):
            res = run_repro(Path(args.fmu_dir).resolve(), script)
            done = "REPRO DONE" in res.stdout
            if res.returncode != 0 or not done:
                bad += 1
                last = (res.stderr.strip().splitlines() or [""])[-1]
                print(f"run {i + 1}: exit {res.returncode}, work done: {done}: {last}", flush=True)
        print(f"bad exits: {bad} of {args.runs}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
