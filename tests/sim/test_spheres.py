"""The sphere model against pybullet's exact check: never optimistic, mostly agreeing,
for the UR5e on four objects and for every other arm whose spec has a sphere fit."""

import numpy as np
import pytest

from tactilekit.arms import resolve_arm
from tactilekit.errors import InputError
from tactilekit.geometry.catalogue import load_object
from tactilekit.plugins import create
from tactilekit.sim import collision
from tactilekit.sim._pb import p
from tactilekit.sim.scene import make_robot
from tactilekit.testing import near_object_configurations


def _object(name: str):
    if name == "lumpy-mesh":  # a non-convex mesh: V-HACD parts in pybullet, the mesh SDF here
        from tactilekit.geometry.shapes import MeshShape
        from tactilekit.testing import lumpy_mesh

        return MeshShape(lumpy_mesh())
    return load_object(name)


#: Arms with a sphere fit besides the UR5e (their spec's sphere_model), each checked on
#: a primitive and the non-convex mesh with fewer configurations than the UR5e.
OTHER_ARMS = ("ur3e", "ur10e", "panda", "xarm6")
#: Configurations per (arm, object) in the conservativeness test.
COUNT = {"ur5e": 5000}
OTHER_COUNT = 2500

# the UR5e: primitives pybullet holds exactly, a tilted one it holds as a hull, a
# non-convex mesh; the other arms: a primitive and the mesh
CASES = [("ur5e", o) for o in ("ball-small", "box-big", "cylinder-dr", "lumpy-mesh")] + [
    (a, o) for a in OTHER_ARMS if resolve_arm(a).sphere_model for o in ("ball-small", "lumpy-mesh")
]


@pytest.fixture(scope="module", params=CASES, ids=[f"{a}-{o}" for a, o in CASES])
def robot(request):
    arm, obj = request.param
    r = make_robot(_object(obj), create("gripper", "inspire"), arm=arm)
    yield r
    r.close()


def test_what_the_spheres_call_free_pybullet_calls_free(robot):
    n = COUNT.get(robot.arm.spec.name, OTHER_COUNT)
    Q = near_object_configurations(robot, n, np.random.default_rng(1))
    fast = robot.arm.is_valid_fast(Q)
    exact = collision.is_valid(robot.world, Q)
    assert not np.any(fast & ~exact), np.flatnonzero(fast & ~exact)[:5]
    # informative, not conservative for nothing: it clears most free configurations
    assert exact.any() and fast.sum() >= 0.4 * exact.sum(), (fast.sum(), exact.sum())


def test_the_model_checks_the_pairs_pybullet_checks(robot):
    # every pair collision.collisions asks about is on spheres or tabulated, none twice
    from tactilekit.sim.spheres import HAND

    model, body = robot.arm.spheres, robot.world.arm
    model.check(body.q[None])  # builds the gripper's tables
    tabulated = [tuple(sorted(ab)) for ab, _ in model._table_pairs]
    hand = [(a, HAND) for a, _ in model._hand_near]
    checked = model.pairs + tabulated + hand
    expected = body.self_collision_pairs() + [
        (a, HAND) for a in body.collision_links if a != body.mount_link
    ]
    assert sorted(checked) == sorted(expected)
    assert len(model.neighbours) == len(tabulated) and len(model._hand_tables) == len(hand)


def test_fingers_and_hand_object_follow_the_world(robot):
    arm = robot.arm
    Q = near_object_configurations(robot, 800, np.random.default_rng(2))
    free_touching = arm.is_valid_fast(Q, hand_object=False)
    assert not np.any(free_touching & ~collision.is_valid(robot.world, Q, hand_object=False))
    groups = list(robot.groups)
    robot.set_actuation({g: 1.0 for g in groups})  # a closed hand is another shape
    try:
        fast = arm.is_valid_fast(Q)
        assert not np.any(fast & ~collision.is_valid(robot.world, Q))
    finally:
        robot.set_actuation({g: 0.0 for g in groups})


def test_is_valid_answers_as_pybullet_and_leaves_the_arm(robot):
    arm = robot.arm
    q0 = arm.joint_positions()
    Q = near_object_configurations(robot, 300, np.random.default_rng(3))
    np.testing.assert_array_equal(arm.is_valid(Q), collision.is_valid(robot.world, Q))
    np.testing.assert_array_equal(arm.joint_positions(), q0)


