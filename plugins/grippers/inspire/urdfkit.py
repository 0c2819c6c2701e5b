"""A small kit for kinematic trees built from primitive shapes.

It describes links (boxes, cylinders, spheres), joints and their frames as plain
Python data, writes them out as URDF text, and computes forward kinematics of the
same description, so a gripper's geometry lives in one place and the simulator, the
taxel layout and the tests all read it from there.

Poses are (4, 4) float64 homogeneous transforms; lengths in m, angles in rad.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np

# ----------------------------------------------------------------------------- frames


def rot_x(a: float) -> np.ndarray:
    """(3, 3) float64 rotation by ``a`` rad about x."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """(3, 3) float64 rotation by ``a`` rad about y."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """(3, 3) float64 rotation by ``a`` rad about z."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def axis_angle(axis: Sequence[float], angle: float) -> np.ndarray:
    """(3, 3) float64 rotation by ``angle`` rad about the unit vector ``axis`` (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def pose(
    rotation: np.ndarray | None = None, translation: Sequence[float] = (0, 0, 0)
) -> np.ndarray:
    """(4, 4) float64 homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = rotation
    T[:3, 3] = translation
    return T


def rpy_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (rad) of a (3, 3) rotation: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    sp = -float(R[2, 0])
    if abs(sp) > 1.0 - 1e-12:  # gimbal lock: roll and yaw share an axis, put it all in yaw
        pitch = np.copysign(np.pi / 2, sp)
        return 0.0, float(pitch), float(np.arctan2(-R[0, 1], R[1, 1]))
    return (
        float(np.arctan2(R[2, 1], R[2, 2])),
        float(np.arcsin(sp)),
        float(np.arctan2(R[1, 0], R[0, 0])),
    )


# ----------------------------------------------------------------------------- shapes


@dataclass(frozen=True)
class Box:
    """A box of edge lengths ``size`` (m), centred on ``origin`` (a (4, 4) pose in its link)."""

    size: tuple[float, float, float]
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def volume(self) -> float:
        return float(np.prod(self.size))

    def inertia(self, mass: float) -> np.ndarray:
        """(3, 3) float64 inertia tensor about the centre, in the shape's frame, kg m^2."""
        x, y, z = self.size
        return mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])

    def geometry_xml(self) -> str:
        return f'<box size="{_num(self.size)}"/>'


@dataclass(frozen=True)
class Cylinder:
    """A cylinder along its local z (URDF's convention), centred on ``origin``."""

    radius: float
    length: float
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def volume(self) -> float:
        return float(np.pi * self.radius**2 * self.length)

    def inertia(self, mass: float) -> np.ndarray:
        r2, h2 = self.radius**2, self.length**2
        side = mass * (3.0 * r2 + h2) / 12.0
        return np.diag([side, side, mass * r2 / 2.0])

    def geometry_xml(self) -> str:
        return f'<cylinder radius="{_num(self.radius)}" length="{_num(self.length)}"/>'


@dataclass(frozen=True)
class Sphere:
    """A sphere of ``radius`` (m) centred on ``origin``."""

    radius: float
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def volume(self) -> float:
        return float(4.0 / 3.0 * np.pi * self.radius**3)

    def inertia(self, mass: float) -> np.ndarray:
        return np.eye(3) * (0.4 * mass * self.radius**2)

    def geometry_xml(self) -> str:
        return f'<sphere radius="{_num(self.radius)}"/>'


Shape = Box | Cylinder | Sphere


