# SPDX-License-Identifier: Apache-2.0
"""Filter and Q31Filter: the flight step functions with numpy in and out."""
import numpy as np
import pandas as pd
import pytest

import magcal
from magcal import Status
from conftest import BDOT, BDOT_TRUTH


@pytest.fixture(scope="module")
def bdot():
    df = pd.read_csv(BDOT, comment="#")
    t_us = np.round(df["t"].to_numpy() * 1e6).astype(np.int64)
    return df, t_us, df[["bx", "by", "bz"]].to_numpy(), df[["ux", "uy", "uz"]].to_numpy(), df["href"].to_numpy()


def test_status_enum_from_the_c_table():
    assert Status.OK == 0
    for name in ("REJ_B_NONFINITE", "REJ_OUTLIER", "ERR_CFG_GATE", "ERR_PERSIST_CRC", "ERR_NULL"):
        assert name in Status.__members__
    assert Status.REJ_OUTLIER.is_rejection() and not Status.OK.is_rejection()
    assert len({int(s) for s in Status}) == len(Status)


def test_filter_is_the_replay_forward_run(bdot):
    """magcal_step over the log in order gives the replay's final estimate
    (cold start: --warm-start 0), to the digits summary.json prints."""
    _, t, b, u, h = bdot
    f = magcal.Filter(18)
    r = f.step(t, b, h, duty=u)
    assert (r.status == Status.OK).all()
    assert set(r.statuses) == {Status.OK} and r.status_names[0] == "OK"
    assert r.b_cal_nT.shape == (len(t), 3)
    rep = magcal.calibrate(BDOT, warm_start=0)
    e = f.estimate
    np.testing.assert_allclose(e.bias_nT, rep.bias_nT, rtol=1e-9)
    np.testing.assert_allclose(e.D, rep.D, rtol=1e-9)
    np.testing.assert_allclose(e.K_nT, rep.K_nT, rtol=1e-9)
    np.testing.assert_allclose(f.covariance, rep.covariance, rtol=1e-9, atol=1e-300)
    assert f.counters["used"] == rep.summary["used"]
    # residual after the step, |b_cal| - href
    np.testing.assert_allclose(r.residual_nT, np.linalg.norm(r.b_cal_nT, axis=1) - h, atol=1e-6)
    # magcal_apply with the final estimate: the replay's final residuals
    cal = f.apply(b, u)
    np.testing.assert_allclose(np.linalg.norm(cal, axis=1) - h, rep.residuals["final_nT"], rtol=1e-12, atol=1e-9)


def test_filter_single_sample_and_rejections(bdot):
    _, t, b, u, h = bdot
    f = magcal.Filter(9, sensor_noise_nT=(120, 100, 90), gate_nis=16)
    assert f.config["gate_nis"] == 16 and f.config["sensor_noise_nT"] == [120, 100, 90]
    s = f.step(t[0], b[0], h[0])
    assert s.status is Status.OK and isinstance(s.residual_nT, float)
    s = f.step(t[1], [np.nan, 0, 0], h[1])
    assert s.status is Status.REJ_B_NONFINITE and np.isnan(s.b_cal_nT).all()
    s = f.step(t[1], b[1], h[1])  # same time again: not increasing
    assert s.status is Status.OK
    s = f.step(t[1], b[2], h[2])
    assert s.status is Status.REJ_TIME_NOT_INCREASING
    assert f.counters["rejected"]["MAGCAL_REJ_B_NONFINITE"] == 1
    before = f.estimate
    f.step(t[2] + 1, b[2], 5.0)  # href out of range: the estimate is kept
    np.testing.assert_array_equal(f.estimate.bias_nT, before.bias_nT)


def test_bias_moved_flag_on_rejections(bdot):
    """Two like 8,000 nT readings then a clean one (two spikes alike): the
    second moves the bias tentatively and the third undoes it, both with
    FLAG_BIAS_MOVED; the rejections change nothing else."""
    _, t, b, u, h = bdot
    k = len(t) // 2
    b = b.copy()
    b[k:k + 2, 1] += 8000.0
    f = magcal.Filter(18)
    f.step(t[:k], b[:k], h[:k], duty=u[:k])
    before = f.estimate
    r = f.step(t[k:k + 3], b[k:k + 3], h[k:k + 3], duty=u[k:k + 3])
    assert list(r.statuses) == [Status.REJ_SPIKE, Status.REJ_SPIKE, Status.OK]
    moved = (r.flags & magcal.Filter.FLAG_BIAS_MOVED) != 0
    assert list(moved) == [False, True, True]
    assert magcal.Filter.FLAG_BIAS_MOVED == 0x400 and magcal.Filter.FLAG_BIAS_JUMP == 0x40
    f2 = magcal.Filter(18)
    f2.step(t[:k + 2], b[:k + 2], h[:k + 2], duty=u[:k + 2])
    mid = f2.estimate
    np.testing.assert_array_equal(mid.D, before.D)
    np.testing.assert_array_equal(mid.K_nT, before.K_nT)
    assert abs(mid.bias_nT[1] - before.bias_nT[1]) > 1000.0


