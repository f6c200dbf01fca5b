"""Time series as CSV with a JSON sidecar that says what made them.

``write_timeseries(path, names, rows, meta)`` writes ``path`` (CSV, a header row of column
names, one row per sample, numbers in ``repr`` form so they read back exactly) and
``path.with_suffix(".json")`` (the sidecar: ``meta`` plus the seepdem version, the column
names, the row count, the CSV's SHA-256 and ``complete``).  Both are written to a temporary
file in the same folder and renamed into place, the CSV first: a crash leaves either the
previous pair or a CSV whose sidecar does not match it (row count and checksum), never a
truncated file that looks complete.
"""
from __future__ import annotations

import csv
import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from .atomic import atomic_write

__all__ = ["atomic_write_text", "read_sidecar", "sidecar_path", "write_timeseries"]


def sidecar_path(path) -> Path:
    path = Path(path)
    return path.with_suffix(".json")


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    atomic_write(path, lambda fh: fh.write(text), binary=False)
    return path


def write_timeseries(path, names: Sequence[str], rows: Sequence[Sequence[float]], meta: Mapping | None = None,
                     complete: bool = True) -> Path:
    """Write a CSV time series and its JSON sidecar (atomically, CSV first); returns the CSV path.

    Args:
        path: the CSV file.
        names: column names.
        rows: samples, each a sequence of len(names) numbers.
        meta: JSON-serialisable facts to keep beside the data (resolved case, seed, ...).
        complete: False for a partial result (an interrupted run).
    """
    from .. import __version__

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(names)
    for i, row in enumerate(rows):
        if len(row) != len(names):
            raise ValueError(f"rows[{i}]: {len(row)} values for {len(names)} columns")

    def write(fh):
        w = csv.writer(fh)
        w.writerow(names)
        for row in rows:
            w.writerow([repr(float(v)) for v in row])

    atomic_write(path, write, binary=False)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    side = {"seepdem_version": __version__, **dict(meta or {}), "file": path.name, "columns": names,
            "rows": len(rows), "sha256": digest, "complete": bool(complete)}
    atomic_write_text(sidecar_path(path), json.dumps(side, indent=1, default=_json_default) + "\n")
    return path


def _json_default(o):
    try:
        import numpy as np
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_sidecar(path, verify: bool = True) -> dict:
    """The sidecar of a CSV time series; with ``verify``, ValueError unless the CSV matches it
    (row count and SHA-256)."""
    path = Path(path)
    side = json.loads(sidecar_path(path).read_text())
    if verify:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if digest != side.get("sha256"):
            raise ValueError(f"{path}: does not match its sidecar (checksum); the file is incomplete or was changed")
    return side
