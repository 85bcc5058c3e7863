# SPDX-License-Identifier: Apache-2.0
"""The attitude-aided mode (issue 15) through calibrate(): the --attitude
option of the one C option table, Result.misalignment and the m_x, m_y, m_z
states, a DataFrame with the attitude columns, and the same numbers as
`host_sim replay` on a generated log (fixed seed)."""
import subprocess

import numpy as np
import pandas as pd
import pytest

import magcal
from conftest import ROOT, run_cli
from test_replay import _text_without_time

MISALIGN_STATES = ["m_x", "m_y", "m_z"]


@pytest.fixture(scope="module")
def att_log(host_sim, tmp_path_factory):
    """attitude.scn, 3,000 s (CI-sized), fixed seed: the attitude, its sigma and H on every row."""
    d = tmp_path_factory.mktemp("attitude")
    log, truth = d / "att.csv", d / "att_truth.json"
    subprocess.run([host_sim, "generate", str(ROOT / "host_sim/scenarios/attitude.scn"), "--log", str(log),
                    "--truth", str(truth), "--seed", "4545", "--set", "duration=3000"],
                   check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return log, truth


def test_option_is_the_c_table(att_log):
    assert "attitude" in magcal.option_names()
    assert magcal.to_args({"attitude": "off"}) == ["--attitude", "off"]
    with pytest.raises(ValueError, match="--attitude"):
        magcal.calibrate(str(att_log[0]), attitude="on")


def test_misalignment(att_log):
    log, truth = att_log
    res = magcal.calibrate(str(log), lag=0, truth=str(truth))
    m = res.misalignment
    assert m is not None and m["enabled"] and m["determined"]
    assert m["attitude_rows"] == 3000 and m["vector_updates"] == 3000
    assert res.state_names[-3:] == MISALIGN_STATES and len(res.state_names) == 21
    assert res.covariance.shape == (21, 21)
    np.testing.assert_allclose(np.degrees(res.estimate[-3:]), res.misalign_deg, rtol=1e-9)
    np.testing.assert_allclose(np.degrees(res.sigma[-3:]), res.misalign_sigma_deg, rtol=1e-9)
    # against the truth: within 3 sigma, the vector residual at its floor
    true_deg = np.array(m["truth_deg"])
    assert np.all(np.abs(res.misalign_deg - true_deg) < 3 * res.misalign_sigma_deg)
    assert np.all(np.array(m["vector_residual"]["final_over_floor"]) < 1.05)
    p = res.parameters()
    assert list(p.index[-3:]) == MISALIGN_STATES and np.isfinite(p.loc["m_x", "crb_sigma"])
    assert "m_x" in res.estimates.columns and "sigma_m_z" in res.estimates.columns


def test_attitude_off(att_log):
    log, truth = att_log
    res = magcal.calibrate(str(log), lag=0, attitude="off")
    assert res.misalignment["enabled"] is False
    assert len(res.state_names) == 18 and "m_x" not in res.estimates.columns
    assert np.isnan(res.misalign_deg).all()


def test_no_attitude_columns(generated):
    log, _ = generated["tumble"]
    res = magcal.calibrate(str(log), lag=0)
    assert res.misalignment is None and "misalignment" not in res.to_json()


def test_frame_with_mapped_attitude(att_log):
    log, _ = att_log
    df = pd.read_csv(log, comment="#", float_precision="round_trip").rename(columns={"qw": "q0", "hx": "Bref_x"})
    res = magcal.calibrate(df, lag=0, map={"qw": "q0", "hx": "Bref_x"})
    ref = magcal.calibrate(str(log), lag=0)
    assert res.state_names == ref.state_names
    np.testing.assert_array_equal(res.estimate, ref.estimate)
    # an outage: rows without attitude are magnitude samples
    df.loc[100:399, ["q0", "qx", "qy", "qz"]] = np.nan
    res = magcal.calibrate(df, lag=0, map={"qw": "q0", "hx": "Bref_x"})
    assert res.misalignment["attitude_rows"] == 2700


def test_path_identical_to_cli(att_log, host_sim, tmp_path):
    log, truth = att_log
    args = ["--lag", "0", "--truth", str(truth)]
    cli = run_cli(host_sim, log, tmp_path, *args)
    res = magcal.calibrate(str(log), args=args)
    assert _text_without_time(res.to_json()) == _text_without_time(cli["summary_text"])
    pd.testing.assert_frame_equal(res.estimates, pd.read_csv(cli["estimates"]))
