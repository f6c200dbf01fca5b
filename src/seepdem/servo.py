"""Stress-controlled loading: bring a specimen to a target stress with wall servos.

The servo itself runs inside the C++ cycle (``Wall.servo``: PFC's algorithm, METHOD.md);
this module adds the loop that waits for the specimen to reach equilibrium under it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._validate import positive
from .model import Model


@dataclass
class CompactionResult:
    steps: int                      # cycles run
    converged: bool                 # every servo within tol of its target, the walls at rest
    stress: dict[str, float] = field(default_factory=dict)   # mean stress over the last window [Pa]
    wall_position: dict[str, np.ndarray] = field(default_factory=dict)


def compact(model: Model, targets: dict[str, float], area: dict[str, float] | None = None, tol: float = 0.01,
            window: int = 1000, max_steps: int = 1_000_000, gain: float = 0.8, max_velocity: float = 0.1,
            keep_servo: bool = True) -> CompactionResult:
    """Load walls to target normal stresses [Pa] and cycle until equilibrium.

    Equilibrium: over the last ``window`` cycles the mean stress of every servo wall is within
    ``tol`` (relative) of its target and its net travel is below 1e-3 of the skin per cycle
    (``Model.skin_nominal``).

    Args:
        targets: wall name -> target stress [Pa].
        area: wall name -> loaded area [m^2] (needed for planes).
        tol: relative tolerance [-].
        window: cycles per check.
        max_steps: give up after this many cycles (``converged`` is then False).
    """
    positive("tol", tol)
    area = area or {}
    walls = model.walls
    for name, s in targets.items():
        if name not in walls:
            raise KeyError(f"compact: wall {name!r} is unknown; walls are {sorted(walls)}")
        walls[name].servo(s, area=area.get(name), gain=gain, max_velocity=max_velocity)
    steps = 0
    converged = False
    mean = {}
    sub = max(1, window // 20)
    while steps < max_steps:
        start = {n: walls[n].position.copy() for n in targets}
        acc = {n: 0.0 for n in targets}
        for _ in range(window // sub):
            model.cycle(sub)
            steps += sub
            for n in targets:
                acc[n] += walls[n].stress
        mean = {n: acc[n] / (window // sub) for n in targets}
        travel = max(float(np.linalg.norm(walls[n].position - start[n])) for n in targets)
        ok = all(abs(mean[n] - targets[n]) <= tol * max(abs(targets[n]), 1e-300) for n in targets)
        if ok and travel < 1e-3 * model.skin_nominal * window:
            converged = True
            break
    if not keep_servo:
        for n in targets:
            walls[n].servo_off()
    return CompactionResult(steps, converged, mean, {n: walls[n].position for n in targets})
