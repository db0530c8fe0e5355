"""tools/scale_factor_study.py in its smoke mode: 6 minutes of the study's 200 Hz MEMS drive with
400-1900 ppm scale-factor errors, through the KF-GINS files and back, one seed. The scale-factor
states must learn the scale factors the drive excites (gyro z from the turns, accelerometer z from
gravity) to within their 1-sigma, and must improve attitude and velocity over the 15 states on the
same files. The hour-long study is in the README ("Scale factors against KF-GINS")."""
from __future__ import annotations

import math

import numpy as np
import pytest


@pytest.fixture(scope="module")
def smoke(tool, kfgins_stand_in):
    study = tool("scale_factor_study")
    result = study.study(runs=1, hours=0.1, skip_s=60.0, outage_every_s=120.0, outage_s=60.0,
                         kfgins=str(kfgins_stand_in.path))[0]
    return study, result


def test_drive_and_files(smoke):
    study, r = smoke
    assert r["drive"]["turns"] == 8 and r["drive"]["speed_changes"] == 4
    assert r["outages"] == 2
    # the scale-factor filter takes every fix of the cm-level GNSS file (position only)
    assert r["filters"]["sf"]["gnss"]["rejected"] == 0
    assert r["filters"]["sf"]["gnss"]["used"] == 361


@pytest.mark.parametrize("sensor", ["gyro", "accel"])
def test_excited_scale_factors_recovered(smoke, sensor):
    study, r = smoke
    d = r["filters"]["sf"]["scale"][sensor]
    true, est, sigma = (np.array(d[k])[2] for k in ("true_ppm", "estimate_ppm", "sigma_ppm"))   # z axis
    assert abs(true) >= study.SCALE_RANGE_PPM[0]
    assert sigma < 0.3 * study.SCALE_SIGMA_PPM          # learned, not the prior
    assert abs(est - true) < 3.0 * sigma                # and the 1-sigma covers the error
    assert abs(est - true) < 0.3 * abs(true)


def test_scale_states_beat_15_states(smoke):
    _, r = smoke
    f15, fsf = r["filters"]["15_nogate"], r["filters"]["sf"]
    for key in ("roll_pitch_deg", "velocity_3d_m_s", "outage_rms_m"):
        assert fsf[key] < 0.85 * f15[key], key


def test_15_states_with_the_gate_recover_instead_of_locking_out(smoke):
    """The 15 states cannot model the ~1900 ppm accelerometer-z scale error: the 5-sigma gate
    rejects the 2 cm fixes from the standstill on. A position-only reset that left the velocity
    and the accelerometer bias as they were locked the filter out (294 fixes gated, 58 resets,
    5.6 m/s velocity RMS; 12 resets with the velocity alone widened); widening both at the reset
    (docs/algorithm.md §8a) lets the next fixes find them: about as good as no gate at all."""
    _, r = smoke
    f15, f15_open = r["filters"]["15"], r["filters"]["15_nogate"]
    assert f15["gnss"]["reset"] <= 2 and f15["gnss"]["rejected"] < 20, f15["gnss"]
    assert f15["velocity_3d_m_s"] < 1.5 * f15_open["velocity_3d_m_s"], (f15["velocity_3d_m_s"], f15_open["velocity_3d_m_s"])
    assert f15["outage_rms_m"] < 1.5 * f15_open["outage_rms_m"]


def test_kfgins_rows_come_from_its_own_outputs_at_its_epochs(smoke, kfgins_stand_in):
    """KF-GINS run on the same files (here the stand-in of conftest.py: the truth moved 1 m north,
    0.5 m of position 1-sigma per axis): its rows are read from its navigation result and state
    1-sigma, and the table compares with them instead of the issue's figures."""
    study, r = smoke
    k = r["kfgins"]
    assert k["heading_deg"] < 1e-6 and k["roll_pitch_deg"] < 1e-6 and k["velocity_3d_m_s"] < 1e-9
    assert math.isclose(k["outage_rms_m"], kfgins_stand_in.north_m, rel_tol=1e-3)
    horizontal_sigma = math.hypot(kfgins_stand_in.position_sigma_m, kfgins_stand_in.position_sigma_m)
    assert math.isclose(k["outage_end_nees"], (kfgins_stand_in.north_m / horizontal_sigma) ** 2, rel_tol=1e-3)
    row = next(line for line in study.table([r]).splitlines() if line.startswith("| horizontal RMS over the 60 s"))
    ours = r["filters"]["sf"]["outage_rms_m"]
    assert f"| {ours / k['outage_rms_m']:.2f} |" in row     # the ratio is to the KF-GINS run here
