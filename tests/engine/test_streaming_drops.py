"""Non-finite samples in streaming (docs/algorithm.md §8b): insfusion.Navigator drops them and
counts each by reason; the core refuses them with a ValueError saying what it expected and stays
as it was. Dropping must equal not having had the sample: checked against the batch engine on the
dataset without those samples."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import insfusion
from insfusion.engine import prepare, run_engine
from insfusion.increments import imu_increments
from test_closed_loop import _true_start

IMU_BAD = (150, 420)        # IMU samples given a NaN rate
IMU_BAD_TIME = (700,)       # and one given a NaN time
GNSS_BAD_POS = (7,)         # fixes given a NaN latitude
GNSS_BAD_VEL = (12, 13)     # fixes given a NaN velocity (position kept)
MAG_BAD = (300, 301, 302)   # magnetometer samples given a NaN field


def _start(ds):
    init = ds.initial
    return dict(t0_s=ds.imu.t_s[0], lat_rad=init.lat_rad, lon_rad=init.lon_rad, height_m=init.height_m,
                euler_rad=init.euler_rad, vel_ned_m_s=init.vel_ned_m_s, lever_arm_b_m=ds.lever_arm_b_m,
                std_position_m=3.0, std_velocity_m_s=0.3, std_roll_pitch_rad=math.radians(1.0),
                std_yaw_rad=math.radians(3.0), mag_calibrated=ds.mag.calibrated)


@pytest.fixture(scope="module")
def case():
    config = insfusion.Config.preset("paper")
    ds = insfusion.simulate(config, mode="urban", seed=8, duration_s=30.0)
    ds.initial = _true_start(ds, 3.0, 0.3, math.radians(1.0), math.radians(3.0))   # what _start gives
    return config, ds, prepare(ds, config)


def test_non_finite_samples_are_dropped_counted_and_equal_to_their_absence(case):
    config, ds, inputs = case
    gnss, mag = inputs.gnss.copy(), inputs.mag.copy()
    gyro = ds.imu.gyro_rad_s.copy()
    gyro[list(IMU_BAD), 1] = np.nan
    t_imu = ds.imu.t_s.copy()
    t_imu[list(IMU_BAD_TIME)] = np.nan
    gnss[list(GNSS_BAD_POS), 1] = np.nan
    gnss[list(GNSS_BAD_VEL), 5] = np.nan
    mag[list(MAG_BAD), 2] = np.inf
    nav = insfusion.Navigator(config, **_start(ds))
    ig = im = 0
    for k, t in enumerate(ds.imu.t_s):
        while ig < len(gnss) and gnss[ig, 0] <= t + 1e-6:
            g = gnss[ig]
            nav.push_gnss(g[0], g[1], g[2], g[3], vel_ned_m_s=g[4:7], std_ned_m=g[7:10], std_vel_m_s=g[10])
            ig += 1
        while im < len(mag) and mag[im, 0] <= t + 1e-6:
            nav.push_mag(mag[im, 0], mag[im, 1:4], model_n_T=mag[im, 4:7])
            im += 1
        if k > 0:
            nav.push_imu(t_imu[k], gyro[k], ds.imu.accel_m_s2[k])
    assert nav.dropped == {
        "imu: a non-finite time, rate or variance": len(IMU_BAD) + len(IMU_BAD_TIME),
        "gnss: a non-finite time, position or position 1-sigma": len(GNSS_BAD_POS),
        "gnss: a non-finite velocity or velocity 1-sigma (the position used)": len(GNSS_BAD_VEL),
        "magnetometer: a non-finite time, field or model field": len(MAG_BAD),
    }
    # The batch engine on the inputs without those samples: the IMU rows after a dropped one
    # span both intervals with the later sample's rate, as the streaming wrapper integrates them.
    keep = np.ones(ds.imu.t_s.size, bool)
    keep[list(IMU_BAD + IMU_BAD_TIME)] = False
    imu = dataclasses.replace(ds.imu, t_s=ds.imu.t_s[keep], gyro_rad_s=ds.imu.gyro_rad_s[keep],
                              accel_m_s2=ds.imu.accel_m_s2[keep])
    thinned = dataclasses.replace(inputs, imu=imu_increments(imu),
                                  gnss=np.delete(inputs.gnss, list(GNSS_BAD_POS), axis=0),
                                  mag=np.delete(inputs.mag, list(MAG_BAD), axis=0))
    thinned.gnss[[k - len(GNSS_BAD_POS) for k in GNSS_BAD_VEL], 4:7] = np.nan   # a fix without velocity
    row = run_engine(thinned, "cpp")["nav"][-1]
    assert abs(nav.lat_rad - row[1]) * 6.37e6 < 1e-6
    np.testing.assert_allclose(nav.vel_n_m_s, row[4:7], atol=1e-9)
    np.testing.assert_allclose(nav.euler_rad, row[7:10], atol=1e-10)


@pytest.mark.parametrize("push, args, message", [
    ("push_imu", (0.01, [np.nan, 0, 0], [0, 0, 0]), "push_imu: expected finite time and increments"),
    ("push_imu", (np.inf, [0, 0, 0], [0, 0, 0]), "push_imu: expected finite time and increments"),
    ("push_gnss", (0.5, 0.7, np.nan, 10.0, [1, 1, 2]), "push_gnss: expected finite time and position"),
    ("push_gnss", (0.5, 0.7, 0.1, 10.0, [1, 1, 2], [0, np.inf, 0], [0.1, 0.1, 0.1]),
     "push_gnss: .*either a finite velocity"),
    ("push_mag", (0.5, [2e-5, 0, np.nan], [2e-5, 0, 4e-5]), "push_mag: expected finite time, measured field"),
])
def test_the_core_refuses_a_non_finite_sample_and_stays_as_it_was(case, push, args, message):
    """The raw core (_core.Navigator, increments in, the base of insfusion.Navigator) raises."""
    config, ds, _ = case
    nav = insfusion.Navigator(config, **{**_start(ds), "t0_s": 0.0})
    before = (nav.time_s, nav.lat_rad, nav.covariance.copy())
    with pytest.raises(ValueError, match=message):
        getattr(insfusion._core.Navigator, push)(nav, *args)
    assert (nav.time_s, nav.lat_rad) == before[:2]
    np.testing.assert_array_equal(nav.covariance, before[2])
    assert nav.dropped == {}


def test_a_refusal_of_finite_numbers_is_raised_not_counted(case):
    """Only a non-finite number makes a drop: time going backwards, a negative variance or a zero
    position 1-sigma are the caller's errors, raised as the core words them."""
    config, ds, _ = case
    nav = insfusion.Navigator(config, **_start(ds))
    t = ds.imu.t_s
    nav.push_imu(t[1], ds.imu.gyro_rad_s[1], ds.imu.accel_m_s2[1])
    with pytest.raises(ValueError, match="does not come after the state time"):
        nav.push_imu(t[0], ds.imu.gyro_rad_s[1], ds.imu.accel_m_s2[1])
    with pytest.raises(ValueError, match="var_vel: expected a finite variance >= 0"):
        nav.push_imu(t[2], ds.imu.gyro_rad_s[2], ds.imu.accel_m_s2[2], 0.0, -1e-6)
    with pytest.raises(ValueError, match="positive position 1-sigma"):
        nav.push_gnss(t[2], ds.initial.lat_rad, ds.initial.lon_rad, 100.0, std_ned_m=[1.0, 0.0, 2.0])
    assert nav.time_s == t[1] and nav.dropped == {}


