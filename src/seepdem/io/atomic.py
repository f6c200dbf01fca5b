"""Files written so that a crash never leaves a truncated file that looks complete: the data
goes to a temporary file beside the target, is flushed to disk, then renamed into place."""
from __future__ import annotations

import os
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

#: pickle protocol of checkpoints
PROTOCOL = 5


def atomic_write(path, write: Callable[[IO], None], binary: bool = True) -> Path:
    """Call ``write(fh)`` on a temporary file and rename it to ``path`` when it succeeded."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        with tmp.open("wb" if binary else "w", **({} if binary else {"newline": ""})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_pickle(path, obj: Any) -> Path:
    return atomic_write(path, lambda fh: pickle.dump(obj, fh, protocol=PROTOCOL))


def read_pickle(path) -> Any:
    """Load a pickle written by :func:`write_pickle` (only open files you trust: a pickle can
    run code)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    with path.open("rb") as fh:
        try:
            return pickle.load(fh)
        except (pickle.UnpicklingError, EOFError) as exc:
            raise ValueError(f"{path}: not a readable seepdem checkpoint ({exc})") from exc
