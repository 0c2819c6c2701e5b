"""The ``inspire`` hand: URDF, coupling, frames and taxels against the RH56 facts."""

from __future__ import annotations

import numpy as np
import pytest
from tactilekit_plugins.grippers.inspire import InspireHand
from tactilekit_plugins.grippers.inspire.model import DISTAL_LENGTH

from tactilekit.testing import check_gripper
from tactilekit.transforms import rotation_log

FINGERS = ("pinky", "ring", "middle", "index")
EXPECTED_ARRAYS = {
    **{f"{f}_tip": (3, 3) for f in FINGERS},
    **{f"{f}_nail": (12, 8) for f in FINGERS},
    **{f"{f}_pad": (10, 8) for f in FINGERS},
    "thumb_tip": (3, 3),
    "thumb_nail": (12, 8),
    "thumb_middle": (3, 3),
    "thumb_pad": (12, 8),
    "palm": (8, 14),
}


@pytest.fixture(scope="module")
def hand() -> InspireHand:
    return InspireHand()


@pytest.fixture(scope="module")
def loaded(load, hand):
    return load(hand)


def palm_coords(hand, loaded, a):
    """Taxel positions (n, 3) and normals (n, 3) in the palm frame at actuator values a."""
    loaded.set_actuators(a)
    pos, nrm = loaded.world_taxels()
    F = loaded.link_pose("hand_base") @ hand.palm_frame()
    return (pos - F[:3, 3]) @ F[:3, :3], nrm @ F[:3, :3]


def test_conforms(hand):
    check_gripper(hand)


def test_urdf_joints_limits_and_links(loaded):
    info = loaded.info
    assert len(loaded.link) == 13  # base + 4 x 2 finger links + 4 thumb links
    assert len(info) == 12 and all(i[2] == 0 for i in info.values())  # all revolute
    for f in FINGERS:
        assert info[f"{f}_proximal_joint"][8:10] == pytest.approx((0.0, 1.47))
        assert info[f"{f}_distal_joint"][8:10] == pytest.approx((-0.04545, 1.56))
    assert info["thumb_rotation_joint"][8:10] == pytest.approx((0.0, 1.308))
    assert info["thumb_bend_joint"][8:10] == pytest.approx((0.0, 0.6))
    assert info["thumb_intermediate_joint"][8:10] == pytest.approx((0.0, 0.8))
    assert info["thumb_distal_joint"][8:10] == pytest.approx((0.0, 0.4))
    assert set(loaded.link) >= {"hand_base", "index_distal", "thumb_distal", "pinky_proximal"}


def test_straight_finger_lengths_match_the_facts(hand):
    # hand base to fingertip with every joint at 0: 214 / 217 / 214 / 205 mm (facts)
    poses = hand.link_poses()
    for f, want in {"index": 0.214, "middle": 0.217, "ring": 0.214, "pinky": 0.205}.items():
        tip = poses[f"{f}_distal"] @ np.array([0.0, 0.0, DISTAL_LENGTH[f], 1.0])
        assert tip[2] == pytest.approx(want, abs=0.0015), f


def test_finger_groups_couple_the_joints(hand):
    groups = {g.name: g for g in hand.finger_groups()}
    assert list(groups) == [*FINGERS, "thumb_bend", "thumb_rotation"]
    for f in FINGERS:
        g = groups[f]
        assert g.joints == (f"{f}_proximal_joint", f"{f}_distal_joint")
        assert 6.5 <= g.max_force <= 7.0
        for a in (0.0, 0.3, 1.0):
            prox, dist = g.joint_positions(a)
            assert prox == pytest.approx(1.47 * a)
            assert dist == pytest.approx(1.06399 * prox - 0.04545)
    bend = groups["thumb_bend"]
    assert bend.joints == ("thumb_bend_joint", "thumb_intermediate_joint", "thumb_distal_joint")
    b, i, d = bend.joint_positions(0.5)
    assert (b, i, d) == pytest.approx((0.3, 1.334 * 0.3, 0.667 * 0.3), abs=2e-4)
    assert 13.0 <= bend.max_force <= 15.0
    assert groups["thumb_rotation"].joint_positions(1.0) == pytest.approx([1.308])


