# SPDX-License-Identifier: Apache-2.0
"""igrf(), calibrate_many() and the plots."""
import json

import numpy as np
import pandas as pd
import pytest

import magcal
import magcal.plots
from conftest import BDOT, BDOT_TRUTH, SKCUBE, SKCUBE_OPTS


def test_igrf_matches_the_generator_href():
    """host_sim generate wrote href = |IGRF-14| at lat/lon/alt/utc: igrf() on
    the same columns gives it to the digits of the file (0.001 nT)."""
    df = pd.read_csv(BDOT, comment="#").iloc[::97]
    f = magcal.igrf(df["lat"], df["lon"], df["alt"], pd.to_datetime(df["utc"]))
    np.testing.assert_allclose(f.total, df["href"], atol=0.01)
    np.testing.assert_allclose(np.linalg.norm(f.ned, axis=-1), f.total, rtol=1e-12)
    f2 = magcal.igrf(df["lat"].to_numpy(), df["lon"].to_numpy(), df["alt"].to_numpy(), df["utc"].to_numpy())
    np.testing.assert_array_equal(f2.total, f.total)


def test_igrf_broadcast_scalars_and_errors():
    one = magcal.igrf(45.0, 7.0, 500.0, 2025.5)
    assert isinstance(one.total, float) and 20000 < one.total < 60000
    grid = magcal.igrf(np.linspace(-80, 80, 5)[:, None], np.linspace(0, 300, 4)[None, :], 500.0,
                       np.datetime64("2025-06-01T12:00:00"))
    assert grid.total.shape == (5, 4)
    with pytest.raises(ValueError, match="MAGCAL_IGRF_ERR_LATITUDE"):
        magcal.igrf([10.0, 95.0], 0.0, 500.0, 2025.0)
    with pytest.raises(ValueError, match="MAGCAL_IGRF_ERR_TIME"):
        magcal.igrf(0.0, 0.0, 500.0, 2040.0)
    with pytest.raises(ValueError, match="not an ISO 8601"):
        magcal.igrf(0.0, 0.0, 500.0, "noon")


def test_calibrate_many_in_processes():
    one = [magcal.calibrate(SKCUBE, args=["--options", str(SKCUBE_OPTS)]), magcal.calibrate(BDOT)]
    many = magcal.calibrate_many([(SKCUBE, {"args": ["--options", str(SKCUBE_OPTS)]}), BDOT,
                                  "/nonexistent.csv"], workers=2, errors="return")
    assert isinstance(many[2], FileNotFoundError)
    for a, b in zip(one, many[:2]):
        assert {k: v for k, v in a.to_dict().items() if k != "run_time_s"} == \
               {k: v for k, v in b.to_dict().items() if k != "run_time_s"}
    with pytest.raises(FileNotFoundError):
        magcal.calibrate_many(["/nonexistent.csv"], workers=1)


def test_plots_show_the_result(tmp_path):
    res = magcal.calibrate(BDOT, truth=BDOT_TRUTH)
    paths = magcal.plots.plot_all(res, tmp_path)
    assert len(paths) == 6
    for p in paths:
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    fig = magcal.plots.residuals(res)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    used = res.residuals["used"].to_numpy()
    np.testing.assert_array_equal(lines["calibrated (used)"].get_ydata(), res.residuals["final_nT"][used])
    fig = magcal.plots.parameters(res)
    truth = json.loads(BDOT_TRUTH.read_text())
    ax0 = fig.axes[0]
    assert ax0.get_title().startswith("b_x")
    dashed = [ln for ln in ax0.get_lines() if ln.get_linestyle() == "--"]
    assert dashed and dashed[0].get_ydata()[0] == truth["bias_nT"][0]
    s = magcal.plots.predicted_sigma(res)
    assert s.shape == (len(res.residuals),) and (s >= 100).all()


def test_plots_without_duty_or_estimates():
    res = magcal.calibrate(SKCUBE, args=["--options", str(SKCUBE_OPTS)], per_sample=False)
    with pytest.raises(ValueError, match="per_sample"):
        magcal.plots.parameters(res)
    fig = magcal.plots.coverage(res)
    assert "spread 7.9 deg" in fig.axes[0].get_title()  # 238 used samples (README)


def test_duty_residual_with_other_columns():
    log = pd.read_csv(SKCUBE, comment="#")
    res = magcal.calibrate(log, args=["--options", str(SKCUBE_OPTS)])
    pwm = log[["maxPwmCoilX", "maxPwmCoilY", "maxPwmCoilZ"]]
    fig = magcal.plots.duty_residual(res, duty=pwm, label="maxPwmCoil")
    dots = fig.axes[0].get_lines()[0]
    used = res.residuals["used"].to_numpy()
    np.testing.assert_array_equal(dots.get_xdata(), pwm["maxPwmCoilX"].to_numpy()[used])
    with pytest.raises(ValueError, match=r"duty: shape \(10, 3\)"):
        magcal.plots.duty_residual(res, duty=np.zeros((10, 3)))
