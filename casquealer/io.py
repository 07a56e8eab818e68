"""Plain CSV output shared by all results (header line, then one row per point)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["write_csv", "read_csv"]


def write_csv(path: str | Path, columns: dict[str, Sequence[float]], comment: str = "") -> Path:
    """Write equal-length numeric columns to ``path`` with full float precision (repr)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    data = [np.asarray(columns[n], float).ravel() for n in names]
    n = {len(d) for d in data}
    if len(n) > 1:
        raise ValueError(f"columns of unequal length: {dict(zip(names, map(len, data)))}")
    with path.open("w") as fh:
        if comment:
            for line in comment.splitlines():
                fh.write(f"# {line}\n")
        fh.write(",".join(names) + "\n")
        for row in zip(*data):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    return path


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_csv` back into named columns."""
    lines = [ln for ln in Path(path).read_text().splitlines() if ln and not ln.startswith("#")]
    names = lines[0].split(",")
    rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]]).reshape(-1, len(names))
    return {n: rows[:, i] for i, n in enumerate(names)}
