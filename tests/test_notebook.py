"""The drift-reduction notebook runs top to bottom on the library (so it cannot rot).

It is executed once, the way users run it (``jupyter nbconvert --to notebook --execute``, which the
test extra installs) or, without jupyter, with nbclient in this process, and that execution's outputs
are checked.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "drift_reduction.ipynb"


def _jupyter() -> str | None:
    jupyter = Path(sys.executable).with_name("jupyter")
    exe = str(jupyter) if jupyter.is_file() else shutil.which("jupyter")
    if exe is None or subprocess.run([exe, "nbconvert", "--version"], capture_output=True).returncode:
        return None
    return exe


def _execute(tmp_path: Path):
    nbformat = pytest.importorskip("nbformat")
    exe = _jupyter()
    if exe is None:
        nbclient = pytest.importorskip("nbclient")
        nb = nbformat.read(NOTEBOOK, as_version=4)
        nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                resources={"metadata": {"path": str(tmp_path)}}).execute()
        return nb
    out = tmp_path / "executed.ipynb"
    root = str(Path(__file__).resolve().parents[1])
    # as a user's shell: no MPLBACKEND, so the kernel draws its figures inline into the notebook
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    env["PYTHONPATH"] = os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])
    proc = subprocess.run([exe, "nbconvert", "--to", "notebook", "--execute", str(NOTEBOOK), "--output", str(out),
                           "--ExecutePreprocessor.timeout=600"], capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return nbformat.read(out, as_version=4)


@pytest.mark.slow
def test_drift_reduction_notebook_executes(tmp_path):
    nb = _execute(tmp_path)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "loop candidates accepted" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 3  # trajectories, error/drift over distance, loop map
    markdown = "".join(o.get("data", {}).get("text/markdown", "") for o in outputs)
    assert "ATE reduction" in markdown and "rpe_" in markdown
    assert "loop decisions by reason" in text
    tally = text.split("loop decisions by reason:")[1].strip().splitlines()
    assert tally and all(not line.split()[1].endswith(":") for line in tally)  # whole reasons, not first words
