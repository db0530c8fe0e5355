"""NumPy reference implementation of the insfusion navigator (docs/algorithm.md).

Written independently of the C++ core from the algorithm note; the two are cross-checked.
One module per section: layout (§0.1), earth (§1), rotation (§2), mechanization (§3),
error_model (§4), measurements (§5), magnetometer (§5a), kalman (§6), navigator (§7-8).
"""
from . import (earth, error_model, kalman, layout, magnetometer, measurements, mechanization,
               navigator, rotation)
from .layout import Layout, layout_of
from .navigator import Navigator, run_batch

__all__ = ["earth", "error_model", "kalman", "layout", "magnetometer", "measurements",
           "mechanization", "navigator", "rotation", "Layout", "layout_of", "Navigator",
           "run_batch"]

# ---------------------------------------------------------------------------------------------
# Dataset/config entry point: `run(dataset, config)` is added here by the lead engineer
# (it converts a dataset and Config into FilterParams, InitialState and arrays, then calls
# run_batch). Nothing below this line yet.
# ---------------------------------------------------------------------------------------------
