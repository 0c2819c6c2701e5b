"""The robot in the recording: link meshes once, every link's frame at every step."""

import base64
import io

import numpy as np
import pytest
import trimesh

from tactilekit.explore.episode import ExploreConfig
from tactilekit.explore.run import EpisodeSpec, run_episode
from tactilekit.record import Recorder, decode_point_cloud, read_recording
from tactilekit.record.robot_model import Z_UP_TO_GLTF, RobotModel
from tactilekit.transforms import pose_from_quat


def _pose(tf):
    t, r = tf["translation"], tf["rotation"]
    return pose_from_quat(np.array([t[k] for k in "xyz"]), np.array([r[k] for k in "xyzw"]))


@pytest.fixture(scope="module")
def sim_robot():
    from tactilekit.geometry.catalogue import load_object
    from tactilekit.plugins import get_registry
    from tactilekit.sim.scene import make_robot

    robot = make_robot(
        load_object("ball-small"), get_registry().create("gripper", "inspire"), arm=True
    )
    yield robot
    robot.close()


def test_link_poses_are_the_simulators(sim_robot):
    """Forward kinematics over the URDFs puts every link where pybullet has it."""
    from tactilekit.sim._pb import p

    model = RobotModel.of_robot(sim_robot)
    w = sim_robot.world
    w.set_arm(np.array([0.3, -1.2, 1.4, -1.5, -1.2, 0.4]))
    w.set_hand_joints(np.random.default_rng(0).uniform(0, 1, len(w.hand_joints)))
    poses = model.link_poses(sim_robot.joint_names, sim_robot.joint_positions())
    assert set(poses) == set(model.frames)
    for name, index in w.hand_links.items():
        expected = w.hand_link_poses([index])[0]
        np.testing.assert_allclose(poses[f"hand/{name}"][0], expected, atol=1e-6)
    for j in range(p.getNumJoints(w.arm.id, physicsClientId=w.client)):
        link = p.getJointInfo(w.arm.id, j, physicsClientId=w.client)[12].decode()
        s = p.getLinkState(w.arm.id, j, computeForwardKinematics=1, physicsClientId=w.client)
        expected = pose_from_quat(np.array(s[4]), np.array(s[5]))
        np.testing.assert_allclose(poses[f"arm/{link}"][0], expected, atol=1e-6)
    # every link with a visual has a mesh: the UR5e's seven and the hand's thirteen
    assert len(model.meshes) == 20 and all(len(m.faces) for m in model.meshes)


def test_link_meshes_from_the_cache_are_those_of_the_files(tmp_path, monkeypatch, sim_robot):
    """The visual meshes are cached by the files' bytes: a warm build is the same model,
    and a corrupt entry is rebuilt from the file (with a warning), not used."""
    from tactilekit import cache

    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    cold = RobotModel.of_robot(sim_robot)
    entries = sorted((tmp_path / "cache" / "visual").glob("*.npz"))
    assert len(entries) >= 7  # the UR5e's seven OBJ files at least
    warm = RobotModel.of_robot(sim_robot)
    for a, b in zip(cold.meshes, warm.meshes, strict=True):
        assert a.frame == b.frame
        np.testing.assert_array_equal(a.vertices, b.vertices)
        np.testing.assert_array_equal(a.faces, b.faces)
    entries[0].write_bytes(b"not an npz")
    with pytest.warns(RuntimeWarning, match="corrupt cache entry"):
        again = RobotModel.of_robot(sim_robot)
    assert [len(m.faces) for m in again.meshes] == [len(m.faces) for m in cold.meshes]


