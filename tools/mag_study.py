"""The magnetometer in the real world (the README's table): Monte Carlo runs of the report's
sensors in which the true field departs from the filter's model, for the report's 15-state filter
(preset paper15) and the default (hard-iron and field-error states, auto fusion), on the same data.

    python tools/mag_study.py [--runs 10] [--modes urban highway ...] [--cases exact drawn ...]
                              [--filters default ...] [--set SECTION.KEY=VALUE ...] [--jobs 2] [--json FILE]

Cases (the simulator's [mag] settings, docs/simulator.md):
  exact         the simulated field is the model's (what the report assumed)
  drawn         the field differs from the model by a draw from WMM2025's published uncertainty
  vertical_0.3  a fixed 0.3 uT offset, down (about 2 sigma of the model's vertical error)
  hard_5        a 5 uT hard iron (3, -3.5, 2) uT, not calibrated
  residual_1    a 1 uT hard iron (0.6, -0.6, 0.5) uT on samples said to be calibrated: what a
                calibration leaves ([mag] calibrated_bias_sigma_uT)
  soft_3        that hard iron plus 3 % soft iron, not calibrated
  soft_3_cal    the same, calibrated first by insfusion magcal on the run's own log (the attitude fit:
                the log has GNSS; left as it is
                where magcal refuses the log: too little turning; counted, and the rows
                soft_3_cal_accepted are those of the other logs alone)
  disturbance   a 20 uT field (body frame) for 30 s from t = 900 s
Filters: the report's (report_15_state); the default on the data as they come (a simulated
magnetometer without hard or soft iron is calibrated, and says so: hard-iron prior [mag]
calibrated_bias_sigma_uT, 1 uT, as for PX4's vehicle_magnetometer or a magcal-ed log; with iron,
or with magcal refused, the 10 uT of bias_sigma_uT); and the default told nothing of a calibration
(default_uncalibrated: always the 10 uT prior).
Rows: the report's Table 1 quantities, whole run and after the first 5 minutes, the mean NEES;
for the disturbance, how far roll/pitch moved from the same run without it, in their 1-sigma
(median and worst run), beside the same for the run whose magnetometer drops those 30 s of
samples (a perfect rejection: what losing the samples alone costs), and how soon the
magnetometer steered the attitude again after it.
--set SECTION.KEY=VALUE (a TOML value; repeatable) changes the default's configuration, not the
simulator's nor the report's filter's: what each of the default's models costs or gains on the
same data (README, "What the exact field costs").
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import tomllib

import numpy as np

import insfusion
from insfusion import Config
from insfusion.evaluation.commands import DEFAULT_MODES, report_filter
from insfusion.evaluation.consistency import nees
from insfusion.evaluation.errors import nav_errors
from insfusion.evaluation.metrics import TABLE_KEYS, average_runs, metrics_from_errors, rms_table
from insfusion.magcal import CalibrationError, apply_calibration, calibrate_dataset
from insfusion.params import KIND_MAG, KIND_MAG_HEADING, STATUS_USED

HARD_IRON_UT = (3.0, -3.5, 2.0)                        # |b| = 5.0 uT
RESIDUAL_IRON_UT = (0.6, -0.6, 0.5)                    # |b| = 0.99 uT
SOFT_IRON = {"soft_iron_scale": (1.03, 0.98, 1.01), "soft_iron_offdiag": (0.02, -0.01, 0.015)}
DISTURBANCE_T = np.array([12e-6, -10e-6, 12e-6])        # |d| = 19.7 uT
DISTURBANCE_S = (900.0, 930.0)
SKIP_S = 300.0
CASES = ("exact", "drawn", "vertical_0.3", "hard_5", "residual_1", "soft_3", "soft_3_cal", "disturbance")
FILTERS = ("report_15_state", "default", "default_uncalibrated")


def filter_config(name: str, base: Config, settings: dict) -> Config:
    """The configuration filter `name` runs with: the report's, or base with `settings` (nested
    tables, as in a configuration file) over it."""
    return report_filter(base) if name == "report_15_state" else Config.from_dict(settings, "--set", base=base)


def parse_setting(text: str) -> dict:
    """SECTION.KEY=VALUE as {section: {key: value}}, VALUE read as TOML (1e9, false, [1, 2, 3])."""
    name, sep, value = text.partition("=")
    section, dot, key = name.strip().partition(".")
    if not (sep and dot and section and key):
        raise ValueError(f"--set {text}: expected SECTION.KEY=VALUE, e.g. mag.bias_time_s=1e9")
    try:
        return {section: {key: tomllib.loads(f"v = {value}")["v"]}}
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"--set {text}: the value is not a TOML value ({e})") from None


def as_filtered(name: str, ds):
    """The data a filter is given: as they come, or (default_uncalibrated) not said to be calibrated."""
    if name == "default_uncalibrated" and ds.mag.calibrated:
        return dataclasses.replace(ds, mag=dataclasses.replace(ds.mag, calibrated=False, hard_iron_sigma_T=None))
    return ds


def sim_config(case: str) -> Config:
    c = Config.preset("paper")
    m = c.mag
    if case == "drawn":
        m = dataclasses.replace(m, field_error_draw=True)
    elif case == "vertical_0.3":
        m = dataclasses.replace(m, field_error_nT=(0.0, 0.0, 300.0))
    elif case == "hard_5":
        m = dataclasses.replace(m, hard_iron_uT=HARD_IRON_UT)
    elif case == "residual_1":
        m = dataclasses.replace(m, hard_iron_uT=RESIDUAL_IRON_UT)
    elif case in ("soft_3", "soft_3_cal"):
        m = dataclasses.replace(m, hard_iron_uT=HARD_IRON_UT, **SOFT_IRON)
    return c.replace(mag=m)


def disturbed(ds, drop: bool = False):
    """ds with DISTURBANCE_T added to the samples of DISTURBANCE_S, or (drop) without those samples."""
    t = ds.mag.t_s
    on = (t >= DISTURBANCE_S[0]) & (t < DISTURBANCE_S[1])
    if drop:
        mag = dataclasses.replace(ds.mag, t_s=t[~on], field_b_T=ds.mag.field_b_T[~on])
    else:
        field = ds.mag.field_b_T.copy()
        field[on] += DISTURBANCE_T
        mag = dataclasses.replace(ds.mag, field_b_T=field)
    return dataclasses.replace(ds, mag=mag)


def simulate(case: str, mode: str, seed: int):
    ds = insfusion.simulate(sim_config(case), mode=mode, seed=seed)
    if case == "disturbance":
        ds = disturbed(ds)
    if case == "residual_1":   # the simulator calls iron uncalibrated; this is what calibration left
        ds = dataclasses.replace(ds, mag=dataclasses.replace(ds.mag, calibrated=True))
    refused = False
    if case == "soft_3_cal":
        try:
            ds = apply_calibration(ds, calibrate_dataset(ds))
        except CalibrationError:
            refused = True
    return ds, refused


def moved_sigma(sol, clean_sol) -> float:
    """How far roll/pitch moved from the same run without the disturbance, in the run's own
    1-sigma, from the disturbance's start to a minute after its end."""
    t = sol.trajectory.t_s
    window = (t >= DISTURBANCE_S[0]) & (t <= DISTURBANCE_S[1] + 60.0)
    d = np.degrees(sol.trajectory.euler_rad[window, :2] - clean_sol.trajectory.euler_rad[window, :2])
    s = np.degrees(sol.std_euler_rad[window, :2])
    return float(np.max(np.abs(d) / s))


