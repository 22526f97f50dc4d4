"""Peak memory of a large sweep (target: 100,000 runs under 1 GB), whole process tree.

Run: python benchmarks/sweep_memory.py [--n 100000] [--workers 2]
Polls the resident memory of this process and all its children (the Dask
workers) from /proc every 0.5 s and prints the peak of their sum.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path


def tree_rss_mb(root: int) -> float:
    """Sum of VmRSS over ``root`` and its descendants [MB] (Linux /proc)."""
    kids: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/status") as fh:
                ppid = vm = 0
                for line in fh:
                    if line.startswith("PPid:"):
                        ppid = int(line.split()[1])
                    elif line.startswith("VmRSS:"):
                        vm = int(line.split()[1])
            kids.setdefault(ppid, []).append(int(d))
            rss[int(d)] = vm
        except OSError:
            continue
    total, stack = 0, [root]
    while stack:
        p = stack.pop()
        total += rss.get(p, 0)
        stack.extend(kids.get(p, []))
    return total / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from sheetsteer.studies.sweep import sweep, text_progress

    peak = {"mb": 0.0}
    stop = threading.Event()

    def poll():
        while not stop.is_set():
            peak["mb"] = max(peak["mb"], tree_rss_mb(os.getpid()))
            time.sleep(0.5)

    th = threading.Thread(target=poll, daemon=True)
    th.start()
    with tempfile.TemporaryDirectory() as d:
        res = sweep(args.n, seed=1, out=Path(d) / "big.parquet", workers=args.workers,
                    progress=text_progress())
    stop.set()
    th.join()
    print(f"{res.n_runs} runs, {res.runs_per_s:.1f} runs/s, yield {res.summary['yield']:.4f}; "
          f"peak resident memory of the process tree {peak['mb']:.0f} MB")


if __name__ == "__main__":
    main()
