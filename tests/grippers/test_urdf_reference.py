"""The built-in grippers' URDFs load into the same pybullet bodies as the recorded ones.

``data/urdf_reference.json`` was recorded from the hand-written URDF writer the grippers
used before they built their models with yourdfpy: per-link AABBs at a few actuator
settings, every joint's name, type, limits, axis and parent frame, and every link's
mass and inertia. A change in how the URDF text is produced must not change the body
pybullet simulates. Re-record (only for an intended geometry change) with
``python tests/grippers/test_urdf_reference.py``.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from tactilekit_plugins.grippers.inspire import InspireHand
from tactilekit_plugins.grippers.parallel_jaw import ParallelJaw

REFERENCE = Path(__file__).parent / "data" / "urdf_reference.json"
GRIPPERS = {"inspire": InspireHand, "parallel-jaw": ParallelJaw}
#: m / rad. The body is meant to be the same, not close: a joint frame 2e-9 rad off
#: (unrounded rpy) changed a seeded 4-touch episode's contacts.
TOL = 1e-12


def _settings(gripper) -> dict[str, dict[str, float]]:
    names = [g.name for g in gripper.finger_groups()]
    rng = np.random.default_rng(1)
    return {
        "open": {},
        "half": dict.fromkeys(names, 0.5),
        "closed": dict.fromkeys(names, 1.0),
        "mixed": {n: float(rng.uniform()) for n in names},
    }


def snapshot(gripper) -> dict:
    """What pybullet makes of ``gripper.urdf()``, as JSON-ready lists (m, rad, kg)."""
    client = p.connect(p.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "g.urdf")
            Path(path).write_text(gripper.urdf())
            body = p.loadURDF(
                path, useFixedBase=True, flags=p.URDF_USE_IMPLICIT_CYLINDER, physicsClientId=client
            )
        n = p.getNumJoints(body, physicsClientId=client)
        joints, index = {}, {}
        for i in range(n):
            info = p.getJointInfo(body, i, physicsClientId=client)
            name = info[1].decode()
            index[name] = i
            joints[name] = {
                "type": info[2],
                "limits": [info[8], info[9]],
                "axis": list(info[13]),
                "parent_pos": list(info[14]),
                "parent_orn": list(info[15]),
                "parent": info[16],
                "link": info[12].decode(),
            }
        links = {}
        for i in range(-1, n):
            d = p.getDynamicsInfo(body, i, physicsClientId=client)
            links[str(i)] = {"mass": d[0], "inertia": list(d[2]), "com": list(d[3])}
        aabbs = {}
        for setting, a in _settings(gripper).items():
            q = {}
            for g in gripper.finger_groups():
                q.update(zip(g.joints, g.joint_positions(a.get(g.name, 0.0)), strict=True))
            for name, i in index.items():
                p.resetJointState(body, i, q.get(name, 0.0), physicsClientId=client)
            aabbs[setting] = [
                np.ravel(p.getAABB(body, i, physicsClientId=client)).tolist() for i in range(-1, n)
            ]
        base = p.getBodyInfo(body, physicsClientId=client)[0].decode()
        return {"base": base, "joints": joints, "links": links, "aabbs": aabbs}
    finally:
        p.disconnect(client)


@pytest.mark.parametrize("name", sorted(GRIPPERS))
def test_urdf_loads_into_the_recorded_body(name):
    want = json.loads(REFERENCE.read_text())[name]
    got = snapshot(GRIPPERS[name]())
    assert got["base"] == want["base"]
    assert list(got["joints"]) == list(want["joints"])  # names, in pybullet's order
    for j, w in want["joints"].items():
        g = got["joints"][j]
        assert (g["type"], g["parent"], g["link"]) == (w["type"], w["parent"], w["link"]), j
        for key in ("limits", "axis", "parent_pos", "parent_orn"):
            np.testing.assert_allclose(g[key], w[key], rtol=0, atol=TOL, err_msg=f"{j} {key}")
    for i, w in want["links"].items():
        g = got["links"][i]
        np.testing.assert_allclose(g["mass"], w["mass"], rtol=1e-12, err_msg=f"link {i} mass")
        np.testing.assert_allclose(g["inertia"], w["inertia"], rtol=1e-12, err_msg=f"link {i}")
        np.testing.assert_allclose(g["com"], w["com"], rtol=0, atol=TOL, err_msg=f"link {i} com")
    for setting, boxes in want["aabbs"].items():
        np.testing.assert_allclose(got["aabbs"][setting], boxes, rtol=0, atol=TOL, err_msg=setting)


if __name__ == "__main__":
    REFERENCE.parent.mkdir(exist_ok=True)
    data = {name: snapshot(cls()) for name, cls in sorted(GRIPPERS.items())}
    REFERENCE.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {REFERENCE}")
