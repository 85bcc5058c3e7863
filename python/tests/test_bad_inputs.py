# SPDX-License-Identifier: Apache-2.0
"""Bad input raises TypeError/ValueError naming the column (and the row), never a crash."""
import numpy as np
import pandas as pd
import pytest

import magcal
from conftest import BDOT, SKCUBE


@pytest.fixture(scope="module")
def frame():
    return pd.read_csv(BDOT, comment="#").iloc[:600].reset_index(drop=True)


def test_nan_time(frame):
    df = frame.copy()
    df.loc[17, "t"] = np.nan
    with pytest.raises(ValueError, match=r"row 17: column 't': NaN"):
        magcal.calibrate(df)


def test_nan_reference(frame):
    df = frame.copy()
    df.loc[5, "href"] = np.nan
    with pytest.raises(ValueError, match=r"row 5: column 'href': NaN"):
        magcal.calibrate(df)
    df.loc[5, "href"] = np.inf
    with pytest.raises(ValueError, match=r"row 5: column 'href': absurd value inf"):
        magcal.calibrate(df)


def test_nan_field_is_a_missing_sample(frame):
    """As in a CSV log: NaN in bx is a missing sample, rejected with its reason."""
    df = frame.copy()
    df.loc[[10, 11], "by"] = np.nan
    res = magcal.calibrate(df)
    assert res.summary["missing_samples"] == 2
    assert res.summary["rejected"]["MAGCAL_REJ_B_NONFINITE"] == 2
    assert list(res.residuals["status"].iloc[[10, 11]].astype(str)) == ["REJ_B_NONFINITE"] * 2


def test_wrong_dtype(frame):
    df = frame.copy()
    df["bx"] = df["bx"].astype(str)
    with pytest.raises(TypeError, match=r"column 'bx' has dtype object"):
        magcal.calibrate(df)
    df = frame.copy()
    df["t"] = "soon"
    with pytest.raises(TypeError, match=r"'t' has dtype object"):
        magcal.calibrate(df)


def test_wrong_dtype_mapped(frame):
    df = frame.rename(columns={"bz": "magZ"})
    df["magZ"] = df["magZ"].astype(str)
    with pytest.raises(TypeError, match=r"'magZ' \(mapped from bz\)"):
        magcal.calibrate(df, map={"bz": "magZ"})


def test_missing_columns(frame):
    with pytest.raises(ValueError, match=r"missing column 'bz'"):
        magcal.calibrate(frame.drop(columns=["bz"]))
    with pytest.raises(ValueError, match=r"missing column 'uy'.*threes"):
        magcal.calibrate(frame.drop(columns=["uy"]))
    with pytest.raises(ValueError, match=r"missing time column"):
        magcal.calibrate(frame.drop(columns=["t", "utc"]))
    with pytest.raises(ValueError, match=r"required column 'href' not in the header"):
        magcal.calibrate(frame.drop(columns=["href"]), ref="href")
    with pytest.raises(ValueError, match=r"the header has: t, utc, bx, by, bz, ux, uy, uz, lat, lon, alt"):
        magcal.calibrate(frame.drop(columns=["href"]), ref="href")
    with pytest.raises(ValueError, match=r"no reference: the header has neither 'href'"):
        magcal.calibrate(frame.drop(columns=["href", "lat"]))
    with pytest.raises(ValueError, match=r"missing column 'mag1X' \(mapped from bx\)"):
        magcal.calibrate(frame, map={"bx": "mag1X"})


def test_wrong_shapes(frame):
    arrays = {"t": frame["t"].to_numpy(), "b": frame[["bx", "by"]].to_numpy(), "href": frame["href"].to_numpy()}
    with pytest.raises(ValueError, match=r"column 'b': shape \(600, 2\)"):
        magcal.calibrate(arrays)
    arrays = {"t": frame["t"].to_numpy(), "bx": frame["bx"].to_numpy()[:-1], "by": frame["by"].to_numpy(),
              "bz": frame["bz"].to_numpy(), "href": frame["href"].to_numpy()}
    with pytest.raises(ValueError, match=r"column 'bx' has 599 rows; the time column has 600"):
        magcal.calibrate(arrays)
    arrays["bx"] = np.zeros((600, 2))
    with pytest.raises(ValueError, match=r"column 'bx' has shape \(600, 2\)"):
        magcal.calibrate(arrays)
    with pytest.raises(TypeError, match=r"data must be a pandas DataFrame"):
        magcal.calibrate(42)


def test_time_not_increasing(frame):
    df = frame.copy()
    df.loc[30, "t"] = df.loc[29, "t"]
    with pytest.raises(ValueError, match=r"row 30: time 29.000000 s is not after the previous line's 29.000000 s"):
        magcal.calibrate(df)


