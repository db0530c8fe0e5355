#!/usr/bin/env python3
"""Scale factors against KF-GINS: does the filter with its gyro and accelerometer scale-factor
states ([filter] scale_factor_states) reach KF-GINS's 21-state accuracy on MEMS data with
scale-factor errors, read from KF-GINS files?

    python tools/scale_factor_study.py [--runs 3] [--hours 1] [--jobs 1] [--kfgins PATH] [--json FILE]

Data (per run, seed 1 + run): our simulator (insfusion.sim) on a drive of its own (drive_segments:
a 30 s standstill, then TURNS_PER_H turns of 45-180 deg at 1.5-4 m/s^2 lateral and
SPEED_CHANGES_PER_H speed changes between 5 and 20 m/s at 0.8-2.5 m/s^2, in random order,
separated by cruises that fill the hour), IMU at 200 Hz with 10 deg/h gyro and 50 mGal
accelerometer bias instability (Gauss-Markov, 1 h, stationary start: that is also the turn-on
bias), 0.1 deg/sqrt(h) ARW, 0.1 m/s/sqrt(h) VRW, and per axis a constant scale-factor error of
400-1900 ppm (uniform magnitude, random sign); GNSS position only (KF-GINS fuses no GNSS
velocity) at 1 Hz, white, 0.02 m horizontal / 0.03 m vertical RMS, antenna lever arm LEVER_ARM_M.
The scale factors are applied exactly: y = (1 + s) (true output) + the simulator's other errors,
the true output taken from the same route simulated error-free.

Files: write_kfgins(..., sensors=[imu] of the data) -> IMU.txt, GNSS.txt, truth.nav, kf-gins.yaml
(imunoise and initial std, gsstd = asstd = initsgstd = initsastd = SCALE_SIGMA_PPM, the RMS of the
drawn scale errors), and GNSS_outage.txt: the same fixes without 60 s outages every 300 s from
300 s on (as KF-GINS studies cut them). Read back by insfusion.io.load(kf-gins.yaml) and
read_kfgins(config=kf-gins.yaml, gnss=GNSS_outage.txt).

Filters: the configuration `insfusion run kf-gins.yaml` takes (preset paper with the YAML's
imunoise as [imu]: KF-GINS's corrtime is the bias and, by default, the scale-factor correlation
time, scale_time_s 3600 s) with the magnetometer blocks off (the files have no magnetometer): 15
error states, and scale_factor_states = true (21 states, as KF-GINS's); each also with the GNSS
gate off (gnss_gate_sigma = 0: KF-GINS gates nothing). Every filter runs on the full GNSS file and
on the outage file. Covariance interval: the preset's (0.1 s) unless --covariance-interval.

Metrics (after the first --skip seconds, 300 s by default, on the run without outages):
heading RMS |wrapped dyaw|; roll/pitch RMS sqrt((droll^2 + dpitch^2) / 2) (per angle, the
README's Table 1); velocity RMS of the 3-D norm |dv| (Table 1's) and, as a second row, per axis
sqrt((dvN^2 + dvE^2 + dvD^2) / 3); the issue does not say which its 0.0076 m/s is, both are
compared with it. Outages: the horizontal error's RMS over every IMU epoch inside the outages
(the row compared with KF-GINS's 1.12 m), the RMS over the outages of the horizontal error at
each outage's last epoch before the fixes return (the drift), and the mean of that error squared
over the filter's horizontal variance there (1 for an honest filter). Mean over the runs, median
in brackets. Scale factors: the estimate and its 1-sigma at the end of the run without outages
against the simulated ones, and the time-mean of (error / sigma)^2 after the skip (1 for an
honest sigma).

KF-GINS itself (--kfgins PATH, its executable): run on the same files, the full GNSS file and the
outage file, with the configuration write_kfgins wrote; its navigation result and state 1-sigma
give the same rows, in a column of their own that the table then compares with. Without it the
table compares with the figures the issue quoted for KF-GINS (KFGINS_21).

Smoke mode (what tests/tools/test_scale_factor_study.py runs):
    python tools/scale_factor_study.py --runs 1 --hours 0.1 --skip 60 --outage-every 120
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from types import SimpleNamespace

import numpy as np

import insfusion
from insfusion import Config
from insfusion.evaluation.errors import nav_errors
from insfusion.io import load
from insfusion.io._common import utc_to_gps
from insfusion.io.kfgins import (read_kfgins, read_nav_trajectory, read_state_std, write_gnss_file,
                                 write_kfgins)
from insfusion.params import KIND_GNSS_POSITION, STATUS_RESET, STATUS_USED
from insfusion.sim.route import accelerate, compile_route, cruise, stop, turn

# the target (issue): KF-GINS 21 states, and KF-GINS with its scale-factor states pinned (which is
# what insfusion's 15 states gave on the data)
# (the issue does not say whether its velocity figure is the 3-D norm or per axis: both rows are
# compared with it)
KFGINS_21 = {"heading_deg": 0.044, "roll_pitch_deg": 0.0060, "velocity_3d_m_s": 0.0076,
             "velocity_axis_m_s": 0.0076, "outage_rms_m": 1.12}
KFGINS_PINNED = {"heading_deg": 0.147, "roll_pitch_deg": 0.0084, "velocity_3d_m_s": 0.0099,
                 "velocity_axis_m_s": 0.0099, "outage_rms_m": 1.48}
TOLERANCE = 0.15
ROWS = {"heading_deg": "heading RMS, deg", "roll_pitch_deg": "roll/pitch RMS, deg",
        "velocity_3d_m_s": "velocity RMS, 3-D, m/s", "velocity_axis_m_s": "velocity RMS, per axis, m/s",
        "outage_rms_m": "horizontal RMS over the 60 s outages, m",
        "outage_end_m": "horizontal error at the outages' end (RMS), m",
        "outage_end_nees": "mean (error / 1-sigma)^2 at the outages' end, horizontal"}

RATE_HZ = 200.0
TURNS_PER_H, SPEED_CHANGES_PER_H = 79, 44
SCALE_RANGE_PPM = (400.0, 1900.0)
# the RMS of |s| uniform on SCALE_RANGE_PPM: the filter's (and KF-GINS's) 1-sigma for the scale errors
SCALE_SIGMA_PPM = math.sqrt((SCALE_RANGE_PPM[1] ** 3 - SCALE_RANGE_PPM[0] ** 3)
                            / (3.0 * (SCALE_RANGE_PPM[1] - SCALE_RANGE_PPM[0])))
LEVER_ARM_M = (0.3, -0.2, -0.9)
STANDSTILL_S = 30.0
# name: (scale_factor_states, GNSS gate off)
FILTERS = {"15": (False, False), "15_nogate": (False, True), "sf": (True, False), "sf_nogate": (True, True)}
FILTER_LABELS = {"15": "insfusion 15 states", "15_nogate": "15 states, no GNSS gate",
                 "sf": "insfusion + scale factors", "sf_nogate": "scale factors, no GNSS gate"}
INITIAL_STD = {"std_position_m": 0.1, "std_velocity_m_s": 0.05, "std_roll_pitch_deg": 0.1, "std_yaw_deg": 1.0}


def sim_config(scale_ppm: float = 0.0) -> Config:
    """The [imu] of the data (scale_ppm: the 1-sigma the files and the filter are told; the
    simulator itself draws no scale factor, the study applies its own), cm-level GNSS."""
    c = Config.preset("paper")
    imu = dataclasses.replace(
        c.imu, rate_hz=RATE_HZ,
        gyro_white_deg_s=0.1 / 60.0 * math.sqrt(RATE_HZ), accel_white_m_s2=0.1 / 60.0 * math.sqrt(RATE_HZ),
        gyro_bias_deg_s=0.0, gyro_markov_sigma_deg_s=10.0 / 3600.0, gyro_markov_time_s=3600.0,
        accel_bias_m_s2=0.0, accel_markov_sigma_m_s2=50e-5, accel_markov_time_s=3600.0,
        gyro_scale_ppm=scale_ppm, accel_scale_ppm=scale_ppm, scale_time_s=3600.0)
    gnss = dataclasses.replace(c.gnss, rate_hz=1.0, horizontal_rms_m=0.02, vertical_rms_m=0.03,
                               correlated_fraction=0.0, output_velocity=False, lever_arm_m=LEVER_ARM_M)
    mag = dataclasses.replace(c.mag, rate_hz=1.0)      # not written to the KF-GINS files
    flt = dataclasses.replace(c.filter, **INITIAL_STD)  # the initial state's perturbation and 1-sigma
    sim = dataclasses.replace(c.sim, initial_standstill_s=STANDSTILL_S)
    return dataclasses.replace(c.replace(imu=imu, gnss=gnss, mag=mag, filter=flt, sim=sim), name="scale_factor_study")


def drive_segments(rng: np.random.Generator, duration_s: float, grid_hz: float = RATE_HZ) -> tuple[list, dict]:
    """A drive of duration_s: standstill, then turns and speed changes (TURNS_PER_H,
    SPEED_CHANGES_PER_H per hour, at least one each) in random order with cruises between them
    that fill the time. Returns the segments and their counts."""
    hours = duration_s / 3600.0
    n_turn = max(1, round(TURNS_PER_H * hours))
    n_speed = max(1, round(SPEED_CHANGES_PER_H * hours))
    kinds = np.array(["turn"] * n_turn + ["speed"] * n_speed)
    rng.shuffle(kinds)
    v = rng.uniform(8.0, 14.0)
    head = [stop(STANDSTILL_S), accelerate(v, 1.5)]
    events = []
    for kind in kinds:
        if kind == "speed":
            v_new = v
            while abs(v_new - v) < 3.0:
                v_new = rng.uniform(5.0, 20.0)
            events.append(accelerate(v_new, rng.uniform(0.8, 2.5)))
            v = v_new
        else:
            radius = max(12.0, v * v / rng.uniform(1.5, 4.0))
            events.append(turn((1.0 if rng.random() < 0.5 else -1.0) * rng.uniform(45.0, 180.0), radius_m=radius))
    busy = compile_route(head + events, 0.0, grid_hz).end_time_s
    spare = duration_s - busy - 2.0 * (len(events) + 1)
    if spare <= 0:
        raise ValueError(f"{duration_s:g} s is too short for {len(events)} manoeuvres ({busy:.0f} s of them)")
    cruises = 2.0 + spare * rng.dirichlet(np.ones(len(events) + 1))
    segments = head + [cruise(float(cruises[0]))]
    for ev, c in zip(events, cruises[1:]):
        segments += [ev, cruise(float(c))]
    return segments, {"turns": n_turn, "speed_changes": n_speed}


def draw_scale_factors(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Gyro and accelerometer scale-factor errors (3,) each: |s| uniform on SCALE_RANGE_PPM, random sign."""
    def one():
        return rng.choice([-1.0, 1.0], 3) * rng.uniform(*SCALE_RANGE_PPM, 3) * 1e-6
    return one(), one()


