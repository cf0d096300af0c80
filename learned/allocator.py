"""Keep freed memory in the process heap during training (glibc's ``mallopt``).

A SAC gradient step allocates the same tensors every time: a sampled batch of costmaps
(64 x 3 x 84 x 84 bytes, then 5.4 MB as float32), the encoder's activations and their
gradients. glibc serves every allocation above its mmap threshold (128 KiB at start, raised
only as freed blocks teach it) with a fresh ``mmap`` and returns it with ``munmap`` on free,
so each step page-faults its multi-megabyte buffers in again, and the kernel zeroes every
page. Raising the mmap threshold and the trim threshold keeps those blocks in the heap,
where the next step reuses them warm: on this 2-core machine the PathRL learner's gradient
step (batch 64, 1 thread) took a median 20.0 ms instead of 24.7 ms with nothing else running,
and 27 ms instead of 39-43 ms with two training runs beside it (alternating blocks of 25 steps
in one process, benchmarks/bench_pathrl.py ``--malloc ab``).

Hand-written because no chosen library sets this: PyTorch leaves CPU allocation to the C
library, and the usual alternative (preloading jemalloc or tcmalloc) needs a system package
and an ``LD_PRELOAD`` set before the interpreter starts. A no-op where the C library is not
glibc."""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1
"""glibc's ``mallopt`` parameter: free heap top kept before it is returned to the system."""
M_MMAP_THRESHOLD = -3
"""glibc's ``mallopt`` parameter: allocations at least this large get their own ``mmap``."""

MMAP_THRESHOLD_BYTES = 256 * 1024 * 1024
"""Blocks below 256 MiB come from the heap (every per-step tensor; a replay buffer's
gigabyte arrays stay mapped, so they are still zero-filled lazily)."""
TRIM_THRESHOLD_BYTES = 1024 * 1024 * 1024
"""Up to 1 GiB of freed heap stays with the process instead of going back to the system."""
GLIBC_DEFAULT_BYTES = 128 * 1024
"""glibc's initial mmap and trim thresholds (benchmarks compare against them)."""


def keep_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds for this process (see the module docstring).
    Returns whether both were set: False off Linux or where the C library is not glibc."""
    return set_malloc_thresholds(MMAP_THRESHOLD_BYTES, TRIM_THRESHOLD_BYTES)


def set_malloc_thresholds(mmap_bytes: int, trim_bytes: int) -> bool:
    """``mallopt(M_MMAP_THRESHOLD, mmap_bytes)`` and ``mallopt(M_TRIM_THRESHOLD,
    trim_bytes)`` [bytes]; whether both succeeded (False where there is no glibc)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok_mmap = mallopt(M_MMAP_THRESHOLD, int(mmap_bytes)) == 1
    ok_trim = mallopt(M_TRIM_THRESHOLD, int(trim_bytes)) == 1
    return ok_mmap and ok_trim
