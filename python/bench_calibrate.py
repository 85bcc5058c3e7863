#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Time per calibrate() call on the example logs, against host_sim replay.

    python python/bench_calibrate.py [HOST_SIM] [REPEATS]

Prints, per log, the CPU time of one calibrate() call (median of REPEATS,
time.process_time: the machine may be shared) from the path and from a
DataFrame, the CPU time of `host_sim replay --no-plots --quiet` (child
process time), and whether summary.json is the same (but run_time_s).
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

import magcal

ROOT = Path(__file__).resolve().parents[1]
HOST_SIM = sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "build/host-release/host_sim/host_sim")
REPEATS = int(sys.argv[2]) if len(sys.argv) > 2 else 5
LOGS = {
    "skcube (315 rows, replay.opts)": (ROOT / "examples/skcube/skcube_adcs_2017.csv",
                                       ["--options", str(ROOT / "examples/skcube/replay.opts")]),
    "bdot (11,400 rows, --truth)": (ROOT / "examples/bdot/bdot.csv",
                                    ["--truth", str(ROOT / "examples/bdot/bdot_truth.json")]),
}


def cpu(fn) -> float:
    times = []
    for _ in range(REPEATS):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return statistics.median(times)


def cli_cpu(log, args, out) -> float:
    times = []
    for _ in range(REPEATS):
        before = os.times()
        subprocess.run([HOST_SIM, "replay", str(log), *args, "--out", out, "--no-plots", "--quiet"], check=True)
        after = os.times()
        times.append((after.children_user - before.children_user) + (after.children_system - before.children_system))
    return statistics.median(times)


def strip(d: dict, keys) -> dict:
    """Without keys and the output folder (calibrate() writes no files)."""
    out = {k: v for k, v in d.items() if k not in keys}
    if isinstance(out.get("options"), dict):
        out["options"] = {k: v for k, v in out["options"].items() if k != "out"}
    return out


print(f"calibrate() vs {HOST_SIM}, median CPU time of {REPEATS} runs")
for name, (log, args) in LOGS.items():
    df = pd.read_csv(log, comment="#", float_precision="round_trip")
    with tempfile.TemporaryDirectory() as out:
        t_cli = cli_cpu(log, args, out)
        cli = json.loads((Path(out) / "summary.json").read_text())
    r_path = magcal.calibrate(log, args=args)
    r_df = magcal.calibrate(df, args=args)
    t_path = cpu(lambda: magcal.calibrate(log, args=args))
    t_df = cpu(lambda: magcal.calibrate(df, args=args))
    t_min = cpu(lambda: magcal.calibrate(log, args=args, per_sample=False))
    same_path = strip(r_path.to_dict(), {"run_time_s"}) == strip(cli, {"run_time_s"})
    same_df = strip(r_df.to_dict(), {"run_time_s", "log", "log_lines"}) == strip(cli, {"run_time_s", "log", "log_lines"})
    print(f"  {name}: host_sim {t_cli * 1e3:7.1f} ms | calibrate(path) {t_path * 1e3:7.1f} ms "
          f"(per_sample=False {t_min * 1e3:7.1f} ms) | calibrate(DataFrame) {t_df * 1e3:7.1f} ms | "
          f"summary.json same as CLI: path {same_path}, DataFrame {same_df}")
