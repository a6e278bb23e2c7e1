"""Shared by the benchmark scripts: the median timer and the one-line machine description."""
from __future__ import annotations

import datetime as dt
import os
import platform
import time

import numpy as np


def median_ms(fn, runs: int) -> float:
    """Median wall time of ``fn()`` in ms over ``runs`` calls, after one warm-up call (caches, BVH)."""
    fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def machine() -> str:
    """``date, host arch cpu, N cpus, load`` for the README's benchmark lines."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{dt.datetime.now().astimezone().isoformat(timespec='seconds')}, {platform.node()} "
            f"{platform.machine()} {platform.processor() or platform.platform()}, {os.cpu_count()} cpus, "
            f"load {load:.1f}")
