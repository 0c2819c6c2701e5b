"""tactilekit: tactile-only 3D shape reconstruction with a dexterous hand."""

from .hookspecs import hookimpl

__version__ = "0.1.0"

__all__ = ["__version__", "hookimpl"]
