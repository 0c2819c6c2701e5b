"""Copy a training run's EMA weights into the package with the sampler they ship with.

    python scripts/ship_weights.py runs/train-long/model.safetensors \
        plugins/completers/spvd/weights/spvd-noise.safetensors --steps 8 --guidance 2

The checkpoint's weights, config, normalisation and step are kept; only the sampler
defaults a user gets (``SPVDCompleter(checkpoint=...)`` with no options) are set here,
so the committed file says how it was measured.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("source")
    ap.add_argument("dest")
    ap.add_argument("--steps", type=int, default=8, help="network calls")
    ap.add_argument("--solver", default="dpm++2m")
    ap.add_argument("--guidance", type=float, default=1.0)
    ap.add_argument("--prior", default="none", help="'none': from noise (the paper's sampler)")
    ap.add_argument("--prior-t", type=int, default=200)
    ap.add_argument("--contact-sigma", type=float, help="the pull's falloff (default: 0.2)")
    ap.add_argument("--contact-iterations", type=int, help="the pull's passes (default: 3)")
    ap.add_argument(
        "--distilled-from", help="a distilled student's teacher, as the shipped file names it"
    )
    args = ap.parse_args()

    from tactilekit_plugins.completers.spvd.checkpoint import load_checkpoint, save_checkpoint

    ck = load_checkpoint(args.source)
    extra = json.loads(ck.metadata.get("extra", "{}"))
    sampler = {
        "steps": args.steps,
        "solver": args.solver,
        "eta": 0.0,
        "clip_x0": ck.sampler.get("clip_x0", 8.0),
        "guidance": args.guidance,
        "prior": args.prior,
    }
    if args.prior != "none":
        sampler["prior_t"] = args.prior_t
    if args.contact_sigma is not None:
        sampler["contact_sigma"] = args.contact_sigma
    if args.contact_iterations is not None:
        sampler["contact_iterations"] = args.contact_iterations
    # A distilled student is sampled as it was trained: its grid and its provenance stay.
    for key in ("spacing", "teacher_steps", "distilled_from"):
        if key in ck.sampler:
            sampler[key] = ck.sampler[key]
    if args.distilled_from is not None:
        sampler["distilled_from"] = args.distilled_from
    save_checkpoint(
        args.dest, ck.model, lam=ck.lam, scale=ck.scale, step=ck.step, sampler=sampler, extra=extra
    )
    print(f"{args.dest}: step {ck.step}, sampler {json.dumps(sampler)}", file=sys.stderr)


if __name__ == "__main__":
    main()
