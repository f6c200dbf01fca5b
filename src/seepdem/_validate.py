"""Argument checks that name the argument, the value and what is allowed."""
from __future__ import annotations

import math

import numpy as np


def finite_array(name: str, value, shape_tail: tuple[int, ...] = (), dtype=float) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected numbers, got {value!r}") from exc
    if shape_tail and (a.ndim < len(shape_tail) or a.shape[a.ndim - len(shape_tail):] != shape_tail):
        want = "(N, " + ", ".join(map(str, shape_tail)) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        bad = a[~np.isfinite(a)].ravel()[0]
        raise ValueError(f"{name}: every value must be finite, got {bad}")
    return a


def positive(name: str, value, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected a number, got {value!r}") from exc
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        rng = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ValueError(f"{name} = {value!r}: must be {rng}")
    return v


def in_range(name: str, value, lo: float, hi: float, *, lo_open=False, hi_open=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected a number, got {value!r}") from exc
    bad = (not math.isfinite(v)) or (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi)
    if bad:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise ValueError(f"{name} = {value!r}: must lie in {left}{lo}, {hi}{right}")
    return v


def vector3(name: str, value, *, unit: bool = False) -> np.ndarray:
    a = finite_array(name, value)
    if a.shape != (3,):
        raise ValueError(f"{name}: expected 3 numbers, got shape {a.shape}")
    if unit:
        n = float(np.linalg.norm(a))
        if n == 0.0:
            raise ValueError(f"{name} = {value!r}: must be a non-zero vector")
        a = a / n
    return a


def one_of(name: str, value, choices) -> object:
    """``value`` if it is one of ``choices``, else a ValueError naming both."""
    if value not in choices:
        raise ValueError(f"{name} = {value!r}: must be one of {', '.join(map(str, choices))}")
    return value


def whole_number(name: str, value, lo: int = 1) -> int:
    """``value`` as an int if it is a whole number >= lo (bools refused), else a ValueError."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"{name} = {value!r}: must be a whole number >= {lo}")
    return int(value)
