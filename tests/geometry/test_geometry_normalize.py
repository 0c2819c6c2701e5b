"""The per-sample normalisation of eqs. 1-2."""

from __future__ import annotations

import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.geometry import Normalization, fit_normalization, normalize, rotation


@pytest.fixture()
def cloud():
    return np.random.default_rng(0).normal(size=(500, 3)) * [0.02, 0.03, 0.01] + [0.4, 0.1, 0.2]


def test_matches_the_equations(cloud):
    out, norm = normalize(cloud, lam=2.0)
    centred = cloud - cloud.mean(axis=0)
    scale = 2.0 * np.linalg.norm(centred, axis=1).std()
    np.testing.assert_allclose(out, centred / scale)
    np.testing.assert_allclose(norm.center, cloud.mean(axis=0))
    assert norm.scale == pytest.approx(scale)
    # lambda = 1: the distances to the centroid have unit spread
    out1, _ = normalize(cloud)
    assert np.linalg.norm(out1, axis=1).std() == pytest.approx(1.0)
    np.testing.assert_allclose(out1.mean(axis=0), 0, atol=1e-12)


def test_round_trip(cloud):
    out, norm = normalize(cloud)
    np.testing.assert_allclose(norm.invert(out), cloud, atol=1e-15)
    np.testing.assert_allclose(norm.apply(cloud), out)
    again = Normalization(**norm.to_dict())
    np.testing.assert_allclose(again.apply(cloud), out)


def test_invariant_to_translation_and_scale(cloud):
    ref, _ = normalize(cloud)
    moved, _ = normalize(cloud * 3.7 + [-1.0, 5.0, 2.0])
    np.testing.assert_allclose(moved, ref, atol=1e-12)
    # a rotation rotates the output (and leaves its scale alone)
    R = rotation("y", 33)[:3, :3]
    rot, n_rot = normalize(cloud @ R.T)
    np.testing.assert_allclose(rot, ref @ R.T, atol=1e-12)
    assert n_rot.scale == pytest.approx(fit_normalization(cloud).scale)


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (np.zeros((0, 3)), "empty"),
        (np.array([[0.1, 0.2, np.nan], [0, 0, 0]]), "NaN"),
        (np.array([[0.0, 0, np.inf], [0, 0, 0]]), "infinite"),
        (np.array([[0.1, 0.2, 0.3]]), "single point"),
        (np.tile([0.1, 0.2, 0.3], (10, 1)), "identical"),
        (np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]]), "equally far"),
        (np.zeros((5, 2)), r"\(n, 3\)"),
    ],
)
def test_bad_clouds(points, message):
    with pytest.raises(InputError, match=message):
        normalize(points)


def test_bad_lambda(cloud):
    with pytest.raises(InputError, match="lambda"):
        normalize(cloud, lam=0.0)
