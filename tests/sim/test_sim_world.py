import numpy as np
import pybullet as p
import pytest

from tactilekit.errors import InputError
from tactilekit.kinematics import UR5E_HOME, ArmKinematics
from tactilekit.sim import World
from tactilekit.sim.collision import collisions, hand_distances, is_valid
from tactilekit.sim.objects import primitive_of


@pytest.fixture(scope="module")
def arm_world(pincer, shapes):
    w = World(shapes["Box"]([0.04, 0.04, 0.05]), pincer, arm=True)
    yield w
    w.close()


def test_floating_world_builds_with_object_on_the_table(pincer, shapes):
    with World(shapes["Sphere"](0.05), pincer, arm=False) as w:
        assert w.arm is None
        np.testing.assert_allclose(w.shape.pose[:3, 3], [0.5, 0.0, 0.05])
        assert w.object_collision == "sphere"
        assert abs(w.shape.bounds[0, 2]) < 1e-12  # resting on z = 0
        assert w.hand_joints == ("finger_a_joint", "finger_b_joint")
        assert set(w.hand_links) == {"base", "finger_a", "finger_b"}
        with pytest.raises(InputError):
            is_valid(w, np.zeros((1, 6)))


def test_world_places_the_gripper_root_by_its_urdf_frame(pincer, shapes):
    # the test gripper's root has an off-centre inertial frame: pybullet's base pose is
    # the centre of mass, and the world must compensate
    with World(shapes["Box"]([0.02, 0.02, 0.02]), pincer, arm=False) as w:
        T = np.eye(4)
        T[:3, 3] = [0.1, 0.2, 0.3]
        w.set_hand_base(T)
        w.set_hand_joints([0.0, 0.0])
        # finger_a's joint origin is at (-0.012, 0.04, 0.10) in the root
        pose = w.hand_link_poses([w.hand_links["finger_a"]])[0]
        np.testing.assert_allclose(pose[:3, 3], [0.088, 0.24, 0.40], atol=1e-6)


def test_object_position_and_pose_options(pincer, shapes):
    with World(
        shapes["Box"]([0.03, 0.02, 0.01]), pincer, arm=False, object_position=(0.4, 0.1)
    ) as w:
        np.testing.assert_allclose(w.shape.pose[:3, 3], [0.4, 0.1, 0.01])
        assert w.object_collision == "box"
    T = np.eye(4)
    T[:3, 3] = [0.6, 0.0, 0.2]
    with World(shapes["Sphere"](0.03), pincer, arm=False, object_pose=T, table=False) as w:
        np.testing.assert_allclose(w.shape.pose, T)
        assert w.table_id == -1


def test_unrecognised_shape_gets_a_convex_hull(pincer, shapes):
    blob = shapes["Blob"](0.05)
    assert primitive_of(blob.with_pose(np.eye(4))) is None
    with World(blob, pincer, arm=False) as w:
        assert w.object_collision == "hull"
        T = np.eye(4)
        T[:3, 3] = [0.5, 0.0, 0.25]  # root 0.2 m above the sphere's top at z = 0.1
        w.set_hand_base(T)
        d = hand_distances(w, w.object_id, 0.5)
        # the palm box's lowest point is the root origin: no collision margin padding
        assert abs(d[-1] - 0.15) < 2e-3


def test_several_worlds_coexist(pincer, shapes):
    a = World(shapes["Sphere"](0.05), pincer, arm=False)
    b = World(shapes["Sphere"](0.08), pincer, arm=False, object_position=(0.3, 0.2))
    try:
        assert a.client != b.client
        assert p.getNumBodies(physicsClientId=a.client) == p.getNumBodies(physicsClientId=b.client)
        np.testing.assert_allclose(b.shape.pose[:3, 3], [0.3, 0.2, 0.08])
    finally:
        a.close()
        b.close()
    a.close()  # idempotent


def test_arm_world_mounts_the_gripper_on_tool0(arm_world, pincer):
    w = arm_world
    w.set_arm(UR5E_HOME)
    kin = ArmKinematics.for_gripper(pincer)
    np.testing.assert_allclose(w.hand_base, kin.fk(UR5E_HOME)[0] @ pincer.mount(), atol=1e-5)
    np.testing.assert_allclose(w.arm_q, UR5E_HOME)


