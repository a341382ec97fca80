"""Fault injection: every way a hostile user can break a run gets the expected exit code, one clear
message, no traceback, and leaves earlier run folders as they were.

Each case starts from a copy of one tiny simulated sequence (``tiny_dir``: the first 12 frames of
the ``small_loop`` scenario) and an output root holding one earlier ``odometry`` run
(``earlier_out``), breaks something (``setup``), runs one CLI command in-process and checks
``(exit code, message fragment)``; then that the earlier run folder's files are byte-identical and
its ``latest`` link unmoved.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pytest
import yaml

from tests.layouts import write_folder
from xpress_slam.cli.app import main

TINY_FRAMES = 12
FAST = {"backend": {"candidates": {"recent_window_frames": 30}, "verification_workers": 0}}


def _frames(seq: Path) -> list[Path]:
    return sorted((seq / "sensor_data" / "X_band_radar").glob("*.png"))


@pytest.fixture(scope="module")
def tiny_dir(small_sequence_dir, tmp_path_factory) -> Path:
    """The first 12 frames of the small simulated sequence (MOANA layout, GPS, radar_meta.yaml)."""
    root = tmp_path_factory.mktemp("tiny") / "tiny"
    shutil.copytree(small_sequence_dir, root)
    for p in _frames(root)[TINY_FRAMES:]:
        p.unlink()
    keep = {p.stem for p in _frames(root)}
    stamp = root / "data_stamp.csv"
    stamp.write_text("".join(r + "\n" for r in stamp.read_text().splitlines() if r.split(",")[0] in keep))
    return root


@pytest.fixture(scope="module")
def earlier_out(tiny_dir, tmp_path_factory) -> Path:
    """An output root with one complete earlier odometry run of the tiny sequence."""
    out = tmp_path_factory.mktemp("earlier") / "results"
    assert main(["odometry", str(tiny_dir), "--out", str(out)]) == 0
    return out


def _snapshot(root: Path) -> dict[str, str]:
    """Every file (and link target) under ``root``, by content hash."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = "-> " + os.readlink(p)
        elif p.is_file():
            out[rel] = hashlib.sha1(p.read_bytes()).hexdigest()
    return out


def _run_folders(out: Path) -> set[Path]:
    """The run folders (<sequence>/<kind>/<time>) under an output root."""
    return {p for p in out.glob("*/*/*") if p.is_dir() and not p.is_symlink()}


@dataclass
class Env:
    seq: Path
    out: Path
    tmp: Path
    monkeypatch: pytest.MonkeyPatch

    def config(self, data: dict) -> Path:
        path = self.tmp / "config.yaml"
        path.write_text(yaml.safe_dump(data))
        return path


def _corrupt(frames: list[Path]) -> None:
    for p in frames:
        p.write_bytes(b"this is not a PNG")


def _all_unreadable(env: Env) -> list[str]:
    _corrupt(_frames(env.seq))
    return ["run", str(env.seq), "--out", str(env.out)]


def _most_unreadable(env: Env) -> list[str]:
    _corrupt(_frames(env.seq)[1::2])
    cfg = env.config({**FAST, "odometry": {"max_unusable_share": 0.3}})
    return ["odometry", str(env.seq), "--out", str(env.out), "--config", str(cfg)]


def _info_check_unreadable(env: Env) -> list[str]:
    _corrupt(_frames(env.seq)[3:4])
    return ["info", str(env.seq), "--check"]


def _truncated_png(env: Env) -> list[str]:
    p = _frames(env.seq)[2]
    p.write_bytes(p.read_bytes()[:3000])
    return ["info", str(env.seq), "--check"]


def _corrupt_png(env: Env) -> list[str]:
    p = _frames(env.seq)[2]
    data = bytearray(p.read_bytes())
    data[2000:2100] = bytes(b ^ 0x55 for b in data[2000:2100])
    p.write_bytes(bytes(data))
    return ["info", str(env.seq), "--check"]


