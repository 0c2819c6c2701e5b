"""An Inspire RH56DFTP-style tactile right hand built from boxes and cylinders.

Numbers ("the facts" below) come from public sources: Inspire's RH56DFX / RH56DFTP
URDFs, vendor pages and driver code; where they leave a choice open the value is marked
*ours*. No file of Inspire's is used: the URDF model is built (with yourdfpy) from the
tables below.

Root frame (``hand_base``, the mounting flange, the facts' "hand frame")::

                 z (hand axis, towards the fingertips)
                 ^
       pinky  ring  middle  index
         |     |     |     |          MCP joints at z ~ 0.136 m
       +-------------------------+
       |   palm taxels 8 x 14    |    palmar face at x = +12.3 mm
       |                         |  thumb
       |                         |--/   base at (17, 20, 69) mm, index side
       +-------------------------+
              |  wrist  |
              +---------+  z = 0: flange (the 20 mm plate lies below, z < 0)
       -y <--- (pinky side)      index side ---> +y      x: out of the palm (towards you)

Each finger link frame has z along the phalanx (towards its tip), x out of its palmar
skin and the flexion axis along +y, so a positive joint angle curls the finger towards
the palm side (+x of the hand).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from tactilekit.interfaces import FingerGroup, Gripper, TaxelLayout
from tactilekit.transforms import axis_angle, make_pose

from ..primitives import Box, Cylinder, build_urdf, joint, link, link_poses, urdf_text

if TYPE_CHECKING:
    import yourdfpy

# ------------------------------------------------------------------ dimensions (m, rad)

#: Thickness of the adapter plate between UR5e tool0 and the hand's flange.
PLATE_THICKNESS = 0.020
PLATE_RADIUS = 0.0315  # ours: ISO 9409-1-50 flange, diameter 63 mm

FINGERS = ("pinky", "ring", "middle", "index")  # the driver's DOF order
#: MCP joint position (y, z) in the hand frame, from the RH56DFX joint origins (native
#: -z -> our y, native -y -> our z); spacing about 19.2 mm. The 0.3 mm palmar offset
#: of the native origins is dropped: the MCP axes lie in the plane x = 0.
MCP = {
    "index": (0.032268, 0.13653),
    "middle": (0.01295, 0.1371),
    "ring": (-0.0062872, 0.13691),
    "pinky": (-0.025488, 0.13571),
}
#: Splay of each finger relative to the middle finger, rad, positive towards +y (index).
SPLAY = {
    "index": np.radians(2.0),
    "middle": 0.0,
    "ring": -np.radians(3.0),
    "pinky": -np.radians(6.0),
}
PROXIMAL_LENGTH = 0.0328  # MCP to PIP, DFTP
#: PIP joint to fingertip; with the MCP height and the proximal phalanx this gives the
#: facts' straight lengths (index 214, middle 218, ring 215, pinky 205 mm).
DISTAL_LENGTH = {"index": 0.045, "middle": 0.048, "ring": 0.045, "pinky": 0.037}
FINGER_MCP_RANGE = (0.0, 1.47)
FINGER_DISTAL_RATIO = 1.06399  # distal = ratio * proximal + offset
FINGER_DISTAL_OFFSET = -0.04545
FINGER_DISTAL_LIMITS = (-0.04545, 1.56)  # wider than the coupling reaches
#: Phalanx cross-sections, x (dorsal .. palmar) and y half-width, in the link frame.
#: Facts: width 16.7-18.4 mm, dorsal-palmar 21-24 mm; the palmar face of the proximal
#: phalanx sits 12 mm from the joint axis (the pad centre's offset).
PROXIMAL_X = (-0.010, 0.012)
PROXIMAL_HALF_WIDTH = 0.0085
DISTAL_X = (-0.009, 0.011)  # ours: slightly thinner than the proximal phalanx
DISTAL_HALF_WIDTH = 0.008
TIP_RADIUS = 0.010  # ours: the distal phalanx ends in a half cylinder (the curved tip)

#: Palm: two boxes along the hand axis (facts: 39.1 x 40 x 81.4 and 32.2 x 40 x 81.4
#: mm), the thinner on the pinky side, and a wrist box below them.
PALM_FACE_X = 0.0123  # palmar face: the palm taxel array's offset
PALM_Z = (0.0551, 0.1365)  # 81.4 mm, up to the MCP joints
PALM_Y = (-0.0365, 0.0435)  # 80 mm wide, centred on the fingers (mean MCP y = 3.4 mm)
PALM_THICKNESS = {"index": 0.0391, "pinky": 0.0322}
PALM_SPLIT_Y = 0.0035  # where the two palm boxes meet: the palm's middle
WRIST = {"x": (-0.0268, PALM_FACE_X), "y": (-0.025, 0.032), "z": (0.0, 0.0551)}  # ours: y

#: Thumb: rotation (yaw) joint on the palm's index side, axis along -z; 14.0 mm to the
#: bend joint, then 56.0 / 22.7 / 24.6 mm segments.
THUMB_BASE = (0.01696, 0.02045, 0.0691)
THUMB_ROTATION_RANGE = (0.0, 1.308)
THUMB_BEND_RANGE = (0.0, 0.6)
THUMB_INTERMEDIATE_RATIO = 1.334
THUMB_DISTAL_RATIO = 0.667
THUMB_INTERMEDIATE_LIMIT = 0.8
THUMB_DISTAL_LIMIT = 0.4
THUMB_SEGMENTS = (0.014, 0.056, 0.0227, 0.0246)
#: Direction of the open thumb (rotation 0): from the hand axis towards +y by this
#: angle, in the palm plane, pad facing the palm normal.  Ours, chosen so that the open
#: thumb clears the palm array and the closed thumb meets the index and middle fingers.
THUMB_SPREAD = np.radians(60.0)
THUMB_PAD_TWIST = np.radians(-80.0)
THUMB_X = {  # dorsal .. palmar extent of each thumb link; thumb radius about 10 mm
    "thumb_base": (-0.010, 0.009),
    "thumb_proximal": (-0.010, 0.0087),  # the pad sits 8.7 mm from the axis
    "thumb_intermediate": (-0.009, 0.009),
    "thumb_distal": (-0.008, 0.008),
}
THUMB_HALF_WIDTH = {
    "thumb_base": 0.0095,
    "thumb_proximal": 0.0095,
    "thumb_intermediate": 0.009,
    "thumb_distal": 0.0085,
}
THUMB_TIP_RADIUS = 0.008

#: Force limits, N: measured fingertip force 6.5-7 N, thumb bend about 13 N (vendor
#: thumb grip 15 N). The rotation DOF has no figure of its own; it gets the bend's.
FINGER_FORCE = 7.0
THUMB_FORCE = 13.0

MASS = {  # kg, ours: adds up to the vendor's ~540 g
    "hand_base": 0.40,
    "proximal": 0.012,
    "distal": 0.010,
    "thumb_base": 0.015,
    "thumb_proximal": 0.020,
    "thumb_intermediate": 0.008,
    "thumb_distal": 0.008,
}
JOINT_EFFORT = 0.6  # N m, ours: about a fingertip force times a finger length
JOINT_VELOCITY = 3.0  # rad/s, ours

BODY_RGBA = (0.55, 0.57, 0.6, 1.0)
FINGER_RGBA = (0.25, 0.25, 0.28, 1.0)

# ----------------------------------------------------------------------- taxel arrays


def grid(rows: int, cols: int, pitch_rows: float, pitch_cols: float) -> np.ndarray:
    """(rows * cols, 2) float64 offsets of a centred grid, row-major.

    Column 0 is the offset along the rows' direction (row index times ``pitch_rows``),
    column 1 the offset across (column index times ``pitch_cols``), both centred on 0.
    """
    r = (np.arange(rows) - (rows - 1) / 2.0) * pitch_rows
    c = (np.arange(cols) - (cols - 1) / 2.0) * pitch_cols
    rr, cc = np.meshgrid(r, c, indexing="ij")
    return np.column_stack([rr.ravel(), cc.ravel()])


@dataclass(frozen=True)
class _TaxelGrid:
    """A rows x cols taxel grid of one sensor on one link; subclasses say how it lies."""

    sensor: str
    link: str
    rows: int
    cols: int
    pitch_rows: float
    pitch_cols: float

    def offsets(self) -> np.ndarray:
        """(rows * cols, 2) float64 centred offsets of the taxels, m (see :func:`grid`)."""
        return grid(self.rows, self.cols, self.pitch_rows, self.pitch_cols)


@dataclass(frozen=True)
class FlatArray(_TaxelGrid):
    """A rows x cols grid on a flat face of a link.

    ``centre`` is the middle of the grid on the face, ``along`` the direction rows
    advance in, ``normal`` the outward face normal (all in the link frame);
    columns advance along ``normal x along``.
    """

    centre: tuple[float, float, float]
    along: tuple[float, float, float]
    normal: tuple[float, float, float]

    def sample(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (rows * cols, 3) and normals (rows * cols, 3) in the link frame."""
        a, n = np.asarray(self.along, float), np.asarray(self.normal, float)
        across = np.cross(n, a)
        g = self.offsets()
        pos = np.asarray(self.centre) + g[:, :1] * a + g[:, 1:] * across
        return pos, np.tile(n, (len(pos), 1))


