"""tactilekit: tactile-only 3D shape reconstruction with a dexterous hand."""

from .hookspecs import PLUGIN_API, hookimpl

__version__ = "0.1.0"

__all__ = ["PLUGIN_API", "__version__", "hookimpl"]