def test_glb_is_the_link_mesh_in_gltf_axes(tmp_path, sim_robot):
    model = RobotModel.of_robot(sim_robot)
    rec = Recorder(tmp_path / "r.mcap")
    rec.robot(model)
    rec.close()
    ((_, msg),) = read_recording(tmp_path / "r.mcap").iter("/robot")
    by_frame = {m.frame: m for m in model.meshes}
    assert [e["frame_id"] for e in msg["entities"]] == list(by_frame)
    for ent in msg["entities"]:
        (prim,) = ent["models"]
        assert prim["media_type"] == "model/gltf-binary" and ent["frame_locked"]
        glb = base64.b64decode(prim["data"])
        mesh = trimesh.load(io.BytesIO(glb), file_type="glb", force="mesh")
        mesh.apply_transform(np.linalg.inv(Z_UP_TO_GLTF))
        link = by_frame[ent["frame_id"]]
        expected = [link.vertices.min(0), link.vertices.max(0)]
        np.testing.assert_allclose(mesh.bounds, expected, atol=1e-5)


@pytest.fixture(scope="module")
def arm_episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm-episode")
    res, _ = run_episode(
        EpisodeSpec(object="ball-small", mode="rolling", completer="superquadric"),
        ExploreConfig(max_interactions=2, n_points=256, max_plans=4),
        out=out,
    )
    return res, read_recording(out / "episode.mcap"), out


def test_every_step_has_every_links_frame(arm_episode):
    _, rec, _ = arm_episode
    assert rec.complete
    ((_, scene),) = rec.iter("/robot")
    frames = {e["frame_id"] for e in scene["entities"]}
    states = list(rec.iter("/joint_states"))
    # the touches and the planned moves between them, not only the touches
    assert len(states) > 50
    # each joint state is followed by the frames of every link at its time
    steps = []
    for k, (topic, t, _msg) in enumerate(rec.messages):
        if topic == "/joint_states":
            nxt_topic, nxt_t, nxt = rec.messages[k + 1]
            assert nxt_topic == "/tf" and nxt_t == t
            steps.append({tf["child_frame_id"]: tf for tf in nxt["transforms"]})
    assert len(steps) == len(states)
    model_frames = set(steps[0])
    assert frames <= model_frames and len(model_frames) == 24  # 11 arm + 13 hand links
    for step in steps:
        assert set(step) == model_frames
        assert all(tf["parent_frame_id"] == "world" for tf in step.values())
    # the frames follow the joints: the flange-to-palm chain is rigid, the arm moves
    first, last = steps[0], steps[-1]
    assert np.abs(_pose(first["arm/tool0"])[:3, 3] - _pose(last["arm/tool0"])[:3, 3]).max() > 0.01
    for step in (first, last):
        mount = np.linalg.inv(_pose(step["arm/tool0"])) @ _pose(step["hand/hand_base"])
        np.testing.assert_allclose(mount[:3, 3], [0, 0, 0.02], atol=1e-5)
    # the times are the episode clock's: the joint states lie inside the recording's span
    assert states[-1][0] <= max(t for t, _ in rec.iter("/metrics")) + 1e-6


def test_contacts_by_touch_and_beliefs_by_interaction(arm_episode):
    res, rec, _ = arm_episode
    touches = [m for _, m in rec.iter("/contacts_by_touch")]
    with_contacts = [r["interaction"] for r in res.interactions if r["contacts"]]
    assert [m["entities"][0]["id"] for m in touches] == [f"touch-{i}" for i in with_contacts]
    colours = {tuple(m["entities"][0]["cubes"][0]["color"].values()) for m in touches}
    assert len(colours) == len(touches)  # one colour per touch
    assert sum(len(m["entities"][0]["cubes"]) for m in touches) == len(res.cloud)
    beliefs = [decode_point_cloud(m) for _, m in rec.iter("/belief")]
    assert [int(b["interaction"][0]) for b in beliefs] == [
        r["interaction"] for r in res.interactions if "chamfer_mm" in r
    ]
    # candidates with their scores: IG - C_motion where planned, the executed one marked
    for _, msg in rec.iter("/candidates"):
        c = decode_point_cloud(msg)
        planned = np.isfinite(c["score"])
        assert planned.any() and (c["score"][planned] <= c["ig"][planned] + 1e-6).all()
        assert c["chosen"].sum() == 1 and planned[c["chosen"] == 1].all()
        chosen_score = c["score"][c["chosen"] == 1][0]
        assert chosen_score == pytest.approx(np.nanmax(c["score"]), abs=1e-4)
    *_, (_, cloud) = rec.iter("/cloud")
    times = decode_point_cloud(cloud)["time"]
    assert times.min() >= 0 and times.max() <= max(t for t, _ in rec.iter("/joint_states")) + 1e-3