def test_is_valid_reports_the_hand_in_the_table(arm_world, pincer):
    w = arm_world
    w.set_arm(UR5E_HOME)
    # palm facing down 2 cm below the table top, beside the object
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])
    T[:3, 3] = [0.35, 0.25, -0.02]
    kin = ArmKinematics.for_gripper(pincer)
    q, ok = kin.ik(T[None], seed=UR5E_HOME)
    assert ok[0]
    T_up = T.copy()
    T_up[2, 3] = 0.35
    q_up, ok_up = kin.ik(T_up[None], seed=UR5E_HOME)
    assert ok_up[0]
    before = w.arm_q.copy()
    valid = is_valid(w, np.vstack([UR5E_HOME, q[0], q_up[0]]))
    assert valid.tolist() == [True, False, True]
    np.testing.assert_allclose(w.arm_q, before)  # state restored
    w.set_arm(q[0])
    assert "hand-table" in collisions(w)
    w.set_arm(before)


def test_is_valid_checks_joint_limits_and_self_collision(arm_world):
    w = arm_world
    out_of_limits = UR5E_HOME.copy()
    out_of_limits[2] = 3.5  # elbow beyond pi
    folded = np.array([0.0, -1.57, 3.1, 0.0, 0.0, 0.0])  # forearm folded onto the upper arm
    valid = is_valid(w, np.vstack([out_of_limits, folded]))
    assert not valid.any()
    with pytest.raises(InputError):
        is_valid(w, np.zeros((3, 5)))


def test_the_gripper_loader_gives_fingertip_surfaces_where_the_taxels_are(tmp_path):
    # URDF cylinders as pybullet loads them by default are convex hulls standing about
    # 1 mm proud of the true surface: the fingertip link then met the object before its
    # taxels could, and the gripper tests (exact cylinders) checked another geometry.
    from tactilekit.plugins import create
    from tactilekit.sim import load_gripper

    gripper = create("gripper", "inspire")
    tax = gripper.taxels()
    c = p.connect(p.DIRECT)
    try:
        body = load_gripper(gripper, c, tmp_path)
        links = {p.getJointInfo(body, j, physicsClientId=c)[12].decode(): j for j in range(
            p.getNumJoints(body, physicsClientId=c))}  # fmt: skip
        probe = p.createMultiBody(
            0, p.createCollisionShape(p.GEOM_SPHERE, radius=1e-4, physicsClientId=c),
            physicsClientId=c,
        )  # fmt: skip
        gaps = []
        for i in np.flatnonzero(["tip" in tax.sensor_names[s] for s in tax.sensor_ids]):
            link = links[tax.links[i]]
            s = p.getLinkState(body, link, computeForwardKinematics=1, physicsClientId=c)
            R = np.reshape(p.getMatrixFromQuaternion(s[5]), (3, 3))
            out = R @ tax.positions[i] + s[4] + 2e-3 * (R @ tax.normals[i])
            p.resetBasePositionAndOrientation(probe, out.tolist(), [0, 0, 0, 1], physicsClientId=c)
            pts = p.getClosestPoints(probe, body, 0.01, linkIndexB=link, physicsClientId=c)
            gaps.append(min(pt[8] for pt in pts) + 1e-4 - 2e-3)  # taxel to link surface
    finally:
        p.disconnect(c)
    assert len(gaps) > 40
    assert np.abs(gaps).max() < 2e-4  # on the surface (about -1 mm with hull cylinders)


def test_the_moved_world_calls_still_answer_for_one_version(arm_world, pincer):
    from tactilekit.sim import SimRobot

    w = arm_world
    w.set_arm(UR5E_HOME)
    Q = np.vstack([UR5E_HOME, UR5E_HOME + np.array([0.0, 0.0, 3.5, 0.0, 0.0, 0.0])])
    with pytest.deprecated_call():
        assert w.is_valid(Q).tolist() == is_valid(w, Q).tolist() == [True, False]
    with pytest.deprecated_call():
        assert w.collisions() == collisions(w)
    with pytest.deprecated_call():
        np.testing.assert_allclose(
            w.kin.palm_fk(UR5E_HOME), SimRobot(w).arm.kinematics.palm_fk(UR5E_HOME)
        )
    with pytest.deprecated_call():
        assert SimRobot(w).is_valid(Q).tolist() == [True, False]


def test_bad_world_options_are_one_line_input_errors(pincer, shapes):
    for kw, words in ((dict(pedestal=-0.01), "pedestal"), (dict(mesh_collision="x"), "mesh")):
        with pytest.raises(InputError, match=words) as info:
            World(shapes["Sphere"](0.05), pincer, arm=False, **kw)
        assert "\n" not in str(info.value)


