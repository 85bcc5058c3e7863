#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Replay the skCube log from Python and draw the figures.

    pip install ./python                       # once (tools/run-python-example.sh does it in a venv)
    python examples/python/replay_skcube.py [OUT_DIR]

The same replay as `tools/run-example.sh` (host_sim replay with
examples/skcube/replay.opts), here from a pandas DataFrame; then the
synthetic bdot log of known truth. Figures go to OUT_DIR (default
build/python_example/).
"""
import sys
from pathlib import Path

import pandas as pd

import magcal
import magcal.plots

pd.set_option("display.width", 200)
pd.set_option("display.max_columns", 10)
pd.set_option("display.max_colwidth", 90)
ROOT = Path(__file__).resolve().parents[2]
out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "build" / "python_example"

# skCube: raw counts in columns mag1X/Y/Z, 59 nT per count, 9 states
# (examples/skcube/replay.opts says why); href and its sigma come with the log.
log = pd.read_csv(ROOT / "examples/skcube/skcube_adcs_2017.csv", comment="#")
sk = magcal.calibrate(log, name="skcube_adcs_2017.csv", model=9,
                      map={"bx": "mag1X", "by": "mag1Y", "bz": "mag1Z"}, scale=59)
print(sk)                                   # host_sim replay's summary
print(sk.parameters()[["value", "sigma", "verdict", "why"]])
# The log's PWM columns are not given to the 9-state filter (their full scale is
# undocumented); the residual against them shows what torquing leaves.
pwm = log[["maxPwmCoilX", "maxPwmCoilY", "maxPwmCoilZ"]]
paths = magcal.plots.plot_all(sk, out, prefix="skcube_", duty=pwm, duty_label="maxPwmCoil")

# bdot: a generated log with known truth (host_sim generate, seed 202).
bd = magcal.calibrate(ROOT / "examples/bdot/bdot.csv", truth=ROOT / "examples/bdot/bdot_truth.json")
p = bd.parameters()
print(f"\nbdot: {len(bd.determined)} of {bd.model} parameters determined, "
      f"largest error {p['error_sigma'].abs().max():.2f} sigma, "
      f"residual {bd.summary['residual_rms_nT']['final']:.1f} nT "
      f"(noise floor {bd.summary['truth']['noise_floor_nT']:.1f} nT)")
paths += magcal.plots.plot_all(bd, out, prefix="bdot_")
print("\nfigures:", *paths, sep="\n  ")