@dataclass(frozen=True)
class TipArray(_TaxelGrid):
    """A rows x cols grid wrapped around a fingertip's half cylinder (axis along link y).

    Rows run around the curve in steps of ``pitch_rows`` of arc, centred
    ``angle`` rad from the palmar direction (+x) towards the tip (+z); columns run
    along the cylinder axis (+y).
    """

    axis_point: tuple[float, float, float]  # cylinder axis, (x, z) used
    radius: float
    angle: float = np.pi / 4

    def sample(self) -> tuple[np.ndarray, np.ndarray]:
        g = self.offsets()
        phi = self.angle + g[:, 0] / self.radius
        normals = np.column_stack([np.cos(phi), np.zeros_like(phi), np.sin(phi)])
        c = np.asarray(self.axis_point, float)
        pos = np.column_stack([c[0] + 0 * phi, g[:, 1], c[2] + 0 * phi]) + self.radius * normals
        return pos, normals

    def centre_along(self) -> float:
        """z (m, link frame) of the array's middle row."""
        return self.axis_point[2] + self.radius * np.sin(self.angle)


#: Tactile pitches, m (facts: pad 10 x 8 about 1.45 mm, nail 12 x 8 about 1.35 mm,
#: tip 3 x 3 about 6 x 4 mm, palm 8 x 14 on 50.0 x 30.1 mm, thumb from its pad sizes).
PAD_PITCH = 0.00145
NAIL_PITCH = 0.00135
TIP_PITCH = (0.0014, 0.0020)  # around the curve, across
PAD_CENTRE = 0.0196  # along the proximal phalanx
NAIL_TO_TIP = 0.0152  # nail centre to tip-array centre along the phalanx (facts: 15.0-15.2)
PALM_CENTRE = (-0.0004, 0.1196)  # (y, z) in the hand frame
PALM_PITCH = (0.0301 / 8, 0.0500 / 14)  # along the hand axis (8 rows), lateral (14 cols)
THUMB_PAD = (12, 8, 0.0158 / 12, 0.0117 / 8, 0.0263)  # rows, cols, pitches, centre along
THUMB_MIDDLE = (3, 3, 0.0062 / 3, 0.0063 / 3, 0.0170)
THUMB_NAIL = (12, 8, 0.0152 / 12, 0.0105 / 8, 0.0086)
THUMB_TIP = (3, 3, 0.0039 / 3, 0.0060 / 3)