def test_only_the_flexing_groups_curl(hand):
    # Finger grazing closes the groups that curl; the thumb's rotation swings it into
    # opposition about the hand axis and must stay where it is.
    curling = [g.name for g in hand.finger_groups() if g.curls]
    assert curling == [*FINGERS, "thumb_bend"]
    # What the flag stands for: a curling group's first joint turns across the gripper
    # axis (palm x), the rotation group's about it.
    x_palm = hand.palm_frame()[:3, 0]
    open_poses = hand.link_poses()
    for g in hand.finger_groups():
        child = next(j.child for j in hand.model.joints if j.name == g.joints[0])
        closed = hand.link_poses(hand.joint_positions({g.name: 1.0}))[child]
        w = rotation_log(closed[:3, :3] @ open_poses[child][:3, :3].T)
        along = abs(w @ x_palm) / np.linalg.norm(w)
        assert (along < 0.5) if g.curls else (along > 0.99), (g.name, along)


def test_taxel_arrays_have_the_rh56dftp_counts(hand):
    tax = hand.taxels()
    assert len(tax) == 1062
    assert hand.sensor_shapes == EXPECTED_ARRAYS
    counts = np.bincount(tax.sensor_ids, minlength=len(tax.sensor_names))
    for name, n in zip(tax.sensor_names, counts, strict=True):
        rows, cols = EXPECTED_ARRAYS[name]
        assert n == rows * cols, name
        assert len(set(tax.links[tax.sensor_ids == tax.sensor_names.index(name)])) == 1


@pytest.mark.parametrize(
    ("sensor", "pitch_rows", "pitch_cols"),
    [
        ("index_pad", 0.00145, 0.00145),
        ("ring_nail", 0.00135, 0.00135),
        ("middle_tip", 0.0014, 0.0020),
        ("palm", 0.0301 / 8, 0.0500 / 14),
        ("thumb_pad", 0.0158 / 12, 0.0117 / 8),
    ],
)
def test_taxel_pitch(hand, sensor, pitch_rows, pitch_cols):
    tax = hand.taxels()
    rows, cols = hand.sensor_shapes[sensor]
    grid = tax.positions[tax.sensor_ids == tax.sensor_names.index(sensor)].reshape(rows, cols, 3)
    # Row-major: neighbours along a row are one column pitch apart, and so on. The tip
    # wraps around a 10 mm radius, so its row pitch is a chord of the 1.4 mm arc.
    along = np.linalg.norm(np.diff(grid, axis=0), axis=-1)
    across = np.linalg.norm(np.diff(grid, axis=1), axis=-1)
    np.testing.assert_allclose(along, pitch_rows, rtol=1e-3)
    np.testing.assert_allclose(across, pitch_cols, rtol=1e-9)


@pytest.mark.parametrize("state", ["open", "closed"])
def test_taxels_lie_on_their_link_surface_with_outward_normals(hand, loaded, state):
    loaded.set_actuators({g.name: 1.0 if state == "closed" else 0.0 for g in hand.finger_groups()})
    pos, nrm = loaded.world_taxels()
    links = hand.taxels().links
    for x, n, link in zip(pos, nrm, links, strict=True):
        assert abs(loaded.distance(x, link)) < 5e-4, (link, loaded.distance(x, link))
        assert loaded.distance(x + 0.002 * n, link) > 0.0015, link  # outside along the normal
        assert loaded.distance(x - 0.0015 * n, link) < 0.0, link  # inside against it


def test_open_hand_leaves_every_taxel_uncovered(hand, loaded):
    # 1 mm out of the skin must be free of every link, or that taxel could never touch.
    loaded.set_actuators({})
    pos, nrm = loaded.world_taxels()
    covered = [
        i
        for i, (x, n) in enumerate(zip(pos, nrm, strict=True))
        if loaded.distance(x + 0.001 * n) < 0
    ]
    names = sorted({hand.taxels().sensor_names[hand.taxels().sensor_ids[i]] for i in covered})
    assert not covered, f"{len(covered)} taxels buried, in {names}"


def test_model_kinematics_match_pybullet(hand, loaded):
    rng = np.random.default_rng(0)
    for _ in range(3):
        a = {g.name: rng.uniform() for g in hand.finger_groups()}
        loaded.set_actuators(a)
        ours = hand.link_poses(hand.joint_positions(a))
        for link in loaded.link:
            np.testing.assert_allclose(ours[link], loaded.link_pose(link), atol=1e-6)


