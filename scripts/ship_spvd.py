"""Copy a trained SPVD checkpoint to the shipped default, with the sampler settings chosen.

.venv/bin/python scripts/ship_spvd.py runs/spvd-primitives/model.safetensors --steps 10
.venv/bin/python scripts/ship_spvd.py shipped --prior superquadric --prior-t 200

``shipped`` re-ships the current default with new sampler settings (weights unchanged).
"""

from __future__ import annotations

import argparse
import json

from tactilekit_plugins.completers.spvd.checkpoint import load_checkpoint, save_checkpoint
from tactilekit_plugins.completers.spvd.completer import DEFAULT_CHECKPOINT


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--steps", type=int, help="default DDIM steps")
    ap.add_argument("--eta", type=float, help="default DDIM eta")
    ap.add_argument("--prior", help="completer whose prediction seeds sampling ('none': noise)")
    ap.add_argument("--prior-t", type=int, help="diffusion step the prior is noised to")
    args = ap.parse_args()
    source = DEFAULT_CHECKPOINT if args.checkpoint == "shipped" else args.checkpoint
    ck = load_checkpoint(source)
    chosen = {"steps": args.steps, "eta": args.eta, "prior": args.prior, "prior_t": args.prior_t}
    sampler = {**ck.sampler, **{k: v for k, v in chosen.items() if v is not None}}
    # The training record (time, options, data) travels with the weights.
    extra = json.loads(ck.metadata.get("extra", "{}"))
    if args.checkpoint != "shipped":
        extra["source"] = str(args.checkpoint)
    out = save_checkpoint(
        DEFAULT_CHECKPOINT,
        ck.model,
        lam=ck.lam,
        scale=ck.scale,
        step=ck.step,
        sampler=sampler,
        extra=extra,
    )
    print(f"{out}: step {ck.step}, sampler {sampler}")


if __name__ == "__main__":
    main()