def _finger_arrays(finger: str) -> list[FlatArray | TipArray]:
    length = DISTAL_LENGTH[finger]
    tip = TipArray(
        f"{finger}_tip",
        f"{finger}_distal",
        3,
        3,
        *TIP_PITCH,
        axis_point=(0.5 * sum(DISTAL_X), 0.0, length - TIP_RADIUS),
        radius=TIP_RADIUS,
    )
    nail = FlatArray(
        f"{finger}_nail",
        f"{finger}_distal",
        12,
        8,
        NAIL_PITCH,
        NAIL_PITCH,
        centre=(DISTAL_X[1], 0.0, tip.centre_along() - NAIL_TO_TIP),
        along=(0.0, 0.0, 1.0),
        normal=(1.0, 0.0, 0.0),
    )
    pad = FlatArray(
        f"{finger}_pad",
        f"{finger}_proximal",
        10,
        8,
        PAD_PITCH,
        PAD_PITCH,
        centre=(PROXIMAL_X[1], 0.0, PAD_CENTRE),
        along=(0.0, 0.0, 1.0),
        normal=(1.0, 0.0, 0.0),
    )
    return [tip, nail, pad]


def _thumb_arrays() -> list[FlatArray | TipArray]:
    def flat(sensor: str, link: str, spec: tuple) -> FlatArray:
        rows, cols, pr, pc, along = spec
        return FlatArray(
            sensor, link, rows, cols, pr, pc, (THUMB_X[link][1], 0.0, along), (0, 0, 1), (1, 0, 0)
        )

    distal = THUMB_SEGMENTS[3]
    tip = TipArray(
        "thumb_tip",
        "thumb_distal",
        *THUMB_TIP,
        axis_point=(0.5 * sum(THUMB_X["thumb_distal"]), 0.0, distal - THUMB_TIP_RADIUS),
        radius=THUMB_TIP_RADIUS,
    )
    return [
        tip,
        flat("thumb_nail", "thumb_distal", THUMB_NAIL),
        flat("thumb_middle", "thumb_intermediate", THUMB_MIDDLE),
        flat("thumb_pad", "thumb_proximal", THUMB_PAD),
    ]


