"""Threads for large batches that survive ``fork``, ``spawn`` and ``forkserver``.

A large batch is cut into one contiguous chunk of envs per thread; the calling thread steps the
first chunk and a pool of Python threads the others, each running the compiled serial kernel,
which releases the GIL (``nogil``), on its own rows. No OpenMP runtime is involved: a process
that forks after stepping (``multiprocessing``, ``ProcessPoolExecutor``, Gymnasium's
``AsyncVectorEnv``) leaves its child a working package (GNU OpenMP, behind numba's ``prange``
here, terminates a forked child on its first parallel region). The pool is forgotten in a
forked child, whose first large step starts its own. The number of threads is numba's
configured count, ``NUMBA_NUM_THREADS`` (the cores available by default), read without
starting numba's own threading layer.
"""

from __future__ import annotations

import itertools
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numba

__all__ = ["chunk_bounds", "run_chunks", "thread_count"]

_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_pool_lock = threading.Lock()


def _forget_pool_in_child() -> None:
    # The parent's worker threads do not exist in a forked child: a task queued on its pool
    # would wait forever. The child makes its own on first use.
    global _pool, _pool_size, _pool_lock
    _pool, _pool_size, _pool_lock = None, 0, threading.Lock()


os.register_at_fork(after_in_child=_forget_pool_in_child)


def thread_count() -> int:
    """Threads a large batch is stepped on: ``NUMBA_NUM_THREADS`` (numba's configured count;
    ``numba.get_num_threads()`` would start numba's threading layer to answer)."""
    return max(1, int(numba.config.NUMBA_NUM_THREADS))


def chunk_bounds(num_envs: int, chunks: int) -> list[tuple[int, int]]:
    """``chunks`` contiguous ``(start, stop)`` row ranges covering ``num_envs`` rows, as equal
    as whole rows allow (none empty).

    Raises:
        ValueError: on fewer rows than chunks or a count below 1.
    """
    if not (1 <= chunks <= num_envs):
        raise ValueError(f"cannot cut {num_envs} envs into {chunks} chunks")
    edges = [num_envs * k // chunks for k in range(chunks + 1)]
    return list(itertools.pairwise(edges))


def _executor(workers: int) -> ThreadPoolExecutor:
    global _pool, _pool_size
    with _pool_lock:
        if _pool is None or _pool_size < workers:
            if _pool is not None:
                _pool.shutdown(wait=True)
            _pool = ThreadPoolExecutor(max_workers=workers,
                                       thread_name_prefix="haptic-gym-step")
            _pool_size = workers
        return _pool


def run_chunks(function: Callable[..., None], chunk_args: Sequence[tuple]) -> None:
    """``function(*args)`` for every chunk's ``args``: the first in the calling thread, the
    rest on the pool, concurrently; returns when all are done, re-raising the first error."""
    if len(chunk_args) <= 1:
        for args in chunk_args:
            function(*args)
        return
    pool = _executor(len(chunk_args) - 1)
    futures = [pool.submit(function, *args) for args in chunk_args[1:]]
    try:
        function(*chunk_args[0])
    finally:
        for future in futures:
            future.result()
