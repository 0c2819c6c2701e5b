"""The paper's measures beside ours: headline formulas, accumulated contact volume,
dense Chamfer (small synthetic inputs, no simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from tactilekit.bench.report import aggregate, beside_paper, gain_pct, headline
from tactilekit.errors import InputError
from tactilekit.explore.episode import EpisodeResult
from tactilekit.geometry.metrics import contact_volume, dense_chamfer
from tactilekit.types import TactileCloud


def sphere(n: int, radius: float, seed: int) -> np.ndarray:
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * v / np.linalg.norm(v, axis=1, keepdims=True)


def test_the_two_headline_formulas_on_the_papers_means():
    # Table I's interaction means: GR 11.2, dynamic modes (9.2 + 7.6) / 2 = 8.4.
    assert gain_pct(11.2, 8.4) == pytest.approx(33.3, abs=0.05)  # the paper's 34 %
    assert gain_pct(11.2, 8.4, "reduction") == pytest.approx(25.0)
    with pytest.raises(InputError):
        gain_pct(11.2, 8.4, "ratio")


def test_headline_gives_both_formulas_labelled():
    agg = {
        "interactions": {"o": {"grasp-release": 12.0, "finger-grazing": 8.0, "palm-rolling": 4.0}},
        "chamfer_mm": {"o": {"grasp-release": 6.0, "finger-grazing": 4.0, "palm-rolling": 4.0}},
    }
    h = headline(agg)
    assert h["fewer_interactions_paper_pct"] == pytest.approx(100.0)  # 12 / 6 - 1
    assert h["fewer_interactions_pct"] == pytest.approx(50.0)  # 1 - 6 / 12
    assert h["accuracy_improvement_paper_pct"] == pytest.approx(50.0)
    assert h["accuracy_improvement_pct"] == pytest.approx(100.0 / 3.0)


def test_accumulated_volume_counts_a_retouched_spot_once():
    # Two touches on the same 1 mm voxels and one that sensed nothing: the paper's
    # volume is that of the accumulated cloud, 2 voxels over 3 interactions.
    spot = np.array([[0.0005, 0.0005, 0.0005], [0.0015, 0.0005, 0.0005]])
    cloud = np.vstack([spot, spot])
    assert contact_volume(cloud) * 1e9 == pytest.approx(2.0)
    rows = [
        {"contact_volume_mm3": 2.0, "cloud_volume_mm3": 2.0},
        {"contact_volume_mm3": 2.0, "cloud_volume_mm3": 2.0},
        {"contact_volume_mm3": 0.0, "cloud_volume_mm3": 2.0},
    ]
    s = EpisodeResult(rows, None, TactileCloud(), "x", False, 0.0, {}).summary()
    assert s["cloud_volume_per_interaction_mm3"] == pytest.approx(2.0 / 3.0)
    assert s["contact_volume_per_interaction_mm3"] == pytest.approx(4.0 / 3.0)


def test_dense_chamfer_in_mm_normalised_and_in_the_model_frame():
    gt = sphere(12_000, 0.05, 0)
    pred = sphere(2048, 0.052, 1)  # 2 mm too large
    contacts = sphere(200, 0.05, 2)[:100]
    d = dense_chamfer(pred, gt, contacts)
    assert d["chamfer_dense_mm"] == pytest.approx(2.0, abs=0.6)
    diag = np.linalg.norm(gt.max(0) - gt.min(0))
    assert d["chamfer_dense_norm"] == pytest.approx(d["chamfer_dense_mm"] / 1000 / diag)
    assert d["chamfer_model_frame"] > d["chamfer_dense_norm"]  # eq. 2 scale < diagonal
    assert "chamfer_model_frame" not in dense_chamfer(pred, gt, contacts[:1])
    with pytest.raises(InputError, match="10000"):
        dense_chamfer(pred, gt[:5000])


def test_aggregate_and_table_use_the_papers_measures_when_present():
    r = {
        "status": "ok",
        "trial": {"object": "ball-small", "mode": "palm-rolling"},
        "final_chamfer_mm": 3.0,
        "per_interaction": [{"chamfer_norm": 0.03}],
        "interactions": 4,
        "contact_volume_per_interaction_mm3": 150.0,
        "cloud_volume_per_interaction_mm3": 120.0,
        "final_chamfer_dense_mm": 2.5,
        "final_chamfer_dense_norm": 0.024,
        "final_chamfer_model_frame": 0.2,
    }
    agg = aggregate([r])
    assert agg["cloud_volume_mm3"]["ball-small"]["palm-rolling"] == 120.0
    assert agg["volume_mm3"]["ball-small"]["palm-rolling"] == 150.0
    ball = next(x for x in beside_paper(agg).splitlines() if x.startswith("| ball-small"))
    assert "0.024 / 0.048" in ball and "120 / 472" in ball
