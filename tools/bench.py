#!/usr/bin/env python3
"""Benchmark the engines on a 30-minute, 100 Hz run: magnetometer update at every epoch, GNSS
position and velocity at 1 Hz.

    python tools/bench.py [--preset paper] [--runs 5] [--prefix-s 20] [--json FILE]

Prints the C++ batch throughput (epochs per second, median of --runs runs, engine call only,
inputs prepared once), the NumPy reference's on the first --prefix-s seconds, and the peak
resident memory of the process, for the preset's filter (paper: the default 21 states; paper15:
the report's 15). Uses the installed insfusion package.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time

import numpy as np

import insfusion
from insfusion.engine import prepare, run_engine, state_blocks


def _time_engine(inputs, engine: str, runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        run_engine(inputs, engine)
        times.append(time.perf_counter() - t0)
    return times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--prefix-s", type=float, default=20.0, help="seconds run by the NumPy reference")
    ap.add_argument("--mode", default="urban")
    ap.add_argument("--preset", default="paper", help="its filter is timed (paper15: the report's 15 states)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)

    config = insfusion.Config.preset(args.preset)
    ds = insfusion.simulate(config, mode=args.mode, seed=1, duration_s=1800.0)
    inputs = prepare(ds, config)
    n = inputs.imu.shape[0]
    cpp_times = _time_engine(inputs, "cpp", args.runs)

    k = int(np.searchsorted(inputs.imu[:, 0], inputs.imu[0, 0] + args.prefix_s))
    short = prepare(ds, config)
    short.imu = inputs.imu[:k]
    short.gnss = inputs.gnss[inputs.gnss[:, 0] <= inputs.imu[k - 1, 0]]
    short.mag = inputs.mag[inputs.mag[:, 0] <= inputs.imu[k - 1, 0]]
    ref_times = _time_engine(short, "reference", max(1, min(args.runs, 3)))

    result = {
        "preset": args.preset,
        "states": state_blocks(inputs.params)["size"],
        "epochs": n,
        "gnss_fixes": int(inputs.gnss.shape[0]),
        "mag_samples": int(inputs.mag.shape[0]),
        "cpp_batch_epochs_per_s": n / statistics.median(cpp_times),
        "cpp_batch_seconds_median": statistics.median(cpp_times),
        "numpy_reference_epochs_per_s": k / statistics.median(ref_times),
        "numpy_reference_epochs": k,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "runs": args.runs,
    }
    print(f"preset {args.preset}: {result['states']} error states")
    print(f"C++ batch:       {result['cpp_batch_epochs_per_s']:12,.0f} epochs/s "
          f"({n} epochs in {result['cpp_batch_seconds_median']:.3f} s, median of {args.runs})")
    print(f"NumPy reference: {result['numpy_reference_epochs_per_s']:12,.0f} epochs/s ({k} epochs)")
    print(f"peak RSS:        {result['peak_rss_mb']:12.1f} MB")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as out:
            json.dump(result, out, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
