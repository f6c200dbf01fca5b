"""Validation studies that need no DEM time stepping (METHOD.md).

* ``error_analysis``: the goaf study's error analysis of the coarse-grid fluid — simulated
  superficial velocity and Di Felice drag against Darcy/Kozeny–Carman/Di Felice theory, for
  several R = cell size / particle diameter and porosities, with the centre, corrected-centre and
  exact-volume porosity methods.
"""

from .error_analysis import (
    METHODS,
    ErrorRow,
    Packing,
    error_case,
    error_table,
    lattice_packing,
    to_markdown,
    write_csv,
    write_markdown,
)

__all__ = [
    "METHODS",
    "ErrorRow",
    "Packing",
    "error_case",
    "error_table",
    "lattice_packing",
    "to_markdown",
    "write_csv",
    "write_markdown",
]
