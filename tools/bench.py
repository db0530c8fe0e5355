#!/usr/bin/env python3
"""Benchmark insfusion on a 30-minute, 100 Hz run: magnetometer update at every epoch, GNSS
position and velocity at 1 Hz.

    python tools/bench.py [--preset paper] [--covariance-interval S] [--runs 5] [--prefix-s 20] [--json FILE]

Prints, each the median of --runs runs (whole processes: of 3), for the preset's filter (paper:
the default 21 states; paper15: the report's 15): (a) the C++ batch throughput (engine call only,
inputs prepared once); (b) Python streaming, one call per sample (push_imu, push_mag, push_gnss),
over the whole run, and its cost per call above the batch engine's (each run paired with a batch
run just before it); (c) the NumPy reference on the first --prefix-s seconds; (d) `insfusion
simulate` and `insfusion run` of the 30-minute dataset folder as whole processes; (e) Monte Carlo
throughput (`run_study`: simulate, filter, evaluate) on all cores; (f) the peak resident memory
of this process. The machine is described in the output. Uses the installed package.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def _machine() -> str:
    model = platform.processor() or "cpu"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}, Python {platform.python_version()}"


def _python_streaming(config, ds, inputs, runs: int) -> tuple[float, float]:
    """(b): the streaming Navigator fed sample by sample over the whole run, as a user's loop would;
    the samples are sliced into rows first (a driver hands them over one by one). Returns the
    epochs/s and the microseconds per call above the batch engine, each the median over the runs;
    every run is paired with a batch run of the same inputs just before it, so that the machine's
    drift in speed falls on both sides of the difference."""
    k = inputs.imu.shape[0]
    init = inputs.init
    t_imu = ds.imu.t_s[:k].tolist()
    gyro = list(np.ascontiguousarray(ds.imu.gyro_rad_s[:k]))
    accel = list(np.ascontiguousarray(ds.imu.accel_m_s2[:k]))
    mag = [(r[0], np.ascontiguousarray(r[1:4]), np.ascontiguousarray(r[4:7])) for r in inputs.mag]
    gnss = [(r[0], r[1], r[2], r[3], r[4:7].copy(), r[7:10].copy(), r[10]) for r in inputs.gnss]
    rates, overhead_us = [], []
    for _ in range(runs):
        batch_s = _time_engine(inputs, "cpp", 1)[0]
        nav = insfusion.Navigator(config, t0_s=t_imu[0], lat_rad=init.lat_rad, lon_rad=init.lon_rad,
                                  height_m=init.height_m, euler_rad=ds.truth.euler_rad[0],
                                  vel_ned_m_s=ds.truth.vel_ned_m_s[0], lever_arm_b_m=ds.lever_arm_b_m,
                                  mag_calibrated=ds.mag.calibrated)
        ig = im = 0
        t0 = time.perf_counter()
        for i in range(1, k):
            t = t_imu[i]
            while ig < len(gnss) and gnss[ig][0] <= t:
                g = gnss[ig]
                nav.push_gnss(g[0], g[1], g[2], g[3], vel_ned_m_s=g[4], std_ned_m=g[5], std_vel_m_s=g[6])
                ig += 1
            while im < len(mag) and mag[im][0] <= t:
                nav.push_mag(mag[im][0], mag[im][1], model_n_T=mag[im][2])
                im += 1
            nav.push_imu(t, gyro[i], accel[i])
        streaming_s = time.perf_counter() - t0
        rates.append((k - 1) / streaming_s)
        # per call: one IMU and one magnetometer call an epoch
        overhead_us.append((streaming_s / (k - 1) - batch_s / k) / 2 * 1e6)
    return statistics.median(rates), statistics.median(overhead_us)


def _whole_process_s(cmd: list[str], runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _montecarlo_runs_per_min(config) -> float:
    """(e): 2 runs per core of 30 min (simulate, filter, GNSS and INS alone, NEES), all cores."""
    from insfusion.evaluation.montecarlo import run_study
    jobs = os.cpu_count() or 1
    t0 = time.perf_counter()
    run_study(config, ["urban"], 2 * jobs, duration_s=1800.0, jobs=jobs, series=False, progress=False)
    return 2 * jobs / (time.perf_counter() - t0) * 60.0


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else repr(v)


def _config_file(config, path: Path) -> Path:
    """config as a TOML file for `insfusion run --config` (every value written out)."""
    lines = []
    for section, values in config.to_dict().items():
        lines += [f"[{section}]"] + [f"{k} = {_toml_value(v)}" for k, v in values.items()] + [""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--prefix-s", type=float, default=20.0, help="seconds run by the NumPy reference")
    ap.add_argument("--mode", default="urban")
    ap.add_argument("--preset", default="paper", help="its filter is timed (paper15: the report's 15 states)")
    ap.add_argument("--covariance-interval", type=float, default=None, metavar="S",
                    help="[filter] covariance_interval_s for every figure (docs/algorithm.md §8c; default: the preset's)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)

    config = insfusion.Config.preset(args.preset)
    if args.covariance_interval is not None:
        config = config.replace(filter=dataclasses.replace(config.filter, covariance_interval_s=args.covariance_interval))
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
    streaming, overhead_us = _python_streaming(config, ds, inputs, max(1, min(args.runs, 3)))
    with tempfile.TemporaryDirectory() as tmp:
        cli = [sys.executable, "-m", "insfusion"]
        folder = str(Path(tmp) / "ds")
        simulate_s = _whole_process_s(cli + ["simulate", "--preset", args.preset, "--mode", args.mode, "--seed", "1",
                                             "--duration", "1800", "--out", folder], 3)
        settings = ["--config", str(_config_file(config, Path(tmp) / "config.toml"))]
        run_s = _whole_process_s(cli + ["run", folder, "--out", str(Path(tmp) / "out")] + settings, 3)
    montecarlo = _montecarlo_runs_per_min(config)

    result = {
        "preset": args.preset,
        "covariance_interval_s": config.filter.covariance_interval_s,
        "states": state_blocks(inputs.params)["size"],
        "epochs": n,
        "gnss_fixes": int(inputs.gnss.shape[0]),
        "mag_samples": int(inputs.mag.shape[0]),
        "cpp_batch_epochs_per_s": n / statistics.median(cpp_times),
        "cpp_batch_seconds_median": statistics.median(cpp_times),
        "python_streaming_epochs_per_s": streaming,
        "python_streaming_overhead_us_per_call": overhead_us,
        "numpy_reference_epochs_per_s": k / statistics.median(ref_times),
        "numpy_reference_epochs": k,
        "cli_simulate_30min_s": simulate_s,
        "cli_run_30min_s": run_s,
        "montecarlo_runs_per_min": montecarlo,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "runs": args.runs,
        "machine": _machine(),
    }
    print(f"machine: {result['machine']}")
    print(f"preset {args.preset}: {result['states']} error states, covariance interval "
          f"{config.filter.covariance_interval_s:g} s")
    print(f"(a) C++ batch:                {result['cpp_batch_epochs_per_s']:12,.0f} epochs/s "
          f"({n} epochs in {result['cpp_batch_seconds_median']:.3f} s, median of {args.runs})")
    print(f"(b) Python streaming:         {streaming:12,.0f} epochs/s (one call per sample, {n} epochs; "
          f"{result['python_streaming_overhead_us_per_call']:.2f} us per call above the batch engine)")
    print(f"(c) NumPy reference:          {result['numpy_reference_epochs_per_s']:12,.0f} epochs/s ({k} epochs)")
    print(f"(d) insfusion simulate 30 min: {simulate_s:11.2f} s, insfusion run: {run_s:.2f} s (whole processes)")
    print(f"(e) Monte Carlo:              {montecarlo:12.1f} runs of 30 min per minute on {os.cpu_count()} cores")
    print(f"(f) peak RSS:                 {result['peak_rss_mb']:12.1f} MB")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as out:
            json.dump(result, out, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
