"""Speed (and, with a trained checkpoint, quality) of the SPVD completer.

Prints, as a table or JSON:

- parameter count of the architecture;
- network forward time for 2048 generated points + 300 contacts, batch 1 and batch S,
  on a surface-like x_t (late denoising steps) and on pure noise (early steps);
- full completion time (``SPVDCompleter.complete``, 2048 points) against DDIM steps,
  for 1 sample and for S samples in one batch;
- with ``--quality K``: the Chamfer distance to the true surface over K synthetic test
  shapes against steps (the quality side of the speed/quality curve);
- with ``--shipped R``: the shipped completer's whole ``complete`` call (2048 points,
  superquadric prior included) with today's sampler against the sampler it had before
  (10 DDIM steps, no contact pull) and 3 DPM-Solver++ steps, interleaved R times so the
  machine's load hits all alike; medians of ``time_s``, ``prior_time_s`` and
  ``sampling_time_s`` (wall) and ``cpu_s`` (the process's CPU time for the call: with
  ``OMP_NUM_THREADS=1``, the time on one free core, which a loaded machine's wall time
  is not).

Medians over ``--repeats``; the machine is shared, so single timings are noisy.

    .venv/bin/python benchmarks/bench_spvd.py                       # random weights
    .venv/bin/python benchmarks/bench_spvd.py --checkpoint runs/spvd/model.safetensors \\
        --quality 24 --steps 5 10 20 50
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_spvd.py --shipped 15 --repeats 0
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch: avoids 10x stalls

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

torch.set_flush_denormal(True)  # denormal activations once made a forward 20x slower

from _common import median_time, parse_arm  # noqa: E402
from tactilekit_plugins.completers.spvd import SPVDCompleter  # noqa: E402
from tactilekit_plugins.completers.spvd.checkpoint import save_checkpoint  # noqa: E402
from tactilekit_plugins.completers.spvd.model import (  # noqa: E402
    SPVDConfig,
    SPVDUNet,
    count_parameters,
)

from tactilekit.testing import sphere_patch_cloud  # noqa: E402


def timed(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` runs after one warm-up, seconds."""
    return median_time(fn, repeats, warmup=1)


def inputs(kind: str, batch: int, n: int = 2048, m: int = 300, seed: int = 0):
    """x_t (batch, n, 3): 'noise' (clamped Gaussian) or 'surface' (a unit-RMS ellipsoid)."""
    g = torch.Generator().manual_seed(seed)
    if kind == "noise":
        x = torch.randn(batch, n, 3, generator=g).clamp(-3, 3)
    else:
        v = torch.randn(batch, n, 3, generator=g)
        x = v / v.norm(dim=-1, keepdim=True) * torch.tensor([1.3, 1.0, 0.7])
    c = torch.randn(m, 3, generator=g)
    c = c / c.norm(dim=1, keepdim=True)
    c[:, 0] = c[:, 0].abs()  # contacts on one side only
    cp, cn = c.repeat(batch, 1), c.repeat(batch, 1)
    cb = torch.arange(batch).repeat_interleave(m)
    return x, torch.full((batch,), 500), cp, cn, cb


def quality(completer: SPVDCompleter, steps: list[int], k: int, seed: int) -> dict:
    """Chamfer distance (mm, and relative to the object's size) vs DDIM steps."""
    from tactilekit_plugins.completers.spvd.synthetic import SyntheticSource

    from tactilekit.geometry import chamfer_distance

    src = SyntheticSource(n_gt=2048)
    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < k:
        cloud, gt, _ = src.get(len(cases), rng)
        if len(cloud) >= 10:
            cases.append((cloud, gt))
    out = {}
    old = completer.steps
    for s in steps:
        completer.steps = s
        cd, rel = [], []
        for i, (cloud, gt) in enumerate(cases):
            b = completer.complete(cloud, n_points=2048, rng=np.random.default_rng(i))
            d = chamfer_distance(b.points, gt)
            cd.append(d * 1e3)
            rel.append(d / np.linalg.norm(gt.max(0) - gt.min(0)))
        out[s] = {"chamfer_mm": float(np.mean(cd)), "chamfer_rel": float(np.mean(rel))}
    completer.steps = old
    return out


