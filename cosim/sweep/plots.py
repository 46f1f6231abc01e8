"""Plots of a sweep's table ([[plot]] entries of the sweep file): a Pareto front or a scatter.

``kind = "pareto"``: y against x of the ok points, both to be minimised (energy against stroke
time), the non-dominated points joined as the front; ``reference = "table61"`` adds the five
measured rows of the thesis's Table 6.1 (cosim.experiments.TABLE_6_1).  ``kind = "scatter"``:
y against x, one series per value of ``group``.  x and y name a metric or a parameter.
"""
from __future__ import annotations

import math
from pathlib import Path

__all__ = ["pareto_front", "write_plots", "value"]


def value(row: dict, name: str) -> float:
    """A metric or parameter of a row as a float (nan when absent or not a number)."""
    v = row.get("metrics", {}).get(name, row.get("params", {}).get(name))
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return math.nan
    return float(v)


def pareto_front(xy: list[tuple[float, float]]) -> list[int]:
    """Indices of the non-dominated points of ``xy`` (both coordinates minimised; finite points
    only), sorted by x.  A point is dominated when another is <= in both and < in one."""
    idx = sorted((i for i, (x, y) in enumerate(xy) if math.isfinite(x) and math.isfinite(y)),
                 key=lambda i: (xy[i][0], xy[i][1]))
    front, best = [], math.inf
    for i in idx:
        if xy[i][1] < best:
            front.append(i)
            best = xy[i][1]
    return front


def write_plots(folder: Path, sw, rows: list[dict]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    out = []
    for spec in sw.plots:
        x, y = spec["x"], spec["y"]
        fig, ax = plt.subplots(figsize=(7.5, 5.5))
        if spec["kind"] == "pareto":
            xy = [(value(r, x), value(r, y)) for r in ok]
            ax.plot([a for a, _ in xy], [b for _, b in xy], "o", ms=4, color="0.6", label="sweep points")
            front = pareto_front(xy)
            ax.plot([xy[i][0] for i in front], [xy[i][1] for i in front], "o-", color="C0", label="Pareto front")
            lab = spec.get("label")
            if lab:
                for i, r in enumerate(ok):
                    if math.isfinite(xy[i][0]) and math.isfinite(xy[i][1]):
                        ax.annotate(f"{r['params'].get(lab, '')}", xy[i], fontsize=6, xytext=(3, 3),
                                    textcoords="offset points")
            if spec.get("reference") == "table61":
                from cosim.experiments import TABLE_6_1

                scale = 1.0 if "energy" in y.lower() or y.startswith("E_") else math.nan
                ax.plot([r.t_thesis for r in TABLE_6_1], [scale * r.E_thesis for r in TABLE_6_1], "s--", color="C3",
                        label="thesis Table 6.1 (measured)")
                for r in TABLE_6_1:
                    ax.annotate(r.label, (r.t_thesis, scale * r.E_thesis), fontsize=6, color="C3", xytext=(3, -8),
                                textcoords="offset points")
        else:
            group = spec.get("group")
            keys = sorted({str(r["params"].get(group)) for r in ok}) if group else [None]
            for k in keys:
                sel = [r for r in ok if group is None or str(r["params"].get(group)) == k]
                ax.plot([value(r, x) for r in sel], [value(r, y) for r in sel], "o", ms=4,
                        label=f"{group} = {k}" if group else None)
        bad = len(rows) - len(ok)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(spec.get("title", sw.description or sw.name) + (f"  ({bad} points not ok)" if bad else ""),
                     fontsize=9)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        fig.tight_layout()
        path = Path(folder) / spec["file"]
        tmp = path.with_name(f".{path.stem}.tmp.png")
        fig.savefig(tmp, dpi=100)
        plt.close(fig)
        tmp.replace(path)
        out.append(path)
    return out
