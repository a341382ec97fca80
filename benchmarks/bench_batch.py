"""Benchmark of ``xpress-slam batch`` on the Dask executor (not a test).

1. Wall time of the same batch (the same sequence folders, the same frames) run serially
   (``--workers 1``: in one process, one sequence after the other, as before the executor) and on
   ``--workers N`` local worker processes, each as the CLI command a user types (process start,
   cluster start and run-folder writing included), one after the other in the same run. Optionally
   also with the threads inside each task left unpinned (``XPRESS_SLAM_TASK_THREADS=0``) to show what
   oversubscription costs.
2. ``--memory``: the peak resident memory of one SLAM task (the full pipeline plus its run folder, as
   run in a worker: loop verification in the task's process) on one sequence, measured in a fresh
   process - the working set a task declares to Dask.
3. The per-task seconds of the parallel run (from each run folder's metrics.json) give an estimate of
   the wall time of a bigger workload (``--estimate-tasks``) on 1, 2 and 16 workers.

    .venv/bin/python benchmarks/bench_batch.py ROOT [--frames 100] [--workers 2] [--config FILE]
        [--repeat 2] [--unpinned] [--estimate-tasks 63 --estimate-frames 3000]
    .venv/bin/python benchmarks/bench_batch.py --memory SEQUENCE_DIR [--frames N]

ROOT is a folder of sequence folders (e.g. four simulated ones:
``xpress-slam simulate single_island data/bench/single_island`` and so on).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import describe_machine as machine  # noqa: E402

CPU_S: list[float] = []
"""CPU seconds (user + system, the command and its worker processes) of every batch run, in order."""

CLI = [sys.executable, "-c", "import sys; from xpress_slam.cli.app import main; sys.exit(main(sys.argv[1:]))"]


def _batch(root: Path, out: Path, frames: int | None, workers: int, config: Path | None,
           env: dict[str, str] | None = None) -> tuple[float, list[dict]]:
    cmd = [*CLI, "batch", str(root), "--out", str(out), "--workers", str(workers)]
    if frames:
        cmd += ["--max-frames", str(frames)]
    if config:
        cmd += ["--config", str(config)]
    t0, c0 = time.perf_counter(), os.times()
    proc = subprocess.run(cmd, env={**os.environ, **(env or {})}, capture_output=True, text=True)
    wall, c1 = time.perf_counter() - t0, os.times()
    CPU_S.append(c1.children_user + c1.children_system - c0.children_user - c0.children_system)
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout[-3000:] + proc.stderr[-3000:])
        raise SystemExit(f"batch --workers {workers} failed with exit code {proc.returncode}")
    rows = list(csv.DictReader((out / Path(root).resolve().name / "batch" / "latest" / "summary.csv").open()))
    return wall, rows


def _task_seconds(rows: list[dict]) -> list[float]:
    """Per task: the pipeline's total plus its evaluation (metrics.json), i.e. the task's compute."""
    out = []
    for r in rows:
        t = json.loads((Path(r["run_dir"]) / "metrics.json").read_text())["timings_s"]
        out.append(t["total"] + t.get("evaluation", 0.0))
    return out


def bench_wall(args: argparse.Namespace) -> None:
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        tmp = Path(tmp)
        load0 = os.getloadavg()[0]
        serials, parallels = [], []
        for k in range(args.repeat):  # alternate, so that a change of the machine's load hits both
            order = ((1, serials), (args.workers, parallels)) if k % 2 == 0 else \
                ((args.workers, parallels), (1, serials))
            for workers, times in order:
                wall, rows = _batch(args.root, tmp / f"w{workers}_{k}", args.frames, workers, args.config)
                times.append(wall)
                if workers == 1:
                    rows1 = rows
                else:
                    rows2 = rows
            cpu = dict(zip((w for w, _ in order), CPU_S[-2:]))
            print(f"round {k + 1}: serial {serials[-1]:.1f} s wall ({cpu[1]:.1f} CPU s), {args.workers} workers "
                  f"{parallels[-1]:.1f} s wall ({cpu[args.workers]:.1f} CPU s), load average "
                  f"{os.getloadavg()[0]:.1f}", flush=True)
        serial, parallel = min(serials), min(parallels)
        load1 = os.getloadavg()[0]
        unpinned = None
        if args.unpinned:
            unpinned, _ = _batch(args.root, tmp / "unpinned", args.frames, args.workers, args.config,
                                 {"XPRESS_SLAM_TASK_THREADS": "0"})
        same = [{k: v for k, v in r.items() if k not in ("fps", "run_dir")} for r in rows1] == \
               [{k: v for k, v in r.items() if k not in ("fps", "run_dir")} for r in rows2]
        per_task = _task_seconds(rows2)
        frames = sum(int(r["frames"]) for r in rows2)
    print(f"{len(rows1)} sequences, {frames} frames in all ({args.frames or 'all'} per sequence)")
    print(f"load average (1 min) before / after: {load0:.1f} / {load1:.1f}")
    print(f"batch --workers 1: {serial:7.1f} s wall (best of {args.repeat})")
    print(f"batch --workers {args.workers}: {parallel:7.1f} s wall (best of {args.repeat}) = {parallel / serial:.2f} x "
          f"the serial run "
          f"(target <= 0.60: {'met' if parallel / serial <= 0.6 else 'not met'})")
    if unpinned is not None:
        print(f"batch --workers {args.workers}, threads unpinned: {unpinned:7.1f} s wall = "
              f"{unpinned / serial:.2f} x the serial run")
    print(f"summary tables identical (but fps / run_dir): {same}")
    print("per-task compute in the parallel run (s): " + ", ".join(f"{t:.1f}" for t in per_task))
    if args.estimate_tasks:
        _estimate(args.estimate_tasks, args.estimate_frames, sum(per_task) / frames, "wall time per task here")


def bench_memory(args: argparse.Namespace) -> None:
    """Peak RSS of one task in a fresh process (verification in-process, as in a Dask worker)."""
    code = (
        "import resource, sys, tempfile\n"
        "from pathlib import Path\n"
        "from xpress_slam.config import load_config\n"
        "from xpress_slam.executor import pin_threads\n"
        "from xpress_slam.runs.tasks import slam_task\n"
        "pin_threads(1)\n"
        "over = {'backend': {'verification_workers': 0}}\n"
        "n = int(sys.argv[2])\n"
        "if n: over['dataset'] = {'max_frames': n}\n"
        "cfg = load_config(sys.argv[3] if sys.argv[3] else None, over)\n"
        "with tempfile.TemporaryDirectory() as out:\n"
        "    row = slam_task(Path(sys.argv[1]), cfg, Path(out))\n"
        "use = resource.getrusage(resource.RUSAGE_SELF)\n"
        "print(row['frames'], use.ru_utime + use.ru_stime, use.ru_maxrss * 1024)\n")
    print(f"machine: {machine()}")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code, str(args.memory), str(args.frames or 0),
                           str(args.config or "")], capture_output=True, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-3000:])
        raise SystemExit("the task failed")
    frames, cpu, peak = proc.stdout.split()[-3:]
    frames, cpu = int(frames), float(cpu)
    print(f"one SLAM task on {args.memory.name}: {frames} frames in {time.perf_counter() - t0:.0f} s wall, "
          f"{cpu:.0f} CPU s ({1e3 * cpu / frames:.0f} ms per frame), peak resident memory "
          f"{int(peak) / 1024**3:.2f} GiB")
    if args.estimate_tasks:
        _estimate(args.estimate_tasks, args.estimate_frames, cpu / frames, "CPU time, one core per task")


def _estimate(tasks: int, frames: int, s_per_frame: float, basis: str) -> None:
    """Wall time of ``tasks`` equal tasks of ``frames`` frames on 1, 2 and 16 one-core workers."""
    task_s = s_per_frame * frames
    print(f"estimate: {tasks} tasks of {frames} frames at {1e3 * s_per_frame:.0f} ms per frame ({basis}) = "
          f"{task_s / 60:.1f} min per task")
    for w in (1, 2, 16):
        rounds = math.ceil(tasks / w)
        print(f"  {w:2d} workers: {rounds} rounds x {task_s / 60:.1f} min = {rounds * task_s / 3600:.1f} h")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("root", type=Path, nargs="?", help="Folder of sequence folders.")
    p.add_argument("--frames", type=int, default=None, help="--max-frames per sequence.")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--config", type=Path, default=None)
    p.add_argument("--repeat", type=int, default=1, help="Rounds of (serial, parallel), alternating the order.")
    p.add_argument("--unpinned", action="store_true", help="Also run with the task threads left unpinned.")
    p.add_argument("--memory", type=Path, default=None, help="Measure one task's peak memory on this sequence.")
    p.add_argument("--estimate-tasks", type=int, default=0, help="Tasks of the workload to estimate.")
    p.add_argument("--estimate-frames", type=int, default=3000, help="Frames per task of that workload.")
    args = p.parse_args()
    if args.memory is not None:
        bench_memory(args)
    elif args.root is not None:
        bench_wall(args)
    else:
        p.error("give ROOT or --memory SEQUENCE_DIR")


if __name__ == "__main__":
    main()
