"""Monte Carlo: N runs x driving modes, each simulated with its own seed, run through the filter
and evaluated against its truth (integrated, GNSS alone, INS alone, NEES, NIS).

Seeds: run r of mode number m (in the order given) uses seed0 + 1000 m + r, so every run has its
own route, sensor errors and initial error. Other filters (`compare`: name -> Config, same
sensors) can run on the very same simulated data, for a side-by-side on identical inputs. Runs go to local processes
(concurrent.futures.ProcessPoolExecutor, `jobs` workers) or, with `scheduler="tcp://host:port"`,
to a Dask cluster (dask.distributed, the optional extra `insfusion[dask]`). A worker sends back
only summaries and, for the first run of each mode, decimated series for the report.
"""
from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..params import KIND_MAG
from .consistency import average_nis, nees, nis_by_sensor, summarize_nees
from .errors import nav_errors
from .metrics import average_runs, metrics_from_errors, rms_table
from .table import PAPER_TABLE1

GNSS_KEYS = ("horizontal_position_m", "vertical_position_m", "velocity_m_s")
INS_GROWTH_S = (10.0, 60.0, 300.0)


@dataclass(frozen=True)
class Task:
    config: Config
    mode: str
    seed: int
    duration_s: float | None
    skip_s: float = 0.0
    series: bool = False
    compare: tuple[tuple[str, Config], ...] = ()   # other filters run on the same data
    smooth: bool = False                           # also the smoother after the filter (its rows: "smoothed")


def seeds_for(modes: list[str], runs: int, seed0: int = 1) -> list[tuple[str, int]]:
    return [(mode, seed0 + 1000 * m + r) for m, mode in enumerate(modes) for r in range(runs)]


def run_task(task: Task) -> dict:
    """Simulate, run, evaluate one run; returns a small picklable summary."""
    from ..engine import run
    from ..sim import simulate
    from .bias_truth import true_biases
    from .series import run_series
    from .subsystems import gnss_errors, ins_only_trajectory
    t0 = time.perf_counter()
    config = task.config
    ds = simulate(config, mode=task.mode, seed=task.seed, duration_s=task.duration_s)
    step = max(int(round(config.imu.rate_hz / config.gnss.rate_hz)), 1)   # NEES kept at the GNSS rate

    def evaluate(sol):
        err = nav_errors(sol.trajectory, ds.truth)
        ne = nees(err, sol.cov_blocks, step)   # kept at the GNSS rate: computed there only
        return err, ne, {"metrics": metrics_from_errors(err, task.skip_s),
                         "nees": ne, "nis": nis_by_sensor(sol.innovations)}

    # the runs' notes are not kept: describe=False (the same solutions)
    if task.smooth:
        sol, smoothed = run(ds, config, smooth=True, describe=False)
    else:
        sol, smoothed = run(ds, config, describe=False), None
    err, ne, own = evaluate(sol)
    out = {"mode": task.mode, "seed": task.seed, **own, "nees_t_s": err.t_s[::step]}
    if smoothed is not None:
        out["smoothed"] = evaluate(smoothed)[2]
    out["compare"] = {name: evaluate(run(ds, other, describe=False))[2] for name, other in task.compare}
    g = gnss_errors(ds)
    out["gnss_metrics"] = None if g is None else metrics_from_errors(g, task.skip_s, GNSS_KEYS)
    ins = ins_only_trajectory(ds, config)
    ie = nav_errors(ins, ds.truth, "INS-only", with_phi=False)   # Table 1 rows only: no NEES
    out["ins_metrics"] = metrics_from_errors(ie, task.skip_s)
    hz = np.hypot(ie.pos_ned_m[:, 0], ie.pos_ned_m[:, 1])
    out["ins_growth_m"] = {f"{s:g}": float(np.interp(ie.t_s[0] + s, ie.t_s, hz)) for s in INS_GROWTH_S
                           if ie.t_s[-1] - ie.t_s[0] >= s}
    if task.series:
        gb, ab = true_biases(config, task.seed, ds.imu.t_s.size)
        k = match_idx = np.searchsorted(ds.imu.t_s, sol.trajectory.t_s)
        k = np.clip(match_idx, 0, ds.imu.t_s.size - 1)
        s = slice(None, None, step)
        inn = sol.innovations
        keep = (inn[:, 1] < KIND_MAG) | (np.arange(inn.shape[0]) % step == 0)   # magnetometer decimated
        out["series"] = run_series(
            err, sol.trajectory, ds.truth, sol.std_ned_m, sol.std_vel_ned_m_s, sol.std_euler_rad, step=step,
            gyro_bias_deg_h=np.degrees(sol.gyro_bias_rad_s[s]) * 3600.0,
            std_gyro_bias_deg_h=np.degrees(sol.std_gyro_bias_rad_s[s]) * 3600.0,
            accel_bias_m_s2=sol.accel_bias_m_s2[s], std_accel_bias_m_s2=sol.std_accel_bias_m_s2[s],
            true_gyro_bias_deg_h=np.degrees(gb[k][s]) * 3600.0, true_accel_bias_m_s2=ab[k][s],
            innovations=inn[keep],
            gnss_t_s=None if g is None else g.t_s, gnss_horizontal_m=None if g is None else np.hypot(
                g.pos_ned_m[:, 0], g.pos_ned_m[:, 1]),
            ins_t_s=ie.t_s[s], ins_horizontal_m=hz[s],
            nees_position=ne["position"])
    out["elapsed_s"] = time.perf_counter() - t0
    return out


