# SPDX-License-Identifier: Apache-2.0
"""Turn a DataFrame, a mapping of arrays or a structured array into the
columns the replay engine reads, with clear errors for bad input.

Column names are those of the CSV log format (docs/replay.md): ``t`` or
``utc``, ``bx, by, bz``, optional ``ux, uy, uz``, ``href`` or ``lat, lon,
alt`` with ``utc``, optional ``href_sigma_nT``; ``--map`` (``map=``)
renames them exactly as for a CSV file. Names match case-insensitively,
surrounding blanks ignored, as in the CSV reader.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

_B = ("bx", "by", "bz")
_U = ("ux", "uy", "uz")


class _Table:
    """Case-insensitive view of named 1-D columns."""

    def __init__(self, data: Any):
        self.cols: dict[str, tuple[str, Any]] = {}
        self.index_times = None
        self.kind = type(data).__name__
        try:
            import pandas as pd
        except ImportError:  # pragma: no cover - pandas is a dependency
            pd = None
        if pd is not None and isinstance(data, pd.DataFrame):
            for name in data.columns:
                self._add(str(name), data[name])
            if isinstance(data.index, pd.DatetimeIndex):
                self.index_times = data.index
        elif isinstance(data, np.ndarray) and data.dtype.names:
            for name in data.dtype.names:
                self._add(name, data[name])
        elif isinstance(data, Mapping):
            for name, value in data.items():
                if not isinstance(name, str):
                    raise TypeError(f"column names must be strings, not {name!r}")
                arr = value if hasattr(value, "dtype") else np.asarray(value)
                low = name.strip().lower()
                if low in ("b", "b_nt", "duty", "u") and getattr(arr, "ndim", 1) == 2:
                    if arr.shape[1] != 3:
                        raise ValueError(f"column '{name}': shape {arr.shape}, expected (n, 3)")
                    three = _B if low.startswith("b") else _U
                    for i, sub in enumerate(three):
                        self._add(sub, np.asarray(arr)[:, i], f"{name}[:, {i}]")
                else:
                    self._add(name, value)
        else:
            raise TypeError(
                "data must be a pandas DataFrame, a mapping of column name to array, "
                f"a numpy structured array or a path to a CSV log, not {type(data).__name__}")

    def _add(self, name: str, value: Any, label: str | None = None) -> None:
        key = name.strip().lower()
        if key not in self.cols:
            self.cols[key] = (label or name, value)

    def get(self, name: str):
        return self.cols.get(name.strip().lower())


def _label(logical: str, name: str) -> str:
    return f"'{name}'" if name == logical else f"'{name}' (mapped from {logical})"


def _numeric(table: _Table, logical: str, name: str, n: int | None) -> np.ndarray | None:
    got = table.get(name)
    if got is None:
        return None
    label, value = got
    arr = value.to_numpy() if hasattr(value, "to_numpy") else np.asarray(value)
    if arr.dtype.kind == "O":
        # pandas nullable columns with pd.NA come as objects: accept numbers and missing values
        try:
            import pandas as pd
            if hasattr(value, "dtype") and pd.api.types.is_numeric_dtype(value.dtype):
                arr = value.to_numpy(dtype=float, na_value=np.nan)
        except (ImportError, TypeError, ValueError):
            pass
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"column {_label(logical, label)} has dtype {arr.dtype}; expected numbers "
                        "(float or int)")
    if arr.ndim != 1:
        raise ValueError(f"column {_label(logical, label)} has shape {arr.shape}; expected one value per row")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"column {_label(logical, label)} has {arr.shape[0]} rows; the time column has {n}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def _times(table: _Table, names: dict[str, str], need_utc) -> tuple[np.ndarray | None, list[str] | None, int, str]:
    """(t seconds or None, utc strings or None, n, label of the time column);
    need_utc(have_t) says whether the utc column is read at all (as in the CSV
    reader: for the time when there is no t, or for IGRF)."""
    t_got = table.get(names["t"])
    utc_got = table.get(names["utc"])
    t = None
    utc = None
    t_label = ""
    if t_got is not None:
        label, value = t_got
        arr = value.to_numpy() if hasattr(value, "to_numpy") else np.asarray(value)
        if arr.dtype.kind == "M" or _is_tz_datetime(value):
            if utc_got is None:
                utc_got = (label, value)
                t_got = None
        if t_got is not None and arr.dtype.kind == "m":  # timedelta64: seconds since an origin
            if np.isnat(arr).any():
                row = int(np.flatnonzero(np.isnat(arr))[0])
                raise ValueError(f"column {_label('t', label)}, row {row}: missing time (NaT)")
            t = np.ascontiguousarray(arr / np.timedelta64(1, "s"), dtype=np.float64)
            t_label = label
        elif t_got is not None:
            t = _numeric(table, "t", names["t"], None)
            t_label = label
    if utc_got is not None and (t is None or need_utc(True)):
        utc = _utc_strings("utc", *utc_got)
        t_label = t_label or utc_got[0]
    elif t_got is None and table.index_times is not None:
        utc = _utc_strings("utc", "index", table.index_times)
        t_label = "index"
    if t is None and utc is None:
        raise ValueError(f"missing time column: neither {_label('t', names['t'])} nor "
                         f"{_label('utc', names['utc'])} (or a DatetimeIndex)")
    n = len(t) if t is not None else len(utc)
    if utc_got is not None and utc is None:
        utc_len = len(utc_got[1])
        if utc_len != n:
            raise ValueError(f"column {_label('utc', utc_got[0])} has {utc_len} rows; the time column has {n}")
    if t is not None and utc is not None and len(utc) != n:
        raise ValueError(f"column {_label('utc', utc_got[0])} has {len(utc)} rows; the time column has {n}")
    return t, utc, n, t_label


def _is_tz_datetime(value: Any) -> bool:
    return str(getattr(value, "dtype", "")).startswith("datetime64[") and "," in str(value.dtype)


def _utc_strings(logical: str, label: str, value: Any) -> list[str]:
    """ISO 8601 strings for host_sim's UTC parser (the CSV reader's)."""
    dtype = getattr(value, "dtype", None)
    if dtype is not None and str(dtype).startswith("datetime64["):
        import pandas as pd
        idx = pd.DatetimeIndex(value)
        if idx.tz is not None:
            idx = idx.tz_convert("UTC").tz_localize(None)
        arr = idx.to_numpy()
        if np.isnat(arr).any():
            row = int(np.flatnonzero(np.isnat(arr))[0])
            raise ValueError(f"column {_label(logical, label)}, row {row}: missing time (NaT)")
        return [s + "Z" for s in np.datetime_as_string(arr)]
    arr = value.to_numpy() if hasattr(value, "to_numpy") else np.asarray(value)
    if arr.ndim != 1:
        raise ValueError(f"column {_label(logical, label)} has shape {arr.shape}; expected one value per row")
    if arr.dtype.kind == "M":
        return _utc_strings(logical, label, arr)
    if arr.dtype.kind not in "OUS":
        raise TypeError(f"column {_label(logical, label)} has dtype {arr.dtype}; expected ISO 8601 "
                        "strings or datetime64")
    out = []
    for row, s in enumerate(arr):
        if isinstance(s, bytes):
            s = s.decode("utf-8", "replace")
        if not isinstance(s, str):
            raise TypeError(f"column {_label(logical, label)}, row {row}: {s!r} is not an ISO 8601 string")
        out.append(s.strip())
    return out


def columns(data: Any, names: dict[str, str], ref: str) -> dict[str, Any]:
    """The columns for _magcal.replay, checked (TypeError/ValueError naming the column)."""
    table = _Table(data)

    def need_utc(have_t: bool) -> bool:  # IGRF needs the utc column, the time may not
        return ref == "igrf" or (ref == "auto" and table.get(names["href"]) is None)

    t, utc, n, _ = _times(table, names, need_utc)
    cols: dict[str, Any] = {"n": n, "t": t, "utc": utc, "names": {}}
    for logical in names:
        got = table.get(names[logical])
        cols["names"][logical] = got[0] if got is not None else names[logical]
    b = [_numeric(table, c, names[c], n) for c in _B]
    for c, arr in zip(_B, b):
        if arr is None:
            raise ValueError(f"missing column {_label(c, names[c])}: no magnetometer reading")
    cols["b"] = np.ascontiguousarray(np.stack(b, axis=1))
    u = [_numeric(table, c, names[c], n) for c in _U]
    have_u = [x is not None for x in u]
    if any(have_u) and not all(have_u):
        missing = [_label(c, names[c]) for c, h in zip(_U, have_u) if not h]
        raise ValueError(f"missing column {', '.join(missing)} (duty columns come in threes)")
    cols["duty"] = np.ascontiguousarray(np.stack(u, axis=1)) if all(have_u) else None
    cols["href"] = _numeric(table, "href", names["href"], n)
    cols["href_sigma"] = _numeric(table, "href_sigma_nT", names["href_sigma_nT"], n)
    if cols["href_sigma"] is None and names["href_sigma_nT"] == "href_sigma_nT":
        cols["href_sigma"] = _numeric(table, "href_sigma_nT", "href_sigma", n)
    for c in ("lat", "lon", "alt"):
        cols[c] = _numeric(table, c, names[c], n)
    use_href = ref == "href" or (ref == "auto" and cols["href"] is not None)
    if use_href and cols["href"] is None:
        raise ValueError(f"missing column {_label('href', names['href'])}: no reference magnitude")
    if not use_href:
        missing = [_label(c, names[c]) for c in ("lat", "lon", "alt") if cols[c] is None]
        if utc is None:
            missing.append(_label("utc", names["utc"]))
        if missing:
            raise ValueError(f"missing column {', '.join(missing)}: no reference (neither "
                             f"{_label('href', names['href'])} nor a position with utc for IGRF-14)")
    elif utc is not None and t is not None:
        utc = None  # the CSV reader does not read utc when it has t and href
    cols["utc"] = utc
    return cols
