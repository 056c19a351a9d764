"""The Dask worker plugin of terranav batches: every worker process, including one that
its nanny restarts after a crash or a kill, runs :func:`terranav.batch.tasks.warm_up` once
when it joins (numba kernels loaded from the shared on-disk cache, terranav imported)
instead of paying that inside its first run.

In a module of its own because it imports :mod:`distributed`, which only Dask batches need.
"""

from __future__ import annotations

import asyncio

from distributed.diagnostics.plugin import WorkerPlugin

from .tasks import warm_up

__all__ = ["WarmUpPlugin"]


class WarmUpPlugin(WorkerPlugin):
    """Runs :func:`~terranav.batch.tasks.warm_up` (with ``cache_dir`` as ``NUMBA_CACHE_DIR``)
    in a thread of each worker at setup, so that the worker's event loop keeps answering the
    scheduler's heartbeats while the kernels load (a cold compile can take minutes)."""

    name = "terranav-warm-up"

    def __init__(self, cache_dir: str | None = None):
        self.cache_dir = cache_dir

    async def setup(self, worker):
        await asyncio.get_running_loop().run_in_executor(None, warm_up, self.cache_dir)