@dataclass
class Link:
    """A rigid link: its collision (and visual) shapes, its mass and a display colour."""

    name: str
    shapes: list[Shape] = field(default_factory=list)
    mass: float = 0.0
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    #: Put the inertial frame on the link frame (inertia taken about the origin). For a
    #: root link this matters: pybullet reports and sets a base's pose at its inertial
    #: frame, so with this set the base pose *is* the link pose.
    inertial_at_origin: bool = False

    def inertial(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre of mass (3,) and inertia (3, 3) about it, in the link frame.

        Mass is spread over the shapes by volume; shapes that overlap count twice,
        which is good enough for a model that is moved kinematically. With
        ``inertial_at_origin`` the returned centre is 0 and the inertia is about it.
        """
        if not self.shapes or self.mass <= 0:
            return np.zeros(3), np.eye(3) * 1e-9
        vols = np.array([s.volume for s in self.shapes])
        masses = self.mass * vols / vols.sum()
        centres = np.array([s.origin[:3, 3] for s in self.shapes])
        com = np.zeros(3) if self.inertial_at_origin else masses @ centres / self.mass
        inertia = np.zeros((3, 3))
        for s, m, c in zip(self.shapes, masses, centres, strict=True):
            R = s.origin[:3, :3]
            d = c - com
            inertia += R @ s.inertia(m) @ R.T + m * (d @ d * np.eye(3) - np.outer(d, d))
        return com, inertia


@dataclass
class Joint:
    """A joint between ``parent`` and ``child``; ``origin`` is the child frame in the
    parent frame at q = 0, ``axis`` a (3,) unit vector in the child frame."""

    name: str
    parent: str
    child: str
    origin: np.ndarray
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    kind: str = "revolute"  # "revolute", "prismatic" or "fixed"
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 1.0
    velocity: float = 1.0

    def motion(self, q: float) -> np.ndarray:
        """(4, 4) float64 child-frame motion for joint position ``q`` (rad or m)."""
        if self.kind == "revolute":
            return pose(axis_angle(self.axis, q))
        if self.kind == "prismatic":
            return pose(translation=np.asarray(self.axis) * q)
        return np.eye(4)


# ----------------------------------------------------------------------------- output


def _num(values: float | Sequence[float]) -> str:
    vals = np.atleast_1d(np.asarray(values, dtype=np.float64))
    # 9 significant digits keep sub-micrometre positions while the text stays short.
    return " ".join(f"{v:.9g}" if abs(v) > 1e-15 else "0" for v in vals)


def _origin_xml(T: np.ndarray) -> str:
    return f'<origin xyz="{_num(T[:3, 3])}" rpy="{_num(rpy_from_matrix(T[:3, :3]))}"/>'


def to_urdf(robot_name: str, links: Sequence[Link], joints: Sequence[Joint]) -> str:
    """URDF text of the tree ``links`` + ``joints``; visuals repeat the collision shapes."""
    out = [f'<?xml version="1.0"?>\n<robot name={quoteattr(robot_name)}>']
    for link in links:
        out.append(f"  <link name={quoteattr(link.name)}>")
        com, inertia = link.inertial()
        i = inertia
        out.append(
            f"    <inertial>{_origin_xml(pose(translation=com))}"
            f'<mass value="{_num(max(link.mass, 1e-6))}"/>'
            f'<inertia ixx="{_num(i[0, 0])}" ixy="{_num(i[0, 1])}" ixz="{_num(i[0, 2])}"'
            f' iyy="{_num(i[1, 1])}" iyz="{_num(i[1, 2])}" izz="{_num(i[2, 2])}"/></inertial>'
        )
        for s in link.shapes:
            geom = f"<geometry>{s.geometry_xml()}</geometry>"
            colour = f'<material name=""><color rgba="{_num(link.rgba)}"/></material>'
            out.append(f"    <visual>{_origin_xml(s.origin)}{geom}{colour}</visual>")
            out.append(f"    <collision>{_origin_xml(s.origin)}{geom}</collision>")
        out.append("  </link>")
    for j in joints:
        out.append(f"  <joint name={quoteattr(j.name)} type={quoteattr(j.kind)}>")
        out.append(
            f"    <parent link={quoteattr(j.parent)}/><child link={quoteattr(j.child)}/>"
            f"{_origin_xml(j.origin)}"
        )
        if j.kind != "fixed":
            out.append(
                f'    <axis xyz="{_num(j.axis)}"/><limit lower="{_num(j.lower)}"'
                f' upper="{_num(j.upper)}" effort="{_num(j.effort)}"'
                f' velocity="{_num(j.velocity)}"/>'
            )
        out.append("  </joint>")
    out.append("</robot>\n")
    return "\n".join(out)


def forward_kinematics(
    root: str, joints: Sequence[Joint], q: Mapping[str, float] | None = None
) -> dict[str, np.ndarray]:
    """Pose (4, 4) float64 of every link in the root frame; joints missing from ``q`` are 0.

    ``joints`` must list every parent before its children (the order :func:`to_urdf`
    needs as well).
    """
    q = q or {}
    poses = {root: np.eye(4)}
    for j in joints:
        poses[j.child] = poses[j.parent] @ j.origin @ j.motion(float(q.get(j.name, 0.0)))
    return poses


# ----------------------------------------------------------------------------- taxels


def grid(rows: int, cols: int, pitch_rows: float, pitch_cols: float) -> np.ndarray:
    """(rows * cols, 2) float64 offsets of a centred grid, row-major.

    Column 0 is the offset along the rows' direction (row index times ``pitch_rows``),
    column 1 the offset across (column index times ``pitch_cols``), both centred on 0.
    """
    r = (np.arange(rows) - (rows - 1) / 2.0) * pitch_rows
    c = (np.arange(cols) - (cols - 1) / 2.0) * pitch_cols
    rr, cc = np.meshgrid(r, c, indexing="ij")
    return np.column_stack([rr.ravel(), cc.ravel()])