def test_a_pedestal_lifts_the_object_on_a_post_of_the_table(pincer, shapes):
    with World(shapes["Sphere"](0.05), pincer, arm=False, pedestal=0.03) as w:
        assert abs(w.shape.bounds[0, 2] - 0.03) < 1e-12  # resting on the post's top
        # the post is table: a point 1 cm beside it at half its height is 2 mm from it
        probe = p.createMultiBody(
            0,
            p.createCollisionShape(p.GEOM_SPHERE, radius=1e-3, physicsClientId=w.client),
            basePosition=[0.5 + 0.008 + 0.003, 0.0, 0.015],
            physicsClientId=w.client,
        )
        (c,) = p.getClosestPoints(w.table_id, probe, 0.01, physicsClientId=w.client)
        # Bullet's cylinder-sphere distance is iterative (GJK): tens of micrometres off
        assert c[8] == pytest.approx(0.002, abs=1e-4)


def test_palm_facing_points_the_palm_normal_and_keeps_the_gripper_axis_across_it():
    from tactilekit.testing import palm_facing

    T = palm_facing([0.1, 0.2, 0.3], [0, 0, -2.0], [1.0, 0.0, 0.5])
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1.0])
    np.testing.assert_allclose(T[:3, 0], [1.0, 0, 0], atol=1e-15)  # the part along z dropped
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-15)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def _bits(values) -> bytes:
    return np.asarray(values, np.float64).tobytes()


def test_world_rotation_helpers_give_scipys_floats_bit_for_bit():
    # set_arm's plain-float conversions stand in for transforms' scipy ones: pybullet
    # must get the very same floats (every branch of the matrix -> quaternion formula:
    # random rotations, half turns about each axis, near-identities)
    from tactilekit.transforms import (
        axis_angle,
        matrix_to_quat,
        quat_to_matrix,
        random_rotations,
    )
    from tactilekit.transforms import quat_to_rows as _quat_to_rows
    from tactilekit.transforms import rows_to_quat as _rows_to_quat

    rng = np.random.default_rng(3)
    Rs = list(random_rotations(rng, 20000))
    for axis in ("x", "y", "z"):
        Rs += [axis_angle(axis, a) for a in (np.pi, np.pi - 1e-9, -np.pi, 1e-12, 0.0)]
    branches = set()
    for R in Rs:
        d = [R[0, 0], R[1, 1], R[2, 2], np.trace(R)]
        branches.add(int(np.argmax(d)))
        assert _bits(_rows_to_quat(R.tolist())) == _bits(matrix_to_quat(R))
    assert branches == {0, 1, 2, 3}
    quats = rng.normal(size=(20000, 4)) * rng.uniform(0.5, 2.0, size=(20000, 1))
    for q in quats:
        assert _bits(_quat_to_rows(q.tolist())) == _bits(quat_to_matrix(q))
    with pytest.raises(ValueError):
        _quat_to_rows([np.nan, 0.0, 0.0, 1.0])


@pytest.mark.parametrize("gripper_name", ["pincer", "inspire"])
def test_set_arm_gives_pybullet_the_poses_of_the_scipy_path(
    gripper_name, pincer, shapes, monkeypatch
):
    # the gripper base pose and quaternion pybullet gets are those of the plain
    # tool0_pose() @ flange @ mount() @ inertial path through scipy, float for float
    from tactilekit.plugins import create
    from tactilekit.sim import world as world_module
    from tactilekit.transforms import matrix_to_quat, pose_from_quat

    gripper = pincer if gripper_name == "pincer" else create("gripper", "inspire")
    with World(shapes["Box"]([0.04, 0.04, 0.05]), gripper, arm=True) as w:
        got = []
        real = world_module.p.resetBasePositionAndOrientation

        def spy(body, pos, orn, **kw):
            got.append((pos, orn))
            return real(body, pos, orn, **kw)

        monkeypatch.setattr(world_module.p, "resetBasePositionAndOrientation", spy)
        rng = np.random.default_rng(4)
        lo, hi = w.arm.lower, w.arm.upper
        for q in rng.uniform(lo, hi, size=(2000, len(lo))):
            w.set_arm(q)
            # tool0 through scipy (tool0_pose itself now takes quat_to_rows)
            s = world_module.p.getLinkState(
                w.arm.id, w.arm.tool0, computeForwardKinematics=1, physicsClientId=w.client
            )
            tool0 = pose_from_quat(np.array(s[4]), np.array(s[5]))
            assert _bits(w.arm.tool0_pose()) == _bits(tool0)
            T = tool0 @ w.arm_flange @ gripper.mount()
            com = T @ w._hand_inertial
            pos, orn = got.pop()
            assert _bits(pos) == _bits(com[:3, 3])
            assert _bits(orn) == _bits(matrix_to_quat(com[:3, :3]))
            assert _bits(w.hand_base) == _bits(T)
            np.testing.assert_array_equal(w.arm_q, q)
