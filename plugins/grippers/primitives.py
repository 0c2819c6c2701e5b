"""Gripper models built from primitive shapes, as yourdfpy URDF models.

A built-in gripper describes its links as boxes, cylinders and spheres with a mass, and
its joints as yourdfpy :class:`~yourdfpy.Joint` s; :func:`link` turns the shapes into a
yourdfpy link (visuals, collisions and the inertia of the shapes), :func:`build_urdf`
assembles and validates the model, and :func:`urdf_text` writes it. yourdfpy does the
URDF XML, the rpy angles and the forward kinematics (:func:`link_poses`); what is left
here is what no URDF library knows: the inertia of a link made of primitives.

Poses are (4, 4) float64 homogeneous transforms; lengths in m, angles in rad, masses kg.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from tactilekit.transforms import make_pose

if TYPE_CHECKING:
    import yourdfpy

__all__ = ["Box", "Cylinder", "Sphere", "build_urdf", "joint", "link", "link_poses", "urdf_text"]


def _urdf_lib():
    # Deferred: yourdfpy imports trimesh (a quarter of a second), which listing the
    # plugins should not pay for; the first model built pays it instead.
    import yourdfpy

    return yourdfpy


def _identity() -> np.ndarray:
    return np.eye(4)


@dataclass(frozen=True)
class Box:
    """A box of edge lengths ``size`` (m), centred on ``origin`` (a (4, 4) pose in its link)."""

    size: tuple[float, float, float]
    origin: np.ndarray = field(default_factory=_identity)

    @property
    def volume(self) -> float:
        return float(np.prod(self.size))

    def inertia(self, mass: float) -> np.ndarray:
        """(3, 3) float64 inertia tensor about the centre, in the shape's frame, kg m^2."""
        x, y, z = self.size
        return mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])

    def geometry(self) -> yourdfpy.Geometry:
        y = _urdf_lib()
        return y.Geometry(box=y.Box(size=np.asarray(self.size, np.float64)))


@dataclass(frozen=True)
class Cylinder:
    """A cylinder along its local z (URDF's convention), centred on ``origin``."""

    radius: float
    length: float
    origin: np.ndarray = field(default_factory=_identity)

    @property
    def volume(self) -> float:
        return float(np.pi * self.radius**2 * self.length)

    def inertia(self, mass: float) -> np.ndarray:
        r2, h2 = self.radius**2, self.length**2
        side = mass * (3.0 * r2 + h2) / 12.0
        return np.diag([side, side, mass * r2 / 2.0])

    def geometry(self) -> yourdfpy.Geometry:
        y = _urdf_lib()
        return y.Geometry(cylinder=y.Cylinder(radius=float(self.radius), length=float(self.length)))


@dataclass(frozen=True)
class Sphere:
    """A sphere of ``radius`` (m) centred on ``origin``."""

    radius: float
    origin: np.ndarray = field(default_factory=_identity)

    @property
    def volume(self) -> float:
        return float(4.0 / 3.0 * np.pi * self.radius**3)

    def inertia(self, mass: float) -> np.ndarray:
        return np.eye(3) * (0.4 * mass * self.radius**2)

    def geometry(self) -> yourdfpy.Geometry:
        y = _urdf_lib()
        return y.Geometry(sphere=y.Sphere(radius=float(self.radius)))


Shape = Box | Cylinder | Sphere