def test_without_a_model_field_the_geomagnetic_model_is_asked_at_the_position_every_refresh(case, monkeypatch):
    """push_mag without model_n_T: the model's field at the navigator's position when the sample
    comes, asked again only after field_refresh_s: the same state as pushing those fields."""
    import insfusion.streaming as streaming
    config, ds, inputs = case
    asked = []

    def model(start_years, t_s, lat_rad, lon_rad, height_m):
        asked.append((t_s, lat_rad, lon_rad, height_m))
        return streaming.geomag.field_ned_T(lat_rad, lon_rad, height_m, start_years + t_s / streaming.geomag.JULIAN_YEAR_S)

    monkeypatch.setattr(streaming, "_model_field_T", model)
    start = {**_start(ds), "start_time_utc": ds.start_time_utc, "field_refresh_s": 5.0}
    own, given = insfusion.Navigator(config, **start), insfusion.Navigator(config, **start)
    im, field, field_t = 0, None, -math.inf
    for k in range(1, ds.imu.t_s.size):
        while im < len(inputs.mag) and inputs.mag[im, 0] <= ds.imu.t_s[k - 1] + 1e-6:
            t_m = inputs.mag[im, 0]
            if t_m - field_t >= 5.0:
                field = streaming.geomag.field_ned_T(given.lat_rad, given.lon_rad, given.height_m,
                                                     streaming.geomag.decimal_year(ds.start_time_utc)
                                                     + t_m / streaming.geomag.JULIAN_YEAR_S)
                field_t = t_m
            own.push_mag(t_m, inputs.mag[im, 1:4])
            given.push_mag(t_m, inputs.mag[im, 1:4], model_n_T=np.asarray(field, float).reshape(3))
            im += 1
        for nav in (own, given):
            nav.push_imu(ds.imu.t_s[k], ds.imu.gyro_rad_s[k], ds.imu.accel_m_s2[k])
    assert im > 100
    np.testing.assert_allclose([a[0] for a in asked], [0.0, 5.0, 10.0, 15.0, 20.0, 25.0], atol=0.011)   # 30 s
    assert (own.lat_rad, *own.vel_n_m_s, *own.euler_rad) == (given.lat_rad, *given.vel_n_m_s, *given.euler_rad)
    np.testing.assert_array_equal(own.covariance, given.covariance)


