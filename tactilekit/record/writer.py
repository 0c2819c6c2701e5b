"""Episode recording to MCAP (JSON messages, Foxglove schemas).

Messages are flushed to disk after every interaction (:meth:`Recorder.flush`), so a run
killed mid-episode leaves a file that :func:`tactilekit.record.read_recording` still
reads up to the last flush.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..jsonable import jsonable
from ..types import TactileCloud, TactileFrame
from . import schemas

WORLD = "world"


def stamp(t: float) -> dict[str, int]:
    sec = int(np.floor(t))
    return {"sec": sec, "nsec": round((t - sec) * 1e9)}


def pose_msg(T: np.ndarray) -> dict[str, Any]:
    x, y, z, w = Rotation.from_matrix(np.asarray(T)[:3, :3]).as_quat()  # scipy: x y z w
    px, py, pz = np.asarray(T)[:3, 3]
    return {
        "position": {"x": float(px), "y": float(py), "z": float(pz)},
        "orientation": {"x": float(x), "y": float(y), "z": float(z), "w": float(w)},
    }


def point_cloud_msg(
    t: float,
    points: np.ndarray,
    extra: dict[str, np.ndarray] | None = None,
    frame_id: str = WORLD,
) -> dict[str, Any]:
    """A ``foxglove.PointCloud`` of float32 x, y, z and any extra per-point scalars.

    Parameters
    ----------
    points : (n, 3) float64
    extra : dict of str to (n,) float64
        Extra fields (pressure, interaction, ...), colour-mappable in Foxglove.
    """
    cols = {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2], **(extra or {})}
    data = np.stack([np.asarray(v, np.float32) for v in cols.values()], axis=1)
    return {
        "timestamp": stamp(t),
        "frame_id": frame_id,
        "pose": pose_msg(np.eye(4)),
        "point_stride": 4 * len(cols),
        "fields": [
            {"name": k, "offset": 4 * i, "type": schemas.FLOAT32} for i, k in enumerate(cols)
        ],
        "data": base64.b64encode(np.ascontiguousarray(data).tobytes()).decode("ascii"),
    }


class Recorder:
    """Writes one episode's MCAP file.

    Topics: ``/contacts`` (each reading, foxglove.PointCloud), ``/cloud`` (the
    accumulated cloud after each interaction), ``/belief`` and ``/candidates``
    (foxglove.PointCloud), ``/tf`` (foxglove.FrameTransform of the palm and chosen pose),
    ``/joint_states`` (tactilekit.JointState), ``/metrics`` (tactilekit.Metrics).
    """

    def __init__(self, path: str | Path, metadata: dict[str, str] | None = None):
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file)
        self._writer.start(profile="", library="tactilekit")
        if metadata:
            self._writer.add_metadata("tactilekit", {k: str(v) for k, v in metadata.items()})
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._closed = False

    def _channel(self, topic: str, schema: dict[str, Any]) -> int:
        if topic not in self._channels:
            name = schema["title"]
            if name not in self._schema_ids:
                self._schema_ids[name] = self._writer.register_schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schema_ids[name]
            )
        return self._channels[topic]

    def write(self, topic: str, schema: dict[str, Any], t: float, message: dict[str, Any]) -> None:
        ns = round(t * 1e9)
        data = json.dumps(message, default=jsonable).encode()
        self._writer.add_message(self._channel(topic, schema), ns, data, ns)

    def contacts(self, t: float, frame: TactileFrame | TactileCloud, topic: str = "/contacts"):
        extra = {"pressure": frame.pressure}
        if isinstance(frame, TactileCloud):
            extra["interaction"] = frame.interaction.astype(np.float64)
        self.write(topic, schemas.POINT_CLOUD, t, point_cloud_msg(t, frame.points, extra))

    def points(self, t: float, points: np.ndarray, topic: str, **extra: np.ndarray) -> None:
        self.write(topic, schemas.POINT_CLOUD, t, point_cloud_msg(t, points, extra))

    def transform(self, t: float, T: np.ndarray, child: str, parent: str = WORLD) -> None:
        p = pose_msg(T)
        msg = {
            "timestamp": stamp(t),
            "parent_frame_id": parent,
            "child_frame_id": child,
            "translation": p["position"],
            "rotation": p["orientation"],
        }
        self.write("/tf", schemas.FRAME_TRANSFORM, t, msg)

    def joints(self, t: float, names: tuple[str, ...] | list[str], q: np.ndarray) -> None:
        msg = {"timestamp": stamp(t), "name": list(names), "position": np.asarray(q).tolist()}
        self.write("/joint_states", schemas.JOINT_STATE, t, msg)

    def metrics(self, t: float, interaction: int, **values: Any) -> None:
        msg = {"timestamp": stamp(t), "interaction": interaction, **values}
        self.write("/metrics", schemas.METRICS, t, msg)

    def flush(self) -> None:
        """Push everything so far to disk: a killed run keeps it."""
        self._writer.flush()

    def close(self) -> None:
        if not self._closed:
            self._writer.finish()
            self._file.close()
            self._closed = True

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