def _palm_array() -> FlatArray:
    return FlatArray(
        "palm",
        "hand_base",
        8,
        14,
        *PALM_PITCH,
        centre=(PALM_FACE_X, *PALM_CENTRE),
        along=(0.0, 0.0, 1.0),
        # Columns advance along normal x along = x x z = -y: towards the pinky side,
        # which is the palm frame's +y.
        normal=(1.0, 0.0, 0.0),
    )


# ------------------------------------------------------------------------ the model


def _box(x: tuple[float, float], y: tuple[float, float], z: tuple[float, float]) -> Box:
    """An axis-aligned box from its extents (lo, hi) along x, y and z."""
    lo, hi = np.array([x[0], y[0], z[0]]), np.array([x[1], y[1], z[1]])
    return Box(tuple(hi - lo), make_pose(t=(lo + hi) / 2))


def _phalanx(
    x: tuple[float, float], half_width: float, length: float, tip_radius: float | None
) -> list[Box | Cylinder]:
    """A phalanx along +z from 0 to ``length``; with ``tip_radius`` it ends in a half
    cylinder whose axis runs along y (the curved fingertip)."""
    if tip_radius is None:
        return [_box(x, (-half_width, half_width), (0.0, length))]
    cx = 0.5 * (x[0] + x[1])
    # The end cylinder spans the full thickness, so the flat palmar face meets it flush.
    if abs((x[1] - x[0]) / 2 - tip_radius) > 1e-12:
        raise ValueError(f"tip radius {tip_radius} is not half the thickness {x}")
    return [
        _box(x, (-half_width, half_width), (0.0, length - tip_radius)),
        Cylinder(
            tip_radius,
            2 * half_width,
            make_pose(axis_angle("x", np.pi / 2), (cx, 0.0, length - tip_radius)),
        ),
    ]


def _thumb_frame() -> np.ndarray:
    """(3, 3) orientation of the open thumb's frame in the hand frame: z along the
    thumb, x out of its pad, flexion about +y."""
    # The thumb axis leans THUMB_SPREAD from the hand axis towards +y (a turn about
    # the hand's x), then the pad twists about the thumb's own z.
    return axis_angle("x", -THUMB_SPREAD) @ axis_angle("z", THUMB_PAD_TWIST)


@dataclass
class HandModel:
    """The hand as data: links (parents first), joints, taxel arrays, coupled groups."""

    root: str
    links: list[yourdfpy.Link]
    joints: list[yourdfpy.Joint]
    arrays: list[FlatArray | TipArray]
    groups: list[FingerGroup]
    palm_frame: np.ndarray


