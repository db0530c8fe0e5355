"""The evaluation subcommands of the CLI: insfusion reproduce | evaluate | plot (cli.py wires them)."""
from __future__ import annotations

import json
from pathlib import Path

# The report averages over driving modes; a standstill is not one (at rest tilt and the
# horizontal accelerometer bias cannot be told apart: tilt error ~ bias / g ~ 0.5 deg), so
# `static` is studied on its own (--modes static).
DEFAULT_MODES = ["urban", "highway", "winding", "hilly", "figure8"]


def _config(args):
    from ..config import Config
    if getattr(args, "config", None):
        return Config.from_toml(args.config)
    return Config.preset(args.preset)


REPORT_FILTER = "report_15_state"   # the report's own filter, beside the default (its JSON key and column)


def report_filter(config):
    """The report's exact filter on config's sensors: the [filter] table of preset paper15 (15
    states, 3-axis magnetometer against the model taken as exact, the +-10 % gate only)."""
    import tomllib
    from importlib import resources
    from ..config import Config
    text = resources.files("insfusion.presets").joinpath("paper15.toml").read_text("utf-8")
    return Config.from_dict({"filter": tomllib.loads(text)["filter"]}, source=f"{config.name}+paper15 filter",
                            base=config)


def _write_json(path: str, data: dict) -> None:
    from .report import table_json
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(table_json(data), indent=2) + "\n", encoding="utf-8")
    print(f"wrote {path}")


def cmd_reproduce(args) -> int:
    from ..sim import MODES
    from .montecarlo import run_study
    from .report import write_study_report
    from .table import nees_text, nis_text, side_by_side
    config = _config(args)
    modes = args.modes or DEFAULT_MODES
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        raise ValueError(f"--modes: unknown mode(s) {', '.join(unknown)}; known: {', '.join(MODES)}")
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs: expected at least 1, got {args.jobs}")
    duration_s = config.sim.duration_s if args.duration is None else args.duration
    if args.skip >= duration_s:
        raise ValueError(f"--skip {args.skip:g} s leaves no epochs of runs of {duration_s:g} s")
    compare = {} if args.no_compare else {REPORT_FILTER: report_filter(config)}
    table = run_study(config, modes, args.runs, duration_s=args.duration, jobs=args.jobs,
                      scheduler=args.scheduler, seed0=args.seed, skip_s=args.skip,
                      series=bool(args.report), progress=not args.quiet, compare=compare,
                      smooth=not args.no_smooth)
    print(f"insfusion reproduce: configuration {config.name}, {args.runs} run(s) x {len(modes)} mode(s) "
          f"({', '.join(modes)}), {table['elapsed_s']:.1f} s")
    print(side_by_side(table))
    print(nees_text(table["nees"]))
    if "nees_smoothed" in table:
        print(nees_text(table["nees_smoothed"], "the smoother"))
    print(nis_text(table["nis"]))
    for name, c in table["compare"].items():
        print(nees_text(c["nees"], name))
    if args.report:
        print(f"wrote {write_study_report(table, args.report, config.name)}")
    if args.json:
        _write_json(args.json, table)
    return 0


def cmd_evaluate(args) -> int:
    from .metrics import LABELS
    from .pair import evaluate_files
    result, _ = evaluate_files(args.solution, args.truth, skip_s=args.skip)
    print(f"{result['epochs']} epochs over {result['duration_s']:.1f} s")
    print(f"{'quantity':32s} {'RMS':>10s} {'max':>10s} {'p95':>10s}")
    for key, m in result["metrics"].items():
        print(f"{LABELS[key]:32s} {m['rms']:10.4g} {m['max']:10.4g} {m['p95']:10.4g}")
    if result["nees"]:
        print("mean NEES (3 dof, " + result["nees_note"] + "): "
              + ", ".join(f"{k} {v:.2f}" for k, v in result["nees"].items()))
    if args.json:
        _write_json(args.json, result)
    return 0


def cmd_plot(args) -> int:
    from .pair import evaluate_files, pair_series
    from .report import write_pair_report
    result, parts = evaluate_files(args.solution, args.truth, skip_s=args.skip)
    print(f"wrote {write_pair_report(pair_series(*parts), result['metrics'], args.out, result['nees'])}")
    return 0