def shipped(repeats: int, cloud_file: Path | None = None, arms: list[str] | None = None) -> dict:
    """Median timings (s) of the shipped completer's samplers, interleaved, on
    ``cloud_file`` (a PLY or NPZ contact cloud, e.g. an episode's contacts.ply) or the
    first primitive test sample; ``arms`` (``name[:key=value,...]``, spvd-like
    completers) instead of the default's three samplers."""
    from tactilekit_plugins.completers.spvd.contacts import contact_distances

    from tactilekit.data import TactileDataset
    from tactilekit.plugins import create

    if arms:
        made = {}
        for a in arms:
            name, options = parse_arm(a)
            made[a] = create("completer", name, **options)
    else:
        kinds = {
            "before: ddim 10 steps, no pull": dict(solver="ddim", steps=10, contact_sigma=0.0),
            "default (dpm++2m, pull)": {},
            "dpm++2m 3 steps, pull": dict(steps=3),
        }
        made = {k: SPVDCompleter(device="cpu", **kw) for k, kw in kinds.items()}
    data = Path("data/primitives")
    if cloud_file is not None:
        from tactilekit.cloud_io import read_cloud

        cloud = read_cloud(cloud_file)
    elif data.is_dir():  # a real contact cloud; else a synthetic patch
        cloud = TactileDataset(data, "test").sample(0)[0]
    else:
        cloud = sphere_patch_cloud(np.random.default_rng(0), n=400, cap=1.0)
    times: dict[str, dict[str, list[float]]] = {k: {} for k in made}
    for r in range(repeats + 1):
        for k, c in made.items():
            cpu = time.process_time()
            info = c.complete(cloud, 2048, rng=np.random.default_rng(r)).info
            if r == 0:
                continue  # warm-up
            # CPU seconds of this process: on a loaded machine the wall time counts the
            # other jobs' turns too; with one thread this is the time on a free core.
            times[k].setdefault("cpu_s", []).append(time.process_time() - cpu)
            for key in ("time_s", "prior_time_s", "sampling_time_s"):
                times[k].setdefault(key, []).append(info[key])
    out = {k: {key: float(np.median(v)) for key, v in t.items()} for k, t in times.items()}
    for k, c in made.items():
        b = c.complete(cloud, 2048, rng=np.random.default_rng(0))
        out[k]["contact_plane_mm"] = 1e3 * float(
            contact_distances(cloud.points, b.points)["plane"].mean()
        )
        out[k]["steps"], out[k]["solver"] = c.steps, c.solver
    return {"contacts": len(cloud), "arms": out}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, help="trained weights (default: random)")
    ap.add_argument("--widths", type=int, nargs="+", help="architecture, random weights")
    ap.add_argument("--voxel-size", type=float, default=None)
    ap.add_argument("--steps", type=int, nargs="+", default=[10, 20, 50])
    ap.add_argument("--samples", type=int, default=4, help="S, samples per belief")
    ap.add_argument("--eta", type=float, default=None, help="DDIM eta (default: checkpoint's)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quality", type=int, default=0, metavar="K", help="test shapes")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--solver", default=None, help="ddim or dpm++2m (default: the completer's)")
    ap.add_argument("--contact-sigma", type=float, default=None, help="0: no contact pull")
    ap.add_argument("--shipped", type=int, default=0, metavar="R", help="time the shipped sampler")
    ap.add_argument("--cloud", type=Path, help="--shipped: time on this PLY/NPZ contact cloud")
    ap.add_argument(
        "--arm",
        action="append",
        help="--shipped: time this completer (name[:key=value,...], repeatable) instead",
    )
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.shipped:
        res = shipped(args.shipped, args.cloud, args.arm)
        if args.json:
            print(json.dumps(res, indent=2))
            return
        print(f"shipped spvd, {torch.get_num_threads()} thread(s), {res['contacts']} contacts:")
        for k, v in res["arms"].items():
            print(
                f"  {k:>32}: {v['time_s']:.3f} s wall (prior {v['prior_time_s']:.3f}, sampling"
                f" {v['sampling_time_s']:.3f}), {v['cpu_s']:.3f} s CPU,"
                f" contacts to plane {v['contact_plane_mm']:.2f} mm"
            )
        return

    tmp = None
    ckpt = args.checkpoint
    if ckpt is None:
        cfg = SPVDConfig()
        if args.widths:
            cfg.widths = tuple(args.widths)
        if args.voxel_size:
            cfg.voxel_size = args.voxel_size
        torch.manual_seed(0)
        tmp = tempfile.TemporaryDirectory()
        ckpt = save_checkpoint(Path(tmp.name) / "random.safetensors", SPVDUNet(cfg), lam=1.0)
    completer = SPVDCompleter(
        ckpt, device="cpu", eta=args.eta, solver=args.solver, contact_sigma=args.contact_sigma
    )
    model, cfg = completer.model, completer.config
    res: dict = {
        "checkpoint": str(args.checkpoint) if args.checkpoint else "random weights",
        "widths": list(cfg.widths),
        "voxel_size": cfg.voxel_size,
        "parameters": count_parameters(model),
        "threads": torch.get_num_threads(),
        "eta": completer.eta,
        "forward_ms": {},
        "complete_s": {},
    }
    with torch.inference_mode():
        for kind in ("surface", "noise"):
            for b in (1, args.samples):
                x = inputs(kind, b)
                t = timed(lambda x=x: model(*x), args.repeats)
                res["forward_ms"][f"{kind} batch {b}"] = round(t * 1e3, 1)
    cloud = sphere_patch_cloud(np.random.default_rng(0), n=400, cap=1.0)
    for s in args.steps:
        completer.steps = s
        for ns in (1, args.samples):
            t = timed(
                lambda ns=ns: completer.complete(cloud, 2048, ns, np.random.default_rng(0)),
                max(1, args.repeats // 2),
            )
            res["complete_s"][f"{s} steps, {ns} sample(s)"] = round(t, 3)
    if args.quality:
        res["quality"] = quality(completer, args.steps, args.quality, seed=12345)
    if args.json:
        print(json.dumps(res, indent=2))
        return
    print(f"SPVD {res['checkpoint']}: widths {res['widths']}, voxel {res['voxel_size']},")
    print(f"  {res['parameters']:,} parameters, {res['threads']} threads, eta {res['eta']}")
    for k, v in res["forward_ms"].items():
        print(f"  forward {k:>20}: {v:8.1f} ms")
    for k, v in res["complete_s"].items():
        print(f"  complete 2048 pts, {k:>22}: {v:7.3f} s")
    for s, q in res.get("quality", {}).items():
        cd, rel = q["chamfer_mm"], q["chamfer_rel"]
        print(f"  quality {s:>3} steps: Chamfer {cd:.2f} mm ({rel:.4f} x size)")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
