# SPDX-License-Identifier: Apache-2.0
"""The example script and the notebook under examples/python/ run as shipped."""
import json
import os
import subprocess
import sys

import matplotlib
import pytest

from conftest import ROOT

matplotlib.use("Agg")


def test_example_script(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "examples/python/replay_skcube.py"), str(tmp_path)],
                         cwd=ROOT, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    assert out.returncode == 0, out.stderr
    assert "NOT DETERMINED by this log: b_x b_z D11 D22 D33 D12 D13 D23" in out.stdout
    assert "bdot: 18 of 18 parameters determined" in out.stdout
    assert len(list(tmp_path.glob("*.png"))) == 12


def test_notebook_cells(monkeypatch):
    """Every code cell of the notebook, in order (IPython magics left out)."""
    import matplotlib.pyplot as plt
    nb = json.loads((ROOT / "examples/python/replay_skcube.ipynb").read_text())
    assert nb["nbformat"] == 4
    monkeypatch.chdir(ROOT)
    env: dict = {}
    for cell in nb["cells"]:
        if cell["cell_type"] != "code":
            continue
        src = "".join(line for line in cell["source"] if not line.lstrip().startswith("%"))
        exec(compile(src, "notebook", "exec"), env)  # noqa: S102 - our own notebook
    assert env["res"].model == 9 and env["bd"].converged
    plt.close("all")
