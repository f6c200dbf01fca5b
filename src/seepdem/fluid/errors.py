"""Warnings and errors of the fluid package."""

from __future__ import annotations


class FluidAccuracyWarning(UserWarning):
    """A method is used where it is known to be inaccurate (for example the centre method of
    porosity with cells less than 3 particle diameters wide)."""


class FlowRegimeWarning(UserWarning):
    """Darcy's law is used where the particle Reynolds number says it does not hold."""


class ConvergenceError(RuntimeError):
    """A linear or non-linear flow solve did not reach its tolerance.

    Attributes:
        iterations: iterations done.
        residual: relative residual reached.
        tolerance: relative residual asked for.
    """

    def __init__(self, message: str, *, iterations: int, residual: float, tolerance: float):
        super().__init__(f"{message} (after {iterations} iterations the relative residual is "
                         f"{residual:.3e}, the tolerance {tolerance:.1e})")
        self.iterations = iterations
        self.residual = residual
        self.tolerance = tolerance
