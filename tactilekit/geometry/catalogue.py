"""The paper's nine test objects (Table I) and random primitives for datasets.

Every catalogue object is built in its own frame, centred at the origin, with identity
pose; placing it on a table is the simulator's job (``shape.with_pose(T)``).

The deformed-and-rotated (D&R) variants are rotated by 45 degrees about the object-frame
**x axis**. The tilt is the shape's ``orientation`` (its principal axes inside its object
frame, which stays aligned with the world), not its ``pose``, so a placement with
``with_pose`` keeps it. Each D&R shape has its long or symmetry axis along y or z, so a
rotation about x tilts that axis: the ellipsoid (long axis z) and the cylinder (axis z)
lean over by 45 degrees and the box (long side l along y) stands on a long edge. A
rotation about z would be a no-op for the ellipsoid, which is symmetric about z, and
would only yaw the other two, which a hand approaching from above would barely notice.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tactilekit.errors import InputError, UnknownNameError
from tactilekit.geometry.poses import rotation
from tactilekit.geometry.shapes import Box, Cylinder, Ellipsoid, MeshShape, Shape, Sphere
from tactilekit.transforms import make_pose, random_rotations

__all__ = [
    "CATEGORIES",
    "DR_AXIS",
    "DR_DEGREES",
    "ObjectSpec",
    "check_object",
    "get_object",
    "list_objects",
    "load_object",
    "object_names",
    "random_primitive",
]

DR_AXIS = "x"
DR_DEGREES = 45.0
CATEGORIES = ("ball", "box", "cylinder")


@dataclass(frozen=True)
class ObjectSpec:
    """One catalogue entry (dimensions as in the paper's Table I, millimetres).

    Attributes
    ----------
    name : str
      'ball-small', ... as used on the command line.
    category : str
      'ball', 'box' or 'cylinder'.
    variation : str
      'small', 'big' or 'dr' (deformed and rotated).
    description : str
      One line for listings.
    dimensions_mm : dict[str, float]
      Ball ``rx, ry, rz``; box ``w, l, h`` (along x, y, z); cylinder ``rx, ry, h``.
    rotation_deg : float
      Rotation of the object about ``rotation_axis`` (0 when unrotated).
    rotation_axis : str or None
      'x' for the D&R variants, else None.
    """

    name: str
    category: str
    variation: str
    description: str
    dimensions_mm: dict[str, float] = field(default_factory=dict)
    rotation_deg: float = 0.0
    rotation_axis: str | None = None


def _spec(name, category, variation, description, dims, rotated=False):
    return ObjectSpec(
        name=name,
        category=category,
        variation=variation,
        description=description,
        dimensions_mm=dims,
        rotation_deg=DR_DEGREES if rotated else 0.0,
        rotation_axis=DR_AXIS if rotated else None,
    )


_SPECS: tuple[ObjectSpec, ...] = (
    _spec("ball-small", "ball", "small", "sphere r=30 mm", {"rx": 30.0, "ry": 30.0, "rz": 30.0}),
    _spec("ball-big", "ball", "big", "sphere r=45 mm", {"rx": 45.0, "ry": 45.0, "rz": 45.0}),
    _spec(
        "ball-dr",
        "ball",
        "dr",
        "ellipsoid 30x30x45 mm (semi-axes), rotated 45 deg about x",
        {"rx": 30.0, "ry": 30.0, "rz": 45.0},
        rotated=True,
    ),
    _spec("box-small", "box", "small", "cube 60 mm", {"w": 60.0, "l": 60.0, "h": 60.0}),
    _spec("box-big", "box", "big", "cube 90 mm", {"w": 90.0, "l": 90.0, "h": 90.0}),
    _spec(
        "box-dr",
        "box",
        "dr",
        "box 60x90x60 mm (w x l x h), rotated 45 deg about x",
        {"w": 60.0, "l": 90.0, "h": 60.0},
        rotated=True,
    ),
    _spec(
        "cylinder-small",
        "cylinder",
        "small",
        "cylinder r=25 mm, h=80 mm",
        {"rx": 25.0, "ry": 25.0, "h": 80.0},
    ),
    _spec(
        "cylinder-big",
        "cylinder",
        "big",
        "cylinder r=37.5 mm, h=120 mm",
        {"rx": 37.5, "ry": 37.5, "h": 120.0},
    ),
    _spec(
        "cylinder-dr",
        "cylinder",
        "dr",
        "elliptic cylinder 25x37.5 mm (semi-axes), h=80 mm, rotated 45 deg about x",
        {"rx": 25.0, "ry": 37.5, "h": 80.0},
        rotated=True,
    ),
)
_BY_NAME = {s.name: s for s in _SPECS}


def list_objects() -> list[ObjectSpec]:
    """The nine catalogue objects, in Table I order."""
    return list(_SPECS)


def object_names() -> list[str]:
    """Names of the catalogue objects, in Table I order."""
    return [s.name for s in _SPECS]


def _build(spec: ObjectSpec) -> Shape:
    d = {k: v * 1e-3 for k, v in spec.dimensions_mm.items()}
    # the tilt is the shape's orientation, not its pose: placing the object on a table
    # (with_pose) must not undo it
    tilt = rotation(spec.rotation_axis, spec.rotation_deg) if spec.rotation_axis else None
    if spec.category == "ball":
        radii = (d["rx"], d["ry"], d["rz"])
        if tilt is None and len(set(radii)) == 1:
            return Sphere(radii[0], name=spec.name)
        return Ellipsoid(radii, name=spec.name, orientation=tilt)
    if spec.category == "box":
        return Box((d["w"], d["l"], d["h"]), name=spec.name, orientation=tilt)
    return Cylinder((d["rx"], d["ry"]), d["h"], name=spec.name, orientation=tilt)


def get_object(name: str) -> Shape:
    """A catalogue object as a :class:`Shape`, centred at the origin.

    Raises
    ------
    UnknownNameError
      For a name not in the catalogue (with a close-match hint).
    """
    spec = _BY_NAME.get(name)
    if spec is None:
        raise UnknownNameError("object", name, object_names())
    return _build(spec)


def random_primitive(
    category: str,
    rng: np.random.Generator,
    size_range: tuple[float, float] = (0.04, 0.12),
    max_aspect: float = 2.0,
    rotate: bool = False,
    name: str | None = None,
) -> Shape:
    """A primitive with randomised size and aspect ratios, for synthetic datasets.

    The largest full extent is uniform in ``size_range``; the other two are that times
    independent uniform factors in ``[1 / max_aspect, 1]``; the three are then assigned
    to the axes in random order. A ball gets semi-axes of half the extents; a box the
    extents; a cylinder ``rx, ry`` of half the first two and height the third. The
    defaults (40-120 mm, aspect up to 2) bracket the catalogue, whose largest extents are
    60-120 mm and smallest 50-90 mm.

    Parameters
    ----------
    category : str
      'ball', 'box' or 'cylinder'.
    rng : numpy.random.Generator
      Source of randomness.
    size_range : (float, float)
      Range of the largest extent, metres.
    max_aspect : float
      Largest ratio of the largest to the smallest extent (>= 1).
    rotate : bool
      Give the shape a uniformly random ``orientation`` (its pose stays identity).
    name : str or None
      Default ``'random-<category>'``.

    Returns
    -------
    shape : Shape
      Centred at the origin.
    """
    if category not in CATEGORIES:
        raise UnknownNameError("shape category", category, CATEGORIES)
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator")
    lo, hi = (float(v) for v in size_range)
    if not (0 < lo <= hi and np.isfinite(hi)):
        raise InputError(f"size_range must be 0 < low <= high metres, got {size_range!r}")
    if not max_aspect >= 1:
        raise InputError(f"max_aspect must be >= 1, got {max_aspect!r}")
    largest = rng.uniform(lo, hi)
    ext = np.concatenate([[largest], largest * rng.uniform(1 / max_aspect, 1.0, size=2)])
    ext = ext[rng.permutation(3)]
    tilt = make_pose(random_rotations(rng)) if rotate else None
    name = name or f"random-{category}"
    if category == "ball":
        return Ellipsoid(ext / 2, name=name, orientation=tilt)
    if category == "box":
        return Box(ext, name=name, orientation=tilt)
    return Cylinder(ext[:2] / 2, ext[2], name=name, orientation=tilt)


_MESH_SUFFIXES = (".stl", ".obj", ".ply", ".glb", ".gltf", ".off")


def _resolve(name_or_path: str | Path, units: str) -> str | Path:
    """A catalogue name (str) or a mesh file (Path) checked to exist; no mesh is read.

    A URL is refused by name: ``Path`` would fold ``https://`` into ``https:/`` and the
    error would show a path the user never typed.
    """
    from tactilekit.geometry.meshes import MAX_FILE_BYTES, UNITS

    from ..fileio import input_file

    if units not in UNITS:
        raise InputError(f"--units must be one of {', '.join(UNITS)}, got {units!r}")
    key = str(name_or_path)
    if key in _BY_NAME and not isinstance(name_or_path, Path):
        return key
    if "://" in key:
        raise InputError(f"URLs are not fetched; download the file first: {key}")
    if not key.strip():
        raise InputError("the object name is empty; give a catalogue name or a mesh file")
    path = Path(key)
    looks_like_file = path.suffix.lower() in _MESH_SUFFIXES or "/" in key or "\\" in key
    if not (looks_like_file or path.exists()):
        raise UnknownNameError("object", key, object_names())
    return input_file(path, "mesh file", MAX_FILE_BYTES)


def check_object(name_or_path: str | Path, units: str = "m") -> None:
    """Raise what :func:`load_object` would for a bad name or a missing/odd file, at once.

    For checking a list of objects before a long run; the mesh itself is read only by
    :func:`load_object`.
    """
    _resolve(name_or_path, units)


def load_object(name_or_path: str | Path, units: str = "m", resolution: int = 96) -> Shape:
    """A catalogue object by name, or a mesh file as a :class:`MeshShape`.

    Parameters
    ----------
    name_or_path : str or Path
      A catalogue name ('box-dr') or a mesh file (STL, OBJ, PLY, GLB/GLTF, OFF).
    units : 'm' or 'mm'
      Units of a mesh file (ignored for catalogue names).
    resolution : int
      SDF grid resolution of a mesh (cells along its largest extent).

    Raises
    ------
    UnknownNameError
      A name that is neither in the catalogue nor looks like a file.
    InputError
      A URL (never fetched), units other than 'm'/'mm', or a mesh file that cannot be
      used (see :func:`load_mesh`).
    """
    from tactilekit.geometry.meshes import load_mesh

    where = _resolve(name_or_path, units)
    if isinstance(where, str):
        return get_object(where)
    path = where
    mesh = load_mesh(path, units=units)
    return MeshShape(mesh, name=path.stem, resolution=resolution)