def test_floating_hand_moves_from_where_the_palm_starts(tmp_path):
    run_episode(
        EpisodeSpec(object="box-small", mode="grazing", completer="superquadric", seed=1),
        ExploreConfig(max_interactions=1, arm=False, n_points=256),
        out=tmp_path,
    )
    rec = read_recording(tmp_path / "episode.mcap")
    ((_, scene),) = rec.iter("/robot")
    assert all(e["frame_id"].startswith("hand/") for e in scene["entities"])
    steps = [m for _, m in rec.iter("/tf") if len(m["transforms"]) > 1]
    assert len(steps) == rec.topics["/joint_states"].count > 0
    ((_, palm),) = [(t, m) for t, m in rec.iter("/tf") if len(m["transforms"]) == 1]
    from tactilekit.plugins import get_registry

    hand = get_registry().create("gripper", "inspire")
    bases = [
        _pose({tf["child_frame_id"]: tf for tf in step["transforms"]}["hand/hand_base"])
        for step in steps
    ]
    start = _pose(palm["transforms"][0])
    np.testing.assert_allclose(bases[0] @ hand.palm_frame(), start, atol=1e-5)
    # the hand moves with the simulator's: along its approach (palm z) towards the object
    travel = np.array([(b @ hand.palm_frame())[:3, 3] - start[:3, 3] for b in bases])
    assert (travel @ start[:3, 2]).max() > 0.01


def _touch_recording(tmp_path, arm):
    from tactilekit.geometry.catalogue import load_object
    from tactilekit.plugins import get_registry
    from tactilekit.sim.scene import facing_pose, placed
    from tactilekit.touch import record_touch, touch

    reg = get_registry()
    shape = load_object("box-small")
    hand, mode = reg.create("gripper", "inspire"), reg.create("contact_mode", "grazing")
    where = placed(shape, arm=arm)
    start = facing_pose(where, np.array([0.0, 0.0, 1.0]), 0.04)
    result = touch(shape, hand, mode, start, np.random.default_rng(0), arm=arm)
    record_touch(result, where, tmp_path, {"seed": 0})
    return result, read_recording(tmp_path / "touch.mcap"), hand


@pytest.mark.parametrize("arm", [False, True], ids=["floating", "arm"])
def test_touch_recording_draws_the_robot(tmp_path, arm):
    """`tactilekit touch`'s touch.mcap has the episode's robot: the link meshes once and
    every link's frame at every joint state, the hand where the simulator had it."""
    result, rec, hand = _touch_recording(tmp_path, arm)
    assert rec.complete
    ((_, scene),) = rec.iter("/robot")
    frames = {e["frame_id"] for e in scene["entities"]}
    assert any(f.startswith("arm/") for f in frames) == arm
    assert {f for f in frames if f.startswith("hand/")} and "hand/hand_base" in frames
    steps = [m for _, m in rec.iter("/tf") if len(m["transforms"]) > 1]
    traj = result.interaction.trajectory
    assert len(steps) == rec.topics["/joint_states"].count == len(traj) > 5
    # the palm at each step is where the simulator put it: the start pose, then down
    # along the approach to the box's top face
    palms = np.array(
        [
            _pose({tf["child_frame_id"]: tf for tf in step["transforms"]}["hand/hand_base"])
            @ hand.palm_frame()
            for step in steps
        ]
    )
    start = result.interaction.start_pose
    np.testing.assert_allclose(palms[0], start, atol=1e-5)
    travel = (palms[:, :3, 3] - start[:3, 3]) @ start[:3, 2]
    assert travel.max() > 0.03  # the 40 mm standoff, less the skin
    if not arm:  # the recorded poses are the trajectory's own
        np.testing.assert_allclose(palms[-1], traj.base_poses[-1] @ hand.palm_frame(), atol=1e-5)