def _out_is_file(env: Env) -> list[str]:
    env.out.mkdir(parents=True, exist_ok=True)
    (env.out / "file").write_text("x")
    return ["run", str(env.seq), "--out", str(env.out / "file")]


def _out_missing_parent(env: Env) -> list[str]:
    return ["odometry", str(env.seq), "--out", str(env.tmp / "no" / "such" / "results")]


def _out_read_only(env: Env) -> list[str]:
    # tests may run as root, whom permission bits do not stop: the OS's answer is injected
    real = os.access
    env.monkeypatch.setattr(os, "access", lambda p, mode, **kw: (not (Path(p) == env.out and mode & os.W_OK)
                                                                 and real(p, mode, **kw)))
    return ["run", str(env.seq), "--out", str(env.out)]


def _disk_full_while_writing(env: Env) -> list[str]:
    import xpress_slam.io.slam_results as slam_results

    def full(path, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    env.monkeypatch.setattr(slam_results, "write_loops_csv", full)
    return ["run", str(env.seq), "--out", str(env.out), "--config", str(env.config(FAST))]


def _permission_denied_while_writing(env: Env) -> list[str]:
    import xpress_slam.io.results as results

    def denied(run_dir, name, traj, *args, **kwargs):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(Path(run_dir) / f"{name}.tum"))

    env.monkeypatch.setattr(results, "write_trajectory", denied)
    return ["odometry", str(env.seq), "--out", str(env.out)]


def _interrupted_inside_a_frame(env: Env) -> list[str]:
    from xpress_slam.datasets.base import ImageFolderSequence

    real = ImageFolderSequence.__getitem__

    def read(self, index):
        if index == 5:
            raise KeyboardInterrupt
        return real(self, index)

    env.monkeypatch.setattr(ImageFolderSequence, "__getitem__", read)
    return ["run", str(env.seq), "--out", str(env.out), "--config", str(env.config(FAST))]


def _ms_gps_stamps(env: Env) -> list[str]:
    gt = env.seq / "gt_pose.csv"
    rows = [r.split(",", 1) for r in gt.read_text().splitlines()]
    gt.write_text("".join(f"{int(s) // 1_000_000},{rest}\n" for s, rest in rows))
    return ["info", str(env.seq)]


