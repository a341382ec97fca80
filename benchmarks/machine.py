"""The one description of the machine a benchmark ran on (printed with every benchmark's numbers)."""

from __future__ import annotations

import os
import platform


def describe_machine() -> str:
    """Platform, CPU model, cores, load average, Python, numpy and OpenCV versions (and threads)."""
    import cv2
    import numpy as np

    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), cpu)
    except OSError:
        pass
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    return (f"{platform.platform()} | {cpu} | {os.cpu_count()} cores | load average {load} | "
            f"python {platform.python_version()} | numpy {np.__version__} | "
            f"opencv {cv2.__version__} ({cv2.getNumThreads()} threads)")
