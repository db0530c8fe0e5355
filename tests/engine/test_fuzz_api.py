"""Property-based tests of the Python API (insfusion.run on a Dataset built in memory): whatever
one array of a valid dataset is replaced by (non-finite or huge values, another shape, another
dtype, a list, times out of order or repeated), the run either gives a solution that is finite
everywhere, or refuses the dataset with a DatasetError that names the field; never another
exception, never a crash of the extension (a crash would end the test process)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import insfusion
from insfusion.dataset import DatasetError

API = settings(derandomize=True, database=None, deadline=None, max_examples=120,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# (sensor, array): what the fuzz replaces
FIELDS = [("imu", "t_s"), ("imu", "gyro_rad_s"), ("imu", "accel_m_s2"),
          ("gnss", "t_s"), ("gnss", "lat_rad"), ("gnss", "lon_rad"), ("gnss", "height_m"),
          ("gnss", "vel_ned_m_s"), ("gnss", "std_ned_m"), ("gnss", "std_vel_m_s"),
          ("mag", "t_s"), ("mag", "field_b_T")]
BAD_VALUES = [np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0, -1.0]


@pytest.fixture(scope="module")
def base():
    config = insfusion.Config.preset("paper")
    return config, insfusion.simulate(config, mode="urban", seed=3, duration_s=12.0)


@st.composite
def mutation(draw):
    """(sensor, array, how, value or None, where as a fraction of the rows)."""
    sensor, name = draw(st.sampled_from(FIELDS))
    how = draw(st.sampled_from(["value", "value", "shape", "dtype", "list", "order", "repeat", "empty"]))
    return sensor, name, how, draw(st.sampled_from(BAD_VALUES)), draw(st.floats(0.0, 1.0))


def mutated(ds, sensor, name, how, value, where):
    part = getattr(ds, sensor)
    a = np.array(getattr(part, name), dtype=float, copy=True)
    i = min(int(where * a.shape[0]), a.shape[0] - 1)
    if how == "value":
        a[i] = value
    elif how == "shape":
        a = a.reshape(a.shape[0], -1)[:, :-1] if a.ndim == 2 else a[:, None].repeat(2, axis=1)
    elif how == "dtype":
        a = a.astype(str)
    elif how == "list":
        a = a.tolist()
    elif how == "order":
        j = min(i + 1, a.shape[0] - 1)
        a[[i, j]] = a[[j, i]]
    elif how == "repeat":
        a[i] = a[i - 1] if i else a[1]
    else:
        a = a[:0]
    return dataclasses.replace(ds, **{sensor: dataclasses.replace(part, **{name: a})})


@API
@given(m=mutation())
def test_a_run_is_finite_or_refused_with_the_field_named(base, m):
    config, ds = base
    sensor, name, how, value, where = m
    try:
        sol = insfusion.run(mutated(ds, sensor, name, how, value, where), config)
    except DatasetError as e:
        # the array itself, or its sensor where the fault is between arrays (e.g. row counts)
        assert f"{sensor}.{name}" in str(e) or f"{sensor}: " in str(e) or f"{sensor}.t_s" in str(e), (m, str(e))
        assert "np.float64" not in str(e) and "array(" not in str(e), str(e)
        return
    for key in ("lat_rad", "lon_rad", "height_m", "vel_ned_m_s", "euler_rad"):
        assert np.all(np.isfinite(getattr(sol.trajectory, key))), (m, key)
    assert np.all(np.isfinite(sol.std_ned_m)) and np.all(np.isfinite(sol.std_euler_rad)), m
