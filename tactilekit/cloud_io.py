"""Point clouds on disk: PLY (ASCII or binary) and NPZ, with optional normals.

PLY is read and written here rather than through trimesh because trimesh drops vertex
normals of point-only PLY files, and normals are an input of the completion model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import InputError
from .fileio import atomic_write, input_file
from .types import TactileCloud

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


#: Largest cloud file read: a tactile cloud is thousands of contacts, never gigabytes.
MAX_CLOUD_BYTES = 256 * 1024**2
#: Largest PLY header: a few lines; a "header" longer than this is not one.
_MAX_HEADER_BYTES = 64 * 1024
CLOUD_SUFFIXES = (".ply", ".npz")


def _vertex_count(path: Path, words: list[str]) -> int:
    if len(words) < 3:
        raise InputError(f"{path}: PLY line 'element vertex' has no vertex count")
    try:
        n = int(words[2])
    except ValueError:
        raise InputError(
            f"{path}: PLY vertex count must be a whole number, got {words[2]!r}"
        ) from None
    if n < 0:
        raise InputError(f"{path}: PLY vertex count must be 0 or more, got {n}")
    if n == 0:
        raise InputError(f"{path}: PLY header declares 0 vertices: the cloud is empty")
    return n


def _read_header(path: Path, f) -> tuple[str | None, list[tuple[str, str]], int]:
    if f.readline(16).strip() != b"ply":
        raise InputError(f"{path} is not a PLY file (no 'ply' magic line)")
    fmt, props, n_vertex, element, before_vertex = None, [], None, None, []
    while True:
        if f.tell() > _MAX_HEADER_BYTES:
            raise InputError(f"{path}: PLY header has no end_header in its first 64 kB")
        line = f.readline(_MAX_HEADER_BYTES)
        if not line:
            raise InputError(f"{path}: PLY header has no end_header")
        words = line.decode("ascii", "replace").split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "end_header":
            break
        if len(words) < 2:
            raise InputError(f"{path}: malformed PLY header line {line.strip()[:60]!r}")
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            element = words[1]
            if element == "vertex":
                n_vertex = _vertex_count(path, words)
            elif n_vertex is None:
                before_vertex.append(element)
        elif words[0] == "property" and element == "vertex":
            if words[1] == "list":
                raise InputError(f"{path}: list properties on vertices are not supported")
            if words[1] not in _PLY_TYPES or len(words) < 3:
                raise InputError(f"{path}: unknown PLY property {' '.join(words[1:])!r}")
            props.append((words[2], _PLY_TYPES[words[1]]))
    if before_vertex:
        raise InputError(f"{path}: PLY elements before 'vertex' are not supported")
    if n_vertex is None:
        raise InputError(f"{path}: PLY header has no 'element vertex'")
    return fmt, props, n_vertex


def _read_ascii_body(path: Path, f, props: list[tuple[str, str]], n: int) -> np.ndarray:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "input contained no data": reported below
        try:
            rows = np.loadtxt(f, max_rows=n, ndmin=2, dtype=np.float64)
        except ValueError as exc:
            why = str(exc).split(";")[0]  # numpy's own hint names its arguments, not the file
            raise InputError(
                f"{path}: bad PLY vertex data: {why} (rows after end_header)"
            ) from None
    if len(rows) < n:
        raise InputError(
            f"{path}: PLY header declares {n} vertices but the body has {len(rows)}"
            " (truncated file?)"
        )
    if rows.shape[1] != len(props):
        raise InputError(
            f"{path}: PLY vertex rows have {rows.shape[1]} values, the header declares"
            f" {len(props)} properties"
        )
    return rows


def _read_ply(path: Path) -> dict[str, np.ndarray]:
    with open(path, "rb") as f:
        fmt, props, n_vertex = _read_header(path, f)
        if fmt == "ascii":
            rows = _read_ascii_body(path, f, props, n_vertex)
            data = {name: rows[:, i] for i, (name, _) in enumerate(props)}
        elif fmt in ("binary_little_endian", "binary_big_endian"):
            end = "<" if fmt == "binary_little_endian" else ">"
            dt = np.dtype([(name, end + t) for name, t in props])
            raw = f.read(n_vertex * dt.itemsize)
            if len(raw) < n_vertex * dt.itemsize:
                raise InputError(
                    f"{path}: PLY file is truncated: the header declares {n_vertex} vertices,"
                    f" the body holds {len(raw) // max(dt.itemsize, 1)}"
                )
            arr = np.frombuffer(raw, dt, count=n_vertex)
            data = {name: arr[name] for name, _ in props}
        else:
            raise InputError(f"{path}: unknown PLY format {fmt!r}")
    return data


#: Per-point arrays an NPZ cloud may carry besides points and normals.
_PER_POINT = ("pressure", "sensor_ids", "taxel_ids", "interaction", "time")
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    import zipfile

    with open(path, "rb") as f:
        if f.read(4) not in _ZIP_MAGIC:
            raise InputError(f"{path} is not an NPZ file (a zip archive of .npy arrays)")
    try:
        with zipfile.ZipFile(path) as zf:
            # a small archive can inflate to any size; refuse before decompressing
            size = sum(i.file_size for i in zf.infolist())
        if size > 4 * MAX_CLOUD_BYTES:
            raise InputError(
                f"{path}: NPZ arrays hold {size / 1e6:.0f} MB uncompressed, more than the"
                f" {4 * MAX_CLOUD_BYTES / 1e6:.0f} MB a cloud may"
            )
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except InputError:
        raise
    except ValueError as exc:  # numpy: object arrays need pickle, which is never used
        if "pickle" in str(exc):
            raise InputError(
                f"{path}: NPZ holds object (pickled) arrays; save plain numbers"
            ) from None
        raise InputError(f"{path}: cannot read NPZ: {exc}") from None
    except Exception as exc:  # zipfile and numpy raise many kinds for a broken archive
        raise InputError(f"{path}: cannot read NPZ: {type(exc).__name__}: {exc}") from None
    if "points" not in d:
        raise InputError(f"{path}: an NPZ cloud needs a 'points' array (n, 3)")
    for key in ("points", "normals"):
        if key in d:
            a = d[key]
            if not isinstance(a, np.ndarray):  # a member that is not a .npy file
                raise InputError(f"{path}: '{key}' in the NPZ is not a .npy array")
            if a.dtype.kind not in "iuf" or a.ndim != 2 or a.shape[1] != 3:
                raise InputError(
                    f"{path}: '{key}' must be an (n, 3) array of numbers, got {a.shape}"
                    f" of {a.dtype}"
                )
    for key in _PER_POINT:  # the other arrays a TactileCloud takes from an NPZ
        a = d.get(key)
        if a is None:
            continue
        if not isinstance(a, np.ndarray) or a.dtype.kind not in "biuf" or a.ndim != 1:
            raise InputError(f"{path}: '{key}' must be a 1-D array of numbers, one per point")
        if len(a) != len(d["points"]):
            raise InputError(f"{path}: {len(a)} '{key}' values for {len(d['points'])} points")
    if "normals" in d and len(d["normals"]) != len(d["points"]):
        raise InputError(f"{path}: {len(d['normals'])} normals for {len(d['points'])} points")
    return d


def read_cloud(path: str | Path) -> TactileCloud:
    """A tactile cloud from a PLY (x y z [nx ny nz]) or NPZ (points [, normals]) file.

    Missing normals are zeros; completers estimate them (see
    :func:`tactilekit.completion.checked_cloud`).

    Raises
    ------
    InputError
      Anything but a regular file of at most :data:`MAX_CLOUD_BYTES`, another suffix, a
      broken header, a vertex count the body does not hold, rows that are not numbers,
      an NPZ that is not a zip of numeric (n, 3) ``points`` (and ``normals``).
    """
    path = Path(path)
    input_file(path, "point cloud", MAX_CLOUD_BYTES)
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise InputError(f"{path}: unsupported point-cloud format {suffix!r}; use .ply or .npz")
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
        d = {"points": pts, "normals": nrm}
    else:
        d = _read_npz(path)
    try:
        return TactileCloud.from_dict(d)  # other arrays in an NPZ are ignored
    except (ValueError, TypeError) as exc:
        raise InputError(f"{path}: not a tactile cloud: {exc}") from None


def write_cloud(
    path: str | Path,
    points: np.ndarray,
    normals: np.ndarray | None = None,
    fields: dict[str, np.ndarray] | None = None,
) -> None:
    """Write (n, 3) points (and normals) as binary PLY or NPZ, by the file's suffix.

    ``fields`` are extra per-point (n,) arrays, such as ``interaction`` or ``time``:
    PLY properties of type ``int`` (integer arrays) or ``double`` (the rest), NPZ
    arrays of the same name. Written atomically: a full disk or Ctrl-C leaves the
    previous file, never half of one.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise InputError(f"{path}: unsupported point-cloud format {suffix!r}; use .ply or .npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    pts = np.asarray(points, np.float64)
    extra = {k: np.asarray(v) for k, v in (fields or {}).items()}
    for k, v in extra.items():
        if v.shape != (len(pts),):
            raise ValueError(f"field {k!r} has shape {v.shape}, expected ({len(pts)},)")
    if suffix == ".npz":
        arrays = {"points": pts} if normals is None else {"points": pts, "normals": normals}
        with atomic_write(path) as f:
            np.savez(f, **arrays, **extra)
        return
    cols = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if normals is not None:
        cols += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    cols += [(k, "<i4" if v.dtype.kind in "biu" else "<f8") for k, v in extra.items()]
    rows = np.empty(len(pts), np.dtype(cols))
    nrm = None if normals is None else np.asarray(normals, np.float64)
    for i, axis in enumerate("xyz"):
        rows[axis] = pts[:, i]
        if nrm is not None:
            rows["n" + axis] = nrm[:, i]
    for k, v in extra.items():
        rows[k] = v
    ply_type = {"<f4": "float", "<i4": "int", "<f8": "double"}
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by tactilekit\n"
        f"element vertex {len(pts)}\n"
        + "".join(f"property {ply_type[t]} {n}\n" for n, t in cols)
        + "end_header\n"
    )
    with atomic_write(path) as f:
        f.write(header.encode("ascii"))
        f.write(rows.tobytes())
