# SPDX-License-Identifier: Apache-2.0
"""The temperature and auxiliary terms (issue 14) through calibrate(): the
options of the one C option table, the term results, the config fields,
and the same numbers as `host_sim replay` on a generated log (fixed seed)."""
import subprocess

import numpy as np
import pandas as pd
import pytest

import magcal
from conftest import ROOT, run_cli
from test_replay import _text_without_time

TERM_STATES = ["cb_x", "cb_y", "cb_z", "cD11", "cD22", "cD33"]


@pytest.fixture(scope="module")
def temp_log(host_sim, tmp_path_factory):
    """temp_orbit.scn, 1.5 orbits (CI-sized), fixed seed: a log with a temp column and its truth."""
    d = tmp_path_factory.mktemp("terms")
    log, truth = d / "temp.csv", d / "temp_truth.json"
    subprocess.run([host_sim, "generate", str(ROOT / "host_sim/scenarios/temp_orbit.scn"), "--log", str(log),
                    "--truth", str(truth), "--seed", "4343", "--set", "duration=8500"],
                   check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return log, truth


def test_options_are_the_c_table():
    names = magcal.option_names()
    for opt in ("terms", "temp_ref", "temp_scale", "temp_offset", "aux_scale", "term_sigma", "aux_hold"):
        assert opt in names
    assert magcal.to_args({"terms": ["temp_bias", "aux1"], "temp_ref": 21.0}) == \
        ["--terms", "temp_bias,aux1", "--temp-ref", "21.0"]


def test_config_fields():
    cfg = magcal.config_default(18)
    assert cfg["aux.terms"] == 0
    assert cfg["aux.temp_ref_C"] == 20.0
    assert len(cfg["aux.init_aux_G_nT"]) == 6


def test_terms_auto(temp_log):
    log, truth = temp_log
    res = magcal.calibrate(str(log), lag=0, truth=str(truth))
    assert res.terms["enabled"] == ["temp_bias", "temp_scale"]
    assert res.state_names[18:] == TERM_STATES
    assert res.covariance.shape == (24, 24)
    assert res.temp_bias_nT_C.shape == (3,) and res.temp_D_C.shape == (3,)
    p = res.parameters()
    assert list(p.index[18:]) == TERM_STATES
    assert np.isfinite(p.loc["cb_x", "crb_sigma"])
    # the values in state order are those of summary.json's term states
    st = res.terms["states"]["temp_bias"]["cb_y"]
    assert res.estimate[19] == st["value"] and res.sigma[19] == st["sigma"]
    assert "temp_C" in res.residuals and np.isfinite(res.residuals["base_nT"]).any()
    assert "cb_x" in res.estimates.columns and "sigma_cD33" in res.estimates.columns


def test_terms_none_and_list(temp_log):
    log, _ = temp_log
    res = magcal.calibrate(str(log), lag=0, terms="none")
    assert res.terms["enabled"] == [] and len(res.state_names) == 18
    assert np.isnan(res.residuals["base_nT"]).all()
    res = magcal.calibrate(str(log), lag=0, terms=["temp_bias"], temp_ref=20)
    assert res.terms["enabled"] == ["temp_bias"] and res.terms["temp_ref_C"] == 20
    assert res.state_names[18:] == TERM_STATES[:3]


def test_bad_terms(temp_log):
    log, _ = temp_log
    with pytest.raises(ValueError, match="--terms"):
        magcal.calibrate(str(log), terms="temperature")
    with pytest.raises(ValueError, match="aux1"):
        magcal.calibrate(str(log), terms="aux1")  # no aux1 column


def test_frame_with_mapped_temperature(temp_log):
    log, _ = temp_log
    df = pd.read_csv(log, comment="#", float_precision="round_trip").rename(columns={"temp": "T_board"})
    res = magcal.calibrate(df, lag=0, map={"temp": "T_board"})
    ref = magcal.calibrate(str(log), lag=0)
    assert res.terms["enabled"] == ["temp_bias", "temp_scale"]
    np.testing.assert_array_equal(res.estimate, ref.estimate)
    df.loc[5:40, "T_board"] = np.nan  # a gap shorter than the hold: still used
    res = magcal.calibrate(df, lag=0, map={"temp": "T_board"})
    assert res.terms["missing"]["temp"] == 36


def test_path_identical_to_cli(temp_log, host_sim, tmp_path):
    log, truth = temp_log
    args = ["--lag", "0", "--truth", str(truth)]
    cli = run_cli(host_sim, log, tmp_path, *args)
    res = magcal.calibrate(str(log), args=args)
    assert _text_without_time(res.to_json()) == _text_without_time(cli["summary_text"])
    pd.testing.assert_frame_equal(res.estimates, pd.read_csv(cli["estimates"]))


def test_filter_with_terms(temp_log):
    """magcal.Filter with aux={"terms": ...} and the temperature per sample."""
    log, _ = temp_log
    df = pd.read_csv(log, comment="#")
    c = magcal._magcal.constants()
    f = magcal.Filter(18, aux={"terms": c["TERM_TEMP_BIAS"] | c["TERM_TEMP_SCALE"], "temp_ref_C": 20.0})
    assert f.config["aux.terms"] == 3
    t = (df["t"].to_numpy() * 1e6).astype(np.int64)
    r = f.step(t, df[["bx", "by", "bz"]].to_numpy(), df["href"].to_numpy(), df[["ux", "uy", "uz"]].to_numpy(),
               temp_C=df["temp"].to_numpy())
    assert (r.status == magcal.Status.OK).mean() > 0.99
    e = f.estimate
    assert e.terms == 3 and e.temp_bias_nT_C.shape == (3,) and e.aux_G_nT.shape == (2, 3)
    assert f.covariance.shape == (24, 24)
    # without the temperature the filter holds the last one, then rejects
    r = f.step(t[-1] + 10**9 * np.arange(1, 3), df[["bx", "by", "bz"]].to_numpy()[:2], df["href"].to_numpy()[:2],
               df[["ux", "uy", "uz"]].to_numpy()[:2])
    assert list(r.status) == [magcal.Status.REJ_AUX_MISSING] * 2
