"""The command line (DESIGN.md §6): insfusion simulate | run | magcal | reproduce | evaluate | plot, and
insfusion --cmake-dir (the installed C++ package, for find_package(insfusion))."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .config import Config, ConfigError
from .dataset import DatasetError
from .evaluation.commands import DEFAULT_MODES, cmd_evaluate, cmd_plot, cmd_reproduce


def _config_from_args(args) -> Config:
    if getattr(args, "config", None):
        return Config.from_toml(args.config)
    return Config.preset(args.preset)


def _add_config_options(p: argparse.ArgumentParser, default_preset: str | None = "paper",
                        preset_help: str = "") -> None:
    group = p.add_mutually_exclusive_group()
    group.add_argument("--preset", default=default_preset,
                       help=preset_help or f"named configuration preset (default: {default_preset})")
    group.add_argument("--config", metavar="FILE.toml", help="configuration file")


def _run_config(args, ds) -> tuple[Config, str]:
    """A run's configuration: --config or --preset when given; otherwise preset paper with the
    sensor settings the log itself carries (a KF-GINS YAML's imunoise, a PX4 log's EKF2
    parameters); and where it came from."""
    if args.config or args.preset:
        return _config_from_args(args), ""
    base = Config.preset("paper")
    if ds.sensor_settings is None:
        return base, ""
    config = Config.from_dict(ds.sensor_settings, source=f"paper+{ds.source}", base=base)
    return config, (f"configuration: preset paper with the log's own sensor settings ({ds.sensor_settings_source}); "
                    "--preset or --config overrides them")


def cmd_simulate(args) -> int:
    from .dataset import write_dataset
    from .sim import simulate
    config = _config_from_args(args)
    ds = simulate(config, mode=args.mode, seed=args.seed, duration_s=args.duration)
    folder = write_dataset(ds, args.out)
    print(f"wrote {folder} ({ds.imu.t_s.size} IMU samples, "
          f"{0 if ds.gnss is None else ds.gnss.t_s.size} GNSS fixes, mode {args.mode or config.sim.mode})")
    return 0


def cmd_run(args) -> int:
    from .engine import run
    from .io import describe, load
    if Path(args.out).exists() and not Path(args.out).is_dir():   # refused before the run, not after it
        raise ValueError(f"--out {args.out}: a file; expected a folder for solution.csv, innovations.csv and summary.txt")
    options = {}
    if args.mounting_rpy_deg is not None:
        options["mounting_rpy_deg"] = tuple(args.mounting_rpy_deg)
    ds = load(args.input, read_truth=False, force=args.force, **options)
    config, config_note = _run_config(args, ds)
    if args.noise_from_data:
        import dataclasses
        config = config.replace(imu=dataclasses.replace(config.imu, white_noise_from_data=True))
    if args.mag_calibration:
        from .magcal import apply_calibration, read_calibration
        ds = apply_calibration(ds, read_calibration(args.mag_calibration))
    if args.roll_pitch_from_log:
        from .initial_state import with_roll_pitch_from_log
        ds = with_roll_pitch_from_log(ds, config)
    if args.smooth:
        solution, smoothed = run(ds, config, engine=args.engine, smooth=True)
    else:
        solution, smoothed = run(ds, config, engine=args.engine), None
    # summary.txt: what was read (rates, gaps, conversions and drops: the reader's notes), then
    # how the run started and what the filter used and rejected
    run_lines = ([config_note] if config_note else []) + solution.notes[len(ds.notes):]
    forced = [n for n in ds.notes if n.startswith("WARNING (--force)")]
    summary = forced + ([""] if forced else []) + [describe(ds), "", f"run (engine {args.engine}, configuration {config.name}):"]
    summary += [f"  - {line}" for line in run_lines]
    path = solution.write(args.out, summary=summary)
    if smoothed is not None:
        path = f"{path} and {smoothed.write_table(Path(args.out) / 'smoothed.csv')}"
    if args.report:
        from .evaluation.run_report import write_run_report
        print(f"wrote {write_run_report(solution, ds, args.report, chr(10).join(summary))}")
    print(f"wrote {path} ({solution.trajectory.t_s.size} epochs, engine {args.engine}) and "
          f"{Path(args.out) / 'summary.txt'}")
    for line in forced + run_lines:
        print(f"  {line}")
    return 0


def cmd_magcal(args) -> int:
    from .io import load
    from .magcal import calibrate_dataset
    config = _config_from_args(args)
    options = {}
    if args.mounting_rpy_deg is not None:
        options["mounting_rpy_deg"] = tuple(args.mounting_rpy_deg)
    cal = calibrate_dataset(load(args.input, **options), noise_T=config.mag.white_uT * 1e-6, method=args.method,
                            config=config)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(cal.to_toml(), encoding="utf-8")
    for line in cal.summary():
        print(line)
    print(f"wrote {out} (apply it with: insfusion run INPUT --mag-calibration {out})")
    return 0


DEBUG_HELP = "on an error, show the Python traceback instead of the one-line message"


def _seconds(text: str) -> float:
    """An argparse type: a finite number of seconds, zero or more."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds, 0 or more, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="insfusion", description=__doc__)
    parser.add_argument("--cmake-dir", action="store_true",
                        help="print the folder of the installed C++ CMake package (pass it as insfusion_DIR "
                             "to find_package(insfusion)) and exit")
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    sub = parser.add_subparsers(dest="command")

    p = sub.add_parser("simulate", help="write a simulated dataset folder")
    _add_config_options(p)
    p.add_argument("--mode", default=None, help="driving mode (default: the configuration's [sim] mode)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS")
    p.add_argument("--out", required=True, metavar="DIR")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("run", help="run the navigator on a dataset folder or a supported log")
    p.add_argument("input", metavar="INPUT")
    p.add_argument("--out", required=True, metavar="DIR")
    _add_config_options(p, None, "named configuration preset (default: paper, with the sensor settings the log "
                                 "carries: a KF-GINS configuration's imunoise, a PX4 log's EKF2 noise parameters)")
    p.add_argument("--engine", choices=["cpp", "reference"], default="cpp",
                   help="cpp (default) or the NumPy reference (slow; same outputs)")
    p.add_argument("--mounting-rpy-deg", type=float, nargs=3, metavar=("ROLL", "PITCH", "YAW"),
                   help="IMU-to-vehicle mounting for readers that take it (ROS bags; the Husky test "
                        "bag needs 90 0 -90)")
    p.add_argument("--roll-pitch-from-log", action="store_true",
                   help="seed the initial roll and pitch from the orientation the log carries (ROS "
                        "sensor_msgs/Imu), not from the accelerometer; the summary says so")
    p.add_argument("--noise-from-data", action="store_true",
                   help="run with the IMU white noise measured in the log's rest window and the vibration "
                        "measured in its motion, each the larger of measured and configured ([imu] "
                        "white_noise_from_data; the summary always gives both)")
    p.add_argument("--report", default=None, metavar="DIR",
                   help="also write report.md with figures (track, attitude and biases with 3 sigma, innovations)")
    p.add_argument("--mag-calibration", default=None, metavar="CAL.toml",
                   help="calibrate the magnetometer samples first (hard and soft iron from insfusion magcal)")
    p.add_argument("--smooth", action="store_true",
                   help="also write smoothed.csv (the columns of solution.csv) from the fixed-interval "
                        "smoother over the whole log")
    p.add_argument("--force", action="store_true",
                   help="run on data that cannot be navigated (PX4: an IMU covering less than half of its "
                        "time, a GNSS or magnetometer topic with nothing usable) with a warning at the top "
                        "of the summary, instead of refusing it")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("magcal", help="fit the magnetometer's hard and soft iron to a log (writes CAL.toml)")
    p.add_argument("input", metavar="INPUT")
    p.add_argument("--out", required=True, metavar="CAL.toml")
    _add_config_options(p)
    p.add_argument("--mounting-rpy-deg", type=float, nargs=3, metavar=("ROLL", "PITCH", "YAW"),
                   help="IMU-to-vehicle mounting for readers that take it (ROS bags)")
    p.add_argument("--method", choices=("auto", "attitude", "strength"), default="auto",
                   help="fit against the attitude of an INS/GNSS run of the log (needs GNSS) or against the "
                        "model's field strength alone; auto: attitude when the log has GNSS")
    p.set_defaults(func=cmd_magcal)

    p = sub.add_parser("reproduce", help="Monte Carlo reproduction of the report's Table 1")
    p.add_argument("--runs", type=int, default=3, help="runs per mode (default 3)")
    p.add_argument("--modes", nargs="+", default=None, metavar="MODE",
                   help=f"driving modes (default: {' '.join(DEFAULT_MODES)})")
    p.add_argument("--jobs", type=int, default=None, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="Dask scheduler address (tcp://host:port); needs insfusion[dask]")
    _add_config_options(p)
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="run length (default: the configuration's [sim] duration_s, 1800 s)")
    p.add_argument("--seed", type=int, default=1, help="first seed (run r of mode m: seed + 1000 m + r)")
    p.add_argument("--skip", type=_seconds, default=0.0, metavar="SECONDS",
                   help="leave the first SECONDS of each run out of the metrics (default 0: all epochs)")
    p.add_argument("--json", default=None, metavar="FILE")
    p.add_argument("--report", default=None, metavar="DIR", help="write report.md with figures into DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-compare", action="store_true",
                   help="do not also run the report's own 15-state filter on the same data")
    p.add_argument("--no-smooth", action="store_true",
                   help="do not also run the fixed-interval smoother after insfusion's filter")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("evaluate", help="metrics of a solution against a truth")
    p.add_argument("solution", metavar="SOLUTION", help="solution.csv or a folder holding it")
    p.add_argument("--truth", required=True, metavar="TRUTH", help="truth.csv or a dataset folder")
    p.add_argument("--skip", type=_seconds, default=0.0, metavar="SECONDS")
    p.add_argument("--json", default=None, metavar="FILE")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("plot", help="report with figures for a solution against a truth")
    p.add_argument("solution", metavar="SOLUTION", help="solution.csv or a folder holding it")
    p.add_argument("--truth", required=True, metavar="TRUTH", help="truth.csv or a dataset folder")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--skip", type=_seconds, default=0.0, metavar="SECONDS")
    p.set_defaults(func=cmd_plot)

    for command in sub.choices.values():   # also after the command: insfusion run ... --debug
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.cmake_dir:
        from .cpp_package import cmake_dir
        try:
            print(cmake_dir())
        except FileNotFoundError as exc:
            print(f"insfusion: error: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.command is None:
        parser.error("a command is required (simulate, run, magcal, reproduce, evaluate, plot)")
    try:
        return args.func(args)
    except (ConfigError, DatasetError, ValueError, OSError, RuntimeError) as exc:
        if args.debug:
            raise
        print(f"insfusion {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:   # a bug of ours: one line, and how to see where it is
        if args.debug:
            raise
        print(f"insfusion {args.command}: unexpected error ({type(exc).__name__}: {exc}); this is a bug in insfusion: "
              "run the same command with --debug for the traceback and report it", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
