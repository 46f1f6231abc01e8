"""Valve control plots (figs. 2.9-2.16) and force-speed capability curves (figs. 6.4, 6.6,
8.9) for a machine file.

    python -m models.modes.plots --machine telehandler_extender --out DIR

writes into DIR:

* ``valve_control_<MODE>.png`` for PE, PR, HSRE, LSRE, LSRR: K_eq contours over
  (K_a, K_b) in LPH/sqrt(MPa), the alpha_opt line, the physical opening limits and the
  pressure threshold lines (minimum chamber pressure p_cav and maximum p_chamber_max, eq.
  2.32-2.35) for one operating point (``--load``, ``--speed``; default 30 % of the mode's
  stall force and 40 % of its capability speed), with the operating point chosen by
  :func:`models.modes.valve_openings`;
* ``capability_pe_hsre.png`` (fig. 6.4, with the numerical PE/HSRE switch point),
  ``capability_pe_lsre.png`` (fig. 6.6), ``capability_phsre.png`` (fig. 8.9: PHSRE for
  several K_bt/K_sb splits between PE and HSRE).

Exit code 0 on success, 2 on bad arguments (unknown machine, bad numbers).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from models import units
from models.machines import ParameterError, load_machine

__all__ = ["main", "valve_control_plot", "capability_plots"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def valve_control_plot(machine, mode, out_path, *, F=None, v=None, p_s=None, p_r=None):
    """Draw the valve control plot of a discrete ``mode`` for ``machine`` to ``out_path``."""
    import numpy as np

    from models.modes import Mode, alpha_opt, cavitation_load, chamber_pressures, p_eq, valve_openings
    from models.modes.capability import capability_point, max_force

    plt = _plt()
    m = Mode(mode)
    cyl = machine.cylinder
    A_a, A_b, R = cyl.A_a, cyl.A_b, cyl.R
    p_s = machine.pump.p_max if p_s is None else p_s
    p_r = machine.return_line.p_crack if p_r is None else p_r
    kmax = {"sa": machine.valves.sa.K_max, "sb": machine.valves.sb.K_max,
            "at": machine.valves.at.K_max, "bt": machine.valves.bt.K_max}
    na, nb = m.valves
    Ka_max, Kb_max = kmax[na], kmax[nb]
    D = m.D
    if F is None:
        Fs = max_force(m, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
        if m in (Mode.LSRE, Mode.LSRR):
            # an overrunning load that cavitates at alpha_opt, to show the threshold
            F = -D * 0.6 * cavitation_load(m, alpha_opt(R), A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
        else:
            F = D * 0.3 * Fs
    if v is None:
        vc = capability_point(m, D * F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r,
                              Q_max=machine.pump.q_max, K_max=min(Ka_max, Kb_max))
        v = D * 0.4 * (vc if vc > 0 else 0.1)
    peq = p_eq(m, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
    u = units.LPH_PER_SQRT_MPA
    ka = np.linspace(1.0, 1.15 * Ka_max / u, 220)
    kb = np.linspace(1.0, 1.15 * Kb_max / u, 220)
    KA, KB = np.meshgrid(ka, kb)
    KEQ = KA * KB / np.sqrt(KA ** 2 + R ** 3 * KB ** 2)
    fig, ax = plt.subplots(figsize=(7, 6))
    cs = ax.contour(KA, KB, KEQ, levels=10, colors="0.5", linewidths=0.8)
    ax.clabel(cs, fmt="%.0f", fontsize=7)
    a_opt = alpha_opt(R)
    ax.plot(ka, ka / a_opt, "g-", lw=2, label=f"alpha_opt = R^(3/4) = {a_opt:.3f}")
    ax.axvline(Ka_max / u, color="k", lw=1.5, ls="-", label="K_a max (physical)")
    ax.axhline(Kb_max / u, color="k", lw=1.5, ls="--", label="K_b max (physical)")
    title = f"{machine.name}: {m.name}, F = {F / 1e3:.1f} kN, v_cmd = {v:.3f} m/s"
    if peq > 0:
        keq_req = A_b * abs(v) / math.sqrt(peq) / u
        ax.contour(KA, KB, KEQ, levels=[keq_req], colors="b", linewidths=2)
        ax.plot([], [], "b-", lw=2, label=f"K_eq for v_cmd ({keq_req:.0f})")
        # pressure threshold lines: on the K_eq curve every alpha gives fixed pressures;
        # draw the alpha lines where p_in = p_cav and p = p_chamber_max
        alphas = np.exp(np.linspace(math.log(0.05), math.log(50.0), 400))
        pin, pmx = [], []
        for a in alphas:
            pa, pb = chamber_pressures(m, a, F=F, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)
            pin.append(pa if D > 0 else pb)
            pmx.append(max(pa, pb))
        pin, pmx = np.array(pin), np.array(pmx)
        for arr, thr, col, lab in ((pin, machine.control.p_cav, "r", "inlet p = p_cav (cavitation)"),
                                   (pmx, machine.control.p_chamber_max, "m", "p = p_chamber_max")):
            s = np.sign(arr - thr)
            idx = np.nonzero(np.diff(s))[0]
            for i in idx[:1]:
                a = alphas[i]
                K_b = keq_req * math.sqrt(a * a + R ** 3) / a
                ax.plot([a * K_b], [K_b], "o", color=col)
                ax.plot(ka, ka / a, color=col, ls=":", lw=1.5, label=f"{lab}: alpha = {a:.2f}")
        # thesis-style threshold lines (eq. 2.32-2.35): inlet opening giving p_in = p_cav,
        # outlet opening giving p_out = p_chamber_max, at the commanded speed
        S_a, S_b = m.S_a, m.S_b
        # (node pressure, area, line of its opening, chamber): K_a on the x axis, K_b on the y axis
        head = (p_s if S_a > 0 else p_r, A_a, ax.axvline, "p_a")
        rod = (p_s if S_b > 0 else p_r, A_b, ax.axhline, "p_b")
        inlet, outlet = (head, rod) if D > 0 else (rod, head)  # extending: inlet = head (K_a)
        dp_in, dp_out = inlet[0] - machine.control.p_cav, machine.control.p_chamber_max - outlet[0]
        for (_, A, line, p), dp, color, label in ((inlet, dp_in, "r", "Kin_th: {} = p_cav (eq. 2.34)"),
                                                   (outlet, dp_out, "m", "Kout_th: {} = p_max (eq. 2.35)")):
            if dp > 0:
                line(A * abs(v) / math.sqrt(dp) / u, color=color, ls="-.", lw=1, label=label.format(p))
        res = valve_openings(m, v, F=F, p_s=p_s, p_r=p_r, machine=machine)
        if res.K_a > 0:
            ax.plot([res.K_a / u], [res.K_b / u], "k*", ms=14,
                    label=f"operating point ({res.limit}), v = {res.v:.3f}")
    else:
        title += " (mode cannot drive this load)"
    ax.set_xlim(0, ka[-1])
    ax.set_ylim(0, kb[-1])
    ax.set_xlabel(f"K_a = K_{na} [LPH/sqrt(MPa)]")
    ax.set_ylabel(f"K_b = K_{nb} [LPH/sqrt(MPa)]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out_path, dpi=100)
    plt.close(fig)


def _finish_capability(plt, fig, ax, title, path, **legend):
    """Axes labels, title, legend and grid of a force-speed plot; save, close, return the path."""
    ax.set_xlabel("Velocity [m/s]")
    ax.set_ylabel("Force [kN]")
    ax.set_title(title)
    ax.legend(**legend)
    ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def capability_plots(machine, out_dir, *, n=120):
    """Draw figs. 6.4, 6.6 and 8.9 for ``machine`` into ``out_dir``; returns the paths."""
    from models.modes import Mode
    from models.modes.capability import capability_curve, pe_hsre_switch_point

    plt = _plt()
    out_dir = Path(out_dir)
    paths = []
    A_a = machine.cylinder.A_a
    p_s = machine.pump.p_max
    # fig 6.4
    fig, ax = plt.subplots(figsize=(7, 5))
    for m, st in ((Mode.PE, "b-"), (Mode.HSRE, "r-")):
        f, v = capability_curve(m, machine, n, F_min=0.0)
        ax.plot(v, f / 1e3, st, label=m.name)
    Fsw, vsw = pe_hsre_switch_point(machine, n=n)
    ax.plot([vsw], [Fsw / 1e3], "ko", label=f"PE/HSRE switch point {Fsw / 1e3:.1f} kN, {vsw:.3f} m/s")
    paths.append(_finish_capability(plt, fig, ax, f"{machine.name}: PE and HSRE capability (fig. 6.4)",
                                    out_dir / "capability_pe_hsre.png"))
    # fig 6.6
    fig, ax = plt.subplots(figsize=(7, 5))
    for m, st in ((Mode.PE, "b-"), (Mode.LSRE, "g-")):
        f, v = capability_curve(m, machine, n, F_min=-0.5 * p_s * A_a)
        ax.plot(v, f / 1e3, st, label=m.name)
    paths.append(_finish_capability(plt, fig, ax, f"{machine.name}: PE and LSRE capability (fig. 6.6)",
                                    out_dir / "capability_pe_lsre.png"))
    # fig 8.9
    fig, ax = plt.subplots(figsize=(7, 5))
    for m, st in ((Mode.PE, "b-"), (Mode.HSRE, "r-")):
        f, v = capability_curve(m, machine, n, F_min=0.0)
        ax.plot(v, f / 1e3, st, lw=2, label=m.name)
    for a in (0.1, 0.3, 0.5, 0.7, 0.9):
        f, v = capability_curve(Mode.PHSRE, machine, n, F_min=0.0, ratio=a)
        keep = v > 0
        ax.plot(v[keep], f[keep] / 1e3, "--", lw=1, label=f"PHSRE K_bt/K_max = {a}")
    paths.append(_finish_capability(plt, fig, ax, f"{machine.name}: PE, HSRE and PHSRE capability (fig. 8.9)",
                                    out_dir / "capability_phsre.png", fontsize=7))
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m models.modes.plots", description=__doc__.split("\n\n")[0])
    ap.add_argument("--machine", required=True, help="machine name (models/machines/*.toml) or TOML path")
    ap.add_argument("--out", required=True, help="output directory (created if missing)")
    ap.add_argument("--load", type=float, default=None, help="load force for the valve control plots [N]")
    ap.add_argument("--speed", type=float, default=None, help="speed magnitude for the valve control plots [m/s]")
    ap.add_argument("--n", type=int, default=120, help="points per capability curve")
    try:
        args = ap.parse_args(argv)
    except SystemExit as e:
        return int(e.code) if e.code is not None else 2
    try:
        machine = load_machine(args.machine)
    except (FileNotFoundError, ParameterError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.n < 2 or (args.speed is not None and not (args.speed > 0 and math.isfinite(args.speed))) \
            or (args.load is not None and not math.isfinite(args.load)):
        print("error: --n must be >= 2, --speed > 0 and --load finite", file=sys.stderr)
        return 2
    out = Path(args.out)
    os.makedirs(out, exist_ok=True)
    from models.modes import DISCRETE_MODES

    written = []
    for m in DISCRETE_MODES:
        p = out / f"valve_control_{m.name}.png"
        F = None if args.load is None else args.load
        v = None if args.speed is None else m.D * args.speed
        valve_control_plot(machine, m, p, F=F, v=v)
        written.append(p)
    written += capability_plots(machine, out, n=args.n)
    for p in written:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
