"""Set-up run in each worker process of a sweep's own Dask cluster (a ``preload``)."""

from __future__ import annotations

import signal
import threading


def dask_setup(worker=None) -> None:
    """Leave Ctrl-C to the driver, which cancels the chunks and stops the cluster.

    A Ctrl-C at a terminal reaches every process of the foreground group, the
    workers too; ignored here, it no longer makes each worker print a
    traceback while the driver shuts them down.
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
