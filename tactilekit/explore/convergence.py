"""When to stop: the belief has stopped changing (paper section IV-A, Execution)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import defaults


@dataclass
class Convergence:
    """Converged once the Chamfer distance between consecutive beliefs stays below
    ``threshold`` for ``k`` consecutive interactions.

    Attributes
    ----------
    threshold : float
        Chamfer distance between consecutive beliefs, m.
    k : int
        How many consecutive small changes are needed.
    """

    threshold: float = defaults.CONVERGENCE_THRESHOLD
    k: int = defaults.CONVERGENCE_K
    history: list[float] = field(default_factory=list)
    _previous: np.ndarray | None = None

    def update(self, belief_points: np.ndarray) -> bool:
        """Add a belief; True once converged. The first belief never converges."""
        from ..geometry.metrics import chamfer_distance

        if self._previous is not None:
            self.history.append(chamfer_distance(self._previous, belief_points))
        self._previous = np.asarray(belief_points)
        return self.converged

    @property
    def converged(self) -> bool:
        recent = self.history[-self.k :]
        return len(recent) == self.k and max(recent) < self.threshold