def make_dataset(seed: int, duration_s: float):
    """The simulated dataset with the study's scale factors applied, the true scale factors and the
    drive's counts."""
    rng = np.random.default_rng([seed, 20260601])
    segments, counts = drive_segments(rng, duration_s)
    s_gyro, s_accel = draw_scale_factors(rng)
    config = sim_config()
    ds = insfusion.simulate(config, seed=seed, duration_s=duration_s, route=segments)
    exact = insfusion.simulate(config.replace(sim=dataclasses.replace(config.sim, error_free=True)),
                               seed=seed, duration_s=duration_s, route=segments).imu
    imu = dataclasses.replace(ds.imu, gyro_rad_s=ds.imu.gyro_rad_s + s_gyro * exact.gyro_rad_s,
                              accel_m_s2=ds.imu.accel_m_s2 + s_accel * exact.accel_m_s2)
    peak = {"yaw_rate_deg_s": float(np.degrees(np.max(np.abs(exact.gyro_rad_s[:, 2])))),
            "accel_xy_m_s2": float(np.max(np.hypot(exact.accel_m_s2[:, 0], exact.accel_m_s2[:, 1])))}
    return dataclasses.replace(ds, imu=imu), {"gyro": s_gyro, "accel": s_accel}, {**counts, **peak}


