"""The result table of a sweep: one row per point, written as the points finish.

``results.jsonl`` is the record: one JSON object per finished point, appended with one
``write`` and an ``fsync`` (a kill leaves at most a torn last line, which :func:`read_rows`
drops and :meth:`Table.open` cuts off).  A point's row is written only by the driver, once,
when its Dask future finishes; on reading, a point id seen twice keeps its first row.
``results.csv`` is the same table flat (parameters, metrics, status, reason, wall time),
rewritten to a temporary name and renamed, at checkpoints and at the end.
"""
from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

__all__ = ["Table", "read_rows", "write_csv", "atomic_write", "ROW_KEYS"]

#: the fixed columns of results.csv, before the parameters and the metrics
ROW_KEYS = ("point", "id", "status", "reason", "wall_time", "sim_wall_time", "attempts")
#: after the metrics
TAIL_KEYS = ("host", "pid", "finished")


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, fsync it, rename it over ``path``."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_rows(path: Path) -> tuple[dict[str, dict], int]:
    """The rows of a results.jsonl by point id (first row of an id wins) and the byte length of
    its complete lines (a torn last line is not counted)."""
    rows: dict[str, dict] = {}
    good = 0
    if not path.is_file():
        return rows, 0
    data = path.read_bytes()
    pos = 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        if end < 0:
            break  # torn last line: the process died in the middle of its write
        line = data[pos:end]
        pos = end + 1
        try:
            row = json.loads(line)
        except ValueError:
            break
        good = pos
        if isinstance(row, dict) and "id" in row:
            rows.setdefault(row["id"], row)
    return rows, good


class Table:
    """The append-only record of one sweep folder."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.jsonl = self.folder / "results.jsonl"
        self.csv = self.folder / "results.csv"
        self.rows: dict[str, dict] = {}
        self._fd: int | None = None

    def open(self) -> "Table":
        """Read the rows already there (resume), cut a torn last line, open for appending."""
        self.rows, good = read_rows(self.jsonl)
        if self.jsonl.is_file() and self.jsonl.stat().st_size != good:
            with open(self.jsonl, "r+b") as fh:
                fh.truncate(good)
        self._fd = os.open(self.jsonl, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        return self

    def add(self, row: dict) -> bool:
        """Append ``row`` (False, nothing written, when its point already has a row)."""
        if row["id"] in self.rows:
            return False
        line = (json.dumps(row, sort_keys=True, allow_nan=False, default=str) + "\n").encode()
        os.write(self._fd, line)
        os.fsync(self._fd)
        self.rows[row["id"]] = row
        return True

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()


def write_csv(path: Path, rows: list[dict], params: list[str]) -> None:
    """results.csv: rows sorted by point; columns ROW_KEYS, the parameters, every metric any row
    has (in first-seen order), then host, pid, finished; an absent or non-finite value is empty."""
    rows = sorted(rows, key=lambda r: r["point"])
    metrics: dict[str, None] = {}
    for r in rows:
        for k in r.get("metrics", {}):
            metrics.setdefault(k)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow([*ROW_KEYS, *params, *metrics, *TAIL_KEYS])
    for r in rows:
        p, m = r.get("params", {}), r.get("metrics", {})
        cells = [r.get(k) for k in ROW_KEYS] + [p.get(k) for k in params] + [m.get(k) for k in metrics] + \
                [r.get(k) for k in TAIL_KEYS]
        w.writerow(["" if c is None else repr(c) if isinstance(c, float) else c for c in cells])
    atomic_write(path, buf.getvalue())
