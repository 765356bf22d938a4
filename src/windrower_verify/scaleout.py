"""Run chunks of a campaign on Dask (dask.distributed), in chunk order.

``scheduler`` is ``"local"`` (a LocalCluster of worker processes on this machine, closed
afterwards), a scheduler address (``tcp://host:8786`` ...) for a real cluster, or a
``distributed.Client``.  Results come back in the order of the tasks, so a campaign run
here and one run on Dask assemble the same arrays.
"""

from __future__ import annotations

import os
from typing import Callable, Sequence

from .config import ConfigError

ADDRESS_PREFIXES = ("tcp://", "tls://", "inproc://", "ws://", "wss://")


def run_chunks(scheduler, fn: Callable, tasks: Sequence[tuple], *, broadcast=None, advance=lambda: None,
               source: str = "--scheduler") -> list:
    """``[fn(*task) for task in tasks]`` on Dask; with ``broadcast``, ``fn(shared, *task)``
    where ``shared`` is scattered once to every worker instead of sent with each task."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:  # pragma: no cover - optional dependency
        raise ConfigError(f"the Dask scheduler needs the optional dependency dask[distributed] ({exc})",
                          file=source) from None
    own_client = own_cluster = None
    if isinstance(scheduler, str):
        if scheduler == "local":
            own_cluster = LocalCluster(n_workers=max(1, min(os.cpu_count() or 1, 4)), threads_per_worker=1,
                                       processes=True, dashboard_address=None)
            own_client = Client(own_cluster)
        elif scheduler.startswith(ADDRESS_PREFIXES):
            own_client = Client(scheduler)
        else:
            raise ConfigError(f"expected scheduler None, 'local' or an address like 'tcp://host:8786', "
                              f"found {scheduler!r}", file=source)
        client = own_client
    else:
        client = scheduler
    try:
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
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