def test_samples_may_be_any_sequence_of_three_numbers_and_nothing_else(case):
    """Lists, tuples and NumPy rows give the same state; another length is refused, naming the
    argument, and is not counted as a drop."""
    config, ds, _ = case
    states = []
    for kind in (np.asarray, list, tuple):
        nav = insfusion.Navigator(config, **_start(ds))
        for k in range(1, 50):
            nav.push_imu(ds.imu.t_s[k], kind(ds.imu.gyro_rad_s[k]), kind(ds.imu.accel_m_s2[k]))
        states.append((nav.lat_rad, *nav.vel_n_m_s, *nav.euler_rad))
    assert states[0] == states[1] == states[2]
    with pytest.raises(ValueError, match="gyro_rad_s: expected 3 numbers, got 2"):
        nav.push_imu(ds.imu.t_s[50], [0.0, 0.0], [0.0, 0.0, 9.8])
    with pytest.raises(ValueError, match="field_b_T: expected 3 numbers, got 4"):
        nav.push_mag(ds.imu.t_s[49], [1e-5] * 4, model_n_T=[1e-5] * 3)
    assert nav.dropped == {}


def test_a_state_that_overflows_stops_the_navigator_naming_the_time(case):
    """§8b's last guard: finite samples whose effect overflows (a specific force of 1e300 m/s^2,
    every number finite as given) leave a non-finite state or covariance, and the core stops with
    an error that names the time instead of handing it on."""
    config, ds, _ = case
    nav = insfusion.Navigator(config, **_start(ds))
    t = ds.imu.t_s
    for k in range(1, 11):   # ordinary samples first
        nav.push_imu(t[k], ds.imu.gyro_rad_s[k], ds.imu.accel_m_s2[k])
    with pytest.raises(RuntimeError, match=r"numerical failure at t = \d+\.\d+ s: .*no longer finite"):
        for k in range(11, 200):
            nav.push_imu(t[k], ds.imu.gyro_rad_s[k], np.array([1e300, 0.0, 0.0]))


def test_a_navigator_is_freed_once_dropped(case):
    """Its model-field callback holds no reference back to it (the core's class takes no part in
    cycle detection, so such a cycle would never be freed)."""
    import gc
    import weakref
    config, ds, _ = case
    nav = insfusion.Navigator(config, **_start(ds))
    nav.push_mag(ds.imu.t_s[0], [2e-5, 0.0, 4e-5])   # the callback asked once
    gone = weakref.ref(nav)
    del nav
    gc.collect()
    assert gone() is None
