"""Keep freed memory in the process for reuse, so large tensors are not page-faulted every step.

    from svae_lab.training.allocator import reuse_freed_memory; reuse_freed_memory()

    @released_after          # each call's garbage collected and the heap's free pages returned
    def train(cfg): ...

glibc always serves a block over 32 MiB with a fresh `mmap` and returns it to the kernel on `free`.
svae_uni's first encoder and last decoder layers have 15.5 M weights each, so every training step
allocates and frees their 62 MB gradients, and the kernel zero-fills
those pages again on first touch: the backward pass and `zero_grad` (which frees the gradients)
then spend much of their time in page faults. The numbers computed do not change; only where
their memory comes from (a seeded run gives the same test metrics either way).

Where the C library is not glibc (macOS, musl), nothing is changed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import gc
from collections.abc import Callable
from typing import ParamSpec, TypeVar

# mallopt parameters from glibc's <malloc.h>.
M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4
INT_MAX = 2**31 - 1

P = ParamSpec("P")
T = TypeVar("T")

_applied = False
_libc = None


def reuse_freed_memory() -> bool:
    """Hand back what is free now, then make glibc serve large blocks from its heap and keep
    freed memory there (process-wide).

    `malloc_trim(0)` first returns the heap's free pages to the system (the data module's raw
    scans, dropped after setup). Then `M_MMAP_MAX = 0` stops
    the fresh `mmap` per large block, and `M_TRIM_THRESHOLD = INT_MAX` keeps the heap from
    shrinking, so the pages of last step's gradients serve the next step's. The cost is that a
    process keeps its peak memory until it exits, and fragments it more (a higher peak RSS,
    most of all for the largest job process of the paper sweep; benchmarks/job_memory.py).
    `release_freed_memory` at the end of each job (`released_after`) gives the heap back before
    the next one.

    Returns:
        True where the setting is in force (glibc), False where the C library has no `mallopt`.
    """
    global _applied
    if _applied:
        return True
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
        libc.malloc_trim.argtypes = [ctypes.c_size_t]
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    global _libc
    _libc = libc
    libc.malloc_trim(0)
    _applied = bool(mallopt(M_MMAP_MAX, 0)) and bool(mallopt(M_TRIM_THRESHOLD, INT_MAX))
    return _applied


def release_freed_memory() -> None:
    """Hand the heap's free pages back to the system (`malloc_trim(0)`), where
    `reuse_freed_memory` is in force: at the end of a job, so that the next job a reused worker
    process runs starts from the memory it needs, not from the last job's peak."""
    if _libc is not None:
        _libc.malloc_trim(0)


def released_after(job: Callable[P, T]) -> Callable[P, T]:
    """`job`, then a garbage collection (Lightning's trainer and module refer to each other, so
    only a collection frees them) and `release_freed_memory`, however the job ends: a reused
    worker process's next job starts from the memory it needs."""

    @functools.wraps(job)
    def run(*args: P.args, **kwargs: P.kwargs) -> T:
        try:
            return job(*args, **kwargs)
        finally:
            gc.collect()
            release_freed_memory()

    return run
