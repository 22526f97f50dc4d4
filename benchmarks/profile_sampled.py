"""Where the compiled sampled loop spends its time: a ``perf`` profile by kernel function.

Run:  python benchmarks/profile_sampled.py [--plant rigid|compliant] [--runs 200] [--top 30]

numba's machine code has no symbols for ``perf``; this script compiles the loop
afresh (a temporary numba cache, so the LLVM module is at hand), writes a
``/tmp/perf-PID.map`` naming every function of it, then profiles its own
process with ``perf record -p`` over N runs of the paper scenario (2 kHz,
sensor noise, 15 s simulated) and prints ``perf report``'s flat profile.  The
Python garbage collector is frozen first, as in a sweep's workers.  Kernel
functions appear as ``module.function``; those LLVM inlined into their caller
count as the caller (``_compiled_loop_kernel.run`` holds the loop itself, the inlined
RK4 stages and row bookkeeping).  Needs ``perf`` (linux-tools) and
``perf_event_paranoid`` <= 2.
"""

from __future__ import annotations

import argparse
import gc
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time


def short_name(mangled: str) -> str:
    """``_ZN10sheetsteer5model10compliance12_potential_sB4...`` -> ``compliance._potential_s``."""
    m = re.match(r"(?:cfunc\.)?_ZN(?:7cpython)?((?:\d+[A-Za-z_]\w*?)+)B", mangled)
    if not m:
        return mangled[:60]
    parts, rest = [], m.group(1)
    while rest and rest[0].isdigit():
        k = re.match(r"\d+", rest).group(0)
        parts.append(rest[len(k):len(k) + int(k)])
        rest = rest[len(k) + int(k):]
    return ".".join(parts[-2:])


def write_perf_map(dispatcher) -> int:
    """Name every function of the dispatcher's compiled module in /tmp/perf-PID.map."""
    syms = []
    for ov in dispatcher.overloads.values():
        lib = ov.library
        for f in lib._final_module.functions:
            if not f.is_declaration:
                addr = lib.get_pointer_to_function(f.name)
                if addr:
                    syms.append((addr, short_name(f.name)))
    syms.sort()
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as fh:
        for i, (a, name) in enumerate(syms):
            size = syms[i + 1][0] - a if i + 1 < len(syms) else 0x10000
            fh.write(f"{a:x} {size:x} {name}\n")
    return len(syms)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plant", choices=("rigid", "compliant"), default="rigid")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--top", type=int, default=30)
    args = ap.parse_args()
    if shutil.which("perf") is None:
        sys.exit("profile_sampled: perf is not installed (apt-get install linux-tools-generic)")
    cache = tempfile.mkdtemp(prefix="sheetsteer-prof-")
    os.environ["NUMBA_CACHE_DIR"] = cache  # before numba loads: compile, do not load a cache

    from sheetsteer import paper_scenario
    from sheetsteer.engines import _compiled_loop_kernel, compiled_loop
    from sheetsteer.problem import Problem

    t0 = time.perf_counter()
    compiled_loop.warmup()
    print(f"compiled in {time.perf_counter() - t0:.1f} s; "
          f"{write_perf_map(_compiled_loop_kernel.run)} functions mapped")
    pb = Problem.from_scenario(paper_scenario(control_rate_hz=2000.0, sensor_noise=True,
                                              plant=args.plant, t_end_s=15.0))
    compiled_loop.run(pb, record=False)
    gc.collect()
    gc.freeze()
    data = os.path.join(cache, "perf.data")
    perf = subprocess.Popen(["perf", "record", "-F", "4000", "-p", str(os.getpid()), "-o", data],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)  # perf attaches
    c0 = time.process_time()
    for _ in range(args.runs):
        compiled_loop.run(pb, record=False)
    cpu = (time.process_time() - c0) / args.runs
    perf.send_signal(signal.SIGINT)
    perf.wait()
    print(f"{args.plant}: {args.runs} runs, {cpu * 1e3:.2f} ms CPU per run "
          f"({cpu / 30000 * 1e9:.0f} ns per control period)\n")
    rep = subprocess.run(["perf", "report", "-i", data, "--no-children", "--sort", "symbol",
                          "--stdio"], capture_output=True, text=True)
    lines = [ln.rstrip() for ln in rep.stdout.splitlines() if ln.strip() and
             not ln.startswith("#")]
    for ln in lines[:args.top]:
        print(ln[:100])
    shutil.rmtree(cache, ignore_errors=True)
    os.remove(f"/tmp/perf-{os.getpid()}.map")


if __name__ == "__main__":
    main()
