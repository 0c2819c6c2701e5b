import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.types import (
    Belief,
    Interaction,
    TactileCloud,
    TactileFrame,
    Trajectory,
    merge_close,
)


def frame(n, interaction=0, t=0.0):
    rng = np.random.default_rng(n + interaction)
    return TactileFrame(
        points=rng.normal(size=(n, 3)),
        normals=np.tile([0, 0, 1.0], (n, 1)),
        pressure=np.ones(n),
        sensor_ids=np.zeros(n),
        taxel_ids=np.arange(n),
        time=t,
        interaction=interaction,
    )


def test_cloud_accumulates_frames_in_order():
    cloud = TactileCloud()
    for i in range(3):
        cloud = cloud.add(frame(4 + i, interaction=i, t=float(i)))
    assert len(cloud) == 4 + 5 + 6
    assert cloud.n_interactions == 3
    assert list(np.unique(cloud.interaction)) == [0, 1, 2]
    assert cloud.sensor_ids.dtype == np.int32 and cloud.points.dtype == np.float64


def test_truncate_drops_newest_first():
    cloud = TactileCloud().add(frame(10, 0, 0.0)).add(frame(10, 1, 1.0))
    half = cloud.truncate(0.5)
    assert len(half) == 10 and set(half.interaction) == {0}
    assert len(cloud.truncate(0.0)) == 20
    assert len(cloud.truncate(0.95)) == 1  # never empty
    with pytest.raises(InputError):
        cloud.truncate(1.0)


def test_shapes_are_checked():
    with pytest.raises(InputError, match=r"points must have shape \(n, 3\)"):
        TactileFrame(np.zeros((3, 2)), np.zeros((3, 3)), np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(InputError, match="normals has 2 rows, expected 3"):
        TactileFrame(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(InputError, match="samples"):
        Belief(np.zeros((5, 3)), samples=np.zeros((2, 4, 3)))
    with pytest.raises(InputError, match="start_pose"):
        Interaction(0, "grasp", np.eye(3), TactileCloud())


def test_cloud_dict_round_trip_and_defaults():
    cloud = TactileCloud().add(frame(5, 2, 1.5))
    again = TactileCloud.from_dict(cloud.to_dict())
    for k, v in cloud.to_dict().items():
        np.testing.assert_array_equal(v, getattr(again, k))
    bare = TactileCloud.from_dict({"points": np.zeros((3, 3))})
    assert len(bare) == 3 and (bare.sensor_ids == -1).all()


def test_trajectory_cost_duration_concat():
    names = ("a", "b")
    t = Trajectory(names, [[0, 0], [1, -1], [1, 1]], [0, 1, 3])
    assert t.duration == 3
    assert t.motion_cost() == 4
    assert t.motion_cost(np.array([2.0, 0.5])) == 2 * 1 + 0.5 * 3
    u = t.concat(Trajectory(names, [[1, 1], [0, 0]], [0, 2]))
    assert len(u) == 5 and u.duration == 5
    with pytest.raises(InputError, match="non-decreasing"):
        Trajectory(names, [[0, 0], [1, 1]], [1, 0])
    with pytest.raises(InputError):
        t.concat(Trajectory(("x", "y"), [[0, 0]], [0]))


def test_unique_keeps_first_reading_per_taxel_and_place():
    f = frame(5, 0, 0.0)
    cloud = TactileCloud().add(f).add(f).add(frame(5, 1, 1.0))
    u = cloud.unique()
    assert len(u) == 10
    assert list(u.interaction) == [0] * 5 + [1] * 5  # order kept, first occurrence wins


def test_merge_is_a_distance_not_a_grid():
    """0.1 mm merging, wherever the pair lies (the old rounding kept a pair 0.01 mm apart
    across a grid line and merged 0.09 mm apart only inside a cell)."""
    base = np.array([[0.01, 0.02, 0.03], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0]])
    for offset in np.linspace(0.0, 1e-4, 11):  # slide the pair across a 0.1 mm cell
        start = np.array([0.5e-4 + offset, 0.0, 0.0])
        for gap, merged in ((1e-5, True), (0.9e-4, True), (1.1e-4, False)):
            pts = np.vstack([base, start, start + np.array([gap, 0, 0])])
            cloud = TactileCloud.from_dict({"points": pts})
            assert len(cloud.merge(1e-4)) == (4 if merged else 5), (offset, gap)


def test_merge_keeps_the_first_reading_greedily():
    # a chain 0.06 mm apart: 0 is kept, 1 and 0.06 mm away is dropped, 2 is 0.12 mm
    # from the kept 0 and stays although it is 0.06 mm from the dropped 1
    pts = np.c_[np.arange(6) * 0.6e-4, np.zeros(6), np.zeros(6)]
    cloud = TactileCloud.from_dict({"points": pts, "time": np.arange(6.0)})
    assert list(cloud.merge(1e-4).time) == [0.0, 2.0, 4.0]
    assert list(merge_close(pts[::-1], 1e-4)) == [0, 2, 4]  # first in order, not in space