def test_filter_config_refused():
    with pytest.raises(ValueError, match="MAGCAL_ERR_CFG_GATE"):
        magcal.Filter(18, gate_nis=0.5)
    with pytest.raises(ValueError, match="MAGCAL_ERR_CFG_MODEL"):
        magcal.Filter(10)
    with pytest.raises(TypeError, match="no field 'gate'"):
        magcal.Filter(18, gate=30)
    with pytest.raises(ValueError, match=r"b_nT: shape"):
        magcal.Filter(9).step([0], [[1.0, 2.0]], [50000.0])
    with pytest.raises(TypeError, match=r"b_nT: dtype"):
        magcal.Filter(9).step([0], ["a", "b", "c"], [50000.0])


def test_save_restore_load(bdot):
    _, t, b, u, h = bdot
    f = magcal.Filter(18)
    f.step(t[:3000], b[:3000], h[:3000], duty=u[:3000])
    img = f.save()
    g = magcal.Filter(18)
    g.restore(img)
    np.testing.assert_array_equal(g.estimate.bias_nT, f.estimate.bias_nT)
    bad = bytearray(img)
    bad[len(bad) // 2] ^= 0xFF
    with pytest.raises(ValueError, match="MAGCAL_ERR_PERSIST"):
        magcal.Filter(18).restore(bytes(bad))
    h2 = magcal.Filter(18)
    h2.load(f.estimate.bias_nT, f.estimate.D, f.estimate.K_nT, covariance=f.covariance)
    np.testing.assert_allclose(h2.estimate.bias_sigma_nT, f.estimate.bias_sigma_nT, rtol=1e-9)
    with pytest.raises(ValueError, match="MAGCAL_ERR_LOAD_VALUE"):
        h2.load([1e9, 0, 0], np.zeros(6), np.zeros(9), sigma=(100, 0.01, 100))


def test_q31_filter_recovers_the_bdot_truth(bdot):
    """The fixed-point filter on the bdot log in counts (1 nT per count), Q15
    duties and Q8 |H|: its estimate lies within 4 of its sigmas of the truth."""
    import json
    _, t, b, u, h = bdot
    truth = json.loads(BDOT_TRUTH.read_text())
    q = magcal.Q31Filter(18)
    r = q.step(t, np.round(b).astype(np.int32), np.round(h * 256).astype(np.uint32),
               duty_q15=np.round(u * q.DUTY_ONE).astype(np.int32))
    assert (r.status == Status.OK).mean() > 0.99
    e = q.estimate
    z = np.abs(e.bias_nT - truth["bias_nT"]) / e.bias_sigma_nT
    assert (z < 4).all(), z
    zk = np.abs(e.K_nT - np.array(truth["K_nT"])) / e.K_sigma_nT
    assert (zk < 4).all(), zk
    assert q.raw_estimate["bias_nT_q8"][0] == round(e.bias_nT[0] * 256)
    with pytest.raises(TypeError, match="b_counts: dtype"):
        q.step(t[:2], b[:2], np.zeros(2, np.uint32))


def test_self_check_settings_reach_both_filters(bdot):
    """The self-check settings of both configurations are fields of their
    config dicts: a stuck run of 3 readings is refused from the third on,
    by the float filter and by the fixed-point one."""
    _, t, b, u, h = bdot
    f = magcal.Filter(9, stuck_run=3, jump_window=50)
    assert f.config["stuck_run"] == 3 and f.config["jump_window"] == 50
    st = [f.step(t[k], b[0], h[0]).status for k in range(4)]
    assert st[:2] == [Status.OK, Status.OK] and st[2:] == [Status.REJ_STUCK] * 2
    q = magcal.Q31Filter(9, stuck_run=3, fit_window=800)
    assert q.config["stuck_run"] == 3 and q.config["fit_window"] == 800
    n = 4
    r = q.step(t[:n], np.repeat(np.round(b[:1]).astype(np.int32), n, axis=0),
               np.repeat(np.round(h[:1] * 256).astype(np.uint32), n))
    assert list(r.status[:2]) == [Status.OK, Status.OK]
    assert list(r.status[2:]) == [Status.REJ_STUCK] * 2
    with pytest.raises(ValueError, match="MAGCAL_ERR_CFG"):
        magcal.Filter(9, stuck_run=1)


def test_version_is_the_c_library_version():
    import importlib.metadata
    import re
    from conftest import ROOT
    want = re.search(r"project\(magcal VERSION ([0-9.]+)", (ROOT / "CMakeLists.txt").read_text()).group(1)
    assert magcal.__version__ == want
    try:
        assert importlib.metadata.version("pymagcal") == want
    except importlib.metadata.PackageNotFoundError:  # run from the source tree
        pass
