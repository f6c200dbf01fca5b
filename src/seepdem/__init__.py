"""seepdem: CFD-DEM simulation of water-driven particle migration in broken and crushed rock."""
from __future__ import annotations

import os
from importlib.metadata import PackageNotFoundError, version

# Pin OpenMP threads to cores unless the user chose otherwise: on the virtual machines we
# measured, letting threads migrate costs up to half the throughput.  Must happen before the
# OpenMP runtime loads.  SEEPDEM_BIND=0 leaves the runtime's default (do that when several
# seepdem processes share a machine; the sweep runner does it for its workers).
_WE_BIND = os.environ.get("SEEPDEM_BIND", "1") != "0" and "OMP_PROC_BIND" not in os.environ
if _WE_BIND:
    os.environ["OMP_PROC_BIND"] = "true"

# The cores this process may use, read before the OpenMP runtime loads: with OMP_PROC_BIND=true
# it pins the importing thread to the first core as it loads (the sweep runner sizes its
# default worker pool by this).
try:
    _START_CPUS = frozenset(os.sched_getaffinity(0))
except AttributeError:  # pragma: no cover - not Linux
    _START_CPUS = frozenset()

from . import _core  # noqa: E402

# ... and a process inherits the mask of the thread that starts it: every process started from
# here (``seepdem run`` from a script, a process pool) ran all its threads on that one core.  The
# importing thread gets its mask back; the runtime's own threads stay on their cores (its first
# place is not bound again; measured on the benchmark beds: the same throughput either way).
if _WE_BIND and _START_CPUS:
    try:
        os.sched_setaffinity(0, _START_CPUS)
    except OSError:  # pragma: no cover - a restricted cpuset
        pass
# Arrays of 4 MB or more ask the kernel for transparent huge pages (cpp/seepdem/memory.hpp): on a
# bed of millions of balls the force pass's reads of the neighbours' state otherwise miss the
# TLB.  SEEPDEM_HUGE_PAGES=0 leaves every array in the kernel's default pages.
if os.environ.get("SEEPDEM_HUGE_PAGES", "1") == "0":
    _core.set_huge_pages(False)
from .contact import (  # noqa: E402
    EPSD, SJKR, ContactBond, ContactModel, Hertz, Linear, LinearContact, LinearSpring, Material, Mindlin,
    ParallelBond, RRLinear, Tsuji, TwistSpring, Viscous, damping_ratio, mix)
from .model import Balls, Model, Wall, default_threads

try:
    __version__ = version("seepdem")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"

__all__ = ["Balls", "ContactBond", "ContactModel", "EPSD", "Hertz", "Linear", "LinearContact", "LinearSpring",
           "Material", "Mindlin", "Model", "ParallelBond", "RRLinear", "SJKR", "Tsuji", "TwistSpring", "Viscous", "Wall",
           "damping_ratio", "default_threads", "mix", "__version__", "_core"]
