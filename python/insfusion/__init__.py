"""insfusion: loosely coupled INS/GNSS/magnetometer navigation.

    import insfusion
    config = insfusion.Config.preset("paper")
    dataset = insfusion.simulate(config, mode="urban", seed=1)
    solution = insfusion.run(dataset, config)

The compiled core (`insfusion._core`) is imported when first needed, so the pure-Python parts
(configuration, readers, the NumPy reference, the simulator) work without it.
"""
from __future__ import annotations

from .config import Config, ConfigError
from .dataset import Dataset, DatasetError, read_dataset, write_dataset

__version__ = "0.1.0"
__all__ = ["Config", "ConfigError", "Dataset", "DatasetError", "Navigator", "read_dataset", "run",
           "simulate", "write_dataset", "free_inertial"]


def run(dataset, config=None, engine: str = "cpp", smooth: bool = False):
    """Run the navigator on a Dataset; with smooth=True returns (filtered, smoothed) Solutions
    (see insfusion.engine.run)."""
    from .engine import run as _run
    return _run(dataset, config, engine, smooth)


def simulate(config=None, mode=None, seed: int = 0, **kwargs):
    """Simulate a scenario; returns a Dataset with its truth (see insfusion.sim)."""
    from .sim import simulate as _simulate
    return _simulate(config if config is not None else Config.preset("paper"), mode=mode, seed=seed, **kwargs)


def free_inertial(imu, lat_rad, lon_rad, height_m, vel_ned_m_s, q_nb):
    """Free inertial navigation over ImuData from an initial state: (N, 10) rows
    [t, lat, lon, h, vN, vE, vD, roll, pitch, yaw] (the INS-alone subsystem)."""
    from .streaming import free_inertial as _free_inertial
    return _free_inertial(imu, lat_rad, lon_rad, height_m, vel_ned_m_s, q_nb)


def __getattr__(name):
    if name == "Navigator":
        from .streaming import Navigator
        return Navigator
    raise AttributeError(f"module 'insfusion' has no attribute '{name}'")
