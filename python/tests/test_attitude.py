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
from magcal import Status
from conftest import ROOT, run_cli
from test_replay import _text_without_time

MISALIGN_STATES = ["m_x", "m_y", "m_z"]
VECTOR_FLAG = magcal.Filter.FLAG_VECTOR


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
    assert "attitude_frame" in magcal.option_names()
    assert magcal.to_args({"attitude_frame": "ecef"}) == ["--attitude-frame", "ecef"]
    with pytest.raises(ValueError, match="--attitude-frame"):
        magcal.calibrate(str(att_log[0]), attitude_frame="eci")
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


def _attitude_arrays(log):
    df = pd.read_csv(log, comment="#", float_precision="round_trip")
    t = np.round(df["t"].to_numpy() * 1e6).astype(np.int64)
    q = df[["qw", "qx", "qy", "qz"]].to_numpy()
    sig = np.radians(df["att_sigma_deg"].to_numpy())
    return df, t, q, sig, df[["hx", "hy", "hz"]].to_numpy()


def test_filter_step_with_attitude_is_the_replay(att_log):
    """Filter.step with q, att_sigma_rad and href_vec_nT (magcal_step_att) over
    the generated log in order: the replay's forward run (cold start, lag 0,
    model 18 + misalignment) to its printed digits, the misalignment
    converged to the truth within 3 sigma."""
    log, truth = att_log
    df, t, q, sig, h = _attitude_arrays(log)
    f = magcal.Filter(18, duty_lag=0, aux={"terms": magcal.Filter.TERM_MISALIGN})
    r = f.step(t, df[["bx", "by", "bz"]].to_numpy(), df["href"].to_numpy(), duty=df[["ux", "uy", "uz"]].to_numpy(),
               q=q, att_sigma_rad=sig, href_vec_nT=h)
    assert (r.status == Status.OK).all()
    assert (r.flags & VECTOR_FLAG != 0).all()  # every sample a vector update
    rep = magcal.calibrate(str(log), warm_start=0, lag=0, model=18, truth=str(truth))
    e = f.estimate
    assert e.terms & magcal.Filter.TERM_MISALIGN
    np.testing.assert_allclose(e.bias_nT, rep.bias_nT, rtol=1e-9)
    np.testing.assert_allclose(e.D, rep.D, rtol=1e-9)
    np.testing.assert_allclose(e.K_nT, rep.K_nT, rtol=1e-9)
    np.testing.assert_allclose(np.degrees(e.misalign_rad), rep.misalign_deg, rtol=1e-9)
    np.testing.assert_allclose(np.degrees(e.misalign_sigma_rad), rep.misalign_sigma_deg, rtol=1e-9)
    np.testing.assert_allclose(f.covariance, rep.covariance, rtol=1e-9, atol=1e-300)
    assert f.covariance.shape == (21, 21)
    true_deg = np.array(rep.misalignment["truth_deg"])
    assert np.all(np.abs(np.degrees(e.misalign_rad) - true_deg) < 3 * np.degrees(e.misalign_sigma_rad))


def test_filter_step_attitude_outage_and_shapes(att_log):
    """NaN attitude = a magnitude update (the replay's empty cells); one
    sample with (4,), (3,) shapes; all three or none; no effect without
    TERM_MISALIGN."""
    log, _ = att_log
    df, t, q, sig, h = _attitude_arrays(log)
    b, href, u = df[["bx", "by", "bz"]].to_numpy(), df["href"].to_numpy(), df[["ux", "uy", "uz"]].to_numpy()
    n = 600
    q_out = q[:n].copy()
    q_out[200:400] = np.nan
    f = magcal.Filter(18, duty_lag=0, aux={"terms": magcal.Filter.TERM_MISALIGN})
    r = f.step(t[:n], b[:n], href[:n], duty=u[:n], q=q_out, att_sigma_rad=sig[:n], href_vec_nT=h[:n])
    vec = (r.flags & VECTOR_FLAG) != 0
    assert vec[:200].all() and not vec[200:400].any() and vec[400:].all()
    # the same through the replay: rows without attitude cells
    d2 = df.iloc[:n].copy()
    d2.loc[200:399, ["qw", "qx", "qy", "qz"]] = np.nan
    rep = magcal.calibrate(d2, warm_start=0, lag=0, model=18)
    assert rep.misalignment["attitude_rows"] == 400
    np.testing.assert_allclose(np.degrees(f.estimate.misalign_rad), rep.misalign_deg, rtol=1e-9)
    # one sample: q (4,), per-axis sigma (3,), H (3,)
    one = f.step(int(t[n]), b[n], float(href[n]), duty=u[n], q=q[n], att_sigma_rad=np.full(3, sig[n]),
                 href_vec_nT=h[n])
    assert one.status == Status.OK and one.flags & VECTOR_FLAG
    with pytest.raises(TypeError, match="all three"):
        f.step(int(t[n + 1]), b[n + 1], float(href[n + 1]), duty=u[n + 1], q=q[n + 1])
    with pytest.raises(ValueError, match="q: shape"):
        f.step(t[n + 1:n + 3], b[n + 1:n + 3], href[n + 1:n + 3], duty=u[n + 1:n + 3], q=q[n + 1],
               att_sigma_rad=sig[n + 1:n + 3], href_vec_nT=h[n + 1:n + 3])
    # without the misalignment states the attitude changes nothing (magcal_step)
    a = magcal.Filter(18, duty_lag=0)
    b2 = magcal.Filter(18, duty_lag=0)
    ra = a.step(t[:n], b[:n], href[:n], duty=u[:n], q=q[:n], att_sigma_rad=sig[:n], href_vec_nT=h[:n])
    rb = b2.step(t[:n], b[:n], href[:n], duty=u[:n])
    np.testing.assert_array_equal(ra.b_cal_nT, rb.b_cal_nT)
    np.testing.assert_array_equal(a.covariance, b2.covariance)
    assert not ((ra.flags & VECTOR_FLAG) != 0).any()


def test_reference_vector_from_the_position(att_log):
    """A frame without hx, hy, hz: H from IGRF-14 at lat, lon, alt, utc in J2000
    (attitude_frame, the replay's --attitude-frame): the result of the log with them."""
    log, _ = att_log
    df = pd.read_csv(log, comment="#", float_precision="round_trip")
    ref = magcal.calibrate(str(log), lag=0)
    res = magcal.calibrate(df.drop(columns=["hx", "hy", "hz"]), lag=0, attitude_frame="j2000")
    assert res.misalignment["reference_vector"] == "igrf_j2000" and ref.misalignment["reference_vector"] == "log"
    np.testing.assert_allclose(res.misalign_deg, ref.misalign_deg, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.estimate, ref.estimate, rtol=1e-6, atol=1e-9)
