"""Completion quality on a dataset split: Chamfer and F-score per category and truncation.

A broad dataset's categories are its shape families, the held-out set's its models
(:func:`ensure_heldout`), so the per-category tables are per-family tables there.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .data import TactileDataset
from .errors import InputError
from .interfaces import Completer


def sample_order(dataset: TactileDataset, limit: int | None = None) -> np.ndarray:
    """Indices of the samples an evaluation of at most ``limit`` samples uses.

    A limited evaluation still covers every truncation level and spreads over the
    records (and so the categories), instead of taking the first records.
    """
    n = len(dataset) if limit is None else min(limit, len(dataset))
    if n == len(dataset):
        return np.arange(n)
    levels = len(dataset.truncations)
    k = np.arange(n)
    return ((k * len(dataset.records)) // n) * levels + k % levels


#: How near a contact a point must be to count as on a measured patch (``piling``), m.
PILING_RADIUS = 0.002


def piling(points: np.ndarray, truth: np.ndarray, contacts: np.ndarray) -> float:
    """How much more densely ``points`` cover the measured patches than the truth does.

    Parameters
    ----------
    points : (n, 3) float64
        A belief, metres.
    truth : (m, 3) float64
        Points spread over the true surface.
    contacts : (k, 3) float64

    Returns
    -------
    ratio : float
        The fraction of ``points`` within :data:`PILING_RADIUS` of a contact over the
        same fraction of ``truth`` (nan when no true point is that near).
    """
    from .geometry.metrics import nearest_distances

    near = [np.mean(nearest_distances(p, contacts) < PILING_RADIUS) for p in (points, truth)]
    return float(near[0] / near[1]) if near[1] > 0 else float("nan")


def evaluate_completer(
    completer: Completer,
    dataset: TactileDataset,
    *,
    n_points: int = 2048,
    threshold: float = 0.005,
    rng: np.random.Generator,
    limit: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    skipped: list[dict[str, Any]] | None = None,
    contacts_to_mesh: bool = False,
) -> list[dict[str, Any]]:
    """One row per (record, truncation) sample: Chamfer (mm, normalised), F-score, time.

    ``time_s`` is the completion's own ``Belief.info["time_s"]`` (the whole
    :meth:`~tactilekit.interfaces.Completer.complete` call). With ``contacts_to_mesh``
    each row also has ``contact_mesh_mm``, the mean distance from the sample's contacts
    to the belief's surface mesh (:func:`tactilekit.export.belief_mesh`, what
    ``--mesh`` writes): how closely the belief honours what was measured, and
    ``piling``, the fraction of the belief's points within :data:`PILING_RADIUS` of a
    contact over the same fraction of the true surface's points (1: the belief covers
    the measured patches as densely as the rest; a completer that piles its points onto
    what was measured, close to copying it, scores several). With a ``skipped`` list, a
    sample the completer refuses as input (too few distinct contacts) is appended to it
    as ``{"record", "category", "truncation", "reason"}`` instead of ending the run.
    """
    from .geometry.metrics import chamfer_distance, fscore, normalized_chamfer

    order = sample_order(dataset, limit)
    rows = []
    for k, i in enumerate(order):
        cloud, rec, level = dataset.sample(int(i))
        try:
            belief = completer.complete(cloud, n_points=n_points, n_samples=1, rng=rng)
        except InputError as exc:
            if skipped is None:
                raise
            skipped.append(
                {
                    "record": int(rec.mesh_id),
                    "category": rec.category,
                    "truncation": float(level),
                    "reason": str(exc),
                }
            )
            if progress:
                progress(k + 1, len(order))
            continue
        gt = np.asarray(rec.gt_points, np.float64)
        f, p, r = fscore(belief.points, gt, threshold)
        extra = {}
        if contacts_to_mesh:
            from .export import belief_mesh, belief_normals

            mesh = belief_mesh(belief.points, belief_normals(belief))
            _, dist, _ = mesh.nearest.on_surface(cloud.points)
            extra["contact_mesh_mm"] = 1000.0 * float(np.mean(dist))
            extra["piling"] = piling(belief.points, gt, cloud.points)
        rows.append(
            {
                "record": int(rec.mesh_id),
                "category": rec.category,
                "truncation": float(level),
                "contacts": len(cloud),
                "chamfer_mm": 1000.0 * chamfer_distance(belief.points, gt),
                "chamfer_norm": normalized_chamfer(belief.points, gt),
                "fscore": f,
                "precision": p,
                "recall": r,
                "time_s": belief.info["time_s"],
                **extra,
            }
        )
        if progress:
            progress(k + 1, len(order))
    return rows


def aggregate(rows: Iterable[dict[str, Any]], by: str) -> dict[str, dict[str, float]]:
    """Means of the metrics grouped by ``by`` ('category' or 'truncation'), plus 'all'."""
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        groups[str(row[by])].append(row)
        groups["all"].append(row)
    keys = ("chamfer_mm", "chamfer_norm", "fscore", "time_s")
    return {
        g: {"n": len(rs), **{k: float(np.mean([r[k] for r in rs])) for k in keys}}
        for g, rs in sorted(groups.items(), key=lambda kv: (kv[0] == "all", kv[0]))
    }


def markdown_table(results: dict[str, dict[str, dict[str, float]]], metric: str) -> str:
    """A table of ``metric`` with one row per completer and one column per group."""
    groups = sorted({g for r in results.values() for g in r}, key=lambda g: (g == "all", g))
    lines = ["| completer | " + " | ".join(groups) + " |", "|---" * (len(groups) + 1) + "|"]
    for name, table in results.items():
        cells = [f"{table[g][metric]:.4g}" if g in table else "" for g in groups]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: Where ``eval-completion --heldout`` keeps the held-out set when given no directory.
HELDOUT_CACHE = Path.home() / ".cache" / "tactilekit" / "heldout"


def ensure_heldout(
    root: str | Path | None = None,
    *,
    log: Callable[[str], None] | None = None,
    workers: int | None = None,
) -> Path:
    """The held-out set's directory, generated there first if it is missing or partial.

    The held-out set is pybullet_data's models outside random_urdfs
    (:data:`tactilekit.data.shapes.HELDOUT_MODELS`), never trained on, touched by the
    same heuristic, contact modes and sensor model as the broad corpus
    (:func:`tactilekit.data.corpus.heldout_config` with its defaults, seed 0), all in
    the ``test`` split. Built once: 16 records, about 5 minutes on one core.

    Raises
    ------
    InputError
        ``root`` holds another dataset.
    """
    from .data.corpus import heldout_config
    from .data.dataset import read_manifest
    from .data.generate import default_workers, generate

    root = Path(root) if root is not None else HELDOUT_CACHE
    if (root / "manifest.json").is_file():
        m = read_manifest(root)
        if m["config"].get("preset") != "heldout":
            raise InputError(
                f"{root} holds another dataset than the held-out set; give another directory"
            )
        if m.get("complete"):
            return root
    if log:
        log(f"building the held-out set in {root} (once: a few minutes)")
    generate(root, heldout_config(), seed=0, workers=workers or default_workers())
    return root
