"""Where a study's chunks run: forked local workers or a Dask cluster.

A study (a sweep, a train) cuts its runs into tasks; each executor runs
``task_fn(task)`` for every task, reports the runs done through ``progress(done, n,
seconds)``, and on a Ctrl-C cancels what is still running (the chunks written stay, for
``resume``).  Each returns (workers, seconds of work, seconds of start-up).
"""

from __future__ import annotations

import os
import time

from sheetsteer.scenario import ConfigError
from sheetsteer.ui.interrupt import CtrlC


class gc_frozen:
    """Python's cyclic GC off the objects alive on entry (numba's, the package's).

    A full collection walks every tracked object; with numba loaded that is
    ~1e5 of them, and the allocations of a run's Python side trigger one every
    few runs (about 4 % of a sampled sweep's time).  Frozen objects are left
    out of every collection until the block ends.
    """

    def __enter__(self):
        import gc

        gc.freeze()
        return self

    def __exit__(self, *exc):
        import gc

        gc.unfreeze()


def fork_available() -> bool:
    """Whether local workers can be forked from this process (Linux).

    Forked workers inherit the compiled loop this process has loaded: they
    start in milliseconds, where a Dask LocalCluster's spawned workers each
    import the package and load numba's cache again (seconds).
    """
    import multiprocessing as mp
    import sys

    return sys.platform.startswith("linux") and "fork" in mp.get_all_start_methods()


def _fork_worker_init() -> None:
    """A forked worker: Ctrl-C is the driver's; the inherited objects out of the GC."""
    import gc
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    gc.freeze()


def run_on_fork_pool(tasks, n_workers, n_runs, done_runs, progress, task_fn):
    """Run the tasks on ``n_workers`` processes forked from this one.

    ``task_fn(task)`` runs one task and returns its :class:`ChunkReport` (default
    :func:`run_chunk`; a train's chunks have their own).

    Returns (n_workers, seconds of work, seconds of start-up).  On a Ctrl-C the
    chunks not started are cancelled, those running finish writing (atomically)
    and the workers exit; the chunks written stay, for ``resume``.
    """
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    t_start = time.perf_counter()
    pool = None
    with CtrlC() as ctrl_c:
        try:
            pool = ProcessPoolExecutor(n_workers, mp_context=mp.get_context("fork"),
                                       initializer=_fork_worker_init)
            pending = {pool.submit(task_fn, tasks[0])}  # forks the workers
            t0 = time.perf_counter()
            pending |= {pool.submit(task_fn, t) for t in tasks[1:]}
            while pending:
                ctrl_c.check()
                done, pending = wait(pending, timeout=0.05, return_when=FIRST_COMPLETED)
                done_runs = _tally((f.result() for f in done), done_runs, n_runs, progress, t0)
            ctrl_c.check()  # a Ctrl-C during the last wait is not lost
            return n_workers, time.perf_counter() - t0, t0 - t_start
        except BrokenProcessPool:
            raise RuntimeError("a sweep worker process died (killed, or out of memory); the "
                               "chunks written so far are kept: run again with --resume"
                               ) from None
        finally:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)


def _tally(reports, done_runs: int, n_runs: int, progress, t0: float) -> int:
    """Count finished chunks' runs, report progress; returns the runs done."""
    for rep in reports:
        done_runs += rep.n_runs
        if progress:
            progress(done_runs, n_runs, time.perf_counter() - t0)
    return done_runs


def _quiet_logs() -> None:
    """Silence distributed's logging (its shutdown chatter after a Ctrl-C)."""
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def run_on_dask(tasks, workers, scheduler, n_runs, done_runs, progress, task_fn,
                warmup=None, warmup_args=()):
    """Run the tasks on a LocalCluster or an existing scheduler (``task_fn`` as for
    :func:`run_on_fork_pool`).

    Returns (n_workers, seconds of work, seconds of start-up).  On a Ctrl-C the
    chunks still running are cancelled (those written stay, for ``resume``) and
    the cluster is shut down quietly.  The workers of our own cluster ignore
    Ctrl-C (:mod:`sheetsteer.studies.dask_worker`): the driver stops them.
    """
    from dask.distributed import Client, LocalCluster, as_completed

    t_start = time.perf_counter()
    cluster = client = futures = None
    with CtrlC() as ctrl_c:
        try:
            if scheduler is None:
                n_w = workers or os.cpu_count() or 1
                cluster = LocalCluster(n_workers=n_w, threads_per_worker=1, processes=True,
                                       dashboard_address=None, host="127.0.0.1",
                                       preload=["sheetsteer.studies.dask_worker"])
                client = Client(cluster)
            else:
                try:
                    client = Client(scheduler, timeout="10s")
                except ValueError as exc:  # not an address: no port, an unknown scheme
                    raise ConfigError(
                        f"--scheduler must be a Dask scheduler address such as "
                        f"tcp://HOST:PORT, got {scheduler!r}: {exc}") from None
                except OSError as exc:
                    raise ConfigError(
                        f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
            ctrl_c.check()
            if warmup is not None:  # each worker warms up before any chunk
                client.run(warmup, *warmup_args)
            ctrl_c.check()
            n_w = len(client.scheduler_info()["workers"])
            t0 = time.perf_counter()
            futures = client.map(task_fn, tasks, pure=False,
                                 key=[f"sheetsteer-chunk-{t.chunk_id}-{id(t)}" for t in tasks])
            pending = as_completed(futures)
            while not pending.is_empty():
                ctrl_c.check()
                batch = pending.next_batch(block=False)
                if not batch:
                    time.sleep(0.05)
                    continue
                done_runs = _tally((f.result() for f in batch), done_runs, n_runs, progress, t0)
            ctrl_c.check()  # a Ctrl-C during the last batch is not lost
            return n_w, time.perf_counter() - t0, t0 - t_start
        except KeyboardInterrupt:
            _quiet_logs()
            if client is not None and cluster is not None:  # our own workers: quiet them
                for kw in ({}, {"nanny": True}):
                    try:
                        client.run(_quiet_logs, **kw)
                    except Exception:  # best effort on the way out
                        pass
            if client is not None and futures is not None:
                client.cancel(futures)
            raise
        finally:
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()


__all__ = ["fork_available", "gc_frozen", "run_on_dask", "run_on_fork_pool"]
