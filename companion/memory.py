"""Hand back to the OS the pages of code the companion no longer runs (Linux).

numba compiles and loads the planner's kernels through LLVM (llvmlite's ~170 MB shared
library). Loading them touches ~65 MB of LLVM's code, which then stays mapped in the
process although, once `companion.loop.warm_up_planner` has loaded every kernel the loop
calls, LLVM is not run again (tests/companion/test_planner_warm_up.py checks both).
`release_code_pages` asks the kernel to unmap those pages from this process
(madvise MADV_PAGEOUT on the library's read-only mappings, Linux >= 5.4). They are clean
file pages: nothing is written out, they stay in the page cache (shared, reclaimable), and
should LLVM run again (a kernel compiled for a new type) they come back at the cost of
page faults. Writable and anonymous memory is never touched.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys

log = logging.getLogger(__name__)

MADV_PAGEOUT = 21   # linux/mman.h
LLVM_LIBRARY = "libllvmlite"


def _mappings(fragment: str):
    """(start, end, perms) of this process's mappings whose file name contains `fragment`."""
    with open("/proc/self/maps", encoding="ascii", errors="replace") as f:
        for line in f:
            parts = line.split()
            if len(parts) > 5 and fragment in parts[5]:
                lo, hi = (int(x, 16) for x in parts[0].split("-"))
                yield lo, hi, parts[1]


def resident_mb(fragment: str = LLVM_LIBRARY, private: bool = False) -> float:
    """Resident size (MB) of this process's mappings of files whose name contains `fragment`;
    with `private`, only the pages no other process maps (0.0 where /proc is not available)."""
    if not sys.platform.startswith("linux"):
        return 0.0
    keys = ("Private_Clean:", "Private_Dirty:") if private else ("Rss:",)
    kb, inside = 0, False
    with open("/proc/self/smaps", encoding="ascii", errors="replace") as f:
        for line in f:
            head = line.split(maxsplit=6)
            if "-" in head[0] and len(head) >= 5 and ":" in head[3]:
                inside = len(head) > 5 and fragment in head[5]
            elif inside and head[0] in keys:
                kb += int(head[1])
    return kb / 1024.0


def release_code_pages(fragment: str = LLVM_LIBRARY) -> float:
    """Unmap the resident pages of the read-only mappings of files named like `fragment`
    from this process (see the module docstring); MB of resident memory released (0.0 when
    the platform or kernel cannot, which is logged, never raised). Pages another process
    maps too stay (the kernel leaves shared pages alone)."""
    if not sys.platform.startswith("linux"):
        return 0.0
    try:
        before = resident_mb(fragment)
        libc = ctypes.CDLL(None, use_errno=True)
        libc.madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
        libc.madvise.restype = ctypes.c_int
        for lo, hi, perms in list(_mappings(fragment)):
            if "w" in perms:
                continue
            if libc.madvise(lo, hi - lo, MADV_PAGEOUT) != 0:
                log.info("madvise(MADV_PAGEOUT) refused: %s", os.strerror(ctypes.get_errno()))
                return 0.0
        return max(before - resident_mb(fragment), 0.0)
    except OSError as exc:
        log.info("code pages not released: %s", exc)
        return 0.0