def test_bad_configurations_are_invalid_not_errors(robot):
    arm = robot.arm
    dof = len(arm.lower)
    Q = np.vstack([np.full(dof, np.nan), arm.upper + 1.0, arm.joint_positions()])
    ok = arm.is_valid_fast(Q)
    assert not ok[0] and not ok[1]
    with pytest.raises(InputError, match="shape"):
        arm.is_valid_fast(np.zeros((2, dof - 1)))


def test_the_forward_kinematics_is_pybullets(robot):
    arm, world = robot.arm, robot.world
    model = arm.spheres
    Q = np.random.default_rng(4).uniform(-np.pi, np.pi, (10, len(arm.lower)))
    c = world.client
    _, t = model.chain.frames(Q)
    q0 = arm.joint_positions()
    try:
        for q, ti in zip(Q, t, strict=True):
            world.set_arm(q)
            for k, link in enumerate(model.chain.links):
                if link < 0:  # the root link (the panda's): its frame from its COM's
                    com = p.getBasePositionAndOrientation(world.arm.id, physicsClientId=c)
                    inertial = p.getDynamicsInfo(world.arm.id, -1, physicsClientId=c)[3:5]
                    inv = p.invertTransform(*inertial)
                    pos = p.multiplyTransforms(*com, *inv)[0]
                else:
                    pos = p.getLinkState(world.arm.id, link, physicsClientId=c)[4]
                np.testing.assert_allclose(pos, ti[k], atol=1e-6)  # pybullet: float32
    finally:
        world.set_arm(q0)


def test_asked_again_one_by_one_the_answers_are_the_same(robot):
    # a planner confirms the model's rejections one at a time: the model answers those
    # from memory, which must be what it would compute, for every flag
    model = robot.arm.spheres
    Q = near_object_configurations(robot, 120, np.random.default_rng(5))
    for hand_object in (True, False):
        batch = model.check(Q, hand_object)
        one_by_one = np.concatenate([model.check(q[None], hand_object) for q in Q])
        np.testing.assert_array_equal(batch, one_by_one)
    assert not batch.all() and batch.any()


def test_the_cached_outset_is_the_measured_one(robot):
    from pathlib import Path

    from tactilekit.sim.spheres import mesh_arrays

    obj, world = robot.arm.spheres.object, robot.world
    if world.object_collision in ("sphere", "box", "cylinder"):
        pytest.skip("pybullet holds this primitive exactly: no outset")
    shapes = p.getCollisionShapeData(world.object_id, -1, physicsClientId=world.client)
    files = [s[4].decode() for s in shapes if s[4] and Path(s[4].decode()).is_file()]
    measured = obj._measure_outset(files, mesh_arrays(world.shape)[0])
    assert obj.outset == pytest.approx(measured, abs=1e-12) and measured > 0


def _reference_lower_bound(obj, x):
    # _ObjectDistance.lower_bound as written before the check's optimisation
    if obj.grid is None:
        return obj._sdf(x) - obj.outset
    g = obj.grid
    local = x @ obj._inv[:3, :3].T + obj._inv[:3, 3]
    gi = (local - g.origin) / g.spacing
    shape = np.array(g.shape)
    inside = np.all((gi >= 0) & (gi <= shape - 1), axis=1)
    d = np.empty(len(x))
    lo, hi = obj._box
    y = local[~inside]
    d[~inside] = np.linalg.norm(np.maximum(np.maximum(lo - y, y - hi), 0.0), axis=1) + obj._rim
    gin = gi[inside]
    i0 = np.minimum(gin.astype(np.int64), shape - 2)
    f = gin - i0
    sx, sy = g.shape[1] * g.shape[2], g.shape[2]
    base = i0[:, 0] * sx + i0[:, 1] * sy + i0[:, 2]
    out = np.zeros(len(gin))
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                w = (f[:, 0] if dx else 1 - f[:, 0]) * (f[:, 1] if dy else 1 - f[:, 1])
                w = w * (f[:, 2] if dz else 1 - f[:, 2])
                out += w * g.grid_values[base + dx * sx + dy * sy + dz]
    d[inside] = out - obj.lipschitz
    return d - obj.outset


