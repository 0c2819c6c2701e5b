"""A whole episode from names: what ``tactilekit explore`` and the benchmark call."""

from __future__ import annotations

import json
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__, defaults
from ..jsonable import jsonable
from .episode import EpisodeResult, ExploreConfig, Explorer
from .episode import start_pose_for_trial as _start_pose

SUMMARY_SCHEMA_VERSION = 1


@dataclass
class EpisodeSpec:
    """Names and numbers that define an episode; with the seed, it is reproducible."""

    object: str = defaults.DEFAULT_OBJECT
    gripper: str = defaults.DEFAULT_GRIPPER
    mode: str = defaults.DEFAULT_MODE
    completer: str = defaults.DEFAULT_COMPLETER
    planner: str = defaults.DEFAULT_PLANNER
    trial: int = 0
    seed: int = 0
    units: str = "m"
    #: sensor model: a preset name or a mapping of overrides (:mod:`tactilekit.sensor_model`)
    sensor: Any = defaults.DEFAULT_SENSOR


def versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"tactilekit": __version__, "python": platform.python_version()}
    for dist in ("torch", "pybullet", "ompl", "pytorch-kinematics", "numpy", "trimesh"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            pass
    return out


def run_episode(
    spec: EpisodeSpec,
    config: ExploreConfig,
    out: Path | None = None,
    on_interaction: Any = None,
    completer: Any = None,
) -> tuple[EpisodeResult, dict[str, Any]]:
    """Build everything from ``spec``, run, and (with ``out``) write the episode files."""
    from ..geometry.catalogue import load_object
    from ..plugins import get_registry
    from ..sensor_model import SensorModel
    from ..sim.scene import make_robot

    sensor = SensorModel.resolve(spec.sensor)
    reg = get_registry()
    shape = load_object(spec.object, units=spec.units)
    gripper = reg.create("gripper", spec.gripper)
    contact_mode = reg.create("contact_mode", spec.mode)
    contact_mode.check(gripper)
    mode, modes = contact_mode.name, {contact_mode.name: contact_mode}
    planner = reg.create("planner", spec.planner)
    completer = completer or reg.create("completer", spec.completer)
    rng = np.random.default_rng(spec.seed)
    # the sensor's draws get their own stream spawned from the episode's: the ideal model
    # draws nothing and leaves the episode exactly as it was
    robot = make_robot(shape, gripper, arm=config.arm, sensor=sensor, rng=rng.spawn(1)[0])
    recorder = export = None
    try:
        placed = robot.shape  # the simulator's ground truth
        gt = placed.sample_surface(config.n_points, np.random.default_rng(10_000 + spec.seed))[0]
        if out is not None:
            from ..record import Recorder

            out.mkdir(parents=True, exist_ok=True)
            recorder = Recorder(out / "episode.mcap", {**spec.__dict__, **versions()})
            recorder.points(0.0, gt, "/ground_truth")
            export = _EpisodeExport(out, completer, on_interaction)
            completer, on_interaction = export, export.after_interaction
        explorer = Explorer(
            robot, completer, planner, modes, mode, config, rng, gt, recorder, on_interaction
        )
        # The other initial poses of the protocol, in order, for a first touch that
        # gathers too little to complete.
        others = [_start_pose(placed, k) for k in range(1, 5) if k != spec.trial % 5]
        if spec.trial % 5:
            others.insert(0, _start_pose(placed, 0))
        try:
            result = explorer.run(_start_pose(placed, spec.trial), others)
        finally:
            if export is not None:  # on Ctrl-C too: the mesh of the last belief there is
                export.finish()
    finally:
        if recorder is not None:
            recorder.close()
        robot.close()
    summary = {
        "schema_version": SUMMARY_SCHEMA_VERSION,
        "spec": dict(spec.__dict__),
        "config": result.config,
        "sensor_model": sensor.as_dict(),
        "versions": versions(),
        **result.summary(),
        "per_interaction": result.interactions,
    }
    if export is not None:
        summary["exports"] = [str(path) for path in export.written]
    if out is not None:
        (out / "summary.json").write_text(json.dumps(summary, indent=2, default=jsonable))
        _picture(result, gt, placed, out / "episode.png", spec)
    return result, summary


class _EpisodeExport:
    """Writes an episode's clouds after every interaction, and the belief mesh at the end.

    It stands in for the completer (every call passes through, its cloud and belief are
    kept) and wraps the per-interaction callback, so the files follow the episode as it
    runs: a Ctrl-C keeps those of the interactions done. Files: ``contacts.ply``,
    ``beliefs.ply`` (all beliefs, an ``interaction`` field), ``belief.ply`` (the last),
    ``belief_mesh.ply``/``.obj`` (see :mod:`tactilekit.export`).
    """

    def __init__(self, out: Path, completer: Any, on_interaction: Any) -> None:
        self.out, self.completer, self.user_callback = out, completer, on_interaction
        self.cloud: Any = None
        self.belief: Any = None
        self.beliefs: list[tuple[int, Any]] = []
        # What this episode wrote, in order: a file an earlier run left in the same
        # folder is not this episode's.
        self.written: dict[Path, None] = {}

    def __getattr__(self, name: str) -> Any:  # the completer's name, settings, ...
        return getattr(self.completer, name)

    def complete(self, cloud: Any, *args: Any, **kwargs: Any) -> Any:
        self.cloud = cloud
        self.belief = self.completer.complete(cloud, *args, **kwargs)
        return self.belief

    def after_interaction(self, row: dict[str, Any]) -> None:
        from ..export import write_belief, write_beliefs, write_contacts

        if self.cloud is not None and len(self.cloud):
            write_contacts(self.out / "contacts.ply", self.cloud)
            self.written[self.out / "contacts.ply"] = None
        if self.belief is not None:
            self.beliefs.append((int(row["interaction"]), self.belief))
            write_beliefs(self.out / "beliefs.ply", self.beliefs)
            write_belief(self.out / "belief.ply", self.belief)
            self.written.update(dict.fromkeys((self.out / "beliefs.ply", self.out / "belief.ply")))
            self.belief = None  # a row without a new belief adds none
        if self.user_callback is not None:
            self.user_callback(row)

    def finish(self) -> None:
        """The final belief's mesh; a belief that does not close is reported, not fatal."""
        import sys

        from ..errors import ExecutionError, InputError
        from ..export import write_belief_mesh

        if not self.beliefs:
            return
        try:
            self.written.update(dict.fromkeys(write_belief_mesh(self.out, self.beliefs[-1][1])))
        except (ExecutionError, InputError) as exc:
            print(f"warning: no belief mesh written: {exc}", file=sys.stderr)


def _picture(result: EpisodeResult, gt: np.ndarray, shape: Any, path: Path, spec) -> None:
    """Chamfer progression beside the final belief against the ground truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 4.5))
    ax = fig.add_subplot(1, 2, 1)
    ch = [r.get("chamfer_mm") for r in result.interactions]
    ax.plot(
        [r["interaction"] for r in result.interactions],
        [c if c is not None else np.nan for c in ch],
        "o-",
    )
    ax.set_xlabel("interaction")
    ax.set_ylabel("Chamfer distance to ground truth (mm)")
    ax.set_title(f"{spec.object}, {spec.mode}: {result.stop_reason}")
    ax.grid(alpha=0.3)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    g = gt * 1000
    ax3.scatter(*g.T, s=1, c="0.7", label="ground truth")
    if result.belief is not None:
        b = result.belief.points * 1000
        ax3.scatter(*b.T, s=1, c="tab:red", label="belief")
    if len(result.cloud):
        c = result.cloud.points * 1000
        ax3.scatter(*c.T, s=2, c="k", label="contacts")
    lo, hi = g.min(0), g.max(0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.2
    for setter, m in zip((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim), mid, strict=True):
        setter(m - half, m + half)
    ax3.set_xlabel("x (mm)")
    ax3.set_ylabel("y (mm)")
    ax3.set_zlabel("z (mm)")
    ax3.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
