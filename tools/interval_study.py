#!/usr/bin/env python3
"""What the covariance interval (docs/algorithm.md §8c) costs in accuracy and consistency: the
report's Monte Carlo study (Table 1 rows and NEES) with the covariance propagated at every IMU
step and once per interval, every filter on the same simulated runs.

    python tools/interval_study.py [--preset paper] [--runs 10] [--jobs 2] [--intervals 0.05 0.1 0.2]

Prints one line per filter: its Table 1 rows, its NEES (position, velocity, attitude) and the
change of each row against the per-step filter.
"""
from __future__ import annotations

import argparse
import dataclasses

from insfusion import Config
from insfusion.evaluation.montecarlo import run_study

MODES = ["urban", "highway", "winding", "hilly", "figure8"]


def with_interval(config: Config, interval_s: float) -> Config:
    return config.replace(filter=dataclasses.replace(config.filter, covariance_interval_s=interval_s))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--duration", type=float, default=None, help="seconds per run (default: the preset's)")
    ap.add_argument("--intervals", type=float, nargs="+", default=[0.05, 0.1, 0.2])
    a = ap.parse_args()
    base = with_interval(Config.preset(a.preset), 0.0)
    compare = {f"interval {t:g} s": with_interval(base, t) for t in a.intervals}
    table = run_study(base, MODES, a.runs, duration_s=a.duration, jobs=a.jobs, series=False, progress=False,
                      compare=compare)
    rows = {"every step": {"rms": table["insfusion"], "nees": table["nees"]}, **table["compare"]}
    reference = table["insfusion"]
    print(f"preset {a.preset}, {len(MODES)} modes x {a.runs} runs, {table['elapsed_s']:.0f} s")
    for name, r in rows.items():
        nees = "  ".join(f"{b} {r['nees'][b]['mean']:.2f}" for b in ("position", "velocity", "attitude"))
        cells = "  ".join(f"{k} {v:.4g} ({100 * (v / reference[k] - 1):+.1f} %)"
                          for k, v in r["rms"].items() if v is not None and reference.get(k))
        print(f"{name:>18}: {cells}\n{'':>18}  NEES {nees}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