def test_palm_frame_faces_the_way_the_palm_taxels_do(hand, loaded):
    pos, nrm = palm_coords(hand, loaded, {})
    tax = hand.taxels()
    palm = tax.sensor_ids == tax.sensor_names.index("palm")
    np.testing.assert_allclose(nrm[palm], np.tile([0.0, 0.0, 1.0], (palm.sum(), 1)), atol=1e-9)
    # The origin sits on the palm surface, in the middle of the palm array.
    np.testing.assert_allclose(pos[palm].mean(axis=0), 0.0, atol=1e-9)
    # x points at the fingertips, y = z x x to the pinky side (a right hand).
    for f in FINGERS:
        tip = pos[tax.sensor_ids == tax.sensor_names.index(f"{f}_tip")].mean(axis=0)
        assert tip[0] > 0.07
    y = {
        f: pos[tax.sensor_ids == tax.sensor_names.index(f"{f}_pad")].mean(axis=0)[1]
        for f in FINGERS
    }
    assert y["pinky"] > y["ring"] > y["middle"] > y["index"]
    thumb = pos[tax.sensor_ids == tax.sensor_names.index("thumb_pad")].mean(axis=0)
    assert thumb[1] < y["index"] and thumb[0] < 0  # beside the index, nearer the wrist


def test_closing_moves_the_finger_skin_to_the_palm_side(hand, loaded):
    tax = hand.taxels()
    open_pos, open_n = palm_coords(hand, loaded, {})
    closed_pos, closed_n = palm_coords(hand, loaded, {g.name: 1.0 for g in hand.finger_groups()})
    for sensor in [f"{f}_{part}" for f in FINGERS for part in ("pad", "nail", "tip")]:
        k = tax.sensor_ids == tax.sensor_names.index(sensor)
        assert np.all(closed_pos[k, 2] > open_pos[k, 2]), sensor
        # The skin turns by the curl (1.47 rad at the pad, about 3 rad at the nail and
        # tip, which then face the palm).
        turn = np.arccos(np.clip(np.sum(closed_n[k] * open_n[k], axis=1), -1, 1))
        assert np.all(turn > 1.4), sensor
    for sensor in ("thumb_pad", "thumb_nail", "thumb_tip"):
        k = tax.sensor_ids == tax.sensor_names.index(sensor)
        assert closed_pos[k, 2].mean() > open_pos[k, 2].mean() + 0.01, sensor


def test_thumb_opposes_index_and_middle(hand, loaded):
    # A pinch: half-closed fingers, thumb rotated into opposition and half bent.
    pos, nrm = palm_coords(
        hand, loaded, {"index": 0.5, "middle": 0.5, "thumb_rotation": 1.0, "thumb_bend": 0.6}
    )
    tax = hand.taxels()

    def centre(sensor):
        k = tax.sensor_ids == tax.sensor_names.index(sensor)
        return pos[k].mean(axis=0), nrm[k].mean(axis=0) / np.linalg.norm(nrm[k].mean(axis=0))

    (t, tn), (i, i_n), (m, mn) = centre("thumb_tip"), centre("index_tip"), centre("middle_tip")
    assert np.linalg.norm(t - (i + m) / 2) < 0.015
    assert tn @ i_n < -0.5 and tn @ mn < -0.5


def test_mount_points_the_fingers_along_tool_z(hand, loaded):
    M = hand.mount()
    assert M[:3, 3] == pytest.approx([0.0, 0.0, 0.020])  # the 20 mm plate
    palm_in_tool = M @ hand.palm_frame()
    assert palm_in_tool[:3, 0] == pytest.approx([0.0, 0.0, 1.0])  # gripper axis = tool z
    assert abs(palm_in_tool[:3, 2] @ [0, 0, 1]) < 1e-12  # palm normal across it
    loaded.set_actuators({})
    pos, _ = loaded.world_taxels()
    tips = pos[hand.taxels().sensor_ids == hand.taxels().sensor_names.index("middle_tip")]
    assert (tips @ M[:3, :3].T + M[:3, 3])[:, 2].min() > 0.2


def test_model_is_built_once_per_instance(hand):
    assert hand.urdf() is hand.urdf()
    assert hand.taxels() is hand.taxels()
    with pytest.raises(ValueError):
        hand.taxels().positions[0, 0] = 1.0  # shared: read-only
    other = InspireHand()
    assert other.urdf() == hand.urdf() and other.model is not hand.model
    hand.palm_frame()[0, 3] = 5.0  # a copy: the hand keeps its frame
    assert hand.palm_frame()[0, 3] != 5.0


def test_capabilities_cover_every_contact_mode(hand):
    assert hand.capabilities == {"fingers", "power-grasp", "curl", "palm"}
