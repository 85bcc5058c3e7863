# SPDX-License-Identifier: Apache-2.0
"""calibrate() against `host_sim replay` on the same data: identical
summary.json, estimates.csv and residuals, from a path and from a DataFrame."""
import json
import re

import numpy as np
import pandas as pd
import pytest

import magcal
from conftest import BDOT, BDOT_TRUTH, ROOT, SKCUBE, SKCUBE_OPTS, run_cli

# Keys of summary.json that differ by nature: the wall-clock time, and for a
# DataFrame the log's name and its line count (a CSV file has comment and
# header lines, a DataFrame rows).
VARIABLE = {"run_time_s"}
FRAME_VARIABLE = VARIABLE | {"log", "log_lines"}


def _without(d: dict, keys) -> dict:
    """summary.json without keys, and without the output folder among the
    options in effect (the CLI's --out; calibrate() writes no files)."""
    out = {k: v for k, v in d.items() if k not in keys}
    if isinstance(out.get("options"), dict):
        out["options"] = {k: v for k, v in out["options"].items() if k != "out"}
    return out


def _text_without_time(s: str) -> str:
    s = re.sub(r'"out": "[^"]*"', '"out": ""', s)
    return "\n".join(line for line in s.splitlines() if '"run_time_s"' not in line)


CASES = {
    "skcube": (SKCUBE, ["--options", str(SKCUBE_OPTS)]),
    "bdot": (BDOT, ["--truth", str(BDOT_TRUTH)]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_path_identical_to_cli(case, host_sim, tmp_path):
    log, args = CASES[case]
    cli = run_cli(host_sim, log, tmp_path, *args)
    res = magcal.calibrate(str(log), args=args)
    # the same writer: the same text, byte for byte, but for the run time
    assert _text_without_time(res.to_json()) == _text_without_time(cli["summary_text"])
    est = pd.read_csv(cli["estimates"])
    pd.testing.assert_frame_equal(res.estimates, est)
    r = pd.read_csv(cli["residuals"])
    assert len(r) == len(res.residuals)
    assert (r["status"].to_numpy() == ("MAGCAL_" + res.residuals["status"].astype(str)).to_numpy()).all()
    for col in ("raw_nT", "final_nT"):
        a = res.residuals[col].to_numpy()
        b = r[col].to_numpy()
        ok = np.isfinite(b)
        np.testing.assert_allclose(a[ok], b[ok], rtol=5e-4, atol=1e-3)  # the CSV has 4 digits


@pytest.mark.parametrize("case", sorted(CASES))
def test_dataframe_identical_to_cli(case, host_sim, tmp_path):
    log, args = CASES[case]
    cli = run_cli(host_sim, log, tmp_path, *args)
    df = pd.read_csv(log, comment="#", float_precision="round_trip")
    res = magcal.calibrate(df, args=args)
    assert _without(res.to_dict(), FRAME_VARIABLE) == _without(cli["summary"], FRAME_VARIABLE)
    assert res.summary["log"] == "<DataFrame>"
    est = pd.read_csv(cli["estimates"])
    pd.testing.assert_frame_equal(res.estimates.drop(columns="row"), est.drop(columns="line"))
    lines = est["line"].to_numpy()
    assert (res.estimates["row"].to_numpy() == np.arange(len(df))).all() and (np.diff(lines) > 0).all()


def test_skcube_keywords_equal_options_file(host_sim, tmp_path):
    """The options of replay.opts given as keywords: the same run."""
    cli = run_cli(host_sim, SKCUBE, tmp_path, "--options", SKCUBE_OPTS)
    df = pd.read_csv(SKCUBE, comment="#")
    res = magcal.calibrate(df, model=9, map={"bx": "mag1X", "by": "mag1Y", "bz": "mag1Z"}, scale=59)
    keys = FRAME_VARIABLE | {"options_files"}
    assert _without(res.to_dict(), keys) == _without(cli["summary"], keys)
    # what the README says of this log
    assert res.model == 9 and res.summary["used"] == 238
    assert set(res.not_determined) == {"b_x", "b_z", "D11", "D22", "D33", "D12", "D13", "D23"}
    assert "b_y" in set(res.summary["weakly_determined"])
    assert not res.converged


def test_bdot_recovers_truth():
    res = magcal.calibrate(BDOT, truth=BDOT_TRUTH)
    p = res.parameters()
    assert res.model == 18 and res.converged
    assert list(p.index) == res.state_names and (p["verdict"] == "determined").all()
    assert (p["error_sigma"].abs() < 3).all()
    assert abs(res.summary["residual_rms_nT"]["final"] - res.summary["truth"]["noise_floor_nT"]) < 2.0
    # the covariance is that of the sigmas
    np.testing.assert_allclose(np.sqrt(np.diag(res.covariance)), res.sigma, rtol=1e-6)
    assert np.allclose(res.covariance, res.covariance.T)
    np.testing.assert_allclose(res.crb_sigma, p["crb_sigma"])
    assert res.K_nT.shape == (3, 3) and res.D_matrix[0, 1] == res.D[3]


@pytest.mark.parametrize("name", ["tumble", "pwm_lag1"])
def test_generated_log_with_igrf_reference(name, generated, host_sim, tmp_path):
    """A generated log with the reference from IGRF-14 at lat/lon/alt/utc
    (--ref igrf), as a DataFrame with datetime64 times: identical to the CLI,
    and the truth recovered."""
    log, truth = generated[name]
    lag = json.loads(truth.read_text())["lag"]
    args = ["--ref", "igrf", "--truth", str(truth), "--lag", str(lag)]
    cli = run_cli(host_sim, log, tmp_path, *args)
    df = pd.read_csv(log, comment="#", float_precision="round_trip").drop(columns=["href"])
    df["utc"] = pd.to_datetime(df["utc"])
    res = magcal.calibrate(df, ref="igrf", truth=truth, lag=lag)
    assert _without(res.to_dict(), FRAME_VARIABLE) == _without(cli["summary"], FRAME_VARIABLE)
    assert res.summary["config"]["reference"] == "igrf"
    z = res.parameters()["error_sigma"].abs()
    assert (z < 3.5).all(), z
    assert res.model == (9 if name == "tumble" else 18)


def test_time_index_and_b_matrix():
    """A DatetimeIndex as the time and b/duty as (n, 3) arrays in a mapping."""
    df = pd.read_csv(BDOT, comment="#")
    ref = magcal.calibrate(df.drop(columns=["utc"]))
    arrays = {"t": df["t"].to_numpy(), "b": df[["bx", "by", "bz"]].to_numpy(),
              "duty": df[["ux", "uy", "uz"]].to_numpy(), "href": df["href"].to_numpy()}
    res = magcal.calibrate(arrays)
    np.testing.assert_array_equal(res.estimate, ref.estimate)
    idx = df.set_index(pd.to_datetime(df["utc"])).drop(columns=["t", "utc"])
    res2 = magcal.calibrate(idx)
    np.testing.assert_array_equal(res2.estimate, ref.estimate)


def test_options_change_the_run(host_sim, tmp_path):
    cli = run_cli(host_sim, BDOT, tmp_path, "--noise", "120,100,90", "--ref-sigma", "10", "--warm-start", "0")
    res = magcal.calibrate(BDOT, noise=(120, 100, 90), ref_sigma=10, warm_start=0)
    assert _text_without_time(res.to_json()) == _text_without_time(cli["summary_text"])
    assert res.config["sensor_noise_nT"] == [120.0, 100.0, 90.0]
    assert res.summary["warm_start"]["samples"] == 0


def test_batch_option_matches_cli(host_sim, tmp_path):
    cli = run_cli(host_sim, BDOT, tmp_path, "--batch")
    res = magcal.calibrate(BDOT, batch=True)
    assert _text_without_time(res.to_json()) == _text_without_time(cli["summary_text"])
    assert res.summary["batch"]["status"].startswith("MAGCAL")


def test_option_table_comes_from_c():
    names = magcal.option_names()
    for n in ("model", "lag", "noise", "ref_sigma_rel", "process_noise", "gate", "init_sigma",
              "warm_start", "map", "duty_axes", "truth", "batch"):
        assert n in names
    assert "--ref-sigma-rel" in magcal.replay_help()
    assert magcal.to_args({"noise": (1, 2.5, 3), "batch": True, "map": {"bx": "m"}, "lag": None}) == \
        ["--noise", "1,2.5,3", "--batch", "--map", "bx=m"]
    assert "ref_sigma_rel" in magcal.calibrate.__doc__


def test_result_views():
    res = magcal.calibrate(SKCUBE, args=["--options", str(SKCUBE_OPTS)])
    assert "NOT DETERMINED" in str(res)
    assert res.residuals["used"].sum() == res.summary["used"]
    assert res.residuals["status"].astype(str).isin([s.name for s in magcal.Status]).all()
    assert set(res.residuals["status"].astype(str)) >= {"OK", "REJ_OUTLIER"}
    assert list(res.estimates.columns[:4]) == ["t_s", "line", "status", "used"]
    assert len(res.estimates) == res.summary["samples"]
    why = res.verdict("D23")[1]
    assert any("prior" in w for w in why)


def test_ukf_transform_option():
    """ukf_transform= is the replay's --ukf-transform (the one C option table):
    on the skCube cold start the state transform determines the bias and
    scale along the field, the default (measurement) does not."""
    assert "ukf_transform" in magcal.option_names()
    assert magcal.to_args({"ukf_transform": "state"}) == ["--ukf-transform", "state"]
    with pytest.raises(ValueError, match="--ukf-transform"):
        magcal.calibrate(SKCUBE, args=["--options", str(SKCUBE_OPTS)], ukf_transform="n")
    dflt = magcal.calibrate(SKCUBE, args=["--options", str(SKCUBE_OPTS)], per_sample=False)
    state = magcal.calibrate(SKCUBE, args=["--options", str(SKCUBE_OPTS)], ukf_transform="state", per_sample=False)
    assert dflt.summary["config"]["ukf_transform"] == "measurement"
    assert state.summary["config"]["ukf_transform"] == "state"
    assert state.summary["used"] > dflt.summary["used"]
    assert state.summary["along_field"]["bias_determined"] and state.summary["along_field"]["scale_determined"]
    assert not dflt.summary["along_field"]["bias_determined"]


def test_timedelta_time_column():
    df = pd.read_csv(BDOT, comment="#").drop(columns=["utc"])
    ref = magcal.calibrate(df)
    df2 = df.assign(t=pd.to_timedelta(df["t"], unit="s"))
    np.testing.assert_array_equal(magcal.calibrate(df2).estimate, ref.estimate)


def test_timezone_aware_utc_is_converted():
    """A tz-aware utc column (here Europe/Berlin) is the same instants in UTC."""
    df = pd.read_csv(BDOT, comment="#").iloc[:2000].drop(columns=["href", "t"])
    ref = magcal.calibrate(df)
    df["utc"] = pd.to_datetime(df["utc"]).dt.tz_convert("Europe/Berlin")
    np.testing.assert_array_equal(magcal.calibrate(df).estimate, ref.estimate)
    assert ref.summary["config"]["reference"] == "igrf"
