"""The ``adaptive`` contact mode: per touch, the installed mode that suits the surface.

Beyond the paper, which found palm-rolling strongest on curved surfaces and weak on
flat ones (the palm is small and concave), where finger-grazing did best. This mode
knows no other mode by name: it classifies the predicted surface at the target as one
of :data:`tactilekit.defaults.SURFACES` and picks, among the installed modes the
gripper can do, one that declares that surface in ``ContactMode.surfaces``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tactilekit import hookimpl
from tactilekit.errors import InputError
from tactilekit.hookspecs import Register
from tactilekit.interfaces import ContactMode, Gripper, Robot
from tactilekit.types import Belief, Interaction

TACTILEKIT_PLUGIN_API = "1.0"


def surface_class(
    belief: Belief | None,
    target: np.ndarray | None,
    radius: float = 0.025,
    flat_below: float = 0.01,
) -> str | None:
    """``"flat"`` or ``"curved"``: the predicted surface within ``radius`` of ``target``.

    The curvature proxy is the smallest PCA eigenvalue's share of the predicted points
    near the target: close to 0 on a plane. None when there is no belief or too few
    points near the target to tell.

    Parameters
    ----------
    belief
        The predicted shape (its ``points`` (n, 3) float64, m).
    target : (3,) float64 or None
        Where the touch aims, world frame, m.
    radius
        Neighbourhood radius, m: about the palm's size.
    flat_below
        Eigenvalue share under which the patch counts as flat.
    """
    if belief is None or target is None:
        return None
    d = np.linalg.norm(belief.points - np.asarray(target), axis=1)
    nb = belief.points[d < radius]
    if len(nb) < 8:
        return None
    ev = np.linalg.eigvalsh(np.cov((nb - nb.mean(axis=0)).T))
    flatness = ev[0] / max(ev.sum(), 1e-18)
    return "curved" if flatness > flat_below else "flat"


class Adaptive(ContactMode):
    """Per touch, the installed mode that declares the predicted local surface.

    Parameters
    ----------
    modes
        The modes to choose among; default: every installed contact mode that declares
        surfaces (selectors such as this one excluded).
    radius, flat_below
        See :func:`surface_class`.
    unknown
        The surface assumed before the first belief, or where the belief is too thin
        near the target to tell: ``"flat"`` (a sweeping mode gathers the most there).
    """

    name = "adaptive"

    def __init__(
        self,
        modes: Sequence[ContactMode] | None = None,
        radius: float = 0.025,
        flat_below: float = 0.01,
        unknown: str = "flat",
    ):
        self._modes = None if modes is None else list(modes)
        self.radius = radius
        self.flat_below = flat_below
        self.unknown = unknown

    @property
    def modes(self) -> list[ContactMode]:
        """The modes this one chooses among (loaded from the registry on first use)."""
        if self._modes is None:
            from tactilekit.plugins import get_registry

            table = get_registry().entries["contact_mode"]
            found = [e.create() for _, e in sorted(table.items()) if e.name != self.name]
            self._modes = [m for m in found if m.surfaces and not _is_selector(m)]
        return self._modes

    def usable(self, gripper: Gripper) -> list[ContactMode]:
        """The modes ``gripper`` has the capabilities for."""
        caps = set(gripper.capabilities)
        return [m for m in self.modes if set(m.requires) <= caps]

    def check(self, gripper: Gripper) -> None:
        if not self.usable(gripper):
            names = ", ".join(m.name for m in self.modes) or "none"
            raise InputError(
                f"contact mode {self.name!r}: gripper {gripper.name!r} can do none of the"
                f" modes it chooses among ({names})"
            )

    def select(
        self,
        gripper: Gripper,
        belief: Belief | None,
        target_point: np.ndarray | None,
        target_normal: np.ndarray | None,
    ) -> ContactMode:
        self.check(gripper)
        usable = self.usable(gripper)
        surface = surface_class(belief, target_point, self.radius, self.flat_below)
        surface = surface or self.unknown
        suited = [m for m in usable if surface in m.surfaces] or usable
        # A specialist for the surface before a generalist, a mode that declares no
        # surface last; then by name, so the choice does not depend on install order.
        return min(suited, key=lambda m: (not m.surfaces, len(m.surfaces), m.name))

    def run(self, robot: Robot, index: int, rng: np.random.Generator) -> Interaction:
        """Touch with the mode for an unknown surface (the explorer calls :meth:`select`
        with the target instead)."""
        return self.select(robot.gripper, None, None, None).run(robot, index, rng)

    def interact(self, robot: Robot, rng: np.random.Generator) -> dict[str, Any] | None:
        return self.select(robot.gripper, None, None, None).interact(robot, rng)


def _is_selector(mode: ContactMode) -> bool:
    return type(mode).select is not ContactMode.select


@hookimpl
def tactilekit_register_contact_modes(register: Register) -> None:
    register(Adaptive)
