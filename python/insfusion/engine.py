"""From a Dataset and a Config to an engine and back to a Solution (docs/algorithm.md §9).

`prepare` gathers the engine's inputs (IMU increments, GNSS rows and their 1-sigma, the model
field along the route, the initial state for the configuration's state layout); `run` hands them
to the C++ core or the NumPy reference (same inputs, same outputs) and turns the result into a
Solution with notes on what each sensor contributed.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from .config import Config
from .dataset import Dataset
from .dataset_checks import check_dataset
from .gnss_noise import consider_unestimated_errors, gnss_array, unestimated_gnss_position_variance
from .imu_coverage import within_imu_coverage
from .imu_noise import with_measured_noise
from .increment_variance import increment_variance
from .increments import imu_increments
from .initial_state import dataset_hard_iron_prior_T, initial_state
from .model_field import mag_array, mag_fused
from .params import FilterParams, InitialState
from .repeated_samples import without_repeated_imu_samples
from .solution import Solution
from .update_summary import summarize_updates

ENGINES = ("cpp", "reference")


@dataclass
class EngineInputs:
    params: FilterParams
    init: InitialState
    imu: np.ndarray     # (N, 7) increments
    gnss: np.ndarray    # (M, 13)
    mag: np.ndarray     # (K, 7)
    notes: list[str] = field(default_factory=list)
    imu_increment_var: np.ndarray | None = None   # (N, 2), None: zeros


def state_blocks(params: FilterParams, engine: str = "cpp") -> dict[str, int]:
    """The state layout the parameters choose, as the engine lays it out: {"size": n, block name:
    first index} (docs/algorithm.md §0.1). Each engine answers for itself, so that a layout
    mistake in one is caught by the cross-check rather than handed to both."""
    if engine == "cpp":
        from . import _core
        return dict(_core.layout(params))
    if engine == "reference":
        from .reference.layout import layout_of
        lay = layout_of(params)
        return {"size": lay.n, **{name: lay.offset(name) for name in lay.blocks}}
    raise ValueError(f"unknown engine '{engine}'; expected one of {', '.join(ENGINES)}")


def _checked(ds: Dataset) -> tuple[Dataset, str | None]:
    """The dataset without repeated IMU samples, and the note on them; a DatasetError unless it
    passes the checks (dataset_checks.py)."""
    ds, repeat_note = without_repeated_imu_samples(ds)
    check_dataset(ds)
    return ds, repeat_note


def _without_unused_mag_blocks(config: Config, ds: Dataset) -> tuple[Config, list[str]]:
    """The configuration without the hard-iron and field-error blocks (docs/algorithm.md §0.1)
    when no magnetometer sample will be fused: no update reaches them and nothing in the dynamics
    couples them to the other states, so they would only carry their prior (and 12 columns of it
    in solution.csv) at the cost of a larger state."""
    flt = config.filter
    blocks = [name for name, on in (("hard-iron", flt.mag_bias_states), ("field-error", flt.field_error_states)) if on]
    if not blocks or mag_fused(ds, config):
        return config, []
    config = config.replace(filter=replace(flt, mag_bias_states=False, field_error_states=False))
    several = len(blocks) > 1
    return config, [f"state: no magnetometer sample to fuse, so the {' and '.join(blocks)} block{'s' if several else ''} "
                    f"left out (nothing would move {'them' if several else 'it'} from the prior)"]


def prepare(ds: Dataset, config: Config, engine: str = "cpp", describe: bool = True) -> EngineInputs:
    """The engine's inputs and the notes on how they were made; describe=False leaves out what
    only the notes use (the IMU noise measured on the data, unless the filter takes it from there)."""
    return _prepare_checked(*_checked(ds), config, engine, describe)


def _prepare_checked(ds: Dataset, repeat_note: str | None, config: Config, engine: str,
                     describe: bool) -> EngineInputs:
    """prepare() of a dataset that _checked() returned."""
    imu = ds.imu
    ds, coverage_notes = within_imu_coverage(ds, mag_fused(ds, config), config.filter.time_tolerance_s)
    config, layout_notes = _without_unused_mag_blocks(config, ds)
    config, noise_notes = with_measured_noise(config, ds, describe)
    params = config.filter_params(ds.lever_arm_b_m)
    init, how = initial_state(ds, config, state_blocks(params, engine))
    notes = [how] + noise_notes + coverage_notes + layout_notes + ([repeat_note] if repeat_note else [])
    if ds.mag is not None and ds.mag.calibrated and params.mag_bias_states:
        sigma = dataset_hard_iron_prior_T(config, ds) * 1e6
        notes.append("magnetometer samples calibrated: residual hard-iron prior "
                     f"({', '.join(f'{v:.2g}' for v in sigma)}) uT ([mag] calibrated_bias_sigma_uT, or what the "
                     "calibration left undetermined)")
    rate_hz = 1.0 / float(np.median(np.diff(imu.t_s)))
    if abs(rate_hz / config.imu.rate_hz - 1.0) > 0.1:
        notes.append(f"IMU data at {rate_hz:.1f} Hz but [imu] rate_hz = {config.imu.rate_hz:g}: the white-noise "
                     f"sigmas are per sample at {config.imu.rate_hz:g} Hz (density sigma^2 / rate_hz); set rate_hz "
                     "to the rate at which they were specified")
    extra = increment_variance(imu, config)
    extra_note = extra.note()
    if extra_note:
        notes.append(extra_note)
    return EngineInputs(params=params, init=init, imu=imu_increments(imu), gnss=gnss_array(ds, config), mag=mag_array(ds, config),
                        notes=notes, imu_increment_var=extra.var if np.any(extra.var) else None)


def run_engine(inputs: EngineInputs, engine: str = "cpp", smooth: bool = False) -> dict:
    """The engine's output arrays (docs/algorithm.md §8) and its state layout, out["layout"]; with
    smooth, out["smoothed"] holds the smoother's rows (§10) under the same keys."""
    if engine == "cpp":
        from . import _core
        out = _core.run_batch(inputs.params, inputs.init, inputs.imu, inputs.gnss, inputs.mag,
                              inputs.imu_increment_var, smooth=smooth)
    elif engine == "reference":
        from .reference.batch import run_batch
        out = run_batch(inputs.params, inputs.init, inputs.imu, inputs.gnss, inputs.mag, inputs.imu_increment_var,
                        smooth=smooth)
    else:
        raise ValueError(f"unknown engine '{engine}'; expected one of {', '.join(ENGINES)}")
    out["layout"] = state_blocks(inputs.params, engine)
    return out


