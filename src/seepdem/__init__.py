"""seepdem: CFD-DEM simulation of water-driven particle migration in broken and crushed rock."""
from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from . import _core
from .contact import LinearContact
from .model import Balls, Model, Wall, default_threads

try:
    __version__ = version("seepdem")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"

__all__ = ["Balls", "LinearContact", "Model", "Wall", "default_threads", "__version__", "_core"]
