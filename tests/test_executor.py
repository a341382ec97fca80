"""Batches and sweeps on the Dask executor: the same summaries whatever the parallelism, one row per
(setting, sequence), failures reported with their sequence and setting, an existing cluster by address,
grid files checked before anything runs."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import pytest
import yaml

from xpress_slam.cli.app import main
from xpress_slam.runs.tasks import TIMING_COLUMNS
from xpress_slam.executor import Executor, Task
from xpress_slam.sweep import load_grid

SLAM = {"backend": {"keyframes": {"every_frames": 2}, "candidates": {"recent_window_frames": 30},
                    "verification": {"max_loop_distance_m": 35.0}}}
"""configs/slam_small.yaml: loops on the small_loop scenario's revisits (from frame ~55)."""

GRID = {"grid": {"backend.pose_graph.robust_kernel": ["cauchy", "huber"],
                 "backend.keyframes.every_frames": [2, 3]}}


@pytest.fixture(scope="module")
def three_sequences(small_sequence_dir, tmp_path_factory) -> Path:
    """A folder of three sequences: the shared small_loop fixture and two more seeds of it (20 frames)."""
    from xpress_slam.simulation import simulate_to_folder

    root = tmp_path_factory.mktemp("three")
    shutil.copytree(small_sequence_dir, root / "a_seed0")
    for seed in (1, 2):
        simulate_to_folder("small_loop", root / f"seq_seed{seed}", seed=seed, n_frames=20)
    return root


