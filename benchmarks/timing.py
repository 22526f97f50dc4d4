"""What every benchmark here shares: best-of timers, the machine's name and its load.

Imported by the scripts beside it (``python benchmarks/X.py`` puts this folder on the
path).  Nothing here is a test assertion.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path


def best_of(fn, k: int, clock=time.perf_counter) -> float:
    """Least time of k calls of fn [s] on ``clock`` (the wall clock by default)."""
    out = []
    for _ in range(k):
        t0 = clock()
        fn()
        out.append(clock() - t0)
    return min(out)


def cpu_best_of(fn, k: int) -> float:
    """Least CPU time of this process over k calls [s] (the load moves it far less)."""
    return best_of(fn, k, clock=time.process_time)


def machine() -> str:
    """CPU model, cores, OS, and the versions that decide the compiled code's speed."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import numpy as np

    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"python {platform.python_version()}, numpy {np.__version__}, "
            f"numba {numba.__version__}")


def load() -> str:
    return "load average " + ", ".join(f"{v:.2f}" for v in os.getloadavg())
