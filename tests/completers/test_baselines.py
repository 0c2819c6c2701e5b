"""The baseline completers: conformance, recovery of simple shapes, uncertainty."""

import numpy as np
import pytest

from tactilekit.errors import InputError
from tactilekit.plugins import create
from tactilekit.testing import check_completer, sphere_patch_cloud
from tactilekit.types import TactileCloud

CENTRE = np.array([0.5, 0.0, 0.03])


def cloud_of(points, normals):
    n = len(points)
    return TactileCloud(
        points, normals, np.ones(n), np.zeros(n), np.arange(n), np.zeros(n), np.linspace(0, 1, n)
    )


@pytest.mark.parametrize("name", ["superquadric", "gpis"])
def test_conformance(name):
    check_completer(create("completer", name))


@pytest.mark.parametrize("name", ["superquadric", "gpis"])
def test_sphere_cap_gives_the_sphere(name):
    cloud = sphere_patch_cloud(np.random.default_rng(1), n=600, cap=1.0)
    belief = create("completer", name).complete(cloud, 1024, rng=np.random.default_rng(0))
    r = np.linalg.norm(belief.points - CENTRE, axis=1)
    assert abs(r.mean() - 0.03) < 2e-3
    # The far side, never touched, is predicted too (a closed shape, not the patch).
    assert (belief.points[:, 0] < CENTRE[0] - 0.02).mean() > 0.1


def test_superquadric_recovers_an_ellipsoid():
    rng = np.random.default_rng(2)
    radii = np.array([0.04, 0.025, 0.03])
    u = rng.normal(size=(800, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts = u * radii
    nrm = pts / radii**2
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    belief = create("completer", "superquadric").complete(cloud_of(pts + CENTRE, nrm), 512, rng=rng)
    np.testing.assert_allclose(sorted(belief.info["scales_m"]), sorted(radii), rtol=0.05)
    np.testing.assert_allclose(belief.info["centre_m"], CENTRE, atol=2e-3)


def _noisy_face(rng, n=800, half=0.025, tilt_deg=2.0):
    """One 5 cm face of a 6 cm cube (centred at CENTRE, face at y = -0.03), contacts
    with 0.5 mm of noise and normals tilted by a few degrees, all leaning the same way
    across the face (estimated normals' bias): what one grazing strip gives."""
    xz = rng.uniform(-half, half, size=(n, 2))
    pts = CENTRE + np.c_[xz[:, 0], np.full(n, -0.03), xz[:, 1]] + rng.normal(0, 5e-4, (n, 3))
    lean = np.deg2rad(tilt_deg) * xz / half  # normals fan out like a 1 m sphere's
    nrm = np.c_[np.sin(lean[:, 0]), -np.ones(n), np.sin(lean[:, 1])]
    return pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def test_a_flat_face_is_not_read_as_a_far_centre():
    from tactilekit_plugins.completers._common import centre_from_normals

    pts, nrm = _noisy_face(np.random.default_rng(4))
    centre, radius = centre_from_normals(pts, nrm)
    # The normals' few degrees of fan would put the centre about 1 m behind; the guess
    # stays a few cm behind the face, within the cube.
    assert -0.03 < centre[1] - CENTRE[1] < 0.01
    assert radius < 0.045


def test_superquadric_of_a_flat_face_stays_near_the_face():
    pts, nrm = _noisy_face(np.random.default_rng(5))
    belief = create("completer", "superquadric").complete(
        cloud_of(pts, nrm), 1024, rng=np.random.default_rng(0)
    )
    # The face's own extent (2.5 cm half-width) is kept, and the untouched depth is not
    # blown up to twice the cube (session 7: 6-7 cm scales, 30 mm Chamfer).
    assert max(belief.info["scales_m"]) < 0.05
    assert np.abs(belief.points[:, 1] - CENTRE[1]).max() < 0.08


def test_gpis_is_less_certain_far_from_contacts():
    cloud = sphere_patch_cloud(np.random.default_rng(3), n=400, cap=0.7)
    belief = create("completer", "gpis").complete(
        cloud, 512, n_samples=4, rng=np.random.default_rng(0)
    )
    near = belief.points[:, 0] > CENTRE[0] + 0.025  # on the touched cap (around +x)
    far = belief.points[:, 0] < CENTRE[0] - 0.02
    assert belief.variance[far].mean() > 5 * belief.variance[near].mean()
    spread = belief.samples.std(axis=0).sum(axis=1)
    assert spread[far].mean() > spread[near].mean()


@pytest.mark.parametrize("name", ["superquadric", "gpis"])
def test_bad_clouds(name):
    c = create("completer", name)
    one = cloud_of(np.array([[0.5, 0, 0.1]]), np.array([[1.0, 0, 0]]))
    with pytest.raises(InputError, match="distinct point"):
        c.complete(one)
    dup = cloud_of(np.tile([0.5, 0, 0.1], (50, 1)), np.tile([1.0, 0, 0], (50, 1)))
    with pytest.raises(InputError, match="1 distinct point"):
        c.complete(dup)
    cloud = sphere_patch_cloud(np.random.default_rng(0))
    huge = cloud_of(cloud.points * 1000, cloud.normals)  # mm read as m
    with pytest.raises(InputError, match=r"expected 0\.001 \.\. 5 m"):
        c.complete(huge)
    inf = cloud_of(np.r_[cloud.points, [[np.inf, 0, 0]]], np.r_[cloud.normals, [[1, 0, 0]]])
    with pytest.raises(InputError, match="NaN or infinite"):
        c.complete(inf)


def test_missing_normals_are_estimated():
    cloud = sphere_patch_cloud(np.random.default_rng(4), n=500, cap=1.0)
    bare = cloud_of(cloud.points, np.zeros_like(cloud.points))
    belief = create("completer", "superquadric").complete(bare, 512, rng=np.random.default_rng(0))
    r = np.linalg.norm(belief.points - CENTRE, axis=1)
    assert abs(r.mean() - 0.03) < 3e-3


@pytest.mark.parametrize("rotvec", [[0.0, 0.0, 0.0], [0.3, -0.2, 0.4], [2.5, 1.0, -0.5]])
def test_superquadric_jacobian_is_the_residuals_derivative(rotvec):
    """The fit's analytic Jacobian against central differences of its residuals, at the
    identity (a special case of the rotation's derivative) and away from it."""
    from scipy.optimize._numdiff import approx_derivative
    from tactilekit_plugins.completers import superquadric as sq

    pts, nrm = _noisy_face(np.random.default_rng(6), n=60)
    centre = CENTRE + np.array([0.001, 0.0, 0.002])
    theta = np.r_[np.log([0.02, 0.03, 0.04]), 0.6, 1.4, rotvec, centre]
    jac = sq._jacobian(theta, pts, nrm, 0.03)
    num = approx_derivative(
        lambda x: sq._residuals(x, pts, nrm, 0.03), theta, method="3-point", abs_step=1e-7
    )
    assert jac.shape == num.shape == (2 * len(pts) + 5, 11)
    np.testing.assert_allclose(jac, num, rtol=1e-4, atol=1e-6 * np.abs(num).max())
