# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures: the repository, the host_sim command line tool to compare
with, and logs generated with fixed seeds."""
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SKCUBE = ROOT / "examples/skcube/skcube_adcs_2017.csv"
SKCUBE_OPTS = ROOT / "examples/skcube/replay.opts"
BDOT = ROOT / "examples/bdot/bdot.csv"
BDOT_TRUTH = ROOT / "examples/bdot/bdot_truth.json"


def _host_sim() -> str | None:
    env = os.environ.get("MAGCAL_HOST_SIM")
    if env:
        if not os.access(env, os.X_OK):
            raise RuntimeError(f"MAGCAL_HOST_SIM={env} is not an executable")
        return env
    for cand in (ROOT / "build/host-release/host_sim/host_sim",):
        if os.access(cand, os.X_OK):
            return str(cand)
    return shutil.which("host_sim")


@pytest.fixture(scope="session")
def host_sim() -> str:
    """The host_sim binary (MAGCAL_HOST_SIM, or build/host-release). The CLI
    comparisons are skipped without it unless MAGCAL_REQUIRE_CLI=1."""
    exe = _host_sim()
    if exe is None:
        if os.environ.get("MAGCAL_REQUIRE_CLI") == "1":
            raise RuntimeError("host_sim not found (set MAGCAL_HOST_SIM)")
        pytest.skip("host_sim not built (set MAGCAL_HOST_SIM to compare with the command line)")
    return exe


def run_cli(host_sim: str, log, out: Path, *args) -> dict:
    """host_sim replay LOG ARGS --out OUT: the parsed summary.json and the paths."""
    cmd = [host_sim, "replay", str(log), *map(str, args), "--out", str(out), "--no-plots", "--quiet"]
    subprocess.run(cmd, check=True, cwd=ROOT)
    return {"summary": json.loads((out / "summary.json").read_text()),
            "summary_text": (out / "summary.json").read_text(),
            "estimates": out / "estimates.csv", "residuals": out / "residuals.csv"}


@pytest.fixture(scope="session")
def generated(host_sim, tmp_path_factory):
    """Logs of known truth from host_sim generate, fixed seeds, CI-sized:
    a tumble (9 states) and a PWM log with lag 1 (18 states)."""
    d = tmp_path_factory.mktemp("generated")
    out = {}
    for name, scn, sets in (("tumble", "tumble.scn", ["duration=3000"]),
                            ("pwm_lag1", "pwm_lag1.scn", ["duration=6000"])):
        log, truth = d / f"{name}.csv", d / f"{name}_truth.json"
        cmd = [host_sim, "generate", str(ROOT / "host_sim/scenarios" / scn), "--log", str(log),
               "--truth", str(truth), "--seed", "4242"]
        for s in sets:
            cmd += ["--set", s]
        subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
        out[name] = (log, truth)
    return out
