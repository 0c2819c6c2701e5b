"""The ``spvd`` completer: conditional sparse point-voxel diffusion (the paper's model).

Importing this package is cheap: torch is imported when a completer is built or a
training run starts, not at plugin discovery.
"""

from __future__ import annotations

from typing import Any

from tactilekit import hookimpl

from .cli import tactilekit_register_commands
from .completer import (
    DEFAULT_CHECKPOINT,
    NOISE_CHECKPOINT,
    NOISE_TEACHER_CHECKPOINT,
    SPVDCompleter,
    SPVDNoiseCompleter,
)

__all__ = [
    "DEFAULT_CHECKPOINT",
    "NOISE_CHECKPOINT",
    "NOISE_TEACHER_CHECKPOINT",
    "SPVDCompleter",
    "SPVDNoiseCompleter",
    "tactilekit_register_commands",
]


@hookimpl
def tactilekit_register_completers(register: Any) -> None:
    register(
        "spvd",
        SPVDCompleter,
        "Sparse point-voxel diffusion conditioned on contacts and normals (the paper's)",
    )
    register(
        "spvd-noise",
        SPVDNoiseCompleter,
        "spvd with its noise-start weights: the paper's sampler from pure noise, distilled"
        " to one network call; better beyond primitives",
    )
