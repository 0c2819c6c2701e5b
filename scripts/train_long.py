"""The long, resumable background SPVD run (issue 12): EMA, condition dropout, EDM weighting.

Started (and resumed: rerun the same command) by ``scripts/train_long.sh``; every option
has the run's value as its default, so ``python scripts/train_long.py`` continues it.
Writes ``OUT/last.safetensors`` (resume state), ``OUT/model.safetensors`` (EMA weights),
``OUT/best.safetensors`` (lowest validation Chamfer so far) and ``OUT/train.jsonl``
(one JSON line per logged step, validation every ``--val-every`` steps); plot it with
``scripts/plot_train_curve.py``.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

SHIPPED = "plugins/completers/spvd/weights/spvd-primitives.safetensors"
# runs/ does not outlive a checkout, so a new session's run continues from the weights
# the last one committed (the EMA of the long run, the distilled spvd-noise's teacher)
# rather than from the shipped default.
CONTINUED = "plugins/completers/spvd/weights/spvd-noise-teacher.safetensors"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/train-long")
    ap.add_argument(
        "--data",
        action="append",
        help="dataset directory, repeatable (default: data/primitives and, when present,"
        " data/primitives-3modes); validation uses the first one's 'val' split",
    )
    ap.add_argument(
        "--init",
        default=CONTINUED if os.path.exists(CONTINUED) else SHIPPED,
        help="weights a new run starts from ('none'); default: the committed long-run EMA",
    )
    ap.add_argument("--steps", type=int, default=40_000)
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument("--lr", type=float, default=5e-4)
    ap.add_argument("--warmup", type=float, default=0.005)
    ap.add_argument("--ema-decay", type=float, default=0.999)
    ap.add_argument("--cond-drop", type=float, default=0.1)
    ap.add_argument("--loss-weight", default="edm")
    ap.add_argument("--val-every", type=int, default=250)
    ap.add_argument("--val-samples", type=int, default=32)
    ap.add_argument("--val-chamfer-samples", type=int, default=16)
    ap.add_argument("--val-steps", type=int, default=10)
    ap.add_argument("--save-every", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--device", default="cpu", help="torch device: cpu, or cuda on a GPU machine")
    ap.add_argument("--max-time-h", type=float, help="stop (saving) after this many hours")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--distill",
        help="teacher checkpoint: distill its sampler into --distill-steps steps instead"
        " (the student starts from --init, by default the teacher)",
    )
    ap.add_argument("--distill-steps", type=int, default=3)
    ap.add_argument(
        "--tune-sampler",
        action="store_true",
        help="fine-tune --init's own few-step sampler on the Chamfer distance to the true"
        " surfaces instead (its sampler ships unchanged)",
    )
    ap.add_argument("--contact-weight", type=float, default=1.0)
    ap.add_argument(
        "--density-weight",
        type=float,
        default=0.0,
        help="with --tune-sampler: weight of the density-aware Chamfer term",
    )
    ap.add_argument(
        "--contact-relative",
        action="store_true",
        help="with --tune-sampler: a contact's distance counts only beyond the truth's own",
    )
    ap.add_argument(
        "--transport-weight",
        type=float,
        default=0.0,
        help="with --tune-sampler: weight of the optimal-transport term",
    )
    ap.add_argument(
        "--global-dim",
        type=int,
        default=128,
        help="width of the global contact code (0: none); grown from --init when it has none",
    )
    args = ap.parse_args()

    from tactilekit_plugins.completers.spvd.checkpoint import load_checkpoint
    from tactilekit_plugins.completers.spvd.model import SPVDConfig
    from tactilekit_plugins.completers.spvd.train import TrainOptions, train

    data = args.data or [
        d for d in ("data/primitives", "data/primitives-3modes") if os.path.isdir(d)
    ]
    opts = TrainOptions(
        warmup=args.warmup,
        ema_decay=args.ema_decay,
        cond_drop=args.cond_drop,
        loss_weight=args.loss_weight,
        val_every=args.val_every,
        val_samples=args.val_samples,
        val_chamfer_samples=args.val_chamfer_samples,
        val_steps=args.val_steps,
        save_every=args.save_every,
        threads=args.threads,
        max_time=None if args.max_time_h is None else 3600.0 * args.max_time_h,
        device=args.device,
        distill=args.distill,
        distill_steps=args.distill_steps,
        tune_sampler=args.tune_sampler,
        contact_weight=args.contact_weight,
        density_weight=args.density_weight,
        contact_relative=args.contact_relative,
        transport_weight=args.transport_weight,
    )

    def progress(rec: dict) -> None:
        print(rec, flush=True)

    init = None if args.init == "none" else args.init
    if args.distill and init == CONTINUED:  # the default start: the teacher itself
        init = args.distill
    base = load_checkpoint(init).config if init else SPVDConfig()
    base.global_dim = args.global_dim
    res = train(
        data,
        args.out,
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        seed=args.seed,
        options=opts,
        init=init,
        config=base,
        progress=progress,
    )
    print(res, flush=True)
    sys.exit(0 if res.finished else 3)


if __name__ == "__main__":
    main()