def disturbance_effect(sol, clean_sol, dropped_sol) -> dict:
    """moved_sigma of the disturbed run and of the run that dropped those samples; the time from
    the disturbance's end to the first magnetometer sample that steered the attitude again."""
    inn = sol.innovations
    steer = np.isin(inn[:, 1], [KIND_MAG, KIND_MAG_HEADING]) & (inn[:, 2] == STATUS_USED)
    after = inn[steer & (inn[:, 0] >= DISTURBANCE_S[1]), 0]
    return {"roll_pitch_moved_sigma": moved_sigma(sol, clean_sol),
            "roll_pitch_moved_sigma_if_dropped": moved_sigma(dropped_sol, clean_sol),
            "mag_used_again_after_s": float(after[0] - DISTURBANCE_S[1]) if after.size else float("inf")}


def one(task):
    case, mode, seed, filters, settings = task
    ds, refused = simulate(case, mode, seed)
    clean = simulate("exact", mode, seed)[0] if case == "disturbance" else None
    base = sim_config(case)
    out = {"calibration_refused": refused}
    for name in filters:
        config = filter_config(name, base, settings)
        sol = insfusion.run(as_filtered(name, ds), config)
        err = nav_errors(sol.trajectory, ds.truth)
        ne = nees(err, sol.cov_blocks)
        late = err.t_s >= err.t_s[0] + SKIP_S
        out[name] = {"all": metrics_from_errors(err, 0.0), "late": metrics_from_errors(err, SKIP_S),
                     "nees": {k: float(np.mean(v[late])) for k, v in ne.items()}}
        if case == "disturbance":
            clean_in = as_filtered(name, clean)
            out[name]["disturbance"] = disturbance_effect(sol, insfusion.run(clean_in, config),
                                                          insfusion.run(disturbed(clean_in, drop=True), config))
    return case, out


