"""Contact volume and time of one simulated interaction: 9 objects x 3 modes x 5 starts.

Prints a markdown table of mean contact volume per interaction (mm^3, voxels of 1 mm)
per object and mode, the time per interaction, and the ratios grazing/grasp and
rolling/grasp (the paper measured 302 and 294 against 70 mm^3 on the real robot).

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_interaction.py [--arm]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import json
import time

import numpy as np

MODES = ("grasp-release", "finger-grazing", "palm-rolling")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arm", action="store_true", help="UR5e-mounted hand (default floating)")
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from tactilekit.explore.episode import start_pose_for_trial
    from tactilekit.geometry.catalogue import get_object, object_names
    from tactilekit.plugins import create
    from tactilekit.sim.scene import placed
    from tactilekit.touch import touch

    gripper = create("gripper", "inspire")
    vol: dict[str, dict[str, list[float]]] = {}
    times: dict[str, list[float]] = {m: [] for m in MODES}
    for name in object_names():
        shape = get_object(name)
        where = placed(shape)
        vol[name] = {}
        for mode in MODES:
            vs = []
            for trial in range(args.trials):
                start = start_pose_for_trial(where, trial)
                t0 = time.perf_counter()
                try:
                    res = touch(
                        shape,
                        gripper,
                        create("contact_mode", mode),
                        start,
                        np.random.default_rng(trial),
                        arm=args.arm,
                    )
                except Exception as exc:  # an unreachable start counts as no volume
                    print(f"# {name} {mode} trial {trial}: {exc}")
                    continue
                times[mode].append(time.perf_counter() - t0)
                vs.append(res.contact_volume * 1e9)
            vol[name][mode] = vs
    mean = {n: {m: float(np.mean(v)) if v else 0.0 for m, v in d.items()} for n, d in vol.items()}
    overall = {m: float(np.mean([mean[n][m] for n in mean])) for m in MODES}
    tmean = {m: float(np.median(t)) for m, t in times.items()}
    if args.json:
        print(json.dumps({"volume_mm3": mean, "overall": overall, "time_s": tmean}))
        return
    print(
        f"contact volume per interaction (mm^3), {'arm' if args.arm else 'floating'} hand,"
        f" mean of {args.trials} start poses"
    )
    print("| object | GR | FG | PR |\n|---|---|---|---|")
    for n, d in mean.items():
        best = max(d.values())
        cells = [f"**{d[m]:.0f}**" if d[m] == best else f"{d[m]:.0f}" for m in MODES]
        print(f"| {n} | " + " | ".join(cells) + " |")
    print("| **mean** | " + " | ".join(f"{overall[m]:.0f}" for m in MODES) + " |")
    g = max(overall["grasp-release"], 1e-9)
    print(
        f"\nratio to grasp-release: grazing {overall['finger-grazing'] / g:.2f}x,"
        f" rolling {overall['palm-rolling'] / g:.2f}x (paper: 4.3x, 4.2x; target >= 2x)"
    )
    print(
        "median time per interaction (s, incl. world build): "
        + ", ".join(f"{m} {t:.3f}" for m, t in tmean.items())
        + " (target <= 1 s)"
    )


if __name__ == "__main__":
    main()
