"""Write the fuzz corpus: broken PLY, OBJ, NPZ, MCAP, JSONL and config files.

Each file is one way a real file goes wrong (a cut download, a hand edit, the wrong
file given). ``tests/cli/test_fuzz_corpus.py`` replays every file through the command
that reads it. Run ``python tests/data/fuzz/make_corpus.py`` to rewrite the corpus; the
files are committed so the suite needs no generator.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
RNG = np.random.default_rng(11)
PTS = (RNG.normal(size=(20, 3)) * 0.03 + [0.5, 0.0, 0.03]).round(5)


def ply_header(n: object, props: str = "xyz", fmt: str = "ascii") -> str:
    return (
        f"ply\nformat {fmt} 1.0\nelement vertex {n}\n"
        + "".join(f"property float {p}\n" for p in props)
        + "end_header\n"
    )


def rows(pts: np.ndarray) -> str:
    return "".join(" ".join(f"{v:g}" for v in p) + "\n" for p in pts)


def npz_bytes(**arrays: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _member(name: str) -> zipfile.ZipInfo:
    # a fixed date, so rewriting the corpus gives the same bytes
    return zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))


def main() -> None:
    files: dict[str, bytes | str] = {
        # PLY point clouds (tactilekit complete)
        "ply_count_not_a_number.ply": ply_header("lots") + rows(PTS),
        "ply_count_negative.ply": ply_header(-5) + rows(PTS),
        "ply_count_zero.ply": ply_header(0) + rows(PTS),
        "ply_count_exceeds_body.ply": ply_header(116) + rows(PTS),
        "ply_count_missing.ply": ply_header("") + rows(PTS),
        "ply_short_row.ply": ply_header(20) + rows(PTS[:19]) + "0.5 0.1\n",
        "ply_text_body.ply": ply_header(20) + "hello world again\n" * 20,
        "ply_no_end_header.ply": ply_header(20).replace("end_header\n", "") + rows(PTS),
        "ply_no_magic.ply": rows(PTS),
        "ply_empty.ply": b"",
        "ply_binary_noise.ply": RNG.bytes(512),
        "ply_binary_truncated.ply": ply_header(20, fmt="binary_little_endian").encode()
        + PTS.astype("<f4").tobytes()[:100],
        "ply_list_property.ply": "ply\nformat ascii 1.0\nelement vertex 2\n"
        "property list uchar int idx\nend_header\n1 0\n1 1\n",
        "ply_unknown_type.ply": ply_header(2).replace("float x", "quaternion x") + "0 0 0\n1 1 1\n",
        "ply_unknown_format.ply": ply_header(20, fmt="binary_middle_endian") + rows(PTS),
        "ply_face_before_vertex.ply": "ply\nformat ascii 1.0\nelement face 0\n"
        "property list uchar int vertex_indices\n"
        + ply_header(20)[len("ply\nformat ascii 1.0\n") :]
        + rows(PTS),
        "ply_no_xyz.ply": ply_header(20, props="abc") + rows(PTS),
        "ply_nan_points.ply": ply_header(20)
        + rows(np.where(np.arange(20)[:, None] < 3, np.nan, PTS)),
        "ply_two_points.ply": ply_header(2) + rows(PTS[:2]),
        "ply_wrong_units_mm.ply": ply_header(20) + rows(PTS * 1e4),
        # NPZ point clouds (tactilekit complete)
        "npz_random_bytes.npz": RNG.bytes(300),
        "npz_zip_magic_then_garbage.npz": b"PK\x03\x04" + RNG.bytes(200),
        "npz_string_points.npz": npz_bytes(points=np.array([["a", "b", "c"]] * 20)),
        "npz_points_wrong_shape.npz": npz_bytes(points=PTS[:, :2]),
        "npz_points_1d.npz": npz_bytes(points=PTS[:, 0]),
        "npz_no_points.npz": npz_bytes(pts=PTS),
        "npz_normals_mismatch.npz": npz_bytes(points=PTS, normals=PTS[:5]),
        "npz_complex_points.npz": npz_bytes(points=PTS.astype(complex)),
        "npz_truncated.npz": npz_bytes(points=PTS)[:150],
    }
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr(_member("points.npy"), b"not an npy array at all")
    files["npz_member_not_npy.npz"] = buf.getvalue()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w"):
        pass
    files["npz_empty_zip.npz"] = buf.getvalue()
    buf = io.BytesIO()
    np.save(buf, np.array([{"a": 1}] * 3, dtype=object), allow_pickle=True)
    obj = io.BytesIO()
    with zipfile.ZipFile(obj, "w") as zf:
        zf.writestr(_member("points.npy"), buf.getvalue())
    files["npz_object_points.npz"] = obj.getvalue()
    # OBJ meshes (tactilekit objects show)
    files |= {
        "obj_empty.obj": b"",
        "obj_binary_noise.obj": RNG.bytes(400),
        "obj_vertices_only.obj": "".join(f"v {a} {b} {c}\n" for a, b, c in PTS),
        "obj_single_triangle.obj": "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n",
        "obj_face_index_out_of_range.obj": "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 99\n",
        "obj_nan_vertex.obj": "v nan 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\n"
        "f 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n",
        "obj_text.obj": "this is not a mesh\n" * 10,
        # found by the mesh property test: trimesh read (3, 2) vertices, then raised
        "obj_vertex_two_coordinates.obj": "v 0 0 0\nv 0 0 0\nv 1 2\nf 1 2 3\n",
    }
    # MCAP recordings (tactilekit record show)
    files |= {
        "mcap_empty.mcap": b"",
        "mcap_random_bytes.mcap": RNG.bytes(256),
        "mcap_text.mcap": "hello, not a recording\n",
        # a run killed before its first flush: read as an empty cut recording (exit 0)
        "ok_mcap_cut_before_first_chunk.mcap": b"\x89MCAP0\r\n",
    }
    # JSONL results stores (tactilekit report)
    good = {"schema_version": 1, "key": "k", "status": "ok"}
    files |= {
        "jsonl_only_corrupt.jsonl": 'garbage\n{"key": \n[1, 2, 3]\n',
        "jsonl_empty.jsonl": b"",
        "jsonl_binary_noise.jsonl": RNG.bytes(300),
        "jsonl_other_schema_only.jsonl": json.dumps({**good, "schema_version": 99}) + "\n",
        "jsonl_no_keys.jsonl": '{"status": "ok"}\n{"a": 1}\n',
        "jsonl_blank_lines.jsonl": "\n\n   \n",
    }
    # benchmark --config files
    files |= {
        "config_arm_string.json": '{"arm": "false"}',
        "config_unknown_key.json": '{"max_interaction": 5}',
        "config_not_an_object.json": "[1, 2, 3]",
        "config_not_json.json": "objects = ball-small\n",
        "config_trials_out_of_range.json": '{"trials": [1, 9]}',
        "config_trials_strings.json": '{"trials": ["a"]}',
        "config_seed_negative.json": '{"seed": -1}',
        "config_seed_float.json": '{"seed": 1.5}',
        "config_max_interactions_zero.json": '{"max_interactions": 0}',
        "config_objects_empty.json": '{"objects": []}',
        "config_episode_unknown.json": '{"episode": {"foo": 1}}',
        "config_episode_wrong_type.json": '{"episode": {"planner_time": "fast"}}',
        "config_episode_not_object.json": '{"episode": 3}',
        "config_deep_nesting.json": "[" * 5000 + "]" * 5000,
        "config_not_utf8.json": b"\xff\xfe{\x00}\x00",
        "config_empty.json": b"",
    }
    for name, data in files.items():
        (HERE / name).write_bytes(data.encode() if isinstance(data, str) else data)
    print(f"{len(files)} files in {HERE}")


if __name__ == "__main__":
    main()
