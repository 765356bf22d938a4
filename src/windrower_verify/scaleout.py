"""Run chunks of a campaign on Dask (dask.distributed), in chunk order.

``scheduler`` is ``"local"`` (a LocalCluster of worker processes on this machine, closed
afterwards), a scheduler address (``tcp://host:8786`` ...) for a real cluster, or a
``distributed.Client``.  Results come back in the order of the tasks, so a campaign run
here and one run on Dask assemble the same arrays.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Callable, Iterator, Sequence

from .config import ConfigError

ADDRESS_PREFIXES = ("tcp://", "tls://", "inproc://", "ws://", "wss://")


@contextmanager
def dask_client(scheduler, *, source: str = "--scheduler") -> Iterator:
    """A ``distributed.Client`` for ``scheduler`` ("local": a LocalCluster of worker
    processes on this machine; an address; or a Client, used as it is), closed on exit when
    made here."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - optional dependency
        raise ConfigError(f"the Dask scheduler needs the optional dependency dask[distributed] ({exc})",
                          file=source) from None
    if not isinstance(scheduler, str):
        yield scheduler
        return
    own_cluster = None
    if scheduler == "local":
        own_cluster = LocalCluster(n_workers=max(1, min(os.cpu_count() or 1, 4)), threads_per_worker=1,
                                   processes=True, dashboard_address=None)
        client = Client(own_cluster)
    elif scheduler.startswith(ADDRESS_PREFIXES):
        client = Client(scheduler)
    else:
        raise ConfigError(f"expected scheduler None, 'local' or an address like 'tcp://host:8786', "
                          f"found {scheduler!r}", file=source)
    try:
        yield client
    finally:
        client.close()
        if own_cluster is not None:
            own_cluster.close()


def run_chunks(scheduler, fn: Callable, tasks: Sequence[tuple], *, broadcast=None, advance=lambda: None,
               source: str = "--scheduler") -> list:
    """``[fn(*task) for task in tasks]`` on Dask; with ``broadcast``, ``fn(shared, *task)``
    where ``shared`` is scattered once to every worker instead of sent with each task."""
    from distributed import as_completed
    with dask_client(scheduler, source=source) as client:
        if broadcast is not None:
            (shared,) = client.scatter([broadcast], broadcast=True)
            futures = [client.submit(fn, shared, *task, pure=False) for task in tasks]
        else:
            futures = [client.submit(fn, *task, pure=False) for task in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        parts: list = [None] * len(futures)
        for fut in as_completed(futures):
            parts[index[fut.key]] = fut.result()
            advance()
        return parts