def build_model() -> HandModel:
    """Assemble the RH56-style hand from the tables above."""
    links: list[yourdfpy.Link] = []
    joints: list[yourdfpy.Joint] = []
    palm_index = _box(
        (PALM_FACE_X - PALM_THICKNESS["index"], PALM_FACE_X), (PALM_SPLIT_Y, PALM_Y[1]), PALM_Z
    )
    palm_pinky = _box(
        (PALM_FACE_X - PALM_THICKNESS["pinky"], PALM_FACE_X), (PALM_Y[0], PALM_SPLIT_Y), PALM_Z
    )
    links.append(
        link(
            "hand_base",
            [
                # The adapter plate belongs to the hand, so that the arm's last link and
                # the wrist are joined without a gap in collision checks.
                Cylinder(PLATE_RADIUS, PLATE_THICKNESS, make_pose(t=(0, 0, -PLATE_THICKNESS / 2))),
                _box(WRIST["x"], WRIST["y"], WRIST["z"]),
                palm_index,
                palm_pinky,
            ],
            MASS["hand_base"],
            BODY_RGBA,
            inertial_at_origin=True,
        )
    )
    groups: list[FingerGroup] = []
    lim = dict(effort=JOINT_EFFORT, velocity=JOINT_VELOCITY)
    for f in FINGERS:
        y, z = MCP[f]
        prox, dist = f"{f}_proximal", f"{f}_distal"
        links.append(
            link(
                prox,
                _phalanx(PROXIMAL_X, PROXIMAL_HALF_WIDTH, PROXIMAL_LENGTH, None),
                MASS["proximal"],
                FINGER_RGBA,
            )
        )
        links.append(
            link(
                dist,
                _phalanx(DISTAL_X, DISTAL_HALF_WIDTH, DISTAL_LENGTH[f], TIP_RADIUS),
                MASS["distal"],
                FINGER_RGBA,
            )
        )
        lo, hi = FINGER_MCP_RANGE
        d_lo = FINGER_DISTAL_RATIO * lo + FINGER_DISTAL_OFFSET
        d_hi = FINGER_DISTAL_RATIO * hi + FINGER_DISTAL_OFFSET
        joints.append(
            joint(
                f"{prox}_joint",
                "hand_base",
                prox,
                make_pose(axis_angle("x", -SPLAY[f]), (0.0, y, z)),
                (0.0, 1.0, 0.0),
                "revolute",
                lo,
                hi,
                **lim,
            )
        )
        joints.append(
            joint(
                f"{dist}_joint",
                prox,
                dist,
                make_pose(t=(0.0, 0.0, PROXIMAL_LENGTH)),
                (0.0, 1.0, 0.0),
                "revolute",
                *FINGER_DISTAL_LIMITS,
                **lim,
            )
        )
        groups.append(
            FingerGroup(f, (f"{prox}_joint", f"{dist}_joint"), (lo, d_lo), (hi, d_hi), FINGER_FORCE)
        )

    # Thumb: rotation about the hand axis, then three flexion joints.
    R_thumb = _thumb_frame()
    names = ("thumb_base", "thumb_proximal", "thumb_intermediate", "thumb_distal")
    for i, name in enumerate(names):
        length = THUMB_SEGMENTS[i]
        tip = THUMB_TIP_RADIUS if name == "thumb_distal" else None
        shapes = _phalanx(THUMB_X[name], THUMB_HALF_WIDTH[name], length, tip)
        if name == "thumb_base":
            # The base reaches back over the rotation axis, where it sits on the palm.
            hw = THUMB_HALF_WIDTH[name]
            shapes = [_box(THUMB_X[name], (-hw, hw), (-0.008, length))]
        links.append(link(name, shapes, MASS[name], FINGER_RGBA))
    b_lo, b_hi = THUMB_BEND_RANGE
    i_hi = min(THUMB_INTERMEDIATE_RATIO * b_hi, THUMB_INTERMEDIATE_LIMIT)
    d_hi = min(THUMB_DISTAL_RATIO * b_hi, THUMB_DISTAL_LIMIT)
    r_lo, r_hi = THUMB_ROTATION_RANGE
    joints += [
        # Axis -z of the hand, written in the thumb frame: rotation swings the thumb
        # from beside the palm (+y) to in front of it (+x), into opposition.
        joint(
            "thumb_rotation_joint",
            "hand_base",
            "thumb_base",
            make_pose(R_thumb, THUMB_BASE),
            tuple(R_thumb.T @ np.array([0.0, 0.0, -1.0])),
            "revolute",
            r_lo,
            r_hi,
            **lim,
        ),
    ]
    # Three flexion joints about their links' +y, each a segment along the one before.
    flexion = (
        ("thumb_bend_joint", "thumb_base", "thumb_proximal", b_lo, b_hi),
        (
            "thumb_intermediate_joint",
            "thumb_proximal",
            "thumb_intermediate",
            0.0,
            THUMB_INTERMEDIATE_LIMIT,
        ),
        ("thumb_distal_joint", "thumb_intermediate", "thumb_distal", 0.0, THUMB_DISTAL_LIMIT),
    )
    for segment, (name, parent, child, lo, hi) in zip(THUMB_SEGMENTS, flexion, strict=False):
        origin = make_pose(t=(0.0, 0.0, segment))
        joints.append(joint(name, parent, child, origin, (0, 1, 0), "revolute", lo, hi, **lim))
    groups.append(
        FingerGroup(
            "thumb_bend",
            ("thumb_bend_joint", "thumb_intermediate_joint", "thumb_distal_joint"),
            (b_lo, 0.0, 0.0),
            (b_hi, i_hi, d_hi),
            THUMB_FORCE,
        )
    )
    groups.append(
        # Opposition, not flexion: grazing leaves it where it is (curls=False).
        FingerGroup(
            "thumb_rotation",
            ("thumb_rotation_joint",),
            (r_lo,),
            (r_hi,),
            THUMB_FORCE,
            curls=False,
        )
    )

    arrays: list[FlatArray | TipArray] = []
    for f in FINGERS:
        arrays += _finger_arrays(f)
    arrays += [*_thumb_arrays(), _palm_array()]

    # Palm frame: on the palm array's centre; z = palm normal (+x of the hand),
    # x = hand axis (+z), y = z cross x (-y of the hand, towards the pinky).
    palm = make_pose(
        np.column_stack([[0, 0, 1], [0, -1, 0], [1, 0, 0]]), (PALM_FACE_X, *PALM_CENTRE)
    )
    return HandModel("hand_base", links, joints, arrays, groups, palm)


