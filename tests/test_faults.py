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
    return {p for p in out.glob("*/*/*") if p.is_dir() and not p.is_symlink() and p.name != "latest"}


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


def _same_stamp_other_image(env: Env) -> list[str]:
    frames = _frames(env.seq)
    shutil.copyfile(frames[4], frames[3].with_name("0" + frames[3].name))  # int() reads both as one stamp
    return ["info", str(env.seq)]


def _same_stamp_same_image(env: Env) -> list[str]:
    frames = _frames(env.seq)
    shutil.copyfile(frames[3], frames[3].with_name("0" + frames[3].name))
    return ["info", str(env.seq)]


def _underscore_in_a_moana_name(env: Env) -> list[str]:
    p = _frames(env.seq)[3]
    p.rename(p.with_name(p.stem[:4] + "_" + p.stem[4:] + ".png"))
    return ["info", str(env.seq)]


def _other_digits_in_a_folder_name(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain")
    p = sorted((lay.path / "images").iterdir())[1]
    p.rename(p.with_name("".join(chr(0x0660 + int(c)) for c in p.stem) + ".png"))  # Arabic-Indic digits
    return ["info", str(lay.path)]


def _underscore_in_a_gps_stamp(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain")
    gps = lay.path / "gps.csv"
    rows = gps.read_text().splitlines()
    rows[2] = rows[2][:4] + "_" + rows[2][4:]
    gps.write_text("\n".join(rows) + "\n")
    return ["info", str(lay.path)]


def _name_climbing_out(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain", extra_yaml="name: ../../../escaped\n")
    return ["odometry", str(lay.path), "--out", str(env.out)]


def _name_absolute(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain", extra_yaml=f"name: {env.tmp / 'abs'}\n")
    return ["odometry", str(lay.path), "--out", str(env.out)]


def _name_a_number(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain", extra_yaml="name: 42\n")
    return ["odometry", str(lay.path), "--out", str(env.out)]


def _latest_a_real_folder(env: Env) -> list[str]:
    latest = env.out / env.seq.name / "run" / "latest"
    latest.mkdir(parents=True)
    (latest / "mine.txt").write_text("the user's own file")
    return ["run", str(env.seq), "--out", str(env.out), "--config", str(env.config(FAST))]


def _origin_not_a_number(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain", extra_yaml="geodetic_origin: [north, 129.1]\n")
    return ["info", str(lay.path)]


def _origin_swapped(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain", extra_yaml="geodetic_origin: [129.1, 34.99]\n")
    return ["info", str(lay.path)]


def _moana_origin_swapped(env: Env) -> list[str]:
    meta = env.seq / "radar_meta.yaml"
    data = yaml.safe_load(meta.read_text())
    data["geodetic_origin"] = data["geodetic_origin"][::-1]
    meta.write_text(yaml.safe_dump(data))
    return ["info", str(env.seq)]


def _resolution_overflowing(env: Env) -> list[str]:
    lay = write_folder(env.tmp / "plain", resolution_m=1e308)
    return ["odometry", str(lay.path), "--out", str(env.out)]


def _config_in_utf16(env: Env) -> list[str]:
    cfg = env.tmp / "config.yaml"
    cfg.write_bytes(yaml.safe_dump({"dataset": {"max_frames": 3}}).encode("utf-16"))
    return ["info", str(env.seq), "--config", str(cfg)]


def _radar_meta_in_utf16(env: Env) -> list[str]:
    meta = env.seq / "radar_meta.yaml"
    meta.write_bytes(meta.read_text().encode("utf-16"))
    return ["info", str(env.seq)]


def _config_in_latin1(env: Env) -> list[str]:
    cfg = env.tmp / "config.yaml"
    cfg.write_bytes("# r\xe9glages\ndataset:\n  max_frames: 3\n".encode("latin-1"))
    return ["info", str(env.seq), "--config", str(cfg)]


def _bad_value_at_line_100(env: Env) -> list[str]:
    gt = env.seq / "gt_pose.csv"
    rows = gt.read_text().splitlines()
    f = rows[99].split(",")
    f[1] = "north"
    rows[99] = ",".join(f)
    gt.write_text("\n".join(rows) + "\n")
    return ["info", str(env.seq)]


def _gps_in_utf16(env: Env) -> list[str]:
    gt = env.seq / "gt_pose.csv"
    gt.write_bytes(gt.read_text().encode("utf-16"))
    return ["info", str(env.seq)]


def _gps_with_semicolons(env: Env) -> list[str]:
    gt = env.seq / "gt_pose.csv"
    gt.write_text(gt.read_text().replace(",", ";"))
    return ["info", str(env.seq)]


def _gps_with_decimal_commas(env: Env) -> list[str]:
    gt = env.seq / "gt_pose.csv"
    gt.write_text(gt.read_text().replace(",", ";").replace(".", ","))
    return ["info", str(env.seq)]


def _gap_without_data_stamp(env: Env) -> list[str]:
    (env.seq / "data_stamp.csv").unlink()
    for p in _frames(env.seq)[4:8]:
        p.unlink()
    return ["run", str(env.seq), "--out", str(env.out), "--config", str(env.config(FAST))]


def _colour_images(env: Env) -> list[str]:
    import cv2
    import numpy as np

    for p in _frames(env.seq):
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(p), np.dstack([g, g // 2, np.zeros_like(g)]))
    return ["info", str(env.seq), "--check"]


def _duplicate_config_key(env: Env) -> list[str]:
    cfg = env.tmp / "config.yaml"
    cfg.write_text("dataset:\n  max_frames: 3\n  max_frames: 30\n")
    return ["info", str(env.seq), "--config", str(cfg)]


def _hidden_resource_forks(env: Env) -> list[str]:
    for p in _frames(env.seq)[:3]:
        p.with_name("._" + p.name).write_bytes(b"\x00\x05\x16\x07 Mac OS X resource fork")
    return ["info", str(env.seq), "--check"]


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
    # issue 28 item 4: a repeated stamp named, the names read strictly
    "two images, one stamp, different images": Case(_same_stamp_other_image, 1,
                                                     "have the same file name stamp"),
    "two images, one stamp, the same image": Case(_same_stamp_same_image, 0, "and the same image;"),
    "'_' in a MOANA file name": Case(_underscore_in_a_moana_name, 1, "timestamps (digits only)"),
    "other scripts' digits in a file name": Case(_other_digits_in_a_folder_name, 1,
                                                 "image file names must be timestamps"),
    # item 8: a dataset's own text never chooses a path outside --out (and item 11: a name that is not text)
    "radar.yaml name: ../../../x": Case(_name_climbing_out, 1, "radar.yaml: name must be a plain folder name"),
    "radar.yaml name: an absolute path": Case(_name_absolute, 1, "radar.yaml: name must be a plain folder name"),
    "radar.yaml name: 42": Case(_name_a_number, 1, "radar.yaml: name must be text"),
    # item 9: checked before any computation, not after it
    "a real folder named latest": Case(_latest_a_real_folder, 1, "latest: a real folder, not the link"),
    # item 11: one line, not a traceback
    "radar.yaml geodetic_origin [north, 129.1]": Case(_origin_not_a_number, 1,
                                                      "radar.yaml: geodetic_origin must be [lat, lon] in degrees"),
    "radar.yaml geodetic_origin swapped": Case(_origin_swapped, 1, "radar.yaml: geodetic_origin [129.1, 34.99] is out "
                                                                   "of range"),
    "radar_meta.yaml geodetic_origin swapped": Case(_moana_origin_swapped, 1, "radar_meta.yaml: geodetic_origin"),
    "radar.yaml resolution_m: 1e308": Case(_resolution_overflowing, 1, "resolution_m 1e+308 is beyond any marine"),
    "a config in UTF-16": Case(_config_in_utf16, 0, "│ frames │ 3 │"),
    "radar_meta.yaml in UTF-16": Case(_radar_meta_in_utf16, 0, "geodetic origin │ 34.99, 129.10"),
    "a config in Latin-1": Case(_config_in_latin1, 1, "config.yaml:1: not UTF-8 text (byte 0xe9"),
    # item 12: file names and user text printed as they are (rich made ':100:' an emoji)
    "an error at line 100": Case(_bad_value_at_line_100, 1, "gt_pose.csv:100: lat"),
    # item 13: what a file holds is read or said
    "gt_pose.csv in UTF-16": Case(_gps_in_utf16, 0, "GPS fixes │ 198"),
    "gt_pose.csv with ';'": Case(_gps_with_semicolons, 1, "gt_pose.csv:2: expected 4 or 13 fields, found 1 (the "
                                                          "fields look separated by ';'"),
    "gt_pose.csv with decimal commas": Case(_gps_with_decimal_commas, 1, "not a decimal comma"),
    "a 12.5 s frame gap without data_stamp.csv": Case(_gap_without_data_stamp, 0, "1 gaps in the frame stamps"),
    "colour images": Case(_colour_images, 0, "colour radar images"),
    "a config key given twice": Case(_duplicate_config_key, 1, "config.yaml:3: 'dataset.max_frames' is given twice "
                                                               "(lines 2 and 3)"),
    "hidden ._ files beside the frames": Case(_hidden_resource_forks, 0, "unreadable frames │ 0"),
    "'_' in a GPS stamp": Case(_underscore_in_a_gps_stamp, 1, "gps.csv:3: stamp_ns is not a number"),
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
    assert not [p for p in tmp_path.rglob("*") if "escaped" in p.name or p.name == "abs"], "written outside --out"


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
    _stop_at_frame(monkeypatch, 4)
    out = tmp_path / "out"
    assert main(["odometry", str(tiny_dir), "--out", str(out)]) == 130
    (run,) = [p for p in (out / tiny_dir.name / "odometry").iterdir() if not p.is_symlink()]
    assert json.loads((run / "metrics.json").read_text())["interrupted"] is True
    assert len((run / "odometry.tum").read_text().splitlines()) == 5


@pytest.mark.slow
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
    assert (out / "root" / "batch" / "latest" / "summary.csv").is_file()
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


# ---------------------------------------------------------------------------------------------- issue 28
# Each test below failed on the code before its fix (issue 28's item number in the docstring).

def _bad_gps(gt: Path, far_line: int = 13, zero_lines: tuple[int, ...] = (15, 16, 17)) -> None:
    """One fix ~5 km north (0.045 deg of latitude) and three 0, 0 no-fix rows, by line number (1-based; fixes at
    1 Hz from line 1, frames every 2.5 s: the frame at 12.5 s lies between the fixes of lines 13 and 14, the one at
    15 s on that of line 16)."""
    rows = gt.read_text().splitlines()
    f = rows[far_line - 1].split(",")
    f[1] = repr(float(f[1]) + 0.045)
    rows[far_line - 1] = ",".join(f)
    for k in zero_lines:
        f = rows[k - 1].split(",")
        f[1] = f[2] = "0"
        rows[k - 1] = ",".join(f)
    gt.write_text("\n".join(rows) + "\n")


def _read_tum_xy(path: Path):
    import numpy as np

    return np.loadtxt(path)[:, 1:3]


def test_gps_check_rejects_no_fix_rows_jumps_and_repeated_stamps():
    """Item 1 (unit): the check where GPS becomes the reference names each rejected fix by file and line."""
    import numpy as np

    from xpress_slam.evaluation.gps_check import MAX_SHIP_SPEED_M_S, check_fixes
    from xpress_slam.types import GpsTrack

    n = 60
    t = np.arange(n, dtype=np.int64) * 1_000_000_000
    lat = 35.0 + np.arange(n) * 5.0 / 111_000.0  # 5 m/s north
    lon = np.full(n, 129.0)
    lat[20] += 0.045  # ~5 km off
    lat[40:43] = lon[40:43] = 0.0  # no fix
    t[50] = t[49]  # a repeated stamp
    gps = GpsTrack(t, lat, lon, source="gt_pose.csv", lines=np.arange(n) + 1)
    checked = check_fixes(gps)
    assert sorted(r.line for r in checked.rejected) == [21, 41, 42, 43, 51]
    assert len(checked.stamps_ns) == n - 5
    jump = next(r for r in checked.rejected if r.line == 21)
    assert jump.where == "gt_pose.csv:21" and f"{MAX_SHIP_SPEED_M_S:g} m/s" in jump.reason
    assert "no fix" in next(r for r in checked.rejected if r.line == 41).reason
    assert "repeats the stamp" in next(r for r in checked.rejected if r.line == 51).reason
    # a fast but plausible ship (25 m/s) and metre-level noise keep every fix
    fast = GpsTrack(np.arange(n, dtype=np.int64) * 1_000_000_000,
                    35.0 + np.arange(n) * 25.0 / 111_000.0 + np.random.default_rng(0).normal(0, 3e-5, n),
                    np.full(n, 129.0))
    assert check_fixes(fast).rejected == []


def test_gps_outliers_do_not_judge(tiny_dir, earlier_out, tmp_path):
    """Item 1: one fix 5 km off and three 0, 0 rows gave an ATE of kilometres and shifted the *_enu files and
    tracks; now the ATE stays within 1.2x the clean run's, the files where the clean run put them, and the
    rejected fixes are named in the log, metrics.json and report.html."""
    import numpy as np

    seq = tmp_path / tiny_dir.name
    shutil.copytree(tiny_dir, seq)
    _bad_gps(seq / "gt_pose.csv")
    out = tmp_path / "out"
    assert main(["odometry", str(seq), "--out", str(out)]) == 0
    clean = earlier_out / tiny_dir.name / "odometry" / "latest"
    run = out / seq.name / "odometry" / "latest"
    m_clean = json.loads((clean / "metrics.json").read_text())["evaluation"]["gps"]
    m = json.loads((run / "metrics.json").read_text())["evaluation"]["gps"]
    assert m["ate_rmse_m"] <= 1.2 * m_clean["ate_rmse_m"]
    assert sorted(r["line"] for r in m["gps_fixes_rejected"]) == [13, 15, 16, 17]
    assert all(r["file"].endswith("gt_pose.csv") and r["reason"] for r in m["gps_fixes_rejected"])
    for name in ("odometry_enu.tum", "gps_reference_enu.tum"):
        assert np.abs(_read_tum_xy(run / name) - _read_tum_xy(clean / name)).max() < 5.0, name  # interpolated over the rejected fixes
    track = lambda p: np.array(json.loads(p.read_text())["features"][0]["geometry"]["coordinates"])  # noqa: E731
    assert np.abs(track(run / "tracks.geojson") - track(clean / "tracks.geojson")).max() < 5e-5  # ~5 m
    report = (run / "report.html").read_text()
    assert "gt_pose.csv:13" in report and "gt_pose.csv:15" in report


def test_gps_outliers_named_in_the_log(tiny_dir, tmp_path, caplog):
    """Item 1: the log names every rejected fix with its file and line."""
    from xpress_slam.datasets import open_sequence
    from xpress_slam.evaluation.trajectory import evaluate_trajectory

    seq = tmp_path / "seq"
    shutil.copytree(tiny_dir, seq)
    _bad_gps(seq / "gt_pose.csv")
    s = open_sequence(seq)
    truth = s.ground_truth.interpolate(s.stamps_ns)
    with caplog.at_level("WARNING"):
        m = evaluate_trajectory(truth, s.gps, s.geodetic_origin)
    assert m.ate_rmse_m < 10.0
    assert "4 of" in caplog.text and "gt_pose.csv:13:" in caplog.text and "gt_pose.csv:17:" in caplog.text


def test_partial_gps_is_said(tiny_dir, tmp_path):
    """Item 2: GPS over only part of the run: the report says over how many frames the ATE is."""
    seq = tmp_path / tiny_dir.name
    shutil.copytree(tiny_dir, seq)
    gt = seq / "gt_pose.csv"
    gt.write_text("".join(r + "\n" for r in gt.read_text().splitlines()[:16]))  # 15 s of 30
    out = tmp_path / "out"
    assert main(["run", str(seq), "--out", str(out), "--config", str(_fast_config(tmp_path))]) == 0
    run = out / seq.name / "run" / "latest"
    metrics = json.loads((run / "metrics.json").read_text())
    n_used = metrics["optimized"]["n_frames_used"]
    assert n_used < TINY_FRAMES
    assert any(f"covers {n_used} of {TINY_FRAMES} frames" in note for note in metrics["notes"])
    report = " ".join((run / "report.html").read_text().split())
    assert f"The ATE is over the {n_used} of {TINY_FRAMES} frames with GPS" in report


def _fast_config(tmp: Path) -> Path:
    path = tmp / "fast.yaml"
    path.write_text(yaml.safe_dump(FAST))
    return path


def test_batch_names_the_folder_it_skips(tiny_dir, tmp_path, capfd):
    """Item 3: a sub-folder that is not a sequence was left out of the batch without a word."""
    root = tmp_path / "root"
    root.mkdir()
    shutil.copytree(tiny_dir, root / "a")
    (root / "notes").mkdir()
    (root / "notes" / "readme.txt").write_text("not radar")
    out = tmp_path / "out"
    assert main(["batch", str(root), "--out", str(out), "-n", "4", "--workers", "1",
                 "--config", str(_fast_config(tmp_path))]) == 0
    assert "notes:skipped,notasequencefolder" in "".join(capfd.readouterr().err.split())
    assert not (out / "batch").exists()  # item 18: the summary under <out>/<root>/batch/, not <out>/batch/batch/
    summary = json.loads((out / "root" / "batch" / "latest" / "summary.json").read_text())
    rows = summary["rows"] if isinstance(summary, dict) else summary
    assert [(r["sequence"], r["status"]) for r in rows] == [("a", "ok"), ("notes", "skipped")]
    assert "1 folder skipped, not a sequence" in (out / "root" / "batch" / "latest" / "report.html").read_text()


def _stop_at_frame(monkeypatch, frame: int) -> None:
    """Ctrl-C (the stop flag of ``graceful_interrupt``, as the CLI's monitor makes it) after ``frame``."""
    import signal
    from contextlib import contextmanager

    import xpress_slam.cli.app as cli_app
    from xpress_slam.cli.app import StopFlag

    class StopAt(StopFlag):
        def __call__(self, i=None):
            if i == frame:
                self.signum = signal.SIGINT
            return self.signum is not None

    @contextmanager
    def stop_at(flag=None):
        yield StopAt()

    monkeypatch.setattr(cli_app, "graceful_interrupt", stop_at)


@pytest.mark.parametrize("command", ["run", "odometry"])
def test_interrupted_run_leaves_latest_and_says_so(command, tiny_dir, tmp_path, monkeypatch):
    """Item 5: an interrupted run moved 'latest' to its partial folder, and its report.html did not say it was
    interrupted. Now 'latest' stays on the last complete run and the report's first words say it."""
    out = tmp_path / "out"
    args = [command, str(tiny_dir), "--out", str(out), "--config", str(_fast_config(tmp_path))]
    assert main(args) == 0
    kind = out / tiny_dir.name / command
    complete = (kind / "latest").resolve()
    _stop_at_frame(monkeypatch, 4)
    assert main(args) == 130
    assert (kind / "latest").resolve() == complete
    (partial,) = [p for p in kind.iterdir() if not p.is_symlink() and p != complete]
    verdict = " ".join((partial / "report.html").read_text().split())
    assert 'class="verdict">Interrupted after 5 frames: this run is not complete.' in verdict


def _signal_at_frame(monkeypatch, signum: int, frame: int) -> None:
    """Send ``signum`` to this process while frame ``frame`` is read (a real signal, as a user or scheduler)."""
    import signal as _signal  # noqa: F401

    from xpress_slam.datasets.base import ImageFolderSequence

    real = ImageFolderSequence.__getitem__

    def read(self, index):
        if index == frame:
            os.kill(os.getpid(), signum)
        return real(self, index)

    monkeypatch.setattr(ImageFolderSequence, "__getitem__", read)


def test_second_ctrl_c_while_writing_keeps_the_run_folder(tiny_dir, tmp_path, monkeypatch, capfd):
    """Item 6: a second Ctrl-C after the frame loop (while the run folder was written) deleted the run folder."""
    import signal

    import xpress_slam.io.slam_results as slam_results

    _signal_at_frame(monkeypatch, signal.SIGINT, 5)
    real = slam_results.write_loops_csv

    def ctrl_c_again(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)
        return real(*args, **kwargs)

    monkeypatch.setattr(slam_results, "write_loops_csv", ctrl_c_again)
    out = tmp_path / "out"
    assert main(["run", str(tiny_dir), "--out", str(out), "--config", str(_fast_config(tmp_path))]) == 130
    (run,) = [p for p in (out / tiny_dir.name / "run").iterdir() if not p.is_symlink()]
    assert json.loads((run / "metrics.json").read_text())["interrupted"] is True
    assert (run / "checkpoint.pkl").is_file() and (run / "loops.csv").is_file() and not (run / ".partial").exists()
    assert "writing the results; stopping once they are written" in " ".join(capfd.readouterr().err.split())


@pytest.mark.parametrize("signum, code", [("SIGTERM", 143), ("SIGHUP", 129)])
def test_sigterm_and_sighup_stop_like_ctrl_c_and_resume(signum, code, tiny_dir, tmp_path, monkeypatch, capfd):
    """Item 7: SIGTERM and SIGHUP printed nothing, wrote no checkpoint and left an empty folder with .partial.
    Now: a checkpoint, exit 128 + the signal, the resume command printed; --resume equals the uninterrupted run."""
    import signal

    import numpy as np

    cfg = str(_fast_config(tmp_path))
    assert main(["run", str(tiny_dir), "--out", str(tmp_path / "full"), "--config", cfg]) == 0
    full = (tmp_path / "full" / tiny_dir.name / "run" / "latest").resolve()
    _signal_at_frame(monkeypatch, getattr(signal, signum), 5)
    out = tmp_path / "out"
    assert main(["run", str(tiny_dir), "--out", str(out), "--config", cfg]) == code
    err = " ".join(capfd.readouterr().err.split())
    (run,) = [p for p in (out / tiny_dir.name / "run").iterdir() if not p.is_symlink()]
    assert f"{signum}: stopping after this frame" in err and f"continue with: xpress-slam run --resume {run}" in err
    assert (run / "checkpoint.pkl").is_file()
    monkeypatch.undo()
    assert main(["run", "--resume", str(run)]) == 0
    for name in ("odometry.tum", "optimized.tum"):
        a, b = np.loadtxt(full / name), np.loadtxt(run / name)
        assert a.shape == b.shape == (TINY_FRAMES, 8)
        np.testing.assert_allclose(a[:, 1:], b[:, 1:], atol=1e-6)


@pytest.mark.parametrize("name", ["../x", "a/b", "..", ".hidden", "/var/x"])
def test_run_folder_names_stay_inside_out(name, tmp_path):
    """Item 8: whatever a reader names a sequence, the run folder is made under --out or not at all."""
    from xpress_slam.io.run_folder import OutputError, RunFolder

    with pytest.raises(OutputError, match="plain folder name"):
        RunFolder.create(tmp_path / "out", name, "run")
    assert [p.name for p in tmp_path.iterdir()] in ([], ["out"])


class _Crafted:
    """Pickles as a call of os.system: what a crafted checkpoint would run on loading."""

    def __init__(self, command: str):
        self.command = command

    def __reduce__(self):
        return os.system, (self.command,)


def test_crafted_checkpoint_is_refused_before_it_runs(tiny_dir, tmp_path, monkeypatch, capfd):
    """Item 10: a checkpoint is a pickle; a crafted one ran its code before the version check, and the message
    hid it. Now one line names the file and the refused global, and nothing of the pickle runs."""
    import pickle

    out = tmp_path / "out"
    _stop_at_frame(monkeypatch, 4)
    assert main(["run", str(tiny_dir), "--out", str(out), "--config", str(_fast_config(tmp_path))]) == 130
    monkeypatch.undo()
    (run,) = [p for p in (out / tiny_dir.name / "run").iterdir() if not p.is_symlink()]
    marker = tmp_path / "ran"
    (run / "checkpoint.pkl").write_bytes(pickle.dumps({"version": 2, "state": _Crafted(f"touch {marker}")}))
    capfd.readouterr()
    assert main(["run", "--resume", str(run)]) == 1
    err = " ".join(capfd.readouterr().err.split())
    assert f"{run / 'checkpoint.pkl'}: refused to load: the pickle names {os.system.__module__}.system" in err
    assert not marker.exists() and "Traceback" not in err


@pytest.mark.parametrize("payload", [
    b"cos\nsystem\n(S'true'\ntR.",  # protocol 0 GLOBAL
    b"\x80\x04\x8c\x02os\x94\x8c\x06system\x94\x93\x94.",  # protocol 4 STACK_GLOBAL, memoized names
    b"\x80\x04\x8c\x02os\x94\x8c\x06system\x94\x8c\x05numpy\x8c\x05dtype0\x93.",  # names hidden under a POP
    b"\x80\x04\x8c\x08builtins\x8c\x04eval\x93.",
    b"\x80\x04\x8c\x0bxpress_slam\x8c\x0fio.run_folder.x\x93.",  # a dotted attribute path
])
def test_checkpoint_loader_admits_only_its_allow_list(payload):
    """Item 10 (unit): the opcode scan refuses every global outside the allow-list, however it is spelt, and
    the loader refuses it before running anything."""
    from xpress_slam.checkpoint import dumps_state, loads_state, refused_global

    assert refused_global(payload) is not None
    with pytest.raises(ValueError, match="refused"):
        loads_state(payload)
    assert refused_global(dumps_state({"a": [1, 2.0, {3}], "b": __import__("numpy").arange(3)})) is None


def test_an_error_with_a_newline_stays_one_line(tmp_path, capfd):
    """Item 12: user text with a newline printed a second line that looked like the tool's own WARNING."""
    assert main(["info", str(tmp_path / "seq\nWARNING  all frames are fine")]) == 1
    err = capfd.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error:") and "seq\\nWARNING" in err


def test_disk_full_without_a_file_name_names_the_run_folder(tiny_dir, tmp_path, monkeypatch, capfd):
    """Item 13: an OS error without a file name (a library's write) said 'no space left on device' without a path."""
    import xpress_slam.io.slam_results as slam_results

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(slam_results, "write_loops_csv", full)
    out = tmp_path / "out"
    assert main(["run", str(tiny_dir), "--out", str(out), "--config", str(_fast_config(tmp_path))]) == 1
    err = " ".join(capfd.readouterr().err.split())
    assert f"{out / tiny_dir.name / 'run'}/" in err and ": no space left on device" in err


def test_progress_bar_counts_the_loops(small_sequence_dir, tmp_path, capfd):
    """Item 15: the progress bar's loop counter stayed at 0 while loops were accepted (and was cut at 80 columns)."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({"backend": {"candidates": {"recent_window_frames": 30}, "verification_workers": 0}}))
    out = tmp_path / "out"
    assert main(["run", str(small_sequence_dir), "--out", str(out), "--config", str(cfg)]) == 0
    n = json.loads((out / small_sequence_dir.name / "run" / "latest" / "metrics.json").read_text())["n_loops_accepted"]
    assert n > 0
    bar = [line for line in capfd.readouterr().err.splitlines() if "80/80" in line][-1]
    assert f"{n} loops" in bar, bar


@pytest.mark.parametrize("width", [80, 120])
def test_batch_table_stays_readable(width):
    """Item 16: at 80 and 120 columns the batch table cut names to 'sma...' and cut values; loop recall is a
    percentage there as everywhere."""
    from rich.console import Console

    from xpress_slam.cli.slam import summary_table

    rows = [{"sequence": name, "status": "ok", "frames": 1600, "loops_accepted": 12, "wrong_loops": 1,
             "loop_recall_pct": 87.5, "ate_odometry_m": 123.45, "ate_loop_closed_m": 12.34, "ate_reduction_pct": 90.0}
            for name in ("small_loop_day2", "island_expedition")]
    rows.append({"sequence": "broken_one", "status": "failed", "error": "no usable frame"})
    console = Console(width=width, record=True, color_system=None)
    console.print(summary_table("batch: data", rows))
    text = console.export_text()
    assert max(len(line) for line in text.splitlines()) <= width
    for value in ("small_loop_day2", "island_expedition", "broken_one", "1600", "123.45", "12.34", "87.5", "90.0",
                  "failed"):
        assert value in text, (value, text)


def test_localize_and_run_print_their_folder_whole(tmp_path, capfd):
    """Item 16: 'localize' (and the run tables) split their output path mid-token in a table caption."""
    from types import SimpleNamespace

    from xpress_slam.cli.app import console, say

    run_dir = tmp_path / ("a_rather_long_sequence_name_" * 3) / "localize" / "2026-12-24_03-00-00"
    say(console, "results in", run_dir, style="bold")
    out = capfd.readouterr().out
    assert str(run_dir) in out.replace("\n", "") and str(run_dir) in out
    import xpress_slam.cli.multisession as multisession_cli

    ms = SimpleNamespace(sessions=[1], session_rows=lambda: [], accepted=[], candidates=[], n_wrong=None)
    assert "results in" not in (multisession_cli.multisession_table(ms).caption or "")


def test_report_wording():
    """Item 18: 'drifted n/a % of the distance', 'after 1 keyframes', '1 revisit stretch(es)', files listed
    without a description."""
    from types import SimpleNamespace

    from xpress_slam.io.report import _describe, odometry_verdict
    from xpress_slam.io.tables import counted

    short = SimpleNamespace(drift_pct=float("nan"), path_length_m=150.0, ate_rmse_m=1.5, alignment="umeyama",
                            n_frames_used=12, segments=[SimpleNamespace(length_m=200.0)])
    text = odometry_verdict(short, 12)
    assert "n/a" not in text and "drift is not known" in text and "shortest drift segment (200 m)" in text
    assert counted(1, "keyframe") == "1 keyframe" and counted(3, "keyframe") == "3 keyframes"
    assert counted(1, "revisit stretch", "revisit stretches") == "1 revisit stretch"
    for name in ("summary.md", "summary.csv", "results.csv", "results.json", "sweep.csv", "runs.md", "settings.csv",
                 "localized.tum", "localized_enu.kitti", "errors.csv", "candidates.csv", "localization_error.png",
                 "grid.yaml", "sweep.png", "queries_xpress.csv"):
        assert _describe(name), name


def test_info_says_each_fact_once(tiny_dir, capfd):
    """Item 18: 'info' repeated 'format', and gave the GPS fixes and gaps twice in two styles."""
    assert main(["info", str(tiny_dir)]) == 0
    rows = [" ".join(line.strip("│ ").split()) for line in capfd.readouterr().out.splitlines() if "│" in line]
    names = [r.split(" │ ")[0] for r in rows if " │ " in r]
    assert names.count("format") == 1, names
    assert not [n for n in names if n.startswith("gps ")], names  # only the 'GPS ...' rows
    assert any(r.startswith("GPS fixes │ 198 (1.00 Hz), 28 during the frames") for r in rows), rows


def test_gitignore_keeps_simulated_data_out():
    """Item 18: the README simulates into data/, which .gitignore did not list (results/ it did)."""
    ignored = (Path(__file__).resolve().parents[1] / ".gitignore").read_text().split()
    assert "data/" in ignored and "results/" in ignored


def test_help_text_wraps_at_the_terminal_not_the_docstring(monkeypatch, capsys):
    """Item 18: help text kept the docstring's hard line breaks, so a 100-column terminal showed short lines
    ('metrics.json,' alone on one) between its own wraps."""
    monkeypatch.setenv("COLUMNS", "100")
    assert main(["odometry", "--help"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert not [line for line in lines if line.strip() in ("metrics.json,", "'latest'", "interrupted).")], lines
    assert any("metrics.json, the effective config" in line for line in lines)
    assert any(line.strip() == "xpress-slam odometry data/single_island --out results" or
               "Example: xpress-slam odometry data/single_island --out results" in line for line in lines)
