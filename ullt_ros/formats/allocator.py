"""Keep a long-running process's resident memory flat under glibc's allocator.

A process that allocates and frees buffers of a few MB at a steady pace (the MCAP chunk
being built and compressed, Rerun's column batches) grows under glibc even though it leaks
nothing: freed blocks stay in the heap, and the dynamic mmap threshold rises after the first
large free, so later large buffers come from the heap too and fragment it. Measured in the
output process at 1 kHz with recording on: +0.85 MB/min of anonymous memory, none of it
Python objects (tracemalloc); with ``tune()`` and a ``trim()`` every second: +0.05 MB/min.

``tune()``: a fixed mmap threshold (buffers above it are mapped and returned on free) and a
trim threshold; ``trim()``: return free heap pages to the system (``malloc_trim``; about a
millisecond: call it off the critical path). Both do nothing where glibc is not the C
library (macOS, musl).

``freeze()``, Python's own heap: Python's full garbage collections (started by the
interpreter every few tens of seconds under a steady stream of samples) visit every tracked
object and hold the interpreter meanwhile: 20-40 ms over the ~65,000 objects of a built
loads_node. ``freeze()`` moves what is alive once a process is set up out of their reach
(``gc.freeze``): they then visit only what was made since (0.2-0.3 ms there). A frozen object
is still freed by reference counting, never by the collector: what is frozen must not be
garbage in a reference cycle later. A model the node rebuilds after it (a parameter change) is
not frozen; it adds a few dozen tracked objects to the collections (its arrays are untracked).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import gc
import sys

__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "tune", "trim", "freeze"]

MMAP_THRESHOLD = 256 * 1024      # bytes: larger blocks are mmap()ed, unmapped on free
TRIM_THRESHOLD = 1024 * 1024     # bytes of free heap top before free() gives it back
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3       # mallopt parameters (malloc.h)


def _libc():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return libc if hasattr(libc, "malloc_trim") and hasattr(libc, "mallopt") else None
    except OSError:
        return None


_LIBC = _libc()


def tune() -> bool:
    """Fix glibc's mmap and trim thresholds for this process; False where not glibc."""
    if _LIBC is None:
        return False
    return bool(_LIBC.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        _LIBC.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


def trim() -> None:
    """Give free heap memory back to the system (glibc ``malloc_trim(0)``)."""
    if _LIBC is not None:
        _LIBC.malloc_trim(0)


def freeze() -> None:
    """One full collection, then every object alive out of the collector's reach."""
    gc.collect()
    gc.freeze()
