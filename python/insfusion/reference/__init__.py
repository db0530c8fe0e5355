"""NumPy reference implementation of the insfusion navigator (docs/algorithm.md).

Written independently of the C++ core from the algorithm note; the two are cross-checked.
One module per section: layout (§0.1), earth (§1), rotation (§2), mechanization (§3),
error_model (§4), measurements (§5), magnetometer (§5a), kalman (§6), navigator (§7-8), batch
(the batch driver, §8-9, §10) and smoother (§10).
"""
from . import (batch, earth, error_model, kalman, layout, magnetometer, measurements, mechanization,
               navigator, rotation, smoother)
from .batch import run_batch
from .layout import Layout, layout_of
from .navigator import Navigator

__all__ = ["batch", "earth", "error_model", "kalman", "layout", "magnetometer", "measurements",
           "mechanization", "navigator", "rotation", "smoother", "Layout", "layout_of",
           "Navigator", "run_batch"]

