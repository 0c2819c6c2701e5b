"""JSON schemas of what an episode records: Foxglove's where one fits, ours otherwise.

Foxglove opens plain-JSON MCAP files when each channel's schema is a JSON Schema named
like its built-in types (``foxglove.PointCloud``, ``foxglove.FrameTransform``); bytes
fields are base64 strings in the JSON encoding.
"""

from __future__ import annotations

_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}
_VEC3 = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyz"},
}
_QUAT = {
    "type": "object",
    "properties": {k: {"type": "number"} for k in "xyzw"},
}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}

POINT_CLOUD = {
    "title": "foxglove.PointCloud",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "pose": _POSE,
        "point_stride": {"type": "integer"},
        "fields": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "name": {"type": "string"},
                    "offset": {"type": "integer"},
                    "type": {"type": "integer"},
                },
            },
        },
        "data": {"type": "string", "contentEncoding": "base64"},
    },
}

FRAME_TRANSFORM = {
    "title": "foxglove.FrameTransform",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VEC3,
        "rotation": _QUAT,
    },
}

JOINT_STATE = {
    "title": "tactilekit.JointState",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "name": {"type": "array", "items": {"type": "string"}},
        "position": {"type": "array", "items": {"type": "number"}},
    },
}

METRICS = {
    "title": "tactilekit.Metrics",
    "type": "object",
    "description": "Per-interaction figures; keys depend on the run (SI units, *_mm in mm).",
    "properties": {"timestamp": _TIME, "interaction": {"type": "integer"}},
    "additionalProperties": True,
}

#: Foxglove's NumericType enum value for FLOAT32.
FLOAT32 = 7
