"""Giving freed heap memory back to the operating system (glibc's ``malloc_trim``).

A long run's whole-sequence units (retrieval above all) allocate a large working set for a while and free it;
glibc keeps freed memory in its arenas (one per thread that allocated), so the process's RSS stays at that high
mark for the rest of the run although nothing uses it. :func:`release_free_memory` hands the free pages of every
arena back; the pipeline calls it after each whole-sequence unit it computed (``RunContext.unit``). Elsewhere
(another C library) it does nothing.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import functools
import sys


@functools.lru_cache(maxsize=1)
def _malloc_trim():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        fn = libc.malloc_trim
    except (OSError, AttributeError):  # musl and other C libraries have no malloc_trim
        return None
    fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
    return fn


def release_free_memory() -> bool:
    """Return the free pages of the C heap to the OS; True when glibc's ``malloc_trim`` ran (whether or not it
    found pages to release), False where there is none."""
    fn = _malloc_trim()
    if fn is None:
        return False
    fn(0)
    return True