def _inertial(
    shapes: Sequence[Shape], mass: float, at_origin: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass (3,) and inertia (3, 3) about it, in the link frame.

    Mass is spread over the shapes by volume; shapes that overlap count twice, which is
    good enough for a model that is moved kinematically.
    """
    if not shapes or mass <= 0:
        return np.zeros(3), np.eye(3) * 1e-9
    vols = np.array([s.volume for s in shapes])
    masses = mass * vols / vols.sum()
    centres = np.array([s.origin[:3, 3] for s in shapes])
    com = np.zeros(3) if at_origin else masses @ centres / mass
    inertia = np.zeros((3, 3))
    for s, m, c in zip(shapes, masses, centres, strict=True):
        R = s.origin[:3, :3]
        d = c - com
        inertia += R @ s.inertia(m) @ R.T + m * (d @ d * np.eye(3) - np.outer(d, d))
    return com, inertia


def link(
    name: str,
    shapes: Sequence[Shape],
    mass: float,
    rgba: Sequence[float] = (0.6, 0.6, 0.6, 1.0),
    inertial_at_origin: bool = False,
    inertia: np.ndarray | None = None,
) -> yourdfpy.Link:
    """A yourdfpy link whose visuals and collisions are ``shapes``.

    Parameters
    ----------
    mass : float
        kg, spread over the shapes by volume for the inertia.
    inertial_at_origin : bool
        Put the inertial frame on the link frame (inertia taken about the origin). For
        a root link this matters: pybullet reports and sets a base's pose at its
        inertial frame, so with this set the base pose *is* the link pose.
    inertia : (3, 3) float64, optional
        Use this tensor (about the inertial frame) instead of the shapes' one.
    """
    yourdfpy = _urdf_lib()
    com, tensor = _inertial(shapes, mass, inertial_at_origin)
    if inertia is not None:
        tensor = np.asarray(inertia, np.float64)
    colour = yourdfpy.Color(rgba=np.asarray(rgba, np.float64))
    return yourdfpy.Link(
        name=name,
        inertial=yourdfpy.Inertial(
            origin=make_pose(t=com), mass=max(float(mass), 1e-6), inertia=tensor
        ),
        visuals=[
            yourdfpy.Visual(
                origin=s.origin,
                geometry=s.geometry(),
                material=yourdfpy.Material(name="", color=colour),
            )
            for s in shapes
        ],
        collisions=[
            yourdfpy.Collision(name=None, origin=s.origin, geometry=s.geometry()) for s in shapes
        ],
    )


def joint(
    name: str,
    parent: str,
    child: str,
    origin: np.ndarray,
    axis: Sequence[float] = (0.0, 0.0, 1.0),
    kind: str = "revolute",
    lower: float = 0.0,
    upper: float = 0.0,
    effort: float = 1.0,
    velocity: float = 1.0,
) -> yourdfpy.Joint:
    """A yourdfpy joint; ``origin`` is the child frame in the parent frame at q = 0,
    ``axis`` a (3,) unit vector in the child frame; a fixed joint gets no axis or limit."""
    yourdfpy = _urdf_lib()
    movable = kind != "fixed"
    return yourdfpy.Joint(
        name=name,
        type=kind,
        parent=parent,
        child=child,
        origin=np.asarray(origin, np.float64),
        axis=np.asarray(axis, np.float64) if movable else None,
        limit=yourdfpy.Limit(effort=effort, velocity=velocity, lower=lower, upper=upper)
        if movable
        else None,
    )


def build_urdf(
    name: str, links: Sequence[yourdfpy.Link], joints: Sequence[yourdfpy.Joint]
) -> yourdfpy.URDF:
    """The validated yourdfpy model (with its scene graph, for :func:`link_poses`).

    Raises
    ------
    ValueError
        When yourdfpy finds the tree malformed (a joint naming a missing link, ...).
    """
    names = [link.name for link in links]
    # yourdfpy's validate() checks tags and values, not the tree; a joint naming a
    # missing link would otherwise fail deep in its scene-graph code
    missing = sorted({n for j in joints for n in (j.parent, j.child)} - set(names))
    if missing or len(set(names)) != len(names):
        raise ValueError(
            f"URDF model {name!r}: joints name missing links {missing} or links repeat"
        )
    yourdfpy = _urdf_lib()
    robot = yourdfpy.Robot(name=name, links=list(links), joints=list(joints))
    checked = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    if not checked.validate():
        raise ValueError(f"URDF model {name!r} is invalid: {checked.errors}")
    return yourdfpy.URDF(robot=robot, build_scene_graph=True, load_meshes=False)


#: Attributes holding numbers; :func:`urdf_text` writes them with 9 significant digits.
_NUMERIC = {
    "xyz",
    "rpy",
    "size",
    "radius",
    "length",
    "value",
    "lower",
    "upper",
    "effort",
    "velocity",
    "rgba",
    "ixx",
    "ixy",
    "ixz",
    "iyy",
    "iyz",
    "izz",
}


def _num(text: str) -> str:
    return " ".join(f"{v:.9g}" if abs(v) > 1e-15 else "0" for v in map(float, text.split()))


def urdf_text(model: yourdfpy.URDF) -> str:
    """URDF XML of ``model``, one element per line.

    Numbers are written with 9 significant digits (sub-micrometre, sub-microradian),
    not yourdfpy's 17. That is not only for short text: without
    ``URDF_USE_INERTIA_FROM_FILE`` pybullet takes a link's inertia from its collision
    shapes and treats a shape whose frame equals the inertial frame exactly differently
    from one 4e-18 m off (float noise of the volume-weighted centre of mass); and the
    built-in grippers' pybullet bodies stay bit-identical to those of the hand-written
    writer this replaced, which a seeded episode can tell apart at 1e-9.
    """
    from lxml import etree  # yourdfpy's own XML library

    root = model.write_xml()
    for element in root.iter():
        for key in _NUMERIC.intersection(element.attrib):
            element.set(key, _num(element.get(key)))
    return '<?xml version="1.0"?>\n' + etree.tostring(root, pretty_print=True, encoding="unicode")


def link_poses(model: yourdfpy.URDF, q: Mapping[str, float] | None = None) -> dict[str, np.ndarray]:
    """Pose (4, 4) float64 of every link in the root frame at joint positions ``q``.

    Joints missing from ``q`` are at 0.
    """
    q = q or {}
    model.update_cfg({j: float(q.get(j, 0.0)) for j in model.actuated_joint_names})
    root = model.base_link
    return {name: model.get_transform(name, root).copy() for name in model.link_map}
