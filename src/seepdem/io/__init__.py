"""Case files (TOML) and result files: the file-and-command face of seepdem (issue 6).

- :mod:`seepdem.io.case`: the case-file schema, validation (one-line errors naming the key),
  building a :class:`seepdem.Model` through the public API, and running a case.
- :mod:`seepdem.io.timeseries`: CSV time series with a JSON sidecar (resolved case, seepdem
  version, seed), written atomically.
- :mod:`seepdem.io.vtk`: XML VTK files for ParaView (balls, walls, fluid grid, .pvd series),
  written by seepdem itself.
- :mod:`seepdem.io.plots`: PNG plots of the standard results from the time-series columns.
- :mod:`seepdem.io.progress`: the progress line of ``seepdem run``.
"""
from .case import CaseError, SCHEMA, build_case, check_case, load_case, run_case, schema_markdown
from .timeseries import read_sidecar, write_timeseries

__all__ = ["CaseError", "SCHEMA", "build_case", "check_case", "load_case", "run_case", "schema_markdown",
           "read_sidecar", "write_timeseries"]
