"""imhydraulics co-simulation engine on fmpy.

Parts (docs/architecture.md): :mod:`cosim.system` (System, SSP in/out),
:mod:`cosim.execution` (instances, initialization), :mod:`cosim.algorithms`
(Gauss-Seidel, Jacobi), :mod:`cosim.observers` (recorder, progress,
divergence), :mod:`cosim.master` (``simulate``), :mod:`cosim.runs` (``run``:
scenario or SSP to results and metrics), :mod:`cosim.errors` (failures and exit
codes), :mod:`cosim.cli` (``python -m cosim``).

``cosim.run`` and ``cosim.simulate`` are imported on first use, so that
``import cosim`` stays light.
"""

__all__ = ["run", "simulate"]


def __getattr__(name):
    if name == "run":
        from cosim.runs import run

        return run
    if name == "simulate":
        from cosim.master import simulate

        return simulate
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
