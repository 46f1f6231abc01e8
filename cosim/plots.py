"""Plots of a run (PNG, matplotlib Agg): what engineers look at first.

Every figure has a title that fits its width (:func:`fit_title`) and every axis a label with its
unit (tests/test_results_provenance.py looks)."""
from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from cosim.results import RunResult  # noqa: E402
from models.modes.core import MODE_LABELS  # noqa: E402
from models.units import LPH_PER_SQRT_MPA  # noqa: E402


def _get(res: RunResult, key: str):
    return res.data.get(key)


TITLE_SIZE = 11


def fit_title(fig, text: str, fontsize: float = TITLE_SIZE):
    """``fig.suptitle(text)`` wrapped into as many lines as it takes to fit the figure's width
    (measured with the figure's renderer, not guessed from a character count); the Text."""
    room = 0.96 * fig.get_figwidth() * fig.dpi
    renderer = fig.canvas.get_renderer()
    words = len(text)
    while True:
        lines = textwrap.fill(text, max(words, 10), break_long_words=False) if words < len(text) else text
        probe = fig.text(0, 0, lines, fontsize=fontsize)
        width = probe.get_window_extent(renderer).width
        probe.remove()
        if width <= room or words <= 10:
            return fig.suptitle(lines, fontsize=fontsize)
        words = min(words - 1, int(words * room / width))


def label_stacked_axes(axes, ylabels, xlabel: str = "time [s]") -> None:
    """Label a column of axes sharing x (one y label each, ``xlabel`` on the bottom one), then
    grid each and show its legend."""
    for a, ylabel in zip(axes, ylabels):
        a.set_ylabel(ylabel)
    axes[-1].set_xlabel(xlabel)
    for a in axes:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)


def _label(name: str) -> str:
    """A legend label of a run: an FMU path shows as its file name."""
    return Path(name).name if name.endswith(".fmu") else name


def plot_run(folder: Path, res: RunResult, title: str | None = None) -> list[Path]:
    """Write overview.png (motion, pressures, valves, mode, power/energy) into ``folder``, and
    beam.png (angular velocity, tip deflection) for a flexible load."""
    t = res.time
    title = title or res.system.name
    fig, axes = plt.subplots(5, 1, figsize=(9, 12), sharex=True, layout="constrained")
    ax = axes[0]
    for key, lab, scale in (("load.x", "x [mm]", 1e3), ("load.v", "v [mm/s]", 1e3), ("duty.v_cmd", "v_cmd [mm/s]", 1e3)):
        y = _get(res, key)
        if y is not None:
            ax.plot(t, y * scale, label=lab)
    ax.set_ylabel("x [mm], v [mm/s]")
    ax.legend(loc="best", fontsize=8)
    ax = axes[1]
    for key in ("actuator.p_a", "actuator.p_b", "actuator.p_s", "actuator.p_r", "controller.p_s_cmd"):
        y = _get(res, key)
        if y is not None:
            ax.plot(t, y / 1e6, label=key.split(".", 1)[1], lw=1.0 if "cmd" not in key else 0.8,
                    ls="-" if "cmd" not in key else "--")
    ax.set_ylabel("pressure [MPa]")
    ax.legend(loc="best", fontsize=8, ncol=3)
    ax = axes[2]
    for v in ("sa", "sb", "at", "bt"):
        y = _get(res, f"actuator.K_{v}")
        if y is not None:
            ax.plot(t, y / LPH_PER_SQRT_MPA, label=f"K_{v}")
    ax.set_ylabel("valve K [LPH/sqrt(MPa)]")
    ax.legend(loc="best", fontsize=8, ncol=4)
    ax = axes[3]
    y = _get(res, "controller.mode")
    if y is not None:
        ax.step(t, y, where="post", label="mode")
    y = _get(res, "controller.fault")
    if y is not None and y.any():
        ax.step(t, y, where="post", label="fault", color="r")
    ax.set_ylabel("metering mode")
    ax.set_yticks(list(MODE_LABELS))
    ax.set_yticklabels(list(MODE_LABELS.values()), fontsize=7)
    ax = axes[4]
    y = _get(res, "actuator.P_pump")
    if y is not None:
        ax.plot(t, y / 1e3, label="pump power [kW]")
    for key, lab in (("actuator.E_pump", "pump energy [kJ]"), ("actuator.E_throttle", "throttling loss [kJ]")):
        y = _get(res, key)
        if y is not None:
            ax.plot(t, y / 1e3, label=lab)
    ax.set_ylabel("P [kW], E [kJ]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="best", fontsize=8)
    for a in axes:
        a.grid(True, alpha=0.3)
    fit_title(fig, title)
    out = [Path(folder) / "overview.png"]
    fig.savefig(out[0], dpi=90)
    plt.close(fig)
    if "load.w_tip" in res.data:
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True, layout="constrained")
        axes[0].plot(t, res.data["load.omega"], label="omega")
        axes[0].set_ylabel("angular velocity [rad/s]")
        axes[1].plot(t, res.data["load.w_tip"] * 1e3, label="w_tip")
        axes[1].set_ylabel("tip deflection [mm]")
        axes[1].set_xlabel("time [s]")
        for a in axes:
            a.grid(True, alpha=0.3)
        fit_title(fig, f"flexible load: {title}")
        out.append(Path(folder) / "beam.png")
        fig.savefig(out[-1], dpi=90)
        plt.close(fig)
    return out


def plot_compare(path: Path, runs: dict[str, RunResult], title: str = "controllers compared") -> Path:
    """Velocity, pump pressure and pump energy of several controllers on one figure; a run named
    by an FMU path is labelled with the FMU's file name."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True, layout="constrained")
    for name, res in runs.items():
        t = res.time
        for ax, key, scale in zip(axes, ("load.v", "actuator.p_s", "actuator.E_pump"), (1e3, 1e-6, 1e-3)):
            y = res.data.get(key)
            if y is not None:
                ax.plot(t, y * scale, label=_label(str(name)))
    label_stacked_axes(axes, ("v [mm/s]", "p_s [MPa]", "pump energy [kJ]"))
    fit_title(fig, title)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)
