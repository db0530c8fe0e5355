#!/usr/bin/env python3
"""Robustness campaign: faults in the data against the same run without them, default settings.

    python tools/campaign.py [--seeds 3] [--jobs 2] [--no-day] [--json FILE]

Preset paper (its defaults: GNSS gates at 5 sigma, reset after 5 s of rejections), 30-min
highway drives (mostly straight at 20-30 m/s), one simulated dataset per seed; each fault is
applied to that dataset and the run compared with the clean run of the same seed:
- GNSS outliers: 5 % of the fixes moved 10-100 m (and 40-100 m) in a random horizontal direction;
- multipath-like biased segments: 5 m east for 20 s, every 300 s;
- a real jump: from t = 900 s every fix is 50 m north (the antenna moved, a new datum): the time
  until the solution is within 5 m of the clean run's track moved by 50 m, for good, and the resets in the summary;
- GNSS outages of 10, 30, 60 and 120 s: the horizontal error at the end of each, the filter's
  1-sigma there, whether the first fix after it was used, and an unaided INS over the same
  interval started from the truth with the raw sensors (what the filter's calibration buys);
- IMU dropouts (1 % of the samples, in bursts of 2-7) and duplicated IMU samples (0.1 %, the
  same record twice);
- with the day run (default): 24 hours at 100 Hz (8.64 million epochs) through the streaming
  navigator, resident memory sampled every hour, NaN checked, NEES over the last hour.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import insfusion
from insfusion.dataset import Trajectory, rows_of
from insfusion.evaluation.consistency import chi2_quantile, nees
from insfusion.evaluation.errors import ned_difference, nav_errors
from insfusion.initial_state import quat_from_euler
from insfusion.params import KIND_GNSS_POSITION, STATUS_GATED, STATUS_RESET, STATUS_USED
from insfusion.sim import faults

MODE, DURATION_S = "highway", 1800.0
OUTAGES_S = {10.0: 400.0, 30.0: 700.0, 60.0: 1000.0, 120.0: 1300.0}   # length: start time after the run's start
JUMP_AT_S, JUMP_M = 900.0, 50.0
FOLLOW_M = 5.0


def simulate(seed: int) -> insfusion.Dataset:
    return insfusion.simulate(insfusion.Config.preset("paper"), mode=MODE, seed=seed, duration_s=DURATION_S)


def horizontal_error(sol, truth) -> np.ndarray:
    e = nav_errors(sol.trajectory, truth).pos_ned_m
    return np.hypot(e[:, 0], e[:, 1])


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def position_records(sol) -> np.ndarray:
    inn = sol.innovations
    return inn[inn[:, 1] == KIND_GNSS_POSITION]


def gnss_counts(sol) -> dict:
    rec = position_records(sol)
    return {"gated": int(np.sum(rec[:, 2] == STATUS_GATED)), "resets": int(np.sum(rec[:, 2] == STATUS_RESET))}


def ins_only_error(ds, t0: float, t1: float) -> float:
    """Horizontal error of a free INS over [t0, t1] from the truth, raw sensors."""
    tr, imu = ds.truth, ds.imu
    k0 = int(np.searchsorted(tr.t_s, ds.imu.t_s[0] + t0))
    k1 = int(np.searchsorted(tr.t_s, ds.imu.t_s[0] + t1))
    i0 = int(np.searchsorted(imu.t_s, tr.t_s[k0]))
    i1 = int(np.searchsorted(imu.t_s, tr.t_s[k1]))
    part = rows_of(imu, np.arange(i0, i1 + 1))
    rows = insfusion.free_inertial(part, tr.lat_rad[k0], tr.lon_rad[k0], tr.height_m[k0], tr.vel_ned_m_s[k0],
                                   quat_from_euler(tr.euler_rad[k0]))
    d = ned_difference(rows[-1, 1], rows[-1, 2], rows[-1, 3], tr.lat_rad[k1], tr.lon_rad[k1], tr.height_m[k1])[0]
    return float(np.hypot(d[0], d[1]))


def one_seed(seed: int) -> dict:
    rng = np.random.default_rng(1000 + seed)
    ds = simulate(seed)
    t0 = ds.imu.t_s[0]
    out = {}
    clean = insfusion.run(ds)
    h_clean = horizontal_error(clean, ds.truth)
    out["clean"] = {"h_rms": rms(h_clean), "h_max": float(h_clean.max()), **gnss_counts(clean)}

    for name, lo in (("outliers_10_100", 10.0), ("outliers_40_100", 40.0)):
        sol = insfusion.run(faults.gnss_outliers(ds, rng, 0.05, lo, 100.0))
        h = horizontal_error(sol, ds.truth)
        out[name] = {"h_rms": rms(h), "h_max": float(h.max()), **gnss_counts(sol)}

    segments = np.concatenate([faults.gnss_fixes_between(ds, t, t + 20.0) for t in np.arange(300.0, DURATION_S, 300.0)])
    sol = insfusion.run(faults.gnss_moved(ds, segments, [0.0, 5.0, 0.0]))
    h = horizontal_error(sol, ds.truth)
    t = sol.trajectory.t_s - t0
    inside = (t >= 300.0) & (np.mod(t, 300.0) < 20.0)
    out["multipath"] = {"h_rms": rms(h), "h_max": float(h.max()), "h_rms_in_segments": rms(h[inside]),
                        "h_rms_in_segments_clean": rms(h_clean[inside]), **gnss_counts(sol)}

    after = faults.gnss_fixes_between(ds, JUMP_AT_S, math.inf)
    sol = insfusion.run(faults.gnss_moved(ds, after, [JUMP_M, 0.0, 0.0]))
    # against the clean run moved by the jump: the GNSS's own slow error is in both
    e = nav_errors(sol.trajectory, ds.truth).pos_ned_m - nav_errors(clean.trajectory, ds.truth).pos_ned_m
    t = sol.trajectory.t_s - t0
    off = np.hypot(e[:, 0] - np.where(t >= JUMP_AT_S, JUMP_M, 0.0), e[:, 1])
    far = np.flatnonzero((t >= JUMP_AT_S) & (off > FOLLOW_M))
    out["jump"] = {"follow_s": float(t[far[-1] + 1] - JUMP_AT_S) if far.size else 0.0, **gnss_counts(sol)}

    ends = {}
    for length, start in OUTAGES_S.items():
        sol = insfusion.run(faults.gnss_outage(ds, start, start + length))
        t = sol.trajectory.t_s - t0
        k = int(np.searchsorted(t, start + length)) - 1
        h = horizontal_error(sol, ds.truth)
        sigma = float(np.hypot(sol.std_ned_m[k, 0], sol.std_ned_m[k, 1]))
        rec = position_records(sol)
        first = rec[rec[:, 0] - t0 >= start + length - 1e-6][0]
        ends[f"{length:g}"] = {"h_end": float(h[k]), "sigma_end": sigma, "first_fix_used": bool(first[2] == STATUS_USED),
                               "ins_only": ins_only_error(ds, start, start + length)}
    out["outages"] = ends

    for name, faulty in (("imu_dropouts", faults.imu_dropouts(ds, rng, 0.01)),
                         ("imu_duplicates", faults.imu_repeats(ds, rng, 0.001))):
        sol = insfusion.run(faulty)
        h = horizontal_error(sol, ds.truth)
        out[name] = {"h_rms": rms(h), "h_max": float(h.max()),
                     "notes": [n for n in sol.notes if n.startswith("imu")]}
    return out


DAY_S, HOUR_S = 86400.0, 3600.0


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def day_run(seed: int = 1) -> dict:
    """24 h at 100 Hz through the streaming navigator, one Python call per sample (README
    "Streaming"), white GNSS errors (the streaming navigator takes each fix's 1-sigma as white).
    The data are simulated before the loop, so the resident memory sampled during it is the
    navigator's and the loop's on top of a constant."""
    c = insfusion.Config.preset("paper")
    config = c.replace(gnss=dataclasses.replace(c.gnss, correlated_fraction=0.0))
    ds = insfusion.simulate(config, mode="urban", seed=seed, duration_s=DAY_S)
    imu, g, mag, tr, init = ds.imu, ds.gnss, ds.mag, ds.truth, ds.initial
    nav = insfusion.Navigator(config, t0_s=float(imu.t_s[0]), lat_rad=init.lat_rad, lon_rad=init.lon_rad,
                              height_m=init.height_m, euler_rad=init.euler_rad, vel_ned_m_s=init.vel_ned_m_s,
                              start_time_utc=ds.start_time_utc, std_position_m=init.std_position_m,
                              std_velocity_m_s=init.std_velocity_m_s, std_roll_pitch_rad=init.std_roll_pitch_rad,
                              std_yaw_rad=init.std_yaw_rad)
    std = np.column_stack([g.std_ned_m]) if np.all(np.isfinite(g.std_ned_m)) else None
    t, gyro, accel = imu.t_s.tolist(), imu.gyro_rad_s, imu.accel_m_s2
    tg, tm = g.t_s.tolist(), mag.t_s.tolist()
    ig = im = 0
    rss, nan_seen, samples = [], False, []
    last_hour_from = t[0] + DAY_S - HOUR_S
    k_truth = np.searchsorted(tr.t_s, imu.t_s)
    t_wall = time.time()
    next_rss = t[0]
    for k in range(1, len(t)):
        tk = t[k]
        while ig < len(tg) and tg[ig] <= tk:
            nav.push_gnss(tg[ig], g.lat_rad[ig], g.lon_rad[ig], g.height_m[ig], g.vel_ned_m_s[ig],
                          None if std is None else std[ig], None)
            ig += 1
        while im < len(tm) and tm[im] <= tk:
            nav.push_mag(tm[im], mag.field_b_T[im])
            im += 1
        nav.push_imu(tk, gyro[k], accel[k])
        if tk >= next_rss:
            rss.append((tk - t[0], rss_mb()))
            next_rss += HOUR_S
            state = np.array([nav.lat_rad, nav.lon_rad, nav.height_m, *nav.vel_n_m_s, *nav.euler_rad])
            nan_seen |= not np.all(np.isfinite(state)) or not np.all(np.isfinite(nav.covariance))
        if tk >= last_hour_from and k % 100 == 0:
            samples.append((k, nav.lat_rad, nav.lon_rad, nav.height_m, *nav.vel_n_m_s, *nav.euler_rad,
                            nav.covariance[:9, :9].copy()))
    rss.append((t[-1] - t[0], rss_mb()))
    wall = time.time() - t_wall
    rows = np.array([s[:10] for s in samples])
    P = np.array([s[10] for s in samples])
    kt = k_truth[rows[:, 0].astype(int)]
    est = Trajectory(t_s=tr.t_s[kt], lat_rad=rows[:, 1], lon_rad=rows[:, 2], height_m=rows[:, 3],
                               vel_ned_m_s=rows[:, 4:7], euler_rad=rows[:, 7:10])
    err = nav_errors(est, tr)
    blocks = np.stack([P[:, 0:3, 0:3], P[:, 3:6, 3:6], P[:, 6:9, 6:9]], axis=1)
    q = nees(err, blocks)
    q95 = chi2_quantile(0.95, 3)
    after_first_hour = [m for (ts, m) in rss if ts >= HOUR_S]
    return {"epochs": len(t), "wall_s": wall, "rss_mb": rss, "rss_growth_after_first_hour_mb":
            max(after_first_hour) - after_first_hour[0], "nan": bool(nan_seen),
            "nees_last_hour": {name: float(np.mean(v)) for name, v in q.items()},
            "nees_above_95_percent_last_hour": {name: float(np.mean(v > q95)) for name, v in q.items()}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-day", action="store_true", help="skip the 24-hour streaming run")
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args(argv)
    t_start = time.time()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        runs = list(pool.map(one_seed, range(1, args.seeds + 1)))
    print(table(runs))
    result = {"seeds": runs}
    if not args.no_day:
        with ProcessPoolExecutor(max_workers=1) as pool:   # a process of its own: its memory is the run's
            day = pool.submit(day_run).result()
        result["day"] = day
        print(day_text(day))
    print(f"({time.time() - t_start:.0f} s)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)
    return 0


def day_text(day: dict) -> str:
    rss = ", ".join(f"{m:.0f}" for _, m in day["rss_mb"])
    n = day["nees_last_hour"]
    return (f"\n24 hours at 100 Hz ({day['epochs']:,} epochs) through the streaming navigator in {day['wall_s']:.0f} s: "
            f"resident memory every hour {rss} MB (growth after the first hour {day['rss_growth_after_first_hour_mb']:.1f} "
            f"MB); NaN: {'yes' if day['nan'] else 'none'}; NEES over the last hour (3 dof, 1 s samples): position "
            f"{n['position']:.2f}, velocity {n['velocity']:.2f}, attitude {n['attitude']:.2f} (3 expected); samples above "
            f"the chi-square 95 % point: " + ", ".join(f"{v:.1%}" for v in day['nees_above_95_percent_last_hour'].values())
            + " (5 % expected)")


CASES = {"clean": "clean", "outliers_10_100": "5 % outliers of 10-100 m", "outliers_40_100": "5 % outliers of 40-100 m",
         "multipath": "5 m bias for 20 s every 300 s", "imu_dropouts": "IMU: 1 % of samples dropped (bursts of 2-7)",
         "imu_duplicates": "IMU: 0.1 % of samples written twice"}


def table(runs: list[dict]) -> str:
    """The campaign's tables in Markdown: RMS averaged over the seeds, worst over them."""
    def mean(case, key):
        return float(np.mean([r[case][key] for r in runs]))

    clean = mean("clean", "h_rms")
    lines = [f"{MODE}, {DURATION_S / 60:g} min, preset paper, {len(runs)} seeds; horizontal error",
             "", "| case | RMS (m) | vs clean | worst (m) | GNSS fixes rejected / resets (per run) |", "|---|---|---|---|---|"]
    for case, what in CASES.items():
        worst = max(r[case]["h_max"] for r in runs)
        counts = (f"{mean(case, 'gated'):.0f} / {mean(case, 'resets'):.1f}" if "gated" in runs[0][case] else "")
        lines.append(f"| {what} | {mean(case, 'h_rms'):.2f} | {mean(case, 'h_rms') / clean:.2f}x | {worst:.1f} | {counts} |")
    mp_in, mp_clean = mean("multipath", "h_rms_in_segments"), mean("multipath", "h_rms_in_segments_clean")
    follow = ", ".join(f"{r['jump']['follow_s']:.0f}" for r in runs)
    resets = ", ".join(str(r["jump"]["resets"]) for r in runs)
    lines += ["", f"Inside the biased segments: {mp_in:.2f} m RMS against {mp_clean:.2f} m clean.",
              f"A real {JUMP_M:g} m jump at t = {JUMP_AT_S:g} s: the solution is within {FOLLOW_M:g} m of the clean run moved "
              f"for good after {follow} s; resets in the summary: {resets}.",
              "", "| GNSS outage | error at its end (m) | filter 1-sigma (m) | error / 1-sigma (worst) | first fix after "
              "it used | unaided INS from the truth, raw sensors (m) |", "|---|---|---|---|---|---|"]
    for length in OUTAGES_S:
        ends = [r["outages"][f"{length:g}"] for r in runs]
        ratio = max(e["h_end"] / e["sigma_end"] for e in ends)
        used = sum(e["first_fix_used"] for e in ends)
        lines.append(f"| {length:g} s | {np.mean([e['h_end'] for e in ends]):.2f} | "
                     f"{np.mean([e['sigma_end'] for e in ends]):.2f} | {ratio:.2f} | {used} of {len(ends)} | "
                     f"{np.mean([e['ins_only'] for e in ends]):.1f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
