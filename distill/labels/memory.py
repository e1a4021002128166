"""Keep freed memory in the process heap instead of handing it back to the OS after every large array.

glibc serves allocations above its mmap threshold (128 KiB, raised dynamically up to 32 MiB) with a fresh
mmap and returns them with munmap, and trims the heap top above 2x that threshold. A loop that allocates and
frees the same few-MB arrays (an augmented 896x320 sample, a teacher's 1242x375 maps) then page-faults every
page of every array again on each iteration: the augmentation of one sample took 2,460 minor faults and
7.3 ms, and 0 faults and 3.2 ms with the heap kept (measured on the dev VM; docs/training.md). Pinning both
thresholds high keeps those pages mapped; the cost is that freed memory stays in the process until it exits.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD = -1  # glibc <malloc.h>
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_MAX = 32 * 2**20  # glibc's upper bound for M_MMAP_THRESHOLD on 64-bit
TRIM_THRESHOLD = 512 * 2**20


def keep_freed_memory(mmap_threshold: int = MMAP_THRESHOLD_MAX, trim_threshold: int = TRIM_THRESHOLD) -> bool:
    """Raise glibc's mmap and trim thresholds for this process; False where malloc is not glibc's."""
    name = ctypes.util.find_library("c")
    if not name:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, int(mmap_threshold))) and bool(mallopt(M_TRIM_THRESHOLD, int(trim_threshold)))
