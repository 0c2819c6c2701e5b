"""Nearest distances, Chamfer distance, F-score, contact volume."""

from __future__ import annotations

import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.geometry import (
    chamfer_distance,
    contact_volume,
    coverage_distance,
    fit_normalization,
    fscore,
    nearest_distances,
    normalized_chamfer,
)


@pytest.fixture()
def cloud():
    return np.random.default_rng(0).uniform(-0.05, 0.05, (2048, 3))


def test_chamfer_identical_is_zero(cloud):
    assert chamfer_distance(cloud, cloud) == 0.0
    assert chamfer_distance(cloud, cloud[::-1]) == 0.0


def test_chamfer_of_known_configurations():
    a = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    # a shift along a lattice far coarser than the shift: every neighbour is its own image
    shift = np.array([0, 0.002, 0])
    assert chamfer_distance(a, a + shift) == pytest.approx(0.002)
    # asymmetric: b has an extra far point; a->b mean 0, b->a mean (0 + 0 + 3) / 3
    b = np.array([[0.0, 0, 0], [1.0, 0, 0], [4.0, 0, 0]])
    assert chamfer_distance(a, b) == pytest.approx(0.5 * (0 + 1.0))
    assert chamfer_distance(b, a) == chamfer_distance(a, b)


def test_chamfer_normalised(cloud):
    shifted = cloud + np.array([0.001, 0, 0])
    cd = chamfer_distance(cloud, shifted)
    norm = fit_normalization(cloud)
    assert normalized_chamfer(shifted, cloud, by=norm) == pytest.approx(cd / norm.scale)
    diag = np.linalg.norm(cloud.max(axis=0) - cloud.min(axis=0))
    assert normalized_chamfer(shifted, cloud) == pytest.approx(cd / diag)
    assert chamfer_distance(shifted, cloud, normalize_by=norm) == pytest.approx(cd / norm.scale)
    assert chamfer_distance(shifted, cloud, normalize_by=cloud) == pytest.approx(cd / norm.scale)


def test_fscore():
    gt = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0]])
    pred = np.array([[0.0, 0, 0.0005], [0.01, 0, 0], [0.5, 0, 0]])
    f, p, r = fscore(pred, gt, threshold=0.001)
    assert p == pytest.approx(2 / 3)
    assert r == pytest.approx(2 / 4)
    assert f == pytest.approx(2 * p * r / (p + r))
    assert fscore(gt, gt, 1e-6) == (1.0, 1.0, 1.0)
    assert fscore(gt + 1.0, gt, 1e-3) == (0.0, 0.0, 0.0)
    with pytest.raises(InputError, match="threshold"):
        fscore(gt, gt, 0.0)


def test_contact_volume_counts_occupied_voxels():
    # three points in one 1 mm voxel, one in another, one far away
    pts = np.array(
        [
            [0.0001, 0.0001, 0.0001],
            [0.0009, 0.0005, 0.0002],
            [0.0005, 0.0009, 0.0009],
            [0.0015, 0.0001, 0.0001],
            [0.1, 0.1, 0.1],
        ]
    )
    assert contact_volume(pts) == pytest.approx(3e-9)  # 3 mm^3
    assert contact_volume(pts, voxel=0.01) == pytest.approx(2e-6)
    assert contact_volume(np.zeros((0, 3))) == 0.0  # an interaction that touched nothing
    # a dense 10 x 10 mm patch one voxel thick: 100 mm^3
    g = (np.stack(np.meshgrid(np.arange(10), np.arange(10), [0]), -1).reshape(-1, 3) + 0.5) * 1e-3
    assert contact_volume(np.repeat(g, 3, axis=0)) == pytest.approx(100e-9)


def test_nearest_distances_and_the_deprecated_coverage_distance():
    measured = np.array([[0.0, 0, 0], [0.01, 0, 0]])
    pred = np.array([[0.0, 0.003, 0], [0.01, 0, 0.004], [0.1, 0, 0]])
    np.testing.assert_allclose(nearest_distances(pred, measured), [0.003, 0.004, 0.09])
    with pytest.warns(DeprecationWarning, match="nearest_distances"):
        np.testing.assert_allclose(coverage_distance(pred, measured), [0.003, 0.004, 0.09])


@pytest.mark.parametrize(
    "bad",
    [np.zeros((0, 3)), np.array([[0.0, np.nan, 0]]), np.zeros((3, 2)), "not points"],
)
def test_bad_input(cloud, bad):
    with pytest.raises(InputError):
        chamfer_distance(cloud, bad)
    with pytest.raises(InputError):
        fscore(bad, cloud, 0.001)
    with pytest.raises(InputError):
        nearest_distances(bad, cloud)


@pytest.mark.parametrize("bad", [np.array([[0.0, np.nan, 0]]), np.zeros((3, 2))])
def test_contact_volume_bad_input(bad):
    with pytest.raises(InputError):
        contact_volume(bad)
    with pytest.raises(InputError, match="voxel"):
        contact_volume(np.zeros((1, 3)), voxel=-1.0)