def _reference_free(model, Q, hand_object, margin):
    # SphereModel._free as written before its optimisation (issue 14): every test on
    # every configuration, the spheres carried by numpy's float32 matmul
    from tactilekit.sim.spheres import _Body

    k, f = len(Q), model._frame
    model._hand()
    hit = np.zeros(k, bool)
    for tab in [*model.neighbours, *model._hand_tables]:
        hit |= tab.lower_bound(Q) < margin
    R, t = model.chain.frames(Q)
    R, t = R.astype(np.float32), t.astype(np.float32)

    def spheres(kk, gg):
        return np.matmul(model._C32[gg], R[kk, f[gg]].transpose(0, 2, 1)) + t[kk, f[gg]][:, None]

    Cw = np.empty((k, len(f), 3), np.float32)
    for fi in np.unique(f):
        g = np.flatnonzero(f == fi)
        Cw[:, g] = np.matmul(model._Gc32[g], R[:, fi].transpose(0, 2, 1)) + t[:, fi, None]
    GR = model._GR + margin
    tests = []
    for (centre, half), part in zip(model.table.boxes, model.table.parts, strict=True):
        reach = (half + GR[:, None]).astype(np.float32)
        near = np.all(np.abs(Cw - centre.astype(np.float32)) < reach, axis=-1)
        tests.append((near & model._on_table, lambda x, part=part: _Body._part_distance(part, x)))
    gap = Cw - model.object.centre.astype(np.float32)
    r2 = ((model.object.radius + GR) ** 2).astype(np.float32)
    near = np.einsum("kgi,kgi->kg", gap, gap) < r2
    if not hand_object:
        near &= ~model._is_hand
    tests.append((near, lambda x: _reference_lower_bound(model.object, x)))
    for near, distance in tests:
        kk, gg = np.nonzero(near)
        d = distance(spheres(kk, gg).reshape(-1, 3)).reshape(len(kk), -1)
        hit[kk[np.any(d < model._Rr[gg] + margin, axis=1)]] = True
    fa, fb = f[model._oa], f[model._ob]
    ca, cb = model._owner_c
    gap = np.einsum("koij,oj->koi", R[:, fa], ca) + t[:, fa]
    gap -= np.einsum("koij,oj->koi", R[:, fb], cb) + t[:, fb]
    near = np.einsum("koi,koi->ko", gap, gap) < (model._owner_r + margin) ** 2
    kk, pp = np.nonzero(near[:, model._owner_pair])
    pa, pb = model._pa[pp], model._pb[pp]
    gap = Cw[kk, pa] - Cw[kk, pb]
    close = np.einsum("ni,ni->n", gap, gap) < (GR[pa] + GR[pb] - margin) ** 2
    kk, pa, pb = kk[close], pa[close], pb[close]
    diff = spheres(kk, pa)[:, :, None] - spheres(kk, pb)[:, None]
    dd = np.einsum("nabi,nabi->nab", diff, diff)
    lim = model._Rr[pa][:, :, None] + model._Rr[pb][:, None] + margin
    close = (dd < np.maximum(lim, 0.0) ** 2) & (lim > 0)
    hit[kk[close.reshape(len(kk), -1).any(axis=1)]] = True
    return ~hit


def test_the_check_answers_as_the_plain_evaluation(robot):
    # the check orders its tests, skips what is decided and reproduces the float32
    # products without them: it must answer exactly as every test on every
    # configuration does, near the object and anywhere in the limits, for every flag
    from tactilekit.sim.spheres import SAFETY

    model, arm = robot.arm.spheres, robot.world.arm
    rng = np.random.default_rng(6)
    Q = np.vstack(
        [
            near_object_configurations(robot, 2000, rng),
            rng.uniform(arm.lower, arm.upper, (1000, arm.dof)),
        ]
    )
    for hand_object, margin in ((True, 0.0), (False, 0.0), (True, 0.003)):
        got = model.check(Q, hand_object, margin)
        want = _reference_free(model, Q, hand_object, margin + SAFETY)
        np.testing.assert_array_equal(got, want)
        assert got.any() and not got.all()
    # the spheres where the plain evaluation puts them (bit for bit where numpy's matmul
    # fuses its multiply-adds, as OpenBLAS does on x86-64 with FMA)
    T = model.chain.frames_t(Q[:50]).astype(np.float32).astype(np.float64)
    kk, gg = np.repeat(np.arange(50), len(model._frame)), np.tile(np.arange(len(model._frame)), 50)
    R, t = model.chain.frames(Q[:50])
    R, t = R.astype(np.float32), t.astype(np.float32)
    plain = np.matmul(model._C32[gg], R[kk, model._frame[gg]].transpose(0, 2, 1))
    plain += t[kk, model._frame[gg]][:, None]
    np.testing.assert_allclose(model._spheres(T, kk, gg).transpose(1, 2, 0), plain, atol=1e-6)
