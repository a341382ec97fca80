"""Run folders: ``<out>/<sequence>/<YYYY-mm-dd_HH-MM-SS>/`` plus a ``latest`` link; never overwritten."""

from __future__ import annotations

import os
from datetime import datetime
from pathlib import Path


def create_run_dir(out_root: str | Path, sequence_name: str) -> Path:
    """Make a fresh run folder; a second run in the same second gets a ``_1``, ``_2`` ... suffix."""
    base = Path(out_root) / sequence_name
    base.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    for k in range(10_000):
        run = base / (stamp if k == 0 else f"{stamp}_{k}")
        try:
            run.mkdir()
            break
        except FileExistsError:
            continue
    else:  # pragma: no cover - ten thousand runs in one second
        raise RuntimeError(f"cannot create a run folder under {base}")
    latest = base / "latest"
    tmp = base / f".latest.{os.getpid()}"
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    tmp.symlink_to(run.name, target_is_directory=True)
    os.replace(tmp, latest)
    return run
