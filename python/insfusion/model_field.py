"""The geomagnetic model's field along the route, handed to the engines with each magnetometer
sample: the core takes the model field as an input and embeds no model (DESIGN.md §4)."""
from __future__ import annotations

import numpy as np

from .config import Config
from .dataset import Dataset, DatasetError


def _route(ds: Dataset, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Approximate position at times t_s for the model field: GNSS fixes interpolated, else the start."""
    if ds.gnss is not None and ds.gnss.t_s.size:
        g = ds.gnss
        return (np.interp(t_s, g.t_s, g.lat_rad), np.interp(t_s, g.t_s, g.lon_rad),
                np.interp(t_s, g.t_s, g.height_m))
    if ds.initial is not None:
        one = np.ones_like(t_s)
        return ds.initial.lat_rad * one, ds.initial.lon_rad * one, ds.initial.height_m * one
    raise DatasetError(f"{ds.source}: the magnetometer needs a position for the model field: "
                       "give GNSS fixes or an [initial] position")


def model_field_at(ds: Dataset, t_s: np.ndarray, step_s: float = 10.0) -> np.ndarray:
    """Model field (K, 3) NED tesla at times t_s along the route, evaluated every step_s and
    interpolated (the field changes by well under 1 nT over the distance covered in step_s)."""
    from . import geomag
    if t_s.size == 0:
        return np.zeros((0, 3))
    knots = np.arange(t_s[0], t_s[-1] + step_s, step_s)
    lat, lon, h = _route(ds, knots)
    years = geomag.decimal_year(ds.start_time_utc) + knots / geomag.JULIAN_YEAR_S
    field_knots = np.atleast_2d(geomag.field_ned_T(lat, lon, h, years))
    return np.column_stack([np.interp(t_s, knots, field_knots[:, i]) for i in range(3)])


def mag_fused(ds: Dataset, config: Config) -> bool:
    """Whether a run fuses magnetometer samples: [filter] use_mag, and at least one sample."""
    return config.filter.use_mag and ds.mag is not None and ds.mag.t_s.size > 0


def mag_array(ds: Dataset, config: Config) -> np.ndarray:
    """The engines' magnetometer rows (t, measured field body, model field NED; T), none unless fused."""
    if not mag_fused(ds, config):
        return np.zeros((0, 7))
    return np.ascontiguousarray(np.column_stack([ds.mag.t_s, ds.mag.field_b_T, model_field_at(ds, ds.mag.t_s)]))
