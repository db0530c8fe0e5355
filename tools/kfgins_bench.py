#!/usr/bin/env python3
"""insfusion against KF-GINS (i2Nav-WHU's open loosely coupled INS/GNSS in C++) on the same KF-GINS
text files, both as whole processes, what a user times with a stopwatch.

    python tools/kfgins_bench.py --kfgins /path/to/KF-GINS [--runs 3] [--cases 1800:100,3600:200] [--json FILE]

For each case (duration s : IMU rate Hz) an urban drive is simulated (preset `paper`, its IMU at
that rate) and written as KF-GINS files by `write_kfgins` (IMU.txt, GNSS.txt, truth.nav and a
kf-gins.yaml that runs them, its noise from the simulated sensors). Then `KF-GINS kf-gins.yaml` and
`python -m insfusion run kf-gins.yaml --out DIR` run in turn, --runs rounds of each, so that the
machine's drift in speed falls on both alike. Printed: each one's median wall, user and system
seconds, the median of the rounds' wall ratios, and each one's accuracy against the
simulated truth (KF-GINS's KF_GINS_Navresult.nav, insfusion's solution.csv; RMS of the Table 1
rows), so that the speed is not bought with accuracy. Both write every IMU epoch: KF-GINS its
navigation result, IMU errors and state 1-sigma, insfusion its solution.csv and innovations.

A third process is timed in each round, the floor: what no Python reader and writer of these files
can skip. It starts Python, imports numpy and polars, parses IMU.txt with polars, and writes
insfusion's own solution.csv (its table loaded from a .npy, taken from the first run) with
polars, with no filter and no checks. Its bytes are checked against solution.csv. It reads no
GNSS.txt and writes no innovations.csv, so it is a lower bound: KF-GINS's time over the floor's is
more than any process that reads these files and writes that solution.csv could reach. Each side
runs once, not counted, before the rounds.

KF-GINS is not part of insfusion: build it from its own repository and pass its executable.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _timed(cmd: list[str], what: str) -> dict[str, float]:
    """Wall, user and system seconds of one whole process; its failure stops the benchmark."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        sys.exit(f"{what} failed (exit {done.returncode}): {' '.join(cmd)}\n{done.stderr[-2000:]}")
    return {"wall_s": wall, "user_s": after.ru_utime - before.ru_utime, "sys_s": after.ru_stime - before.ru_stime}


# the floor's process (module docstring): argv = IMU.txt, the table (.npy), its column names, the CSV to write
_FLOOR = """
import sys
import numpy as np
import polars as pl
imu, table, names, out = sys.argv[1:5]
pl.read_csv(imu, has_header=False, separator=" ", quote_char=None, schema={f"c{k}": pl.Float64 for k in range(7)}).to_numpy()
t = np.load(table)
pl.DataFrame({n: np.ascontiguousarray(t[:, i]) for i, n in enumerate(open(names).read().split(","))}).write_csv(out)
"""


def _floor_command(imu_file: Path, solution_csv: Path, work: Path) -> tuple[list[str], Path]:
    """The floor's command line and the file it writes, from a run's solution.csv."""
    import numpy as np
    import polars as pl
    table = pl.read_csv(solution_csv)
    np.save(work / "table.npy", table.to_numpy())
    (work / "names.txt").write_text(",".join(table.columns), encoding="utf-8")
    out = work / "floor.csv"
    return [sys.executable, "-c", _FLOOR, str(imu_file), str(work / "table.npy"), str(work / "names.txt"), str(out)], out


def _accuracy(traj, truth) -> dict[str, float]:
    from insfusion.evaluation.errors import nav_errors
    from insfusion.evaluation.metrics import metrics_from_errors
    rows = metrics_from_errors(nav_errors(traj, truth, with_phi=False))
    return {key: row["rms"] for key, row in rows.items()}


