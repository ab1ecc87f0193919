"""Keep freed memory in the process heap instead of returning it to the OS (glibc only).

An update round allocates and frees a few hundred tensors of 0.1–1 MB. glibc serves blocks
that large with fresh ``mmap`` pages (or trims them off the heap top when freed), so every
round starts by page-faulting its working set back in: about 3,000 faults a round at the
paper's sizes, which more than doubled its time. Raising the mmap and trim thresholds lets
the allocator reuse the same memory round after round (0 faults). The cost is that up to
:data:`TRIM_THRESHOLD` of freed memory stays mapped to this process.

It is process-wide; ``PURSUIT_MALLOC_TUNING=0`` leaves the allocator alone.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

#: Allocations below this size come from the heap (glibc's default is 128 KiB, adaptive).
MMAP_THRESHOLD = 4 << 20
#: Freed memory at the heap top is returned to the OS only beyond this much.
TRIM_THRESHOLD = 64 << 20
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_done: bool | None = None


def retain_freed_memory() -> bool:
    """Apply the thresholds once per process; True if glibc accepted them."""
    global _done
    if _done is not None:
        return _done
    _done = False
    if not sys.platform.startswith("linux") or os.environ.get("PURSUIT_MALLOC_TUNING") == "0":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _done = (
        mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
        and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    )
    return _done
