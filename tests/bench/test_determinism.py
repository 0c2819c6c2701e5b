"""Same seed, same trial: whatever the worker count, the order, or the load."""

from __future__ import annotations

import pytest

from tactilekit.bench.runner import BenchConfig, run_benchmark
from tactilekit.bench.store import read_store

pytestmark = pytest.mark.slow


def _per_trial(path) -> dict[str, list]:
    return {
        r["key"]: [
            (row["contacts"], row["chamfer_mm"], row.get("total_contacts"))
            for row in r["per_interaction"]
        ]
        for r in read_store(path).results
    }


def test_one_worker_and_a_two_worker_batch_give_the_same_trials(tmp_path):
    # spvd runs torch, whose reductions round by thread count; three interactions let a
    # difference in one belief reach the next touch's choice.
    cfg = dict(
        objects=("ball-small", "box-small"),
        modes=("palm-rolling",),
        trials=(1,),
        completer="spvd",
        max_interactions=3,
        arm=False,
        n_points=512,
    )
    run_benchmark(tmp_path / "j1.jsonl", BenchConfig(**cfg), workers=1)
    run_benchmark(tmp_path / "j2.jsonl", BenchConfig(**cfg), workers=2)
    one, two = _per_trial(tmp_path / "j1.jsonl"), _per_trial(tmp_path / "j2.jsonl")
    assert len(one) == 2 and one == two
