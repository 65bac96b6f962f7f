"""Independent tasks run serially or on a ``dask.distributed`` cluster.

A design's starts, the simulated labeling of its shortlist and the scoring runs
of ``layoutopt score`` and ``benchmarks/layout_quality.py`` are independent,
pure tasks: :class:`TaskRunner` maps a function over them, in this process
(``workers=0``), on a local cluster of ``workers`` processes (``None``: one per
core), or on an existing cluster (``scheduler="tcp://host:8786"``). Results
come back in the order of the inputs, whatever order the tasks finish in, so a
run is the same on any number of workers; ``on_done`` is called as each task
finishes (a progress bar counts them).

Examples
--------
>>> with TaskRunner(workers=0) as runner:
...     runner.map(abs, [-1, 2, -3])
[1, 2, 3]
"""
from __future__ import annotations

import logging
import os
from typing import Callable, Sequence

from distributed import Client, LocalCluster, as_completed

from layoutopt.errors import LayoutoptError

__all__ = ["TaskError", "TaskRunner", "add_task_arguments", "runner_from_args"]

log = logging.getLogger(__name__)


class TaskError(LayoutoptError):
    """Bad task settings (a worker count below 0, an unreachable scheduler)."""


def _call(func, shared, item):
    return func(item) if shared is None else func(shared, item)


class TaskRunner:
    """Map independent tasks serially or over ``dask.distributed`` workers.

    Parameters
    ----------
    workers : int or None
        0: run in this process, one task after the other. N >= 1: a local
        cluster of N single-threaded worker processes. None (default): one
        worker per core.
    scheduler : str, optional
        Address of an existing dask scheduler (``tcp://host:8786``); ``workers``
        is then ignored.

    Use as a context manager: the local cluster is closed on exit.
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 0):
            raise TaskError(f"workers: expected an integer >= 0 or None (one per core), got {workers!r}")
        self.scheduler = scheduler
        self.requested = workers
        self.client = None
        self.cluster = None

    # -- lifecycle
    def __enter__(self) -> "TaskRunner":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        """Connect to the scheduler or start the local cluster (nothing for serial runs)."""
        if self.client is not None or (self.scheduler is None and self.requested == 0):
            return
        if self.scheduler is not None:
            try:
                self.client = Client(self.scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise TaskError(f"--scheduler {self.scheduler}: expected a reachable dask scheduler, "
                                f"got {exc}") from None
            return
        for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.core",
                     "distributed.worker", "distributed.http.proxy"):
            logging.getLogger(name).setLevel(logging.WARNING)   # the CLI's INFO level is for our own logs
        n = self.requested if self.requested is not None else (os.cpu_count() or 1)
        # ':0': the scheduler's HTTP server takes a free port; on the default 8787 a second cluster
        # on this machine (a notebook's, another design) made it warn and leak a socket
        self.cluster = LocalCluster(n_workers=int(n), threads_per_worker=1, processes=True,
                                    dashboard_address=":0", silence_logs=logging.ERROR)
        self.client = Client(self.cluster)

    def close(self) -> None:
        """Close the client and the local cluster, if any."""
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    @property
    def n_workers(self) -> int:
        """Workers tasks run on (0: serially in this process)."""
        if self.client is None:
            return 0
        return len(self.client.scheduler_info().get("workers", {}))

    # -- work
    def map(self, func: Callable, items: Sequence, *, shared=None,
            on_done: Callable | None = None) -> list:
        """``[func(shared, item) for item in items]`` (``func(item)`` without ``shared``).

        Parameters
        ----------
        func : callable
            A module-level function (it is pickled to the workers).
        items : iterable
            On a cluster each item is submitted as soon as it is produced, so a generator's later
            items are made while the workers run the first ones.
        shared : object, optional
            Passed first to every call; sent to each worker once.
        on_done : callable, optional
            ``on_done(index, result)`` as each task finishes (in finishing order).

        Returns
        -------
        list
            The results in the order of ``items``.
        """
        if self.client is None and (self.scheduler is not None or self.requested != 0):
            self.start()
        if self.client is None:
            out = []
            for k, item in enumerate(items):
                out.append(_call(func, shared, item))
                if on_done is not None:
                    on_done(k, out[-1])
            return out
        shared_future = None if shared is None else self.client.scatter(shared, broadcast=True, hash=False)
        futures = []
        try:
            for item in items:
                futures.append(self.client.submit(_call, func, shared_future, item, pure=False))
        except BaseException:
            self.client.cancel(futures)
            raise
        index = {f.key: k for k, f in enumerate(futures)}
        out = [None] * len(futures)
        try:
            for future in as_completed(futures):
                k = index[future.key]
                out[k] = future.result()
                if on_done is not None:
                    on_done(k, out[k])
        except BaseException:
            self.client.cancel(futures)
            raise
        return out


def add_task_arguments(parser) -> None:
    """Add ``--workers N`` and ``--scheduler ADDRESS`` to an argparse parser."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="dask.distributed worker processes on this machine (default: one per core; "
                            "0: run every task in this process)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run the tasks on an existing dask cluster (e.g. tcp://host:8786)")


def runner_from_args(args) -> TaskRunner:
    """The :class:`TaskRunner` of ``--workers`` / ``--scheduler``."""
    workers = getattr(args, "workers", None)
    if workers is not None and workers < 0:
        raise TaskError(f"--workers: expected an integer >= 0, got {workers}")
    return TaskRunner(workers=workers, scheduler=getattr(args, "scheduler", None))
