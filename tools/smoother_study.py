#!/usr/bin/env python3
"""The smoother against the filter on what the report's table does not cover: GNSS outages on a
straight road, and white GNSS errors (where position can be smoothed too).

    python tools/smoother_study.py [--runs 5] [--jobs 2]

(1) Outages: preset paper, highway, 30 min, a 60 s GNSS outage every 300 s (five per run); the
largest horizontal error inside each outage, filter and smoother, per run. (2) White GNSS
errors: preset paper with [gnss] correlated_fraction = 0, --runs runs x 5 modes, the RMS rows
and NEES of filter and smoother.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import insfusion
from insfusion.evaluation.commands import DEFAULT_MODES
from insfusion.evaluation.errors import nav_errors
from insfusion.evaluation.montecarlo import run_study
from insfusion.evaluation.table import nees_text, side_by_side

OUTAGE_EVERY_S, OUTAGE_S = 300.0, 60.0


def outage_config() -> insfusion.Config:
    c = insfusion.Config.preset("paper")
    return c.replace(gnss=dataclasses.replace(c.gnss, outage_every_s=OUTAGE_EVERY_S, outage_duration_s=OUTAGE_S))


def worst_in_outages(seed: int) -> tuple[list[float], list[float]]:
    config = outage_config()
    ds = insfusion.simulate(config, mode="highway", seed=seed, duration_s=1800.0)
    filtered, smoothed = insfusion.run(ds, config, smooth=True)
    t = filtered.trajectory.t_s - filtered.trajectory.t_s[0]
    which = np.floor(t / OUTAGE_EVERY_S).astype(int)
    inside = (t >= OUTAGE_EVERY_S) & (np.mod(t, OUTAGE_EVERY_S) < OUTAGE_S)
    out = []
    for sol in (filtered, smoothed):
        e = nav_errors(sol.trajectory, ds.truth).pos_ned_m
        h = np.hypot(e[:, 0], e[:, 1])
        whole = [k for k in sorted(set(which[inside])) if k * OUTAGE_EVERY_S + OUTAGE_S <= t[-1]]   # complete outages
        out.append([float(h[inside & (which == k)].max()) for k in whole])
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)

    print(f"(1) 60 s GNSS outages every {OUTAGE_EVERY_S:g} s, highway, 30 min, preset paper: largest horizontal "
          "error inside each outage, m")
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(worst_in_outages, range(1, args.runs + 1)))
    ratios = []
    for seed, (f, s) in zip(range(1, args.runs + 1), results):
        ratios.append(max(s) / max(f))
        print(f"  seed {seed}: filter {' '.join(f'{v:5.1f}' for v in f)} | smoothed {' '.join(f'{v:5.1f}' for v in s)}"
              f" | worst smoothed / worst filter {ratios[-1]:.2f}")
    print(f"  over the runs: worst filter {max(max(f) for f, _ in results):.1f} m, worst smoothed "
          f"{max(max(s) for _, s in results):.1f} m; ratio per run {min(ratios):.2f}-{max(ratios):.2f}")

    c = insfusion.Config.preset("paper")
    white = c.replace(gnss=dataclasses.replace(c.gnss, correlated_fraction=0.0))
    table = run_study(white, DEFAULT_MODES, args.runs, jobs=args.jobs, series=False, progress=False, smooth=True)
    print(f"\n(2) white GNSS errors (correlated_fraction = 0), {args.runs} runs x {len(DEFAULT_MODES)} modes, all epochs")
    print(side_by_side(table))
    print(nees_text(table["nees"]))
    print(nees_text(table["nees_smoothed"], "the smoother"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
