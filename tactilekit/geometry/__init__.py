"""Geometry core: shapes with signed distances, the object catalogue, mesh loading,
per-sample normalisation and point-cloud metrics. SI units (metres) throughout; poses are
4x4 float64 (object -> world). See ``docs/geometry.md``.
"""

from tactilekit.geometry.catalogue import (
    CATEGORIES,
    DR_AXIS,
    DR_DEGREES,
    ObjectSpec,
    get_object,
    list_objects,
    load_object,
    object_names,
    random_primitive,
)
from tactilekit.geometry.meshes import SUPPORTED_SUFFIXES, load_mesh
from tactilekit.geometry.metrics import (
    chamfer_distance,
    contact_volume,
    coverage_distance,
    fscore,
    nearest_distances,
    normalized_chamfer,
)
from tactilekit.geometry.normalize import Normalization, fit_normalization, normalize
from tactilekit.geometry.poses import check_pose, rotation, transform_points, translation
from tactilekit.geometry.shapes import Box, Cylinder, Ellipsoid, MeshShape, Shape, Sphere

__all__ = [
    "CATEGORIES",
    "DR_AXIS",
    "DR_DEGREES",
    "SUPPORTED_SUFFIXES",
    "Box",
    "Cylinder",
    "Ellipsoid",
    "MeshShape",
    "Normalization",
    "ObjectSpec",
    "Shape",
    "Sphere",
    "chamfer_distance",
    "check_pose",
    "contact_volume",
    "coverage_distance",
    "fit_normalization",
    "fscore",
    "get_object",
    "list_objects",
    "load_mesh",
    "load_object",
    "nearest_distances",
    "normalize",
    "normalized_chamfer",
    "object_names",
    "random_primitive",
    "rotation",
    "transform_points",
    "translation",
]