def test_bad_utc(frame):
    df = frame.drop(columns=["t", "href"])
    df.loc[3, "utc"] = "yesterday"
    with pytest.raises(ValueError, match=r"row 3: column 'utc': 'yesterday' is not an ISO 8601 time"):
        magcal.calibrate(df)
    df = frame.drop(columns=["t"])
    df["utc"] = pd.to_datetime(df["utc"])
    df.loc[4, "utc"] = pd.NaT
    with pytest.raises(ValueError, match=r"'utc', row 4: missing time"):
        magcal.calibrate(df)


def test_bad_position(frame):
    df = frame.drop(columns=["href"])
    df.loc[8, "lat"] = 123.0
    with pytest.raises(ValueError, match=r"row 8: column 'lat': absurd value 123"):
        magcal.calibrate(df)


def test_empty_frame(frame):
    with pytest.raises(ValueError, match=r"no usable sample"):
        magcal.calibrate(frame.iloc[:0])


def test_options_checked_by_the_c_parser(frame):
    with pytest.raises(TypeError, match=r"unexpected option 'noize'"):
        magcal.calibrate(frame, noize=3)
    with pytest.raises(ValueError, match=r"--model 7: must be 9, 12 or 18"):
        magcal.calibrate(frame, model=7)
    with pytest.raises(ValueError, match=r"--gate 0.5: must be a number >= 1"):
        magcal.calibrate(frame, gate=0.5)
    with pytest.raises(ValueError, match=r"--noise -1: must be one or three positive numbers"):
        magcal.calibrate(frame, noise=-1)
    with pytest.raises(TypeError, match=r"writes files"):
        magcal.calibrate(frame, out="somewhere")


def test_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        magcal.calibrate(tmp_path / "nothing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("t,bx,by\n0,1,2\n")
    with pytest.raises(ValueError, match=r"required column 'bz' not in the header"):
        magcal.calibrate(bad)
    with pytest.raises(FileNotFoundError):
        magcal.calibrate(SKCUBE, truth=tmp_path / "missing.json")


def test_model_with_duty_but_no_duty_columns_warns(frame):
    with pytest.warns(UserWarning, match=r"--model 18 but the log has no duty columns"):
        magcal.calibrate(frame.drop(columns=["ux", "uy", "uz"]), model=18)


def test_nullable_and_int_columns(frame):
    df = frame.copy()
    df["bx"] = df["bx"].astype("Float64")
    df.loc[2, "bx"] = pd.NA
    df["t"] = df["t"].astype(int)
    res = magcal.calibrate(df)
    assert res.summary["missing_samples"] == 1


def test_no_sample_used_warns_like_exit_6(frame):
    """Every reference out of the filter's range: the CLI writes its outputs
    and exits 6; calibrate() returns the result and warns."""
    df = frame.iloc[:50].copy()
    df["href"] = 5000.0
    with pytest.warns(UserWarning, match=r"no sample was used by the filter \(all 50 rejected\)"):
        res = magcal.calibrate(df)
    assert res.summary["rejected"]["MAGCAL_REJ_HREF_RANGE"] == 50
    assert len(res.not_determined) == res.model


def test_random_damage_raises_only_type_or_value_errors(frame):
    """Seeded random damage to a good frame (dropped, renamed, retyped,
    reordered, truncated columns; NaN, infinities, zeros, huge values): every
    call returns a result or raises TypeError/ValueError, nothing else.
    (The same loop with 1,500 frames ran clean under ASan and UBSan.)"""
    import warnings
    rng = np.random.default_rng(20261217)
    base = frame.iloc[:200]
    cols = list(base.columns)
    bad = [np.nan, np.inf, -np.inf, 0.0, -1.0, 1e300, -1e300, 5e6, 2e7]
    option_sets = [{}, {"model": 9}, {"lag": 1}, {"ref": "igrf"}, {"batch": True}, {"warm_start": 10}]
    outcomes = set()
    for it in range(120):
        df = base.copy()
        for _ in range(int(rng.integers(1, 5))):
            c = cols[int(rng.integers(len(cols)))]
            op = int(rng.integers(7))
            if op == 0 and c in df:
                df = df.drop(columns=[c])
            elif op == 1 and c in df:
                df[c] = df[c].astype(str)
            elif op == 2 and c in df and len(df) and df[c].dtype.kind == "f":
                df.loc[df.index[int(rng.integers(len(df)))], c] = bad[int(rng.integers(len(bad)))]
            elif op == 3:
                df = df.iloc[rng.permutation(len(df))].reset_index(drop=True)
            elif op == 4:
                df = df.iloc[: int(rng.integers(0, 5))]
            elif op == 5 and c in df and df[c].dtype.kind == "f":
                df[c] = df[c] * bad[int(rng.integers(len(bad)))]
            elif op == 6 and c in df and df[c].dtype.kind == "f":
                df[c] = df[c].astype(np.float32)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                magcal.calibrate(df, per_sample=False, **option_sets[it % len(option_sets)])
                outcomes.add("result")
            except (TypeError, ValueError) as e:
                assert str(e), "an error without a message"
                outcomes.add(type(e).__name__)
    assert outcomes == {"result", "TypeError", "ValueError"}
