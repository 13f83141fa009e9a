"""The library's threads: how many, and one map over them.

NumPy lets go of the GIL inside its loops, matrix products and solves, so work
split into long enough pieces runs side by side. BLAS is held to one thread of
its own meanwhile: its threads and ours would fight over the same cores
(measured on the QPs' equality step of 1025 blocks when it was batched NumPy:
73-82 ms on one of our threads with BLAS on one, 85-107 ms with BLAS on two;
32-46 ms on two of ours).
Compiled code called through ctypes lets go of the GIL too. The threads are made
once and kept: a new pool for every call cost 1.3 ms (0.3 ms kept).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

THREADS = max(1, min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))
_blas = None     # threadpoolctl's controller of the loaded BLAS, made on first use (it scans the libraries)
_pool = None     # ((pid, threads), executor): made on first use and kept (a new one costs ~1 ms), again after a fork


def each(fn, n: int) -> list:
    """[fn(0), ..., fn(n - 1)], on THREADS threads when n is large enough to pay (two pieces
    a thread at least; each fn(k) its own piece of the work, writing only its own outputs)."""
    global _blas
    if THREADS == 1 or n < 2 * THREADS:
        return [fn(k) for k in range(n)]
    if _blas is None:
        from threadpoolctl import ThreadpoolController

        _blas = ThreadpoolController()
    with _blas.limit(limits=1, user_api="blas"):
        return list(_executor().map(fn, range(n)))


def _executor() -> ThreadPoolExecutor:
    global _pool
    key = (os.getpid(), THREADS)
    if _pool is None or _pool[0] != key:
        _pool = (key, ThreadPoolExecutor(THREADS, thread_name_prefix="hoverform"))
    return _pool[1]