class Progress:
    """A one-line progress bar on stderr (a line per 10 % when stderr is not a terminal)."""

    def __init__(self, total: int, label: str = "runs", stream=None, enabled: bool = True):
        self.total, self.label, self.done = total, label, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self._last_decile = -1

    def update(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        frac = self.done / max(self.total, 1)
        width = 30
        bar = "#" * int(round(frac * width)) + "." * (width - int(round(frac * width)))
        line = f"[{bar}] {self.done}/{self.total} {self.label}, {time.perf_counter() - self.t0:.0f} s"
        if self.tty:
            self.stream.write("\r" + line + ("\n" if self.done >= self.total else ""))
            self.stream.flush()
        elif int(frac * 10) > self._last_decile or self.done >= self.total:
            self._last_decile = int(frac * 10)
            self.stream.write(line + "\n")
            self.stream.flush()


def _execute(tasks: list[Task], jobs: int, scheduler: str | None, progress: Progress) -> list[dict]:
    results: list[dict | None] = [None] * len(tasks)
    if scheduler:
        try:
            from dask.distributed import Client, as_completed as dask_completed
        except ImportError:
            raise RuntimeError("--scheduler needs dask.distributed: pip install 'insfusion[dask]'") from None
        with Client(scheduler) as client:
            futures = client.map(run_task, tasks, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for fut in dask_completed(futures):
                results[index[fut.key]] = fut.result()
                progress.update()
        return results
    if jobs <= 1:
        for i, t in enumerate(tasks):
            results[i] = run_task(t)
            progress.update()
        return results
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(run_task, t): i for i, t in enumerate(tasks)}
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            progress.update()
    return results


def run_study(config: Config, modes: list[str], runs: int, duration_s: float | None = None, jobs: int | None = None,
              scheduler: str | None = None, seed0: int = 1, skip_s: float = 0.0, series: bool = True,
              progress: bool = True, compare: dict[str, Config] | None = None, smooth: bool = False) -> dict:
    """The whole study: returns the table dict (see `aggregate`) plus the runs' results under "results".
    `compare` runs other filters on the same simulated data (their rows under table["compare"]);
    `smooth` also runs the smoother after the filter (rows under table["smoothed"])."""
    if runs < 1:
        raise ValueError(f"runs: expected at least 1, got {runs}")
    if not modes:
        raise ValueError("modes: expected at least one driving mode")
    jobs = jobs or os.cpu_count() or 1
    first = set()
    tasks = []
    for mode, seed in seeds_for(modes, runs, seed0):
        tasks.append(Task(config, mode, seed, duration_s, skip_s, series and mode not in first,
                          tuple((compare or {}).items()), smooth))
        first.add(mode)
    t0 = time.perf_counter()
    results = _execute(tasks, jobs, scheduler, Progress(len(tasks), enabled=progress))
    table = aggregate(results, modes, runs)
    table["elapsed_s"] = time.perf_counter() - t0
    table["results"] = results
    return table


def _rows(per_run: list[dict]) -> dict:
    avg = average_runs(per_run)
    return {"rms": rms_table(avg),
            "stats": {k: {s: (None if not math.isfinite(v[s]) else v[s]) for s in ("rms", "max", "p95", "pooled_rms")}
                      for k, v in avg.items()}}


def aggregate(results: list[dict], modes: list[str], runs: int) -> dict:
    """{"paper", "insfusion", "gnss_only", "ins_only", "nees", "nis", "runs", "modes", "per_mode", "statistics"},
    and with the smoother run, "smoothed" (rows as "insfusion") and "nees_smoothed"."""
    integ = _rows([r["metrics"] for r in results])
    gnss = _rows([r["gnss_metrics"] for r in results if r["gnss_metrics"] is not None])
    ins = _rows([r["ins_metrics"] for r in results])
    growth = {}
    for key in {k for r in results for k in r["ins_growth_m"]}:
        growth[key] = float(np.mean([r["ins_growth_m"][key] for r in results if key in r["ins_growth_m"]]))
    per_mode = {m: rms_table(average_runs([r["metrics"] for r in results if r["mode"] == m])) for m in modes}
    compare = {name: {"rms": _rows([r["compare"][name]["metrics"] for r in results])["rms"],
                      "nees": summarize_nees([r["compare"][name]["nees"] for r in results]),
                      "nis": average_nis([r["compare"][name]["nis"] for r in results])}
               for name in (results[0].get("compare", {}) if results else {})}
    smoothed, smoothed_stats = {}, {}
    if results and "smoothed" in results[0]:
        rows = _rows([r["smoothed"]["metrics"] for r in results])
        smoothed = {"smoothed": rows["rms"], "nees_smoothed": summarize_nees([r["smoothed"]["nees"] for r in results])}
        smoothed_stats = {"smoothed": rows["stats"]}
    return {"paper": dict(PAPER_TABLE1), "insfusion": integ["rms"], **smoothed,
            "gnss_only": gnss["rms"], "ins_only": ins["rms"],
            "compare": compare,
            "nees": summarize_nees([r["nees"] for r in results]), "nis": average_nis([r["nis"] for r in results]),
            "runs": runs, "modes": list(modes), "per_mode": per_mode,
            "statistics": {"insfusion": integ["stats"], "gnss_only": gnss["stats"], "ins_only": ins["stats"],
                           **smoothed_stats},
            "ins_only_horizontal_error_at_s": growth, "seeds": [r["seed"] for r in results]}
