# SPDX-License-Identifier: Apache-2.0
"""igrf(): IGRF-14 (the flight component, float64) over arrays."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _magcal

__all__ = ["igrf", "IGRFField", "decimal_year"]


@dataclass
class IGRFField:
    """Geodetic north, east, down components and total intensity, nT."""

    north: Any
    east: Any
    down: Any
    total: Any

    @property
    def ned(self) -> np.ndarray:
        """(..., 3) north, east, down."""
        return np.stack([np.asarray(self.north), np.asarray(self.east), np.asarray(self.down)], axis=-1)


def decimal_year(time: Any) -> np.ndarray:
    """Decimal years of times: datetime64, datetime, pandas timestamps, ISO 8601
    strings (host_sim's UTC parser) or numbers (already decimal years)."""
    a = np.asarray(time)
    if a.dtype.kind in "fiu":
        return a.astype(np.float64)
    if a.dtype.kind == "O" and a.size and hasattr(a.reshape(-1)[0], "isoformat"):
        import pandas as pd
        a = pd.DatetimeIndex(a.reshape(-1)).tz_localize(None).to_numpy().reshape(a.shape) \
            if pd.DatetimeIndex(a.reshape(-1)).tz is None else \
            pd.DatetimeIndex(a.reshape(-1)).tz_convert("UTC").tz_localize(None).to_numpy().reshape(a.shape)
    if a.dtype.kind == "M":
        if np.isnat(a).any():
            raise ValueError("time: missing value (NaT)")
        strings = [s + "Z" for s in np.datetime_as_string(a.reshape(-1))]
    elif a.dtype.kind in "OUS":
        strings = [x.decode() if isinstance(x, bytes) else str(x) for x in a.reshape(-1)]
    else:
        raise TypeError(f"time: dtype {a.dtype}; expected datetime64, ISO 8601 strings or decimal years")
    _, years, bad = _magcal.parse_utc(strings)
    if bad >= 0:
        raise ValueError(f"time, element {bad}: '{strings[bad]}' is not an ISO 8601 UTC time")
    return np.frombuffer(years, dtype=np.float64).reshape(a.shape).copy()


def igrf(lat: Any, lon: Any, alt: Any, time: Any, degree: int | None = None) -> IGRFField:
    """IGRF-14 at geodetic positions (``magcal_igrf_geodetic``), vectorised.

    Parameters
    ----------
    lat, lon
        WGS84 latitude [-90, 90] and east longitude, degrees.
    alt
        Height above the ellipsoid, km.
    time
        datetime64 / datetime / ISO 8601 strings, or decimal years (floats).
    degree
        Truncation degree (default: the largest compiled in, 13).

    All inputs broadcast against each other. Returns an :class:`IGRFField`
    (floats for scalar input). A position or time outside the model's range
    raises ValueError with the IGRF status name and the element.
    """
    year = decimal_year(time)
    la, lo, al, yr = np.broadcast_arrays(np.asarray(lat, float), np.asarray(lon, float),
                                         np.asarray(alt, float), year)
    shape = la.shape
    flat = [np.ascontiguousarray(x.reshape(-1), dtype=np.float64) for x in (yr, la, lo, al)]
    n = flat[0].size
    out = np.empty((n, 4))
    st = np.empty(n, np.int32)
    deg = _magcal.constants()["IGRF_MAX_DEGREE"] if degree is None else int(degree)
    _magcal.igrf(flat[0], flat[1], flat[2], flat[3], deg, out, st)
    if np.any(st != 0):
        k = int(np.flatnonzero(st != 0)[0])
        raise ValueError(f"igrf: element {k} (lat {flat[1][k]:g}, lon {flat[2][k]:g}, alt {flat[3][k]:g} km, "
                         f"year {flat[0][k]:.4f}): {_magcal.igrf_status_str(int(st[k]))}")
    parts = [out[:, i].reshape(shape) for i in range(4)]
    if shape == ():
        parts = [float(p) for p in parts]
    return IGRFField(*parts)
