"""Full taxel frames from the emulated Inspire hand over Modbus TCP on localhost.

Prints, for the fewest-requests plan (9 reads of <= 125 registers) and the one-read-per-
array plan (17 reads): the Modbus requests per full frame (counted by the driver and by
the emulator's server), the frame rate of ``read_taxels`` and of ``taxel_frame`` (read
+ layout mapping + forward-kinematics transform into a TactileFrame), and the median
request round trip.

    OMP_WAIT_POLICY=PASSIVE .venv/bin/python benchmarks/bench_inspire_modbus.py [--seconds 3]

Localhost only: it measures the protocol and the software (pymodbus client and server
in one process, two threads), not the hand's own update rate (public notes: about
30 Hz or more, unverified) or a real network.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import json
import time

import numpy as np
from _common import median_time


def _rate(fn, seconds: float) -> tuple[float, int]:
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - t0), n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="per measurement")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from tactilekit_plugins.grippers.inspire import InspireHand
    from tactilekit_plugins.grippers.inspire.driver import InspireHandDriver
    from tactilekit_plugins.grippers.inspire.emulator import HandEmulator

    gripper = InspireHand()
    poses = gripper.link_poses(gripper.joint_positions({"index": 0.4}))
    rng = np.random.default_rng(0)
    raw = np.where(rng.random(1062) < 0.1, rng.integers(300, 4095, 1062), 0)
    out = {}
    with HandEmulator() as emu:
        emu.set_taxels(raw)
        for label, per_array in (("fewest", False), ("per-array", True)):
            with InspireHandDriver(
                *emu.address, timeout=2.0, per_array_reads=per_array, gripper=gripper
            ) as hand:
                hand.read_taxels()  # connect, warm up
                d0, s0 = hand.requests, emu.requests
                got = hand.read_taxels()
                assert np.array_equal(got, raw), "taxels changed on the way"
                per_frame = (hand.requests - d0, emu.requests - s0)
                fps, n = _rate(hand.read_taxels, args.seconds)
                fps_frame, _ = _rate(lambda h=hand: h.taxel_frame(poses), args.seconds)
                rtt = median_time(hand.angles, 200)
                out[label] = {
                    "requests_per_frame_driver": per_frame[0],
                    "requests_per_frame_server": per_frame[1],
                    "read_taxels_fps": round(fps, 1),
                    "taxel_frame_fps": round(fps_frame, 1),
                    "frames_timed": n,
                    "request_rtt_ms_median": round(1e3 * rtt, 3),
                }
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for label, r in out.items():
        print(
            f"{label:9s}: {r['requests_per_frame_driver']} requests/frame "
            f"(server counted {r['requests_per_frame_server']}), "
            f"read_taxels {r['read_taxels_fps']:.0f} frames/s, "
            f"taxel_frame {r['taxel_frame_fps']:.0f} frames/s, "
            f"request round trip {r['request_rtt_ms_median']:.2f} ms (median)"
        )


if __name__ == "__main__":
    main()
