# SPDX-License-Identifier: Apache-2.0
"""A DataFrame, a mapping of arrays or a structured array as a log for
host_sim's own reader, with clear errors for bad input.

The columns a replay can use (``t``, ``utc``, ``bx, by, bz``, ``ux, uy, uz``,
``href``, ``href_sigma_nT``, ``lat, lon, alt`` and whatever else the reader
knows, as renamed by ``--map``) are checked here for type and shape, then
written, values exact (``repr``), to a temporary CSV file that host_sim's
reader reads with the same options as a log file: every reader option and
rule applies unchanged. A line the reader would skip raises ValueError
naming the column and the row instead.
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from typing import Any

import numpy as np

_B = ("bx", "by", "bz")
_U = ("ux", "uy", "uz")
_TEXT = ("utc",)  # logical columns holding text (the others are numbers)


def _key(name: str) -> str:
    """The name as the reader matches it: without a unit in brackets, case-folded."""
    base = name.split("[", 1)[0] if "[" in name else name
    return base.strip().lower()


class _Table:
    """Named 1-D columns, looked up as the reader looks them up."""

    def __init__(self, data: Any):
        self.cols: dict[str, tuple[str, Any]] = {}
        self.index_times = None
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
        key = _key(name)
        if key not in self.cols:
            self.cols[key] = (name, value, label or name)

    def get(self, name: str):
        return self.cols.get(_key(name))


def _label(logical: str, name: str) -> str:
    return f"'{name}'" if _key(name) == logical else f"'{name}' (mapped from {logical})"


def _array(value: Any) -> np.ndarray:
    return value.to_numpy() if hasattr(value, "to_numpy") else np.asarray(value)


def _numbers(logical: str, label: str, value: Any, n: int) -> np.ndarray:
    arr = _array(value)
    if arr.dtype.kind == "O":
        try:  # pandas nullable columns with pd.NA come as objects
            import pandas as pd
            if hasattr(value, "dtype") and pd.api.types.is_numeric_dtype(value.dtype):
                arr = value.to_numpy(dtype=float, na_value=np.nan)
        except (ImportError, TypeError, ValueError):
            pass
    if arr.dtype.kind == "m" and logical == "t":  # timedelta64: seconds since an origin
        if np.isnat(arr).any():
            row = int(np.flatnonzero(np.isnat(arr))[0])
            raise ValueError(f"column {_label(logical, label)}, row {row}: missing time (NaT)")
        arr = arr / np.timedelta64(1, "s")
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"column {_label(logical, label)} has dtype {arr.dtype}; expected numbers (float or int)")
    if arr.ndim != 1:
        raise ValueError(f"column {_label(logical, label)} has shape {arr.shape}; expected one value per row")
    if arr.shape[0] != n:
        raise ValueError(f"column {_label(logical, label)} has {arr.shape[0]} rows; the time column has {n}")
    return arr


def _utc_strings(logical: str, label: str, value: Any, n: int) -> np.ndarray:
    """ISO 8601 text for the reader's UTC parser."""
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
        out = [x + "Z" for x in np.datetime_as_string(arr).tolist()]
    else:
        arr = _array(value)
        if arr.ndim != 1:
            raise ValueError(f"column {_label(logical, label)} has shape {arr.shape}; expected one value per row")
        if arr.dtype.kind == "M":
            return _utc_strings(logical, label, arr, n)
        if arr.dtype.kind not in "OUS":
            raise TypeError(f"column {_label(logical, label)} has dtype {arr.dtype}; expected ISO 8601 "
                            "strings or datetime64")
        out = np.empty(arr.shape[0], dtype=object)
        for row, s in enumerate(arr):
            if isinstance(s, bytes):
                s = s.decode("utf-8", "replace")
            if not isinstance(s, str):
                raise TypeError(f"column {_label(logical, label)}, row {row}: {s!r} is not an ISO 8601 string")
            if any(c in s for c in ",\"\n\r"):
                raise ValueError(f"column {_label(logical, label)}, row {row}: {s!r} is not an ISO 8601 time")
            out[row] = s.strip()
    if len(out) != n:
        raise ValueError(f"column {_label(logical, label)} has {len(out)} rows; the time column has {n}")
    return list(out)


def _text(arr: np.ndarray) -> np.ndarray:
    """Exact text of numbers (repr: the shortest text strtod reads back as the
    same double; nan, inf as such)."""
    if arr.dtype.kind in "iu":
        return [str(v) for v in arr.tolist()]
    return [repr(v) for v in arr.astype(np.float64).tolist()]


def write_log(data: Any, names: dict[str, str], tmpdir: str | None = None) -> tuple[str, int]:
    """Check data and write the columns the reader can use to a temporary CSV
    file: (path, number of rows). The caller removes the file."""
    table = _Table(data)
    wanted = {_key(v): logical for logical, v in names.items()}
    if names.get("href_sigma_nT") == "href_sigma_nT":
        wanted.setdefault("href_sigma", "href_sigma_nT")
    found = [(table.cols[k], logical) for k, logical in wanted.items() if k in table.cols]
    # the number of rows: from the first column found
    lengths = [len(v) for (_, v, _), _ in found if hasattr(v, "__len__")]
    have_time = any(logical in ("t", "utc", "unix", "gps") for _, logical in found)
    if not have_time and table.index_times is None:
        raise ValueError(f"missing time column: neither {_label('t', names['t'])} nor "
                         f"{_label('utc', names['utc'])} (or a DatetimeIndex)")
    n = lengths[0] if lengths else len(table.index_times)
    for c in _B:
        if table.get(names[c]) is None:
            raise ValueError(f"missing column {_label(c, names[c])}: no magnetometer reading")
    have_u = [table.get(names[c]) is not None for c in _U]
    if any(have_u) and not all(have_u):
        missing = [_label(c, names[c]) for c, h in zip(_U, have_u) if not h]
        raise ValueError(f"missing column {', '.join(missing)} (duty columns come in threes)")
    header: list[str] = []
    columns: list[np.ndarray] = []
    for (name, value, label), logical in found:
        if logical in _TEXT:
            columns.append(_utc_strings(logical, label, value, n))
        else:
            columns.append(_text(_numbers(logical, label, value, n)))
        header.append(name if "," not in name and '"' not in name else _key(name))
    if not have_time:
        header.append(names["utc"])
        columns.append(_utc_strings("utc", "index", table.index_times, n))
    fd, path = tempfile.mkstemp(prefix="pymagcal-", suffix=".csv", dir=tmpdir)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(",".join(header) + "\n")
            if n:
                f.write("\n".join(map(",".join, zip(*columns))))
                f.write("\n")
    except BaseException:
        os.unlink(path)
        raise
    return path, n
