"""NumPy reference implementation of the insfusion navigator (docs/algorithm.md).

Written independently of the C++ core from the algorithm note; the two are cross-checked.
One module per section: layout (§0.1), earth (§1), rotation and euler_covariance (§2),
mechanization (§3), error_model (§4), measurements (§5), magnetometer (§5a), kalman (§6),
navigator (§7-8), batch (the batch driver, §8-9, §10) and smoother (§10).

Each module is imported on first use (PEP 562): a run on the C++ core needs only earth and
rotation from here, and importing the navigator's modules took 75 ms of every `insfusion run`.
"""
from importlib import import_module

_MODULES = ("batch", "earth", "error_model", "euler_covariance", "kalman", "layout", "magnetometer",
            "measurements", "mechanization", "navigator", "rotation", "smoother")
_NAMES = {"run_batch": "batch", "Layout": "layout", "layout_of": "layout", "Navigator": "navigator"}

__all__ = [*_MODULES, *_NAMES]


def __getattr__(name: str):
    if name in _MODULES:
        return import_module(f"{__name__}.{name}")
    if name in _NAMES:
        return getattr(import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
