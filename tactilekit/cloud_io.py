"""Point clouds on disk: PLY (ASCII or binary) and NPZ, with optional normals.

PLY is read and written here rather than through trimesh because trimesh drops vertex
normals of point-only PLY files, and normals are an input of the completion model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import InputError
from .types import TactileCloud

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def _read_ply(path: Path) -> dict[str, np.ndarray]:
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise InputError(f"{path} is not a PLY file (no 'ply' magic line)")
        fmt, props, n_vertex, element, before_vertex = None, [], 0, None, []
        while True:
            line = f.readline()
            if not line:
                raise InputError(f"{path}: PLY header has no end_header")
            words = line.decode("ascii", "replace").split()
            if not words or words[0] in ("comment", "obj_info"):
                continue
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                element = words[1]
                if element == "vertex":
                    n_vertex = int(words[2])
                elif not props:
                    before_vertex.append(element)
            elif words[0] == "property" and element == "vertex":
                if words[1] == "list":
                    raise InputError(f"{path}: list properties on vertices are not supported")
                if words[1] not in _PLY_TYPES:
                    raise InputError(f"{path}: unknown PLY type {words[1]!r}")
                props.append((words[2], _PLY_TYPES[words[1]]))
            elif words[0] == "end_header":
                break
        if before_vertex:
            raise InputError(f"{path}: PLY elements before 'vertex' are not supported")
        if fmt == "ascii":
            rows = np.loadtxt(f, max_rows=n_vertex, ndmin=2)
            data = {name: rows[:, i] for i, (name, _) in enumerate(props)}
        elif fmt in ("binary_little_endian", "binary_big_endian"):
            end = "<" if fmt == "binary_little_endian" else ">"
            dt = np.dtype([(name, end + t) for name, t in props])
            raw = f.read(n_vertex * dt.itemsize)
            if len(raw) < n_vertex * dt.itemsize:
                raise InputError(f"{path}: PLY file is truncated")
            arr = np.frombuffer(raw, dt, count=n_vertex)
            data = {name: arr[name] for name, _ in props}
        else:
            raise InputError(f"{path}: unknown PLY format {fmt!r}")
    return data


def read_cloud(path: str | Path) -> TactileCloud:
    """A tactile cloud from a PLY (x y z [nx ny nz]) or NPZ (points [, normals]) file.

    Missing normals are zeros; completers estimate them (see
    :func:`tactilekit.completion.checked_cloud`).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such file: {path}")
    suffix = path.suffix.lower()
    if suffix == ".ply":
        d = _read_ply(path)
        if not {"x", "y", "z"} <= set(d):
            raise InputError(f"{path}: PLY vertices need x, y and z")
        pts = np.stack([d["x"], d["y"], d["z"]], axis=1).astype(np.float64)
        nrm = (
            np.stack([d["nx"], d["ny"], d["nz"]], axis=1).astype(np.float64)
            if {"nx", "ny", "nz"} <= set(d)
            else np.zeros_like(pts)
        )
        return TactileCloud.from_dict({"points": pts, "normals": nrm})
    if suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
        except Exception as exc:
            raise InputError(f"cannot read {path}: {exc}") from None
        if "points" not in d:
            raise InputError(f"{path}: an NPZ cloud needs a 'points' array (n, 3)")
        return TactileCloud.from_dict(d)  # other arrays in the file are ignored
    raise InputError(f"{path}: unsupported point-cloud format {suffix!r}; use .ply or .npz")


def write_cloud(path: str | Path, points: np.ndarray, normals: np.ndarray | None = None) -> None:
    """Write (n, 3) points (and normals) as binary PLY or NPZ, by the file's suffix."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    pts = np.asarray(points, np.float64)
    if suffix == ".npz":
        arrays = {"points": pts} if normals is None else {"points": pts, "normals": normals}
        np.savez(path, **arrays)
        return
    if suffix != ".ply":
        raise InputError(f"{path}: unsupported point-cloud format {suffix!r}; use .ply or .npz")
    names = ["x", "y", "z"] + ([] if normals is None else ["nx", "ny", "nz"])
    cols = pts if normals is None else np.hstack([pts, np.asarray(normals, np.float64)])
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by tactilekit\n"
        f"element vertex {len(pts)}\n"
        + "".join(f"property float {n}\n" for n in names)
        + "end_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(np.ascontiguousarray(cols, "<f4").tobytes())
