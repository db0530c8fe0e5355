"""Measurements the IMU does not carry the filter to (docs/algorithm.md §8). Those after the last
IMU sample are never reached: left out and counted. Those crowded into one IMU interval beyond what the engines
hold ahead of the IMU (QUEUE_CAPACITY: the samples of a 100 Hz magnetometer in an IMU gap of
0.64 s, the fixes of an hour's IMU hole) are dropped, but for the last QUEUE_CAPACITY of each such
interval, those nearest the IMU sample that ends it; the IMU gives one increment over the whole
interval, so the samples inside it would only be fused along a straight guess anyway.

A measurement of interval k (IMU samples k-1, k) is one with t_{k-1} + tol < t <= t_k + tol: the
batch driver pushes it before IMU sample k and the navigator queues it until then."""
from __future__ import annotations

import dataclasses

import numpy as np

from .dataset import Dataset
from .params import QUEUE_CAPACITY


def within_imu_coverage(ds: Dataset, fuse_mag: bool, tol_s: float) -> tuple[Dataset, list[str]]:
    """ds without the measurements no engine can queue, and the notes on those dropped or never reached."""
    t_imu = ds.imu.t_s
    streams = {"GNSS": ds.gnss.t_s if ds.gnss is not None else np.zeros(0),
               "magnetometer": ds.mag.t_s if ds.mag is not None and fuse_mag else np.zeros(0)}
    what = {"GNSS": "fixes", "magnetometer": "samples"}
    notes = []
    after = {name: t > t_imu[-1] + tol_s for name, t in streams.items()}
    for name, late in after.items():
        if late.any():
            notes.append(f"{name}: {int(late.sum())} {what[name]} after the last IMU sample (t = {t_imu[-1]:.3f} s), "
                         "not used")
    crowd = _keep_last_per_interval(t_imu + tol_s, list(streams.values()))
    dropped = {name: int(np.count_nonzero(~k)) for name, k in zip(streams, crowd)}
    if any(dropped.values()):
        first = min(float(t[~k][0]) for t, k in zip(streams.values(), crowd) if (~k).any())
        counts = ", ".join(f"{n} {name} {what[name]}" for name, n in dropped.items() if n)
        notes.append(f"IMU gaps: {counts} dropped from IMU intervals holding more than {QUEUE_CAPACITY} "
                     f"measurements (the first at t = {first:.3f} s); the last {QUEUE_CAPACITY} of each such "
                     "interval kept, as many as the engines hold ahead of the IMU")
    keep = {name: k & ~after[name] for name, k in zip(streams, crowd)}
    gnss, mag = ds.gnss, ds.mag     # a stream left with nothing is no stream (None), as if never logged
    if gnss is not None and not keep["GNSS"].all():
        gnss = None if not keep["GNSS"].any() else dataclasses.replace(
            gnss, **{f.name: getattr(gnss, f.name)[keep["GNSS"]] for f in dataclasses.fields(gnss)})
    if ds.mag is not None and fuse_mag and not keep["magnetometer"].all():
        mag = None if not keep["magnetometer"].any() else dataclasses.replace(
            mag, t_s=mag.t_s[keep["magnetometer"]], field_b_T=mag.field_b_T[keep["magnetometer"]])
    if gnss is ds.gnss and mag is ds.mag:
        return ds, notes
    return dataclasses.replace(ds, gnss=gnss, mag=mag), notes


def _keep_last_per_interval(t_end_s: np.ndarray, times: list[np.ndarray]) -> list[np.ndarray]:
    """For each array of measurement times, which to keep: in each IMU interval k (1 <= k < N:
    t_end_s[k-1] < t <= t_end_s[k]), all of the streams together, the last QUEUE_CAPACITY by time."""
    t_all = np.concatenate(times)
    k_all = np.searchsorted(t_end_s, t_all, side="left")
    keep_all = np.ones(t_all.size, dtype=bool)
    queued = (k_all >= 1) & (k_all < t_end_s.size)     # the others are applied at once, or never reached
    if np.bincount(k_all[queued], minlength=1).max(initial=0) > QUEUE_CAPACITY:
        order = np.lexsort((t_all, k_all))              # by interval, then by time
        k_sorted = k_all[order]
        from_end = np.searchsorted(k_sorted, k_sorted, side="right") - 1 - np.arange(t_all.size)
        keep_all[order] = (from_end < QUEUE_CAPACITY) | ~queued[order]
    return np.split(keep_all, np.cumsum([t.size for t in times])[:-1])
