"""Every kind of run, callable from Python without the CLI; each returns its result data with its run folder.

``slam`` (one sequence), ``resume`` (an interrupted SLAM run), ``odometry`` (odometry only), ``demo``
(simulate the default scenario once, then ``slam``), ``batch`` (every sequence under a folder, in
parallel), ``sweep`` (a parameter grid x those sequences), ``pr_eval`` (place recognition as in the
XPRESS paper), ``multi_session`` (several sequences into one map), ``localize`` (a new session in
such a map). The CLI calls each in one line and prints what it returns. A run is quiet; pass
``monitor=Monitor(progress=...)`` for progress bars and a stop request (see ``runs.base``).

    from xpress_slam import runs

    run = runs.slam("data/small_loop", "configs/slam_small.yaml", out="results")
    print(run.result.metrics_optimized.ate_rmse_m, run.run_dir)
"""

from .base import QUIET, Monitor, as_config, open_window
from .demo_cache import demo
from .pr_evaluation import DEFAULT_METHODS, PrEvalRun, pr_eval
from .sessions import LocalizeRun, MultiSessionRun, localize, multi_session
from .single import DEFAULT_OUT, OdometryRun, SlamRun, odometry, resume, slam
from .tasks import BatchRun, SweepRun, batch, make_executor, sweep

__all__ = [
    "DEFAULT_METHODS", "DEFAULT_OUT", "QUIET", "BatchRun", "LocalizeRun", "Monitor", "MultiSessionRun", "OdometryRun",
    "PrEvalRun", "SlamRun", "SweepRun", "as_config", "batch", "demo", "localize", "make_executor", "multi_session",
    "odometry", "open_window", "pr_eval", "resume", "slam", "sweep",
]
