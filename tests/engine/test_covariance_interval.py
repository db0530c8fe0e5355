"""[filter] covariance_interval_s (docs/algorithm.md §8c) from the configuration to the engines:
read and checked, said in the summary, and set aside (with a note) for the smoother, which needs
the covariance at every IMU step."""
import dataclasses

import numpy as np
import pytest

import insfusion
from insfusion.config import Config, ConfigError
from insfusion.dataset import rows_of


def _with_interval(config: Config, interval_s: float) -> Config:
    return config.replace(filter=dataclasses.replace(config.filter, covariance_interval_s=interval_s))


@pytest.fixture(scope="module")
def short_run():
    config = Config.preset("paper")
    return config, insfusion.simulate(config, mode="urban", seed=4, duration_s=90)


def test_the_configuration_reads_and_checks_it(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[filter]\ncovariance_interval_s = 0.05\n", encoding="utf-8")
    assert Config.from_toml(path).filter_params().covariance_interval_s == 0.05
    path.write_text("[filter]\ncovariance_interval_s = -0.1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="covariance_interval_s"):
        Config.from_toml(path)


def test_the_summary_says_so_and_the_records_are_fewer(short_run):
    config, ds = short_run
    every_step = insfusion.run(ds, _with_interval(config, 0.0))
    interval = insfusion.run(ds, _with_interval(config, 0.1))
    assert any("covariance propagated once per 0.1 s" in n for n in interval.notes)
    assert not any("covariance propagated once per" in n for n in every_step.notes)
    mag = lambda s: np.sum(s.innovations[:, 1] >= 2)   # noqa: E731
    # single samples while the heading is above 1 deg (the first ~45 s: 30 s standing still),
    # then one mean per 0.1 s
    assert mag(interval) < 0.6 * mag(every_step)
    # the same navigation to within what 90 s of a converging filter allows
    d_lat_m = (interval.trajectory.lat_rad - every_step.trajectory.lat_rad) * 6.37e6
    assert np.sqrt(np.mean(d_lat_m**2)) < 0.2


@pytest.mark.parametrize("engine", ["cpp", "reference"])
def test_the_smoother_runs_at_every_step_and_says_so(short_run, engine):
    config, ds = short_run
    if engine == "reference":   # 20 s is enough for the NumPy engine
        ds = dataclasses.replace(ds, imu=rows_of(ds.imu, ds.imu.t_s < ds.imu.t_s[0] + 20.0))
    filtered, smoothed = insfusion.run(ds, _with_interval(config, 0.1), engine=engine, smooth=True)
    _, smoothed_every_step = insfusion.run(ds, _with_interval(config, 0.0), engine=engine, smooth=True)
    assert any("smoothing: the covariance propagated at every IMU step" in n for n in smoothed.notes)
    np.testing.assert_array_equal(smoothed.trajectory.lat_rad, smoothed_every_step.trajectory.lat_rad)
    np.testing.assert_array_equal(smoothed.std_ned_m, smoothed_every_step.std_ned_m)
