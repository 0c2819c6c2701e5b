"""Copy a trained SPVD checkpoint to the shipped default, with the sampler settings chosen.

.venv/bin/python scripts/ship_spvd.py runs/spvd-primitives/model.safetensors --steps 10
"""

from __future__ import annotations

import argparse

from tactilekit_plugins.completers.spvd.checkpoint import load_checkpoint, save_checkpoint
from tactilekit_plugins.completers.spvd.completer import DEFAULT_CHECKPOINT


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--steps", type=int, default=10, help="default DDIM steps")
    args = ap.parse_args()
    ck = load_checkpoint(args.checkpoint)
    sampler = {**ck.sampler, "steps": args.steps}
    out = save_checkpoint(
        DEFAULT_CHECKPOINT,
        ck.model,
        lam=ck.lam,
        scale=ck.scale,
        step=ck.step,
        sampler=sampler,
        extra={"source": str(args.checkpoint), "dataset": "data/primitives"},
    )
    print(f"{out}: step {ck.step}, sampler {sampler}")


if __name__ == "__main__":
    main()
