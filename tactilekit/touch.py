"""One interaction from a start pose: what ``tactilekit touch`` runs."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .interfaces import ContactMode, Gripper
from .types import Interaction


@dataclass
class TouchResult:
    interaction: Interaction
    contact_volume: float
    wall_time: float

    def summary(self) -> dict[str, Any]:
        inter = self.interaction
        return {
            "mode": inter.mode,
            "contact": inter.contact,
            "contacts": len(inter.frame),
            "contact_volume_mm3": self.contact_volume * 1e9,
            "sim_time_s": inter.duration,
            "wall_time_s": self.wall_time,
            "approach_distance_m": inter.info.get("approach_distance"),
            "status": inter.info.get("status", inter.info.get("approach_status")),
        }


def touch(
    shape: Any,
    gripper: Gripper,
    mode: ContactMode,
    start_pose: np.ndarray,
    rng: np.random.Generator,
    arm: bool = False,
    index: int = 0,
) -> TouchResult:
    """Build a world, put the palm at ``start_pose`` and run ``mode`` once."""
    from .geometry.metrics import contact_volume
    from .sim.scene import make_robot

    mode.check(gripper)
    t0 = time.perf_counter()
    robot = make_robot(shape, gripper, arm=arm)
    try:
        robot.reset_palm_pose(start_pose)
        inter = mode.run(robot, index, rng)
    finally:
        robot.close()
    vol = contact_volume(inter.frame.points) if len(inter.frame) else 0.0
    return TouchResult(inter, vol, time.perf_counter() - t0)


def record_touch(result: TouchResult, shape: Any, out: Path, metadata: dict[str, Any]) -> dict:
    """Write ``touch.mcap`` and ``touch.png`` for a touch into ``out``."""
    from .record import Recorder
    from .viz import render_clouds

    out.mkdir(parents=True, exist_ok=True)
    inter = result.interaction
    with Recorder(out / "touch.mcap", metadata) as rec:
        rec.transform(0.0, inter.start_pose, "palm_start")
        traj = inter.trajectory
        if traj is not None:
            for t, q in zip(traj.times, traj.positions, strict=True):
                rec.joints(float(t), traj.joint_names, q)
        if len(inter.frame):
            rec.contacts(inter.duration, inter.frame, topic="/cloud")
        rec.points(0.0, shape.sample_surface(2048, np.random.default_rng(0))[0], "/object")
        rec.metrics(inter.duration, inter.index, **result.summary())
    clouds = {"contacts": (inter.frame.points, "tab:red")} if len(inter.frame) else {}
    render_clouds(
        clouds,
        out / "touch.png",
        mesh=shape,
        title=f"{inter.mode}: {len(inter.frame)} contacts, {result.contact_volume * 1e9:.0f} mm^3",
    )
    return {"recording": str(out / "touch.mcap"), "picture": str(out / "touch.png")}