def run(ds: Dataset, config: Config | None = None, engine: str = "cpp", smooth: bool = False,
        describe: bool = True):
    """Run the navigator on a dataset; returns the Solution (states, 1-sigma, biases, innovations),
    or with smooth=True the pair (filtered, smoothed): the smoothed Solution has the filter's rows
    from the fixed-interval smoother (docs/algorithm.md §10) and shares its innovations.
    describe=False: a run whose notes nobody reads (a Monte Carlo run) skips what only they need
    (prepare); the solution is the same."""
    config = config or Config.preset("paper")
    interval_note = []
    if smooth and config.filter.covariance_interval_s > 0:   # the smoother needs P at every step (§8c)
        interval_note = [f"smoothing: the covariance propagated at every IMU step ([filter] covariance_interval_s = "
                         f"{config.filter.covariance_interval_s:g} applies to runs without the smoother)"]
        config = config.replace(filter=replace(config.filter, covariance_interval_s=0.0))
    checked, repeat_note = _checked(ds)   # refused here, before anything is measured beside the engine
    with ThreadPoolExecutor(max_workers=1) as beside:
        # The IMU noise measured only for the notes (imu_noise.py) is taken on a second thread while
        # the engine runs (run_engine releases the GIL); the filter that takes its noise from the
        # data (white_noise_from_data) needs it first, and prepare measures it.
        measured = (beside.submit(lambda: with_measured_noise(config, checked)[1])
                    if describe and not config.imu.white_noise_from_data else None)
        inputs = _prepare_checked(checked, repeat_note, config, engine, describe and measured is None)
        inputs.notes.extend(interval_note)
        out = run_engine(inputs, engine, smooth)
        if measured is not None:
            inputs.notes[1:1] = measured.result()   # where prepare puts them: after how the run started
    consider_unestimated_errors(out, config, inputs.gnss)
    notes = list(ds.notes) + inputs.notes + summarize_updates(out["innovations"])
    if out["covariance_repairs"]:
        notes.append(f"covariance: found indefinite and repaired {out['covariance_repairs']} times after GNSS "
                     "updates (rounding; docs/algorithm.md §8b)")
    considered = unestimated_gnss_position_variance(config, inputs.gnss)
    if np.any(considered):
        notes.append(f"GNSS: the Gauss-Markov part of its error ({np.sqrt(considered[0]):.2f} m N/E, "
                     f"{np.sqrt(considered[2]):.2f} m D, 1-sigma) cannot be estimated by the filter and "
                     "is included in the reported position 1-sigma")
    if config.filter.covariance_interval_s > 0:
        means = (", and the magnetometer fused as the mean of each interval's samples (one record each; "
                 "docs/algorithm.md §8c)" if config.filter.use_mag and len(inputs.mag) else " (docs/algorithm.md §8c)")
        notes.append(f"covariance propagated once per {config.filter.covariance_interval_s:g} s{means}")
    if ds.mag is not None and not config.filter.use_mag:
        notes.append("magnetometer present but not used (filter.use_mag = false)")
    if ds.mag is None or ds.mag.t_s.size == 0:
        notes.append("no magnetometer data: heading is observable only through GNSS in motion")
    if not len(inputs.gnss):
        notes.append("no GNSS fix within the IMU's time: position and velocity from the IMU alone (free inertial), "
                     "their 1-sigma growing without bound")
    filtered = Solution.from_engine(out, notes=notes, engine=engine)
    if not smooth:
        return filtered
    consider_unestimated_errors(out["smoothed"], config, inputs.gnss)
    smoothed_out = {**out["smoothed"], "innovations": out["innovations"], "layout": out["layout"]}
    how = ["smoothed: fixed-interval Rauch-Tung-Striebel smoother over the whole run (docs/algorithm.md §10); the "
           "innovations are the filter's"]
    if out["smoothed"]["heading_hold_released"]:
        how.append("smoothed: the filter fused heading-only magnetometer samples with their gain held off roll and "
                   "pitch, which a backward pass cannot use; the smoother ran on a forward pass of its own with the "
                   "full gain (docs/algorithm.md §10)")
    smoothed = Solution.from_engine(smoothed_out, engine=engine, notes=notes + how)
    return filtered, smoothed
