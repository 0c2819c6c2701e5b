"""Plot an SPVD training run's log: losses and the validation Chamfer against steps.

.venv/bin/python scripts/plot_train_curve.py runs/train-long/train.jsonl \
    --out docs/completion/train_curve.png

The top axis gives the run's training time (hours of one CPU thread since its first
logged record); the title, the steps, sample presentations and the weights' whole
training time (a fine-tune's or distillation's start included). A distillation run's
panel has the teacher's validation Chamfer as a dashed line.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def read_log(path: str | Path) -> list[dict]:
    """The log's records, later ones winning for a step logged twice (after a resume)."""
    by_step: dict[int, dict] = {}
    for line in Path(path).read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by a kill
        by_step.setdefault(int(rec["step"]), {}).update(rec)
    return [by_step[s] for s in sorted(by_step)]


def plot(records: list[dict], out: str | Path, title: str | None = None) -> Path:
    """Write the two-panel PNG; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    def series(key: str) -> tuple[np.ndarray, np.ndarray]:
        rows = [(r["step"], r[key]) for r in records if r.get(key) is not None]
        return (np.array([a for a, _ in rows]), np.array([b for _, b in rows]))

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    for key, label in (
        ("loss", "training loss (the run's objective)"),
        ("val_loss", "validation loss, EMA weights"),
        ("val_loss_raw", "validation loss, training weights"),
        ("val_loss_eps", "validation plain eps MSE, EMA"),
    ):
        x, y = series(key)
        if key == "loss" and len(y) > 10:
            # Running median over 10 log lines: single batches with far-off targets
            # spike the weighted loss and would hide the trend.
            y = np.array([np.median(y[max(0, i - 9) : i + 1]) for i in range(len(y))])
            label += ", running median"
        if len(x):
            ax1.plot(x, y, "-" if key == "loss" else "o-", ms=3, lw=1, label=label)
    ax1.set_ylabel("loss")
    ax1.set_yscale("log")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    x, y = series("val_chamfer_mm")
    ax2.plot(x, y, "o-", ms=3, color="C3", label="EMA weights, from noise (paper's sampler)")
    _, teacher = series("teacher_val_chamfer_mm")
    if len(teacher):  # a distillation run: the Chamfer its student is read against
        ax2.axhline(teacher[0], color="k", ls="--", lw=1, label="the teacher, its own steps")
    ax2.set_xlabel("optimiser step")
    ax2.set_ylabel("validation mean Chamfer, mm")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    steps, hours = series("time")
    hours = hours - hours[0] if len(hours) else hours  # this run's, not its init's too
    if len(steps) > 1 and steps[-1] > steps[0]:
        # Hours of training at each step, for the top axis (monotone in step).
        top = ax1.secondary_xaxis(
            "top",
            functions=(
                lambda s: np.interp(s, steps, hours / 3600.0),
                lambda h: np.interp(h, hours / 3600.0, steps),
            ),
        )
        top.set_xlabel("training time of this run, h (1 CPU thread)")
        span = hours[-1] / 3600.0
        step_h = 0.25 if span < 3 else (1.0 if span < 12 else 4.0)
        top.set_xticks(np.arange(0.0, span + 1e-9, step_h))
    last = records[-1]
    fig.suptitle(
        title
        or f"{last['step']} steps, {last.get('samples', '?')} samples,"
        f" {last.get('time', 0) / 3600:.2f} h",
        fontsize=10,
    )
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", help="train.jsonl of a run")
    ap.add_argument("--out", default="docs/completion/train_curve.png")
    ap.add_argument("--title")
    args = ap.parse_args()
    print(plot(read_log(args.log), args.out, args.title))


if __name__ == "__main__":
    main()