def _case(kfgins: str, duration_s: float, rate_hz: float, runs: int, tmp: Path) -> dict:
    import insfusion
    from insfusion.config import Config
    from insfusion.dataset import read_trajectory
    from insfusion.io._common import utc_to_gps
    from insfusion.io.kfgins import read_nav_trajectory, write_kfgins

    config = Config.preset("paper")
    config = config.replace(imu=dataclasses.replace(config.imu, rate_hz=rate_hz))
    ds = insfusion.simulate(config, mode="urban", seed=1, duration_s=duration_s)
    folder = tmp / f"{duration_s:g}s_{rate_hz:g}hz"
    files = write_kfgins(ds, folder, sensors=config, std_ned_m_default=(1.0, 1.0, 2.0))
    ours_out = folder / "insfusion"
    ours = [sys.executable, "-m", "insfusion", "run", str(files["config"]), "--out", str(ours_out)]
    theirs = [kfgins, str(files["config"])]
    _timed(ours, "insfusion run")    # not counted: a warm-up of each, and this solution.csv is the floor's table
    _timed(theirs, "KF-GINS")
    floor, floor_out = _floor_command(files["imu"], ours_out / "solution.csv", folder)
    rounds = [(_timed(ours, "insfusion run"), _timed(theirs, "KF-GINS"), _timed(floor, "the floor"))
             for _ in range(runs)]
    if floor_out.read_bytes() != (ours_out / "solution.csv").read_bytes():
        sys.exit(f"the floor wrote other bytes than insfusion's solution.csv ({floor_out}): not a floor of that run")

    def median(side: int, key: str) -> float:
        return statistics.median(r[side][key] for r in rounds)

    t0_sow = utc_to_gps(ds.start_time_utc)[1]
    theirs_traj = read_nav_trajectory(folder / "KF_GINS_Navresult.nav", t0_sow)[0]
    return {"duration_s": duration_s, "imu_rate_hz": rate_hz, "epochs": int(ds.imu.t_s.size), "runs": runs,
            "insfusion": {k: median(0, k) for k in ("wall_s", "user_s", "sys_s")},
            "kfgins": {k: median(1, k) for k in ("wall_s", "user_s", "sys_s")},
            "floor": {k: median(2, k) for k in ("wall_s", "user_s", "sys_s")},
            "speedup_wall": statistics.median(r[1]["wall_s"] / r[0]["wall_s"] for r in rounds),
            "floor_speedup_wall": statistics.median(r[1]["wall_s"] / r[2]["wall_s"] for r in rounds),
            "accuracy_rms": {"insfusion": _accuracy(read_trajectory(ours_out / "solution.csv"), ds.truth),
                             "kfgins": _accuracy(theirs_traj, ds.truth)}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kfgins", required=True, help="the KF-GINS executable")
    parser.add_argument("--runs", type=int, default=3,
                        help="rounds per case, each timing insfusion, KF-GINS and the floor once (default 3)")
    parser.add_argument("--cases", default="1800:100,3600:200",
                        help="duration_s:imu_rate_hz, comma separated (default 1800:100,3600:200)")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)
    if not Path(args.kfgins).is_file():
        parser.error(f"--kfgins {args.kfgins}: no such file (the KF-GINS executable)")
    try:
        cases = [tuple(float(v) for v in c.split(":")) for c in args.cases.split(",")]
        if any(len(c) != 2 or min(c) <= 0 for c in cases):
            raise ValueError
    except ValueError:
        parser.error(f"--cases {args.cases}: expected duration_s:imu_rate_hz pairs of positive numbers, "
                     "e.g. 1800:100,3600:200")
    with tempfile.TemporaryDirectory() as tmp:
        results = [_case(args.kfgins, d, r, args.runs, Path(tmp)) for d, r in cases]
    for c in results:
        ours, theirs = c["insfusion"], c["kfgins"]
        print(f"{c['duration_s']:g} s at {c['imu_rate_hz']:g} Hz ({c['epochs']} epochs), median of {c['runs']} rounds:")
        for name, t in (("insfusion run", ours), ("KF-GINS", theirs), ("the floor", c["floor"])):
            print(f"  {name:14s} {t['wall_s']:7.2f} s wall  {t['user_s']:7.2f} s user  {t['sys_s']:6.2f} s sys"
                  f"  ({c['epochs'] / t['wall_s']:,.0f} epochs/s)")
        print(f"  insfusion is {c['speedup_wall']:.2f}x as fast (median of the rounds' ratios); the floor "
              f"(read IMU.txt, write the same solution.csv, no filter) {c['floor_speedup_wall']:.2f}x")
        for name in ("insfusion", "kfgins"):
            acc = c["accuracy_rms"][name]
            print(f"  accuracy RMS, {name:9s}: horizontal {acc['horizontal_position_m']:.2f} m, vertical "
                  f"{acc['vertical_position_m']:.2f} m, velocity {acc['velocity_m_s']:.3f} m/s, roll/pitch "
                  f"{acc['roll_pitch_deg']:.3f} deg, heading {acc['heading_deg']:.3f} deg")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
