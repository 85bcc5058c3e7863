# SPDX-License-Identifier: Apache-2.0
"""``every=N`` (``--every N``, one definition in the C option table): the
per-sample estimates thinned to rows 0, N, 2N, ... and the last, exactly
the rows and text of ``host_sim replay --every N``; the summary and every
statistic still from every sample; the range checked by the C parser."""
import json

import pandas as pd
import pytest

import magcal
from conftest import BDOT, run_cli

EVERY = 7


def test_every_thins_estimates_as_the_cli(host_sim, tmp_path):
    full = magcal.calibrate(BDOT)
    res = magcal.calibrate(BDOT, every=EVERY)
    n = full.summary["samples"]
    rows = sorted(set(range(0, n, EVERY)) | {n - 1})
    assert len(res.estimates) == len(rows) < n
    pd.testing.assert_frame_equal(res.estimates.reset_index(drop=True),
                                  full.estimates.iloc[rows].reset_index(drop=True))
    cli = run_cli(host_sim, BDOT, tmp_path, "--every", str(EVERY))
    pd.testing.assert_frame_equal(res.estimates, pd.read_csv(cli["estimates"]))
    # residuals.csv keeps the same rows; Result.residuals (arrays, no text) every sample
    assert list(pd.read_csv(cli["residuals"])["t_s"]) == list(res.estimates["t_s"])
    assert len(res.residuals) == n
    # the summary is that of the full run but for the option itself
    a, b = json.loads(res.to_json()), json.loads(full.to_json())
    assert (a["options"]["every"], b["options"]["every"]) == (EVERY, 1)
    for d in (a, b):
        d.pop("run_time_s")
        d["options"].pop("every")
    assert a == b


def test_every_from_an_options_file(tmp_path):
    opts = tmp_path / "thin.opts"
    opts.write_text(f"--every {EVERY}   # one estimate row in {EVERY}\n")
    a = magcal.calibrate(BDOT, args=["--options", str(opts)])
    b = magcal.calibrate(BDOT, every=EVERY)
    pd.testing.assert_frame_equal(a.estimates, b.estimates)
    # a keyword after the file overrides it, as on the command line
    c = magcal.calibrate(BDOT, args=["--options", str(opts)], every=1)
    assert len(c.estimates) == c.summary["samples"]


@pytest.mark.parametrize("bad", [0, -3, "+5", " 5", "1.5", "7x", "", "99999999999999999999"])
def test_every_range_is_the_c_parsers(bad):
    with pytest.raises(ValueError, match=r"--every needs a whole number of rows from 1 to \d+"):
        magcal.calibrate(BDOT, every=bad)


def test_every_is_in_the_option_table():
    assert "every" in magcal.option_names()
    assert "--every N" in magcal.replay_help()