def outage_windows(duration_s: float, every_s: float, length_s: float, first_s: float) -> list[tuple[float, float]]:
    """[t0, t0 + length) for t0 = k every_s >= first_s, ending before the data end."""
    k0 = max(1, math.ceil(first_s / every_s - 1e-9))
    return [(k * every_s, k * every_s + length_s) for k in range(k0, int(duration_s // every_s) + 1)
            if k * every_s + length_s < duration_s - 1.0]


def write_files(ds, folder: Path, windows) -> tuple[Path, Path]:
    """The KF-GINS files of ds (write_kfgins with the data's [imu]) and GNSS_outage.txt without
    the fixes of the outage windows. Returns (kf-gins.yaml, GNSS_outage.txt)."""
    out = write_kfgins(ds, folder, sensors=sim_config(SCALE_SIGMA_PPM))
    g = ds.gnss
    t = g.t_s
    keep = np.ones(t.size, bool)
    for a, b in windows:
        keep &= ~((t >= a) & (t < b))
    cut = dataclasses.replace(g, **{f.name: getattr(g, f.name)[keep] for f in dataclasses.fields(g)
                                    if isinstance(getattr(g, f.name), np.ndarray)})
    sow0 = utc_to_gps(ds.start_time_utc)[1]
    outage = write_gnss_file(folder / "GNSS_outage.txt", sow0 + cut.t_s, cut)
    return out["config"], outage


def run_configs(ds_read, covariance_interval_s: float | None) -> dict[str, Config]:
    """What `insfusion run kf-gins.yaml` takes (preset paper + the YAML's [imu]), the magnetometer
    blocks off; 15 states and with the scale-factor states, each also with the GNSS gate off (as
    KF-GINS, which gates nothing)."""
    base = Config.from_dict(ds_read.sensor_settings, source="paper+kf-gins.yaml", base=Config.preset("paper"))
    flt = dataclasses.replace(base.filter, use_mag=False, mag_bias_states=False, field_error_states=False)
    if covariance_interval_s is not None:
        flt = dataclasses.replace(flt, covariance_interval_s=covariance_interval_s)
    out = {}
    for name, (scale, gate_off) in FILTERS.items():
        f = dataclasses.replace(flt, scale_factor_states=scale)
        if gate_off:
            f = dataclasses.replace(f, gnss_gate_sigma=0.0, gnss_gate_probability=0.0)
        out[name] = base.replace(filter=f)
    return out


def accuracy(sol, truth, skip_s: float) -> dict[str, float]:
    err = nav_errors(sol.trajectory, truth)
    k = err.t_s >= err.t_s[0] + skip_s
    de = np.degrees(err.euler_rad[k])
    dv = err.vel_ned_m_s[k]
    return {"heading_deg": float(np.sqrt(np.mean(de[:, 2] ** 2))),
            "roll_pitch_deg": float(np.sqrt(np.mean((de[:, 0] ** 2 + de[:, 1] ** 2) / 2.0))),
            "velocity_axis_m_s": float(np.sqrt(np.mean(dv ** 2))),
            "velocity_3d_m_s": float(np.sqrt(np.mean(np.sum(dv ** 2, axis=1))))}


def outage_drift(sol, truth, windows) -> dict:
    """Horizontal error inside the outages: RMS over all their epochs, RMS of the error at each
    outage's last epoch before the fixes return, and that end error per outage."""
    err = nav_errors(sol.trajectory, truth)
    h = np.hypot(err.pos_ned_m[:, 0], err.pos_ned_m[:, 1])
    sigma = np.hypot(sol.std_ned_m[:, 0], sol.std_ned_m[:, 1])
    inside, ends, end_sigma = [], [], []
    for a, b in windows:
        k = np.flatnonzero((err.t_s > a) & (err.t_s < b))
        inside.append(h[k])
        ends.append(float(h[k[-1]]))
        end_sigma.append(float(sigma[k[-1]]))
    pooled = np.concatenate(inside)
    return {"outage_rms_m": float(np.sqrt(np.mean(pooled ** 2))),
            "outage_end_m": float(np.sqrt(np.mean(np.square(ends)))),
            "outage_end_nees": float(np.mean((np.array(ends) / np.array(end_sigma)) ** 2)),
            "ends_m": ends, "end_sigma_m": end_sigma}


def gnss_counts(sol) -> dict[str, int]:
    inn = sol.innovations
    pos = inn[:, 1] == KIND_GNSS_POSITION
    return {"used": int(np.sum(pos & (inn[:, 2] == STATUS_USED))),
            "reset": int(np.sum(pos & (inn[:, 2] == STATUS_RESET))),
            "rejected": int(np.sum(pos & (inn[:, 2] != STATUS_USED) & (inn[:, 2] != STATUS_RESET)))}


def scale_recovery(sol, true_scale: dict, skip_s: float) -> dict:
    """Per sensor (gyro, accel): true, final estimate and 1-sigma (ppm), final error / sigma, and the
    time-mean of (error / sigma)^2 after skip_s, per axis."""
    t = sol.trajectory.t_s
    k = t >= t[0] + skip_s
    out = {}
    for name in ("gyro", "accel"):
        est, std = sol.block_estimates[f"{name}_scale"], sol.block_std[f"{name}_scale"]
        e = est - true_scale[name]
        out[name] = {"true_ppm": (true_scale[name] * 1e6).tolist(), "estimate_ppm": (est[-1] * 1e6).tolist(),
                     "sigma_ppm": (std[-1] * 1e6).tolist(), "error_over_sigma": (e[-1] / std[-1]).tolist(),
                     "mean_sq_error_over_sigma": np.mean((e[k] / std[k]) ** 2, axis=0).tolist()}
    return out


def run_kfgins(kfgins: str, yaml_path: Path, gnss_path: Path, folder: Path, t0_sow: float) -> SimpleNamespace:
    """KF-GINS on the study's files with gnss_path as its GNSS file, its outputs into folder: its
    navigation result and position 1-sigma as `trajectory` and `std_ned_m`, what accuracy() and
    outage_drift() read of a solution."""
    folder.mkdir(parents=True, exist_ok=True)
    text = re.sub(r"^gnsspath: .*$", f'gnsspath: "{gnss_path.resolve()}"', yaml_path.read_text(), flags=re.M)
    config = folder / "kf-gins.yaml"
    config.write_text(re.sub(r"^outputpath: .*$", f'outputpath: "{folder.resolve()}"', text, flags=re.M))
    done = subprocess.run([kfgins, str(config)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"KF-GINS failed (exit {done.returncode}) on {config}: {done.stderr[-1000:]}")
    trajectory = read_nav_trajectory(folder / "KF_GINS_Navresult.nav", t0_sow)[0]
    std = read_state_std(folder / "KF_GINS_STD.txt")
    if std["sow"].size != trajectory.t_s.size:
        raise RuntimeError(f"{folder}: {std['sow'].size} rows of state 1-sigma for {trajectory.t_s.size} epochs")
    return SimpleNamespace(trajectory=trajectory, std_ned_m=std["std_position_ned_m"])


def one_run(task) -> dict:
    seed, duration_s, skip_s, outage, interval, keep, kfgins = task
    t0 = time.perf_counter()
    ds, true_scale, drive = make_dataset(seed, duration_s)
    windows = outage_windows(duration_s, outage[0], outage[1], max(skip_s, outage[0]))
    result = {"seed": seed, "drive": drive, "outages": len(windows), "filters": {}}
    with tempfile.TemporaryDirectory(prefix="sf_study_") as tmp:
        folder = Path(keep) / f"seed{seed}" if keep else Path(tmp)
        yaml_path, outage_path = write_files(ds, folder, windows)
        full = load(yaml_path)
        cut = read_kfgins(config=yaml_path, gnss=outage_path)
        if kfgins:
            t0_sow = utc_to_gps(ds.start_time_utc)[1]
            theirs = run_kfgins(kfgins, yaml_path, yaml_path.parent / "GNSS.txt", folder / "kfgins", t0_sow)
            theirs_cut = run_kfgins(kfgins, yaml_path, outage_path, folder / "kfgins_outage", t0_sow)
            result["kfgins"] = {**accuracy(theirs, full.truth, skip_s), **outage_drift(theirs_cut, full.truth, windows)}
    configs = run_configs(full, interval)
    for name, config in configs.items():
        sol = insfusion.run(full, config)
        sol_cut = insfusion.run(cut, config)
        row = {**accuracy(sol, full.truth, skip_s), **outage_drift(sol_cut, full.truth, windows),
               "gnss": gnss_counts(sol), "gnss_outage_run": gnss_counts(sol_cut)}
        if FILTERS[name][0]:
            row["scale"] = scale_recovery(sol, true_scale, skip_s)
            row["scale_outage_run"] = scale_recovery(sol_cut, true_scale, skip_s)
        result["filters"][name] = row
    result["wall_s"] = time.perf_counter() - t0
    return result


def study(runs: int = 3, hours: float = 1.0, skip_s: float = 300.0, outage_every_s: float = 300.0,
          outage_s: float = 60.0, jobs: int = 1, covariance_interval_s: float | None = None,
          keep: str | None = None, first_seed: int = 1, kfgins: str | None = None) -> list[dict]:
    """One result per run (seeds first_seed, first_seed + 1, ...); with kfgins (its executable),
    KF-GINS's rows too."""
    tasks = [(first_seed + r, 3600.0 * hours, skip_s, (outage_every_s, outage_s), covariance_interval_s, keep,
              kfgins) for r in range(runs)]
    if jobs > 1 and runs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            return list(pool.map(one_run, tasks))
    return [one_run(t) for t in tasks]


def summary(results: list[dict]) -> dict:
    """{filter: {row: (mean, median)}} over the runs; "kfgins" too when KF-GINS ran on every run."""
    def rows(of) -> dict:
        return {row: (float(np.mean([of(r)[row] for r in results])), float(np.median([of(r)[row] for r in results])))
                for row in ROWS}

    out = {name: rows(lambda r, name=name: r["filters"][name]) for name in FILTERS}
    if all("kfgins" in r for r in results):
        out["kfgins"] = rows(lambda r: r["kfgins"])
    return out


def table(results: list[dict]) -> str:
    """The markdown table: mean over the runs (median), the scale-factor filter (as insfusion run
    takes it) against KF-GINS's 21 states, and the gain of the scale states over the 15 without
    the gate beside KF-GINS's own (its scale states pinned -> free)."""
    s = summary(results)
    measured = "kfgins" in s       # KF-GINS run on these files: the ratios are to it, else to the figures
    names = list(FILTERS) + (["kfgins"] if measured else [])
    lines = ["| metric | KF-GINS 21-state (the issue's figures) | KF-GINS pinned (issue's insfusion 15) | "
             + " | ".join(FILTER_LABELS[n] if n in FILTERS else "KF-GINS 21 states, run on these files" for n in names)
             + " | ratio to KF-GINS | within 15 %? | gain 15 no gate -> scale (KF-GINS pinned -> 21) |",
             "|---|---|---|" + "---|" * len(names) + "---|---|---|"]
    for row, label in ROWS.items():
        cells = [f"{s[n][row][0]:.3g} ({s[n][row][1]:.3g})" for n in names]
        msf = s["sf"][row][0]
        ref = s["kfgins"][row][0] if measured and row != "outage_end_nees" else KFGINS_21.get(row)
        ratio = f"{msf / ref:.2f}" if ref else "-"
        within = ("yes" if abs(msf / ref - 1.0) <= TOLERANCE else ("better" if msf < ref else "no")) if ref else "-"
        ref_gain = f" ({KFGINS_PINNED[row] / KFGINS_21[row]:.2f})" if row in KFGINS_21 else ""
        gain = f"{s['15_nogate'][row][0] / msf:.2f}{ref_gain}" if row != "outage_end_nees" else "-"
        lines.append(f"| {label} | {KFGINS_21.get(row, '-')} | {KFGINS_PINNED.get(row, '-')} | " + " | ".join(cells)
                     + f" | {ratio} | {within} | {gain} |")
    return "\n".join(lines)


def scale_report(results: list[dict], key: str = "scale") -> str:
    lines = [f"| seed | sensor | simulated ppm (x, y, z) | estimated ppm | 1-sigma ppm | error / sigma | "
             "mean (error / sigma)^2 |", "|---|---|---|---|---|---|---|"]
    z_all = {"gyro": [], "accel": []}
    for r in results:
        for sensor in ("gyro", "accel"):
            d = r["filters"]["sf"][key][sensor]

            def f(v, fmt="{:.0f}"):
                return ", ".join(fmt.format(x) for x in v)
            lines.append(f"| {r['seed']} | {sensor} | {f(d['true_ppm'])} | {f(d['estimate_ppm'])} | "
                         f"{f(d['sigma_ppm'])} | {f(d['error_over_sigma'], '{:+.2f}')} | "
                         f"{f(d['mean_sq_error_over_sigma'], '{:.2f}')} |")
            z_all[sensor].append(d["error_over_sigma"])
    for sensor, z in z_all.items():
        z = np.array(z)
        lines.append(f"{sensor}: RMS of the final error / sigma over runs, per axis x, y, z: "
                     + ", ".join(f"{v:.2f}" for v in np.sqrt(np.mean(z ** 2, axis=0))))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--hours", type=float, default=1.0, help="length of each simulated drive (0.1 for a smoke run)")
    ap.add_argument("--skip", type=float, default=300.0, help="convergence time left out of the metrics, s")
    ap.add_argument("--outage-every", type=float, default=300.0, help="outage period, s (first at max(skip, period))")
    ap.add_argument("--outage", type=float, default=60.0, help="outage length, s")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--covariance-interval", type=float, default=None,
                    help="[filter] covariance_interval_s (default: the preset's, as insfusion run)")
    ap.add_argument("--keep", default=None, help="write the KF-GINS files into this folder (one per seed) and keep them")
    ap.add_argument("--kfgins", default=None, help="KF-GINS's executable: run it on the same files too")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.kfgins and not Path(args.kfgins).is_file():
        ap.error(f"--kfgins {args.kfgins}: no such file (the KF-GINS executable)")
    t0 = time.perf_counter()
    results = study(args.runs, args.hours, args.skip, args.outage_every, args.outage, args.jobs,
                    args.covariance_interval, args.keep, kfgins=args.kfgins)
    r0 = results[0]
    d = r0["drive"]
    print(f"{len(results)} runs of {args.hours:g} h at {RATE_HZ:g} Hz, {time.perf_counter() - t0:.0f} s; "
          f"metrics after {args.skip:g} s; {r0['outages']} outages of {args.outage:g} s every {args.outage_every:g} s; "
          f"drive: {d['turns']} turns, {d['speed_changes']} speed changes (peak yaw rate "
          + ", ".join(f"{r['drive']['yaw_rate_deg_s']:.0f}" for r in results) + " deg/s); scale-factor 1-sigma "
          f"{SCALE_SIGMA_PPM:.0f} ppm; mean over runs (median)")
    print()
    print(table(results))
    print()
    print("per run (" + " / ".join(FILTER_LABELS[n] for n in FILTERS) + "):")
    for r in results:
        f = r["filters"]
        print(f"  seed {r['seed']} ({r['wall_s']:.0f} s): " + "; ".join(
            f"{k} " + " / ".join(f"{f[n][k]:.3g}" for n in FILTERS) for k in ROWS))
        print("    GNSS position fixes rejected (reset), without / with outages: " + " / ".join(
            f"{f[n]['gnss']['rejected']} ({f[n]['gnss']['reset']}), {f[n]['gnss_outage_run']['rejected']} "
            f"({f[n]['gnss_outage_run']['reset']})" for n in FILTERS))
        if "kfgins" in r:
            print("    KF-GINS run on these files: " + "; ".join(f"{k} {r['kfgins'][k]:.3g}" for k in ROWS))
    print()
    print("scale factors at the end of the run without outages:")
    print(scale_report(results))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