def _rotate_deg_in_radar_yaml(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain", extra_yaml="rotate_deg: 45\n")
    return ["info", str(lay.path)]


def _rotate_deg_not_a_number(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain", extra_yaml="rotate_deg: left\n")
    return ["info", str(lay.path)]


def _plain_folder_without_radar_yaml(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain")
    (lay.path / "radar.yaml").unlink()
    return ["info", str(lay.path)]


def _plain_folder_resolution_from_config(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain")
    (lay.path / "radar.yaml").unlink()
    return ["info", str(lay.path), "--config", str(env.config({"dataset": {"resolution_m": 1.5}}))]


def _min_range_beyond_max_range(env: Env) -> list[str]:
    cfg = env.config({"dataset": {"min_range_m": 5000.0}})
    return ["odometry", str(env.seq), "--out", str(env.out), "--config", str(cfg)]


def _min_range_beyond_max_range_in_radar_yaml(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain")
    (lay.path / "radar.yaml").write_text("resolution_m: 1.5\nmin_range_m: 500\n")  # 256 px: 192 m range
    return ["info", str(lay.path)]


def _radar_setting_outside_radar_section(env: Env) -> list[str]:
    meta = env.seq / "radar_meta.yaml"
    meta.write_text(meta.read_text() + "resolution_m: 3.0\n")
    return ["info", str(env.seq)]


def _misspelt_key_in_radar_meta(env: Env) -> list[str]:
    meta = env.seq / "radar_meta.yaml"
    meta.write_text(meta.read_text().replace("geodetic_origin:", "geodetic_orign:"))
    return ["info", str(env.seq)]


def _identical_frames(env: Env) -> list[str]:
    frames = _frames(env.seq)
    for p in frames[1:]:
        shutil.copyfile(frames[0], p)
    return ["odometry", str(env.seq), "--out", str(env.out)]


def _stamps_a_millisecond_off(env: Env) -> list[str]:
    f = env.seq / "data_stamp.csv"
    rows = [r.split(",") for r in f.read_text().splitlines()]
    f.write_text("".join(f"{int(s) + 1_000_000},{k}\n" for s, k in rows))
    return ["info", str(env.seq), "--check"]


def _resume_without_checkpoint(env: Env) -> list[str]:
    run = next(p for p in (env.out / env.seq.name / "odometry").iterdir() if not p.is_symlink())
    return ["run", "--resume", str(run)]


def _resume_with_a_sequence(env: Env) -> list[str]:
    return ["run", str(env.seq), "--resume", str(env.out)]


@dataclass
class Case:
    setup: Callable[[Env], list[str]]
    code: int
    message: str


CASES = {
    "all frames unreadable": Case(_all_unreadable, 1, "no usable frame: all 12 are 12 unreadable"),
    "most frames unreadable": Case(_most_unreadable, 1, "more than odometry.max_unusable_share = 0.3"),
    "info --check with an unreadable frame": Case(_info_check_unreadable, 1, "1 of 12 frames are unreadable"),
    "truncated PNG": Case(_truncated_png, 1, "truncated PNG"),
    "PNG corrupt inside": Case(_corrupt_png, 1, "corrupt PNG (CRC error in its IDAT chunk"),
    "--out is a file": Case(_out_is_file, 1, "is a file, not a folder"),
    "--out with a missing parent": Case(_out_missing_parent, 1, "does not exist"),
    "--out read-only": Case(_out_read_only, 1, "permission denied"),
    "disk full while writing": Case(_disk_full_while_writing, 1, "loops.csv: no space left on device"),
    "permission denied while writing": Case(_permission_denied_while_writing, 1, "odometry.tum: permission denied"),
    "Ctrl-C inside a frame": Case(_interrupted_inside_a_frame, 130, "no checkpoint"),
    "GPS stamps in milliseconds": Case(_ms_gps_stamps, 0, "stamps look like milliseconds"),
    "rotate_deg 45 in radar.yaml": Case(_rotate_deg_in_radar_yaml, 1, "radar.yaml: rotate_deg must be 0, 90"),
    "rotate_deg not a number": Case(_rotate_deg_not_a_number, 1, "radar.yaml: rotate_deg must be 0, 90"),
    "plain folder, no radar.yaml": Case(_plain_folder_without_radar_yaml, 1, "set dataset.resolution_m"),
    "plain folder, resolution from the config": Case(_plain_folder_resolution_from_config, 0, "folder"),
    "min_range_m beyond max_range_m": Case(_min_range_beyond_max_range, 1, "min_range_m 5000 m is not below"),
    "min_range_m beyond the range in radar.yaml": Case(_min_range_beyond_max_range_in_radar_yaml, 1,
                                                       "radar.yaml: min_range_m 500 m is not below max_range_m 192 m"),
    "radar setting outside radar:": Case(_radar_setting_outside_radar_section, 1, "put it under 'radar:'"),
    "misspelt key in radar_meta.yaml": Case(_misspelt_key_in_radar_meta, 1, "did you mean 'geodetic_origin'"),
    "all frames identical": Case(_identical_frames, 0, "same image as frame 0"),
    "data_stamp.csv 1 ms off the names": Case(_stamps_a_millisecond_off, 0, "12 listed X_band_radar stamps differ"),
    "--resume without a checkpoint": Case(_resume_without_checkpoint, 1, "the run was not interrupted"),
    "--resume with a sequence": Case(_resume_with_a_sequence, 1, "give no DATASET_DIR"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_fault(name, tiny_dir, earlier_out, tmp_path, monkeypatch, capfd):
    case = CASES[name]
    seq = tmp_path / tiny_dir.name
    shutil.copytree(tiny_dir, seq)
    out = tmp_path / "results"
    shutil.copytree(earlier_out, out, symlinks=True)
    before = _snapshot(out)
    folders_before = _run_folders(out)
    args = case.setup(Env(seq, out, tmp_path, monkeypatch))
    code = main(args)
    captured = capfd.readouterr()
    text = " ".join((captured.out + captured.err).split())  # rich wraps long lines
    assert code == case.code, text[-2000:]
    assert case.message in text, text[-2000:]
    assert "Traceback" not in text and "libpng" not in text
    after = _snapshot(out)
    if case.code == 0:  # a run that succeeds moves its own 'latest'
        before = {k: v for k, v in before.items() if not k.endswith("latest")}
    assert {k: v for k, v in after.items() if k in before} == before, "an earlier run folder changed"
    assert not [k for k in after if ".partial" in k or k.endswith(".tmp")], "half-written files left"
    if case.code == 1:  # a failed run leaves no (empty) run folder behind
        assert _run_folders(out) <= folders_before


def test_failed_runs_leave_no_run_folder(tiny_dir, tmp_path):
    """A run that fails before writing (no usable frame) removes its empty run folder again."""
    seq = tmp_path / "seq"
    shutil.copytree(tiny_dir, seq)
    _corrupt(_frames(seq))
    out = tmp_path / "out"
    assert main(["run", str(seq), "--out", str(out)]) == 1
    assert not list((out / "seq" / "run").iterdir())


def test_interrupted_odometry_keeps_its_frames(tiny_dir, tmp_path, monkeypatch):
    """Ctrl-C (the stop flag) after frame 4: the trajectory of frames 0..4, marked interrupted, exit 130."""
    from contextlib import contextmanager

    import xpress_slam.cli.app as cli_app

    @contextmanager
    def stop_at_frame_4():
        yield lambda i=None: i == 4

    monkeypatch.setattr(cli_app, "graceful_interrupt", stop_at_frame_4)
    out = tmp_path / "out"
    assert main(["odometry", str(tiny_dir), "--out", str(out)]) == 130
    run = out / tiny_dir.name / "odometry" / "latest"
    assert json.loads((run / "metrics.json").read_text())["interrupted"] is True
    assert len((run / "odometry.tum").read_text().splitlines()) == 5


def test_run_and_batch_of_a_sequence_named_batch_keep_their_own_latest(tiny_dir, tmp_path):
    """Before: the batch summary and the run of a sequence named 'batch' shared <out>/batch/latest."""
    root = tmp_path / "root"
    root.mkdir()
    shutil.copytree(tiny_dir, root / "batch")
    out = tmp_path / "out"
    cfg = tmp_path / "fast.yaml"
    cfg.write_text(yaml.safe_dump(FAST))
    assert main(["run", str(root / "batch"), "--out", str(out), "-n", "6", "--config", str(cfg)]) == 0
    assert main(["batch", str(root), "--out", str(out), "-n", "6", "--config", str(cfg)]) == 0
    assert (out / "batch" / "run" / "latest" / "metrics.json").is_file()
    assert (out / "batch" / "batch" / "latest" / "summary.csv").is_file()
    assert len([p for p in (out / "batch" / "run").iterdir() if not p.is_symlink()]) == 2


def test_utf8_bom_keeps_the_first_gps_row(tiny_dir, tmp_path):
    """Before: the BOM made the first row look like a header, and it was dropped silently."""
    from xpress_slam.datasets import open_sequence

    seq = tmp_path / "seq"
    shutil.copytree(tiny_dir, seq)
    n = len(open_sequence(seq).gps)
    gt = seq / "gt_pose.csv"
    gt.write_bytes(b"\xef\xbb\xbf" + gt.read_bytes())
    assert len(open_sequence(seq).gps) == n
    lay = write_folder(tmp_path / "plain")
    gps = lay.path / "gps.csv"
    gps.write_bytes(b"\xef\xbb\xbf" + gps.read_bytes())
    assert len(open_sequence(lay.path).gps) == len(lay.gps_stamps_ns)
