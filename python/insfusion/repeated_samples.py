"""IMU records a logger wrote twice: the same time and the same values. Such a repeat carries no
motion of its own, so it is dropped, counted and reported; two different samples at one time
are left for `check_dataset` to refuse (which of them is right cannot be known)."""
from __future__ import annotations

import dataclasses

import numpy as np

from .dataset import Dataset, rows_of


def without_repeated_imu_samples(ds: Dataset) -> tuple[Dataset, str | None]:
    """ds without its repeated IMU records, and a note when there were any."""
    imu = ds.imu
    t = np.asarray(imu.t_s)
    gyro, accel = np.asarray(imu.gyro_rad_s), np.asarray(imu.accel_m_s2)
    if t.ndim != 1 or t.size < 2 or gyro.shape != (t.size, 3) or accel.shape != (t.size, 3):
        return ds, None   # check_dataset names what is wrong
    repeat = (t[1:] == t[:-1]) & np.all(gyro[1:] == gyro[:-1], axis=1) & np.all(accel[1:] == accel[:-1], axis=1)
    if not repeat.any():
        return ds, None
    keep = np.concatenate([[True], ~repeat])
    first = int(np.flatnonzero(repeat)[0]) + 1
    note = (f"imu: {int(repeat.sum())} samples were repeats of the sample before (same time and values) and were "
            f"dropped, the first at sample {first} (t = {float(t[first]):.6f} s)")
    return dataclasses.replace(ds, imu=rows_of(imu, keep)), note
