#!/usr/bin/env python3
"""Time and memory of the fixed-interval smoother against the filter alone, on a 1-hour 100 Hz
run (preset paper: magnetometer at every epoch, GNSS position and velocity at 1 Hz).

    python tools/smoother_bench.py [--duration-s 3600] [--runs 3] [--preset paper] [--json FILE]

Each side runs in a process of its own (simulate, prepare, then the engine call --runs times),
so that its peak resident memory is its own; times are the engine call only, median of --runs.
Prints the smoother's time relative to the filter's and its peak memory above the filter's.
"""
from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import subprocess
import sys
import time


def child(args) -> None:
    import insfusion
    from insfusion.engine import prepare, run_engine
    config = insfusion.Config.preset(args.preset)
    ds = insfusion.simulate(config, mode="urban", seed=1, duration_s=args.duration_s)
    inputs = prepare(ds, config)
    times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        run_engine(inputs, "cpp", smooth=args.child == "smooth")
        times.append(time.perf_counter() - t0)
    print(json.dumps({"epochs": int(inputs.imu.shape[0]), "times_s": times,
                      "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=3600.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--child", choices=("filter", "smooth"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args)
        return 0
    sides = {}
    for side in ("filter", "smooth"):
        cmd = [sys.executable, __file__, "--child", side, "--duration-s", str(args.duration_s), "--runs",
               str(args.runs), "--preset", args.preset]
        sides[side] = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    f, s = sides["filter"], sides["smooth"]
    tf, ts = statistics.median(f["times_s"]), statistics.median(s["times_s"])
    result = {"preset": args.preset, "duration_s": args.duration_s, "epochs": f["epochs"],
              "filter_s": tf, "smoother_s": ts, "smoother_over_filter_time": ts / tf,
              "filter_peak_rss_mb": f["peak_rss_mb"], "smoother_peak_rss_mb": s["peak_rss_mb"],
              "smoother_extra_rss_mb": s["peak_rss_mb"] - f["peak_rss_mb"],
              "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}, Python {platform.python_version()}"}
    print(f"{args.duration_s / 3600:g} h at 100 Hz ({f['epochs']} epochs), preset {args.preset}, median of {args.runs}; "
          f"{result['machine']}")
    print(f"  filter alone           {tf:7.2f} s   peak RSS {f['peak_rss_mb']:7.0f} MB")
    print(f"  filter + smoother      {ts:7.2f} s   peak RSS {s['peak_rss_mb']:7.0f} MB")
    print(f"  smoother / filter time {ts / tf:7.2f}     memory above the filter's {result['smoother_extra_rss_mb']:.0f} MB")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