@pytest.fixture(scope="module")
def cluster():
    """One real two-worker LocalCluster for the tests that submit by address (worker start-up is paid once)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      resources={"MEMORY": 8 * 1024**3}) as c:
        yield c


@pytest.fixture()
def slam_config(tmp_path) -> Path:
    path = tmp_path / "slam.yaml"
    path.write_text(yaml.safe_dump(SLAM))
    return path


def _rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.open()))


def _summary(out: Path, kind: str = "batch", stem: str = "summary") -> list[dict[str, str]]:
    return _rows(out / kind / kind / "latest" / f"{stem}.csv")


def _results(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


@pytest.mark.slow
def test_batch_summary_is_the_same_in_process_and_on_two_workers(three_sequences, slam_config, tmp_path):
    runs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        code = main(["batch", str(three_sequences), "--config", str(slam_config), "--out", str(out), "-n", "64",
                     "--workers", workers])
        assert code == 0
        runs[workers] = _summary(out)
        for r in runs[workers]:  # every task wrote its own run folder, under this --out
            assert Path(r["run_dir"]).parent.parent.parent == out.resolve()  # <out>/<sequence>/run/<time>
            assert (Path(r["run_dir"]) / "metrics.json").is_file()
    serial, parallel = runs["1"], runs["2"]
    assert [r["sequence"] for r in serial] == ["a_seed0", "seq_seed1", "seq_seed2"]
    assert int(serial[0]["loops_accepted"]) > 0  # the comparison includes the loop closure
    assert {"status", "skipped", "degenerate"} <= set(serial[0])
    assert _results(parallel) == _results(serial)


@pytest.mark.slow
def test_sweep_runs_every_setting_on_every_sequence(small_sequence_dir, slam_config, cluster, tmp_path):
    root = tmp_path / "root"
    for name in ("north", "south"):
        shutil.copytree(small_sequence_dir, root / name)
    grid = tmp_path / "grid.yaml"
    grid.write_text(yaml.safe_dump(GRID, sort_keys=False))
    out = tmp_path / "out"
    code = main(["sweep", str(grid), str(root), "--config", str(slam_config), "--out", str(out), "-n", "12",
                 "--scheduler", cluster.scheduler_address])
    assert code == 0
    rows = _summary(out, "sweep", "runs")
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
    got = {(r["backend.pose_graph.robust_kernel"], r["backend.keyframes.every_frames"], r["sequence"]) for r in rows}
    assert got == {(k, e, s) for k in ("cauchy", "huber") for e in ("2", "3") for s in ("north", "south")}
    for r in rows:  # each run used its own setting
        effective = yaml.safe_load((Path(r["run_dir"]) / "config.yaml").read_text())
        assert effective["backend"]["pose_graph"]["robust_kernel"] == r["backend.pose_graph.robust_kernel"]
        assert effective["backend"]["keyframes"]["every_frames"] == int(r["backend.keyframes.every_frames"])
        assert effective["dataset"]["max_frames"] == 12
    per_setting = _summary(out, "sweep", "settings")
    assert [r["setting"] for r in per_setting] == ["robust_kernel=cauchy, every_frames=2",
                                                  "robust_kernel=cauchy, every_frames=3",
                                                  "robust_kernel=huber, every_frames=2",
                                                  "robust_kernel=huber, every_frames=3"]
    first = per_setting[0]
    mine = [float(r["ate_loop_closed_m"]) for r in rows if r["setting"] == first["setting"]]
    assert float(first["mean_ate_loop_closed_m"]) == pytest.approx(sum(mine) / 2, rel=1e-4)
    assert float(first["ate_loop_closed_m[north]"]) == pytest.approx(mine[0], rel=1e-4)
    assert (out / "grid" / "sweep" / "latest" / "sweep.png").stat().st_size > 0
    assert (out / "grid" / "sweep" / "latest" / "settings.md").is_file()


@pytest.mark.slow
def test_a_failing_task_is_reported_with_its_sequence_and_setting(small_sequence_dir, slam_config, cluster,
                                                                  tmp_path, capsys):
    root = tmp_path / "root"
    shutil.copytree(small_sequence_dir, root / "a_good")
    shutil.copytree(small_sequence_dir, root / "b_broken")
    (root / "b_broken" / "gt_pose.csv").write_text("this,is,not\nGPS\n")
    grid = tmp_path / "grid.yaml"
    grid.write_text(yaml.safe_dump({"grid": {"backend.pose_graph.robust_kernel": ["cauchy", "huber"]}}))
    out = tmp_path / "out"
    code = main(["sweep", str(grid), str(root), "--config", str(slam_config), "--out", str(out), "-n", "12",
                 "--scheduler", cluster.scheduler_address])
    assert code == 1
    rows = {(r["sequence"], r["setting"]): r for r in _summary(out, "sweep", "runs")}
    assert len(rows) == 4
    for kernel in ("cauchy", "huber"):
        assert rows[("a_good", f"robust_kernel={kernel}")]["status"] == "ok"
        failed = rows[("b_broken", f"robust_kernel={kernel}")]
        assert failed["status"] == "failed" and "gt_pose.csv" in failed["error"]
    text = capsys.readouterr().out
    assert "sequence b_broken, setting robust_kernel=huber skipped" in text
    assert "Traceback" not in text


class _FakeFuture:
    """A Dask future whose task has run: its result, or the error of a worker that died."""

    def __init__(self, fn, args, died: bool):
        self._value = None if died else fn(*args)
        self._died = died

    def result(self):
        if self._died:
            raise OSError("worker lost")
        return self._value


class _FakeClient:
    """Runs each submitted task at once; the task keyed ``dies-...`` loses its worker."""

    def __init__(self):
        self.submitted: list[str] = []

    def submit(self, fn, *args, key: str, **kwargs):
        self.submitted.append(key)
        return _FakeFuture(fn, args, died=key.startswith("dies-"))

    def nthreads(self):
        return {"w0": 1, "w1": 1}

    def cancel(self, futures, force=False):
        pass


def test_executor_keeps_task_order_whatever_order_the_tasks_finish_in(monkeypatch):
    """The outcomes come in task order though the futures complete in reverse; a raising task and a lost
    worker are 'failed' outcomes in their places."""
    import distributed

    monkeypatch.setattr(distributed, "as_completed", lambda futures: reversed(list(futures)))
    tasks = [Task(f"sqrt{x}", math.sqrt, (x,), {"value": str(x)}) for x in (16.0, -1.0, 9.0)]
    tasks.append(Task("dies", math.sqrt, (1.0,)))
    tasks.append(Task("sqrt4.0", math.sqrt, (4.0,)))
    ex = Executor(scheduler="tcp://nowhere:8786", threads_per_task=0)
    ex._client = client = _FakeClient()
    updates = []
    outcomes = ex.run(tasks, lambda done, running, failed, out: updates.append((done, failed)))
    assert len(client.submitted) == 5
    assert [o.task.key for o in outcomes] == ["sqrt16.0", "sqrt-1.0", "sqrt9.0", "dies", "sqrt4.0"]
    assert [o.status for o in outcomes] == ["ok", "failed", "ok", "failed", "ok"]
    assert [o.value for o in outcomes if o.ok] == [4.0, 3.0, 2.0]
    assert "math domain error" in outcomes[1].error and "ValueError" in outcomes[1].traceback
    assert outcomes[3].error == "OSError: worker lost"
    assert updates[-1] == (5, 2)


@pytest.mark.slow
def test_batch_on_an_existing_cluster_by_its_address(small_sequence_dir, slam_config, cluster, tmp_path,
                                                     monkeypatch):
    root = tmp_path / "root"
    for name in ("one", "two"):
        shutil.copytree(small_sequence_dir, root / name)
    out = tmp_path / "cluster"
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", cluster.scheduler_address)  # as --scheduler
    assert main(["batch", str(root), "--config", str(slam_config), "--out", str(out), "-n", "12"]) == 0
    with cluster.get_client() as client:  # the two tasks ran on that cluster's workers
        ran = set().union(*client.run(_tasks_run).values())
    assert {k.rsplit("-", 1)[0] for k in ran} == {"one", "two"}
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS")
    here = tmp_path / "here"
    assert main(["batch", str(root), "--config", str(slam_config), "--out", str(here), "-n", "12",
                 "--workers", "1"]) == 0
    assert [r["status"] for r in _summary(out)] == ["ok", "ok"]
    assert _results(_summary(out)) == _results(_summary(here))


def _tasks_run(dask_worker) -> list[str]:
    """Keys of the batch tasks this worker has seen (Dask passes the worker)."""
    return sorted({str(t[0]) for t in dask_worker.state.log if str(t[0]).startswith(("one-", "two-"))})


def test_grid_file_with_an_unknown_field_is_one_error_naming_file_and_key(small_sequence_dir, tmp_path, capsys):
    grid = tmp_path / "grid.yaml"
    grid.write_text("grid:\n  backend.pose_graph.robust_kernel: [cauchy]\n  backend.pose_graf.kernel_width: [1]\n")
    code = main(["sweep", str(grid), str(small_sequence_dir.parent), "--out", str(tmp_path / "out")])
    assert code == 1
    err = capsys.readouterr().err
    assert f"{grid}:3" in err and "backend.pose_graf.kernel_width" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # nothing ran


def test_grid_values_are_checked_and_settings_are_the_cross_product(tmp_path):
    from xpress_slam.errors import ConfigError

    bad = tmp_path / "bad.yaml"
    bad.write_text("grid:\n  backend.pose_graph.robust_kernel: [cauchy, tukey]\n")
    with pytest.raises(ConfigError, match=r"bad.yaml:2: backend.pose_graph.robust_kernel='tukey'"):
        load_grid(bad)
    section = tmp_path / "section.yaml"
    section.write_text("grid:\n  backend.pose_graph: [1]\n")
    with pytest.raises(ConfigError, match="section.yaml:2: .backend.pose_graph. is a config section"):
        load_grid(section)
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump({"grid": {"place_recognition.xpress.descriptor_size": [10, 20, 100],
                                             "place_recognition.xpress.cluster_count_tolerance": [1, 10, 100]}},
                                   sort_keys=False))
    settings = load_grid(good).settings()
    assert len(settings) == 9 and len({s.folder for s in settings}) == 9
    assert settings[1].overrides() == {"place_recognition": {"xpress": {"descriptor_size": 10,
                                                                        "cluster_count_tolerance": 10}}}


def test_the_table_iii_example_grid_is_valid():
    grid = load_grid(Path(__file__).parent.parent / "configs" / "sweep_table3_grid.yaml")
    assert grid.parameters == {"place_recognition.xpress.descriptor_size": [10, 20, 100],
                               "place_recognition.xpress.cluster_count_tolerance": [1, 10, 100]}


def _interrupt(_: float) -> float:
    raise KeyboardInterrupt


def test_ctrl_c_in_process_cancels_the_rest_and_keeps_what_finished():
    tasks = [Task("a", math.sqrt, (4.0,)), Task("b", _interrupt, (0.0,)), Task("c", math.sqrt, (9.0,))]
    ex = Executor(workers=1)
    outcomes = ex.run(tasks)
    assert ex.interrupted
    assert [(o.task.key, o.status) for o in outcomes] == [("a", "ok"), ("b", "cancelled"), ("c", "cancelled")]
    assert outcomes[0].value == 2.0
