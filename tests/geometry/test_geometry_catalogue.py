"""The object catalogue (Table I), random primitives and load_object."""

from __future__ import annotations

import numpy as np
import pytest

from tactilekit.errors import InputError, UnknownNameError
from tactilekit.geometry import (
    Box,
    Cylinder,
    Ellipsoid,
    MeshShape,
    Sphere,
    get_object,
    list_objects,
    load_object,
    object_names,
    random_primitive,
)

TABLE_I = {
    "ball-small": {"rx": 30, "ry": 30, "rz": 30},
    "ball-big": {"rx": 45, "ry": 45, "rz": 45},
    "ball-dr": {"rx": 30, "ry": 30, "rz": 45},
    "box-small": {"w": 60, "l": 60, "h": 60},
    "box-big": {"w": 90, "l": 90, "h": 90},
    "box-dr": {"w": 60, "l": 90, "h": 60},
    "cylinder-small": {"rx": 25, "ry": 25, "h": 80},
    "cylinder-big": {"rx": 37.5, "ry": 37.5, "h": 120},
    "cylinder-dr": {"rx": 25, "ry": 37.5, "h": 80},
}


def test_names_and_dimensions_match_table_one():
    specs = list_objects()
    assert [s.name for s in specs] == list(TABLE_I) == object_names()
    for spec in specs:
        assert spec.dimensions_mm == TABLE_I[spec.name]
        assert spec.category == spec.name.split("-")[0]
        assert spec.variation == spec.name.split("-")[1]
        assert (spec.rotation_axis == "x") == (spec.variation == "dr")
        assert spec.rotation_deg == (45.0 if spec.variation == "dr" else 0.0)


def test_objects_have_the_stated_geometry():
    assert isinstance(get_object("ball-small"), Sphere)
    assert get_object("ball-big").radius == pytest.approx(0.045)
    c = get_object("cylinder-big")
    assert isinstance(c, Cylinder) and c.radius == pytest.approx(0.0375)
    assert c.height == pytest.approx(0.12)
    assert isinstance(get_object("box-small"), Box)
    for name in object_names():
        shape = get_object(name)
        np.testing.assert_array_equal(shape.pose, np.eye(4))  # centred, unplaced
        assert shape.sdf([[0.0, 0.0, 0.0]])[0] < 0


def test_dr_objects_are_tilted_45_degrees_about_x():
    e = get_object("ball-dr")
    assert isinstance(e, Ellipsoid)
    # the 45 mm axis now points along (0, -sin 45, cos 45)
    tip = 0.045 * np.array([0.0, -np.sqrt(0.5), np.sqrt(0.5)])
    np.testing.assert_allclose(e.sdf([tip, -tip, [0, 0, 0.045]]), [0, 0, e.sdf([[0, 0, 0.045]])[0]])
    assert e.sdf([[0, 0, 0.045]])[0] > 0.001  # no longer touches the old z tip
    box = get_object("box-dr")
    # standing on a long edge: the world-z extent is (60 + 90) / sqrt(2) mm
    assert box.bounds[1, 2] - box.bounds[0, 2] == pytest.approx(0.15 / np.sqrt(2))
    cyl = get_object("cylinder-dr")
    np.testing.assert_allclose(cyl.bounds[1, 0], 0.025)


def test_unknown_name_gives_a_hint():
    with pytest.raises(UnknownNameError, match=r"unknown object 'box-smal'.*'box-small'") as e:
        get_object("box-smal")
    assert "ball-dr" in str(e.value)
    with pytest.raises(UnknownNameError, match="Did you mean 'cylinder-dr'"):
        load_object("cylinder-dt")


def test_random_primitives_respect_the_ranges():
    rng = np.random.default_rng(0)
    for category, cls in [("ball", Ellipsoid), ("box", Box), ("cylinder", Cylinder)]:
        for _ in range(50):
            s = random_primitive(category, rng)
            assert isinstance(s, cls) and s.category == category
            ext = 2 * s._local_half_extents()
            assert 0.04 - 1e-12 <= ext.max() <= 0.12 + 1e-12
            assert ext.max() / ext.min() <= 2.0 + 1e-9
    a = random_primitive("box", np.random.default_rng(5), rotate=True)
    b = random_primitive("box", np.random.default_rng(5), rotate=True)
    np.testing.assert_array_equal(a.extents, b.extents)
    np.testing.assert_array_equal(a.orientation, b.orientation)
    assert not np.allclose(a.orientation, np.eye(3))
    with pytest.raises(UnknownNameError, match="shape category"):
        random_primitive("cone", rng)
    with pytest.raises(InputError, match="size_range"):
        random_primitive("box", rng, size_range=(0.1, 0.05))


def test_load_object_by_name_and_by_file(tmp_path):
    assert load_object("box-dr").name == "box-dr"
    path = tmp_path / "part.stl"
    Box((50.0, 60.0, 70.0)).to_mesh().export(path)  # millimetres
    shape = load_object(path, units="mm")
    assert isinstance(shape, MeshShape) and shape.name == "part"
    np.testing.assert_allclose(shape.dimensions["z"], 0.07)
    with pytest.raises(InputError, match="--units mm"):
        load_object(str(path))
    with pytest.raises(InputError, match="not found"):
        load_object(tmp_path / "missing.obj")
