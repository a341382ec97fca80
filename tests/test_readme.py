"""The README is a user guide that works: short, its test command is the CI's, and every shell block
marked ``<!-- runnable -->`` runs without an error, in order, in a fresh folder.

The blocks run with bash in a temporary folder holding ``configs/`` of the repository and ``.venv``,
a link to the environment running the tests (so ``source .venv/bin/activate`` and
``.venv/bin/xpress-slam`` are this environment's). The set-up step of the quick start
(``python3 -m venv .venv && .venv/bin/pip install -e .``) is checked as text, not executed: CI runs
the same set-up (``.ci/run``). The demo's simulation is the ``small_loop`` sequence of the shared
fixture, given to ``xpress-slam demo`` as its complete cache (``XPRESS_SLAM_CACHE``), so the test
stays cheap; ``tests/test_cli_slam.py`` covers the demo's own simulation and cache.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
SETUP = "python3 -m venv .venv && .venv/bin/pip install -e . && "
TEST_COMMAND = "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && .venv/bin/python -m pytest -n 2 -q --durations=15"
MAX_LINES = 250


def shell_blocks(text: str) -> list[tuple[bool, str]]:
    """(marked runnable, body) of every ```bash block, in order."""
    out = []
    for m in re.finditer(r"(<!-- runnable -->\s*\n)?```bash\n(.*?)```", text, re.S):
        out.append((m.group(1) is not None, m.group(2)))
    return out


def test_readme_is_short_and_its_test_command_is_the_ci_one():
    text = README.read_text()
    assert len(text.splitlines()) <= MAX_LINES
    blocks = [body.strip() for _, body in shell_blocks(text)]
    assert TEST_COMMAND in blocks
    assert TEST_COMMAND in (REPO / ".ci" / "run").read_text()
    runnable = [body for marked, body in shell_blocks(text) if marked]
    assert runnable and runnable[0].startswith(SETUP) and "xpress-slam demo" in runnable[0]


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_readme_config_example_is_valid(tmp_path):
    from xpress_slam.config import load_config

    blocks = re.findall(r"```yaml\n(.*?)```", README.read_text(), re.S)
    assert blocks
    for k, text in enumerate(blocks):
        path = tmp_path / f"example_{k}.yaml"
        path.write_text(text)
        load_config(path)  # an unknown field is an error


@pytest.mark.slow
def test_runnable_readme_blocks_run_in_order(small_sequence_dir, tmp_path):
    from xpress_slam.runs.demo_cache import DEMO_CACHE_VERSION

    cwd = tmp_path / "work"
    cwd.mkdir()
    (cwd / ".venv").symlink_to(Path(sys.prefix), target_is_directory=True)
    (cwd / "configs").symlink_to(REPO / "configs", target_is_directory=True)
    cache = tmp_path / "cache"
    shutil.copytree(small_sequence_dir, cache / "demo-0" / "demo")
    (cache / "demo-0" / ".complete").write_text(f"demo seed=0 frames=None cache={DEMO_CACHE_VERSION}\n")
    env = {**os.environ, "XPRESS_SLAM_CACHE": str(cache), "MPLBACKEND": "Agg", "HOME": str(tmp_path),
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
           # the blocks are one shell session in order: once a block has activated the venv, it stays active
           "PATH": os.pathsep.join([str(Path(sys.prefix) / "bin"), os.environ.get("PATH", "")])}
    blocks = [body for marked, body in shell_blocks(README.read_text()) if marked]
    for k, body in enumerate(blocks):
        if k == 0:
            body = body[len(SETUP):]
        proc = subprocess.run(["bash", "-euo", "pipefail", "-c", body], cwd=cwd, env=env, capture_output=True,
                              text=True, timeout=600)
        assert proc.returncode == 0, f"README block {k + 1} failed:\n{body}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    assert list(cwd.glob("results/demo/**/report.html"))
    assert list(cwd.glob("results/small_loop/**/report.html"))
    for k, code in enumerate(python_blocks(README.read_text())):  # the library example, on data/small_loop
        out = tmp_path / f"example_{k}.py"
        out.write_text(code)
        proc = subprocess.run([sys.executable, str(out)], cwd=cwd, env=env, capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, f"README python block {k + 1} failed:\n{code}\n{proc.stderr[-3000:]}"


@pytest.mark.parametrize("page", [README, *sorted((REPO / "docs").glob("*.md"))], ids=lambda p: p.name)
def test_relative_links_resolve(page):
    text = page.read_text()
    missing = []
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if re.match(r"[a-z]+://", target):
            continue
        path = (page.parent / target).resolve()
        if not path.exists():
            missing.append(target)
    assert missing == []
