"""Give freed heap back to the system after a huge request.

:func:`payloads_freed_once_taken`: a process that takes huge requests (the front doors, the
planner) lets config/fastdds_localhost.xml's history memory policy (DYNAMIC) apply to it:
rmw_fastrtps otherwise imposes PREALLOCATED_WITH_REALLOC, which keeps every history's largest
payload for good (+77 MB after one 10^7-double request). The lockstep loop's processes keep
rmw's own settings.

glibc keeps freed memory in its arenas (and CPython's own frees end there); a process that
converted an 80 MB message would keep its resident size grown until something else reuses
the space. ``malloc_trim(0)`` returns every free page to the kernel; it costs a few ms, so
the nodes call it after a large request only.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os

_libc = None


def release_freed(collect: bool = False) -> bool:
    """``malloc_trim(0)``, after a full garbage collection with ``collect`` (a refused request's
    exception keeps its frames, and so the request, alive in a reference cycle until the
    collector runs; it holds the interpreter for tens of ms: not in a loop process); False
    where the C library has no malloc_trim (not glibc)."""
    global _libc
    if collect:
        gc.collect()
    if _libc is None:
        try:
            _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            _libc.malloc_trim.argtypes = (ctypes.c_size_t,)
        except (OSError, AttributeError):
            _libc = False
    if not _libc:
        return False
    _libc.malloc_trim(0)
    return True


def payloads_freed_once_taken() -> None:
    """Call before rclpy.init: this process's endpoints take the Fast DDS profile's endpoint
    settings (``RMW_FASTRTPS_USE_QOS_FROM_XML=1``; the ROS QoS a node asks for still applies),
    unless the environment says otherwise."""
    os.environ.setdefault("RMW_FASTRTPS_USE_QOS_FROM_XML", "1")
