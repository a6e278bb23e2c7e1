"""release_free_memory: freed heap memory that glibc keeps goes back to the OS."""
from __future__ import annotations

import os
import sys
import threading

import pytest

from rigor.core.memory import release_free_memory


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim and /proc are Linux's")
def test_freed_heap_memory_held_by_a_thread_arena_is_returned():
    """A worker thread allocates ~200 MB in 32 kB blocks (below the mmap threshold: heap memory of its own
    arena), keeps one small block after each, and frees the large ones: free() cannot shrink the heap past the
    small blocks, so the RSS stays up until the free pages are handed back."""
    held, before = [], {}

    def work():
        big = []
        for _ in range(6400):
            big.append(bytearray(32 * 1024))
            held.append(bytearray(64))  # pins: the freed blocks lie between them
        before["rss"] = _rss_bytes()
        del big

    t = threading.Thread(target=work)
    t.start()
    t.join()
    after_free = _rss_bytes()
    assert release_free_memory() is True
    after_trim = _rss_bytes()
    assert before["rss"] - after_free < 100e6  # free() alone gave back less than half
    assert after_free - after_trim > 150e6      # malloc_trim gave the rest back
    assert len(held) == 6400
