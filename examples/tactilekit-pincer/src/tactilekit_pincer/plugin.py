"""The hook implementation and the gripper itself."""

from __future__ import annotations

import numpy as np

from tactilekit import hookimpl
from tactilekit.interfaces import FingerGroup, Gripper, TaxelLayout

FINGER = (0.012, 0.016, 0.06)  # x (thickness), y (width), z (length) of a finger, m
BASE = (0.03, 0.08, 0.02)
STROKE = 0.03  # each finger travels 30 mm towards the centre


def _box_link(name: str, size: tuple[float, float, float], z: float) -> str:
    geom = f'<geometry><box size="{size[0]} {size[1]} {size[2]}"/></geometry>'
    origin = f'<origin xyz="0 0 {z}"/>'
    return (
        f'<link name="{name}"><inertial><mass value="0.05"/>'
        '<inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>'
        f"<visual>{origin}{geom}</visual><collision>{origin}{geom}</collision></link>"
    )


class Pincer(Gripper):
    """Two prismatic fingers closing along y, a 6 x 4 tactile pad on each inner face."""

    name = "pincer"
    capabilities = frozenset({"fingers", "power-grasp"})

    def urdf(self) -> str:
        links = [_box_link("base", BASE, BASE[2] / 2)]
        joints = []
        for side, sign in (("left", 1.0), ("right", -1.0)):
            links.append(_box_link(f"{side}_finger", FINGER, FINGER[2] / 2))
            lo, hi = sorted((0.0, -sign * STROKE))
            joints.append(
                f'<joint name="{side}_slide" type="prismatic"><parent link="base"/>'
                f'<child link="{side}_finger"/>'
                f'<origin xyz="0 {sign * 0.04} {BASE[2]}"/><axis xyz="0 1 0"/>'
                f'<limit lower="{lo}" upper="{hi}" effort="20" velocity="0.1"/></joint>'
            )
        return f'<robot name="pincer">{"".join(links)}{"".join(joints)}</robot>'

    def mount(self) -> np.ndarray:
        return np.eye(4)

    def palm_frame(self) -> np.ndarray:
        # A pincer touches with its fingers, so the "palm" normal is the direction the
        # fingers point (+z of the base); x is across the jaws' closing direction.
        T = np.eye(4)
        T[2, 3] = BASE[2]
        return T

    def finger_groups(self) -> list[FingerGroup]:
        return [
            FingerGroup("jaw", ("left_slide", "right_slide"), (0.0, 0.0), (-STROKE, STROKE), 20.0)
        ]

    def taxels(self) -> TaxelLayout:
        u, v = np.meshgrid(np.linspace(-0.006, 0.006, 4), np.linspace(0.01, 0.055, 6))
        links, pos, nrm = [], [], []
        for side, sign in (("left", 1.0), ("right", -1.0)):
            # The inner face of each finger looks towards the other finger.
            face = -sign * FINGER[1] / 2
            pts = np.c_[u.ravel(), np.full(u.size, face), v.ravel()]
            links += [f"{side}_finger"] * len(pts)
            pos.append(pts)
            nrm.append(np.tile([0.0, -sign, 0.0], (len(pts), 1)))
        n = len(links) // 2
        return TaxelLayout(
            links=np.array(links, dtype=object),
            positions=np.vstack(pos),
            normals=np.vstack(nrm),
            sensor_ids=np.r_[np.zeros(n), np.ones(n)].astype(np.int32),
            sensor_names=["left_pad", "right_pad"],
        )


@hookimpl
def tactilekit_register_grippers(register):
    register("pincer", Pincer, "Example two-finger pincer with 6x4 tactile pads")