def layout_from_arrays(arrays: list[FlatArray | TipArray]) -> TaxelLayout:
    """Stack the arrays into one read-only :class:`TaxelLayout`, in array order."""
    pos, nrm, links, ids = [], [], [], []
    for i, arr in enumerate(arrays):
        p, n = arr.sample()
        pos.append(p)
        nrm.append(n)
        links += [arr.link] * len(p)
        ids.append(np.full(len(p), i, np.int32))
    layout = TaxelLayout(
        np.array(links, dtype=object),
        np.vstack(pos),
        np.vstack(nrm),
        np.concatenate(ids),
        [a.sensor for a in arrays],
    )
    # The layout is cached and shared: make accidental in-place edits fail loudly.
    for a in (layout.links, layout.positions, layout.normals, layout.sensor_ids):
        a.flags.writeable = False
    return layout


class InspireHand(Gripper):
    """Inspire RH56DFTP-style tactile right hand: 6 DOF, 12 coupled joints, 1062 taxels.

    Built from primitives with the public RH56 numbers; see ``docs/grippers.md``.
    Everything is built once per instance, on first use.
    """

    name = "inspire"
    capabilities = frozenset({"fingers", "power-grasp", "curl", "palm"})

    @cached_property
    def model(self) -> HandModel:
        """The hand as data (links, joints, arrays); built on first access."""
        return build_model()

    @cached_property
    def urdf_model(self) -> yourdfpy.URDF:
        """The hand as a yourdfpy model; built on first access."""
        return build_urdf("inspire_rh56dftp_right", self.model.links, self.model.joints)

    @cached_property
    def _urdf(self) -> str:
        return urdf_text(self.urdf_model)

    @cached_property
    def _taxels(self) -> TaxelLayout:
        return layout_from_arrays(self.model.arrays)

    def urdf(self) -> str:
        return self._urdf

    def mount(self) -> np.ndarray:
        """(4, 4) float64: the flange 20 mm (the plate) out along tool0 z, turned 180 deg
        about it (the public UR5e + RH56 mount); the fingers point along tool0 z."""
        return make_pose(axis_angle("z", np.pi), (0.0, 0.0, PLATE_THICKNESS))

    def palm_frame(self) -> np.ndarray:
        return self.model.palm_frame.copy()

    def finger_groups(self) -> list[FingerGroup]:
        return list(self.model.groups)

    def taxels(self) -> TaxelLayout:
        return self._taxels

    # -- extras beyond the Gripper interface ------------------------------------

    @property
    def sensor_shapes(self) -> dict[str, tuple[int, int]]:
        """(rows, cols) of each tactile array by sensor name; taxels are row-major."""
        return {a.sensor: (a.rows, a.cols) for a in self.model.arrays}

    def joint_positions(self, actuators: dict[str, float]) -> dict[str, float]:
        """Joint positions (rad) by joint name for actuator values (0 open .. 1 closed)
        by group name; groups not given stay open."""
        out: dict[str, float] = {}
        for g in self.model.groups:
            q = g.joint_positions(actuators.get(g.name, 0.0))
            out.update(zip(g.joints, q.tolist(), strict=True))
        return out

    def link_poses(self, q: dict[str, float] | None = None) -> dict[str, np.ndarray]:
        """(4, 4) float64 pose of every link in the root frame at joint positions ``q``."""
        return link_poses(self.urdf_model, q)