def summarize(runs: list[dict], filters: list[str], case: str) -> dict:
    """Each filter's row over the runs of one case: RMS over the runs (all epochs and after
    SKIP_S), the mean NEES, and for the disturbance how far it moved the attitude."""
    rows = {}
    for name in filters:
        row = {"all": rms_table(average_runs([r[name]["all"] for r in runs])),
               "late": rms_table(average_runs([r[name]["late"] for r in runs])),
               "nees": {k: float(np.mean([r[name]["nees"][k] for r in runs])) for k in runs[0][name]["nees"]}}
        if case == "disturbance":
            d = [r[name]["disturbance"] for r in runs]
            row["disturbance"] = {
                f"{key}_{stat.__name__}": float(stat([x[key] for x in d]))
                for key in ("roll_pitch_moved_sigma", "roll_pitch_moved_sigma_if_dropped", "mag_used_again_after_s")
                for stat in (np.median, np.max)}
        rows[name] = row
    return rows


def tables(results: list[tuple[str, dict]], cases: list[str], filters: list[str]) -> dict:
    """{case: {"calibration_refused": n, filter: row}} from the runs' (case, result) pairs; where
    magcal refused some logs of a case (they ran uncalibrated), "<case>_accepted" holds the rows
    of the others alone."""
    table = {}
    for case in cases:
        runs = [r for c, r in results if c == case]
        refused = sum(r["calibration_refused"] for r in runs)
        table[case] = {"calibration_refused": refused, **summarize(runs, filters, case)}
        if 0 < refused < len(runs):
            accepted = [r for r in runs if not r["calibration_refused"]]
            table[f"{case}_accepted"] = {"calibration_refused": 0, **summarize(accepted, filters, case)}
    return table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--modes", nargs="+", default=DEFAULT_MODES)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    ap.add_argument("--filters", nargs="+", default=list(FILTERS), choices=FILTERS)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="a setting of the default's configuration (TOML value), e.g. mag.bias_time_s=1e9")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    settings: dict = {}
    try:
        for text in args.set:
            for section, values in parse_setting(text).items():
                settings.setdefault(section, {}).update(values)
        filter_config("default", Config.preset("paper"), settings)   # refused here, not in a worker
    except (ValueError, insfusion.ConfigError) as e:
        ap.error(str(e))
    tasks = [(case, mode, 1 + 1000 * m + r, args.filters, settings) for case in args.cases
             for m, mode in enumerate(args.modes) for r in range(args.runs)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(one, tasks))
    table = tables(results, args.cases, args.filters)
    print(f"{len(tasks)} runs ({args.runs} x {len(args.modes)} modes x {len(args.cases)} cases), "
          f"{time.perf_counter() - t0:.0f} s; RMS over the runs, whole run / after {SKIP_S:.0f} s; "
          "NEES after it (3 dof each)")
    short = {"horizontal_position_m": "horiz m", "vertical_position_m": "vert m", "velocity_m_s": "vel m/s",
             "roll_pitch_deg": "r/p deg", "heading_deg": "head deg"}
    print("| case | filter | " + " | ".join(short[k] for k in TABLE_KEYS) + " | NEES pos / vel / att |")
    print("|---|---|" + "---|" * (len(TABLE_KEYS) + 1))
    for case, rows in table.items():
        rows = dict(rows)
        refused = rows.pop("calibration_refused")
        if refused:
            print(f"  ({case}: magcal refused {refused} of {args.runs * len(args.modes)} logs: too little turning; "
                  f"those ran uncalibrated; {case}_accepted: the others alone)")
        for name, row in rows.items():
            cells = [f"{row['all'][k]:.3g} / {row['late'][k]:.3g}" for k in TABLE_KEYS]
            n = row["nees"]
            line = f"| {case} | {name} | " + " | ".join(cells) + \
                f" | {n['position']:.2f} / {n['velocity']:.2f} / {n['attitude']:.3g} |"
            print(line)
        if case == "disturbance":
            for name, row in rows.items():
                d = row["disturbance"]
                print(f"  disturbance, {name}: roll/pitch moved {d['roll_pitch_moved_sigma_median']:.2f} sigma "
                      f"(median run), {d['roll_pitch_moved_sigma_max']:.2f} (worst); with the samples dropped "
                      f"{d['roll_pitch_moved_sigma_if_dropped_median']:.2f} / "
                      f"{d['roll_pitch_moved_sigma_if_dropped_max']:.2f}; magnetometer steering the attitude again "
                      f"{d['mag_used_again_after_s_max']:.2f} s after it ended at the latest")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(table, f, indent=1)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
