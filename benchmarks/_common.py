"""Timing and memory helpers shared by the benchmark scripts."""

from __future__ import annotations

import time
import tracemalloc
from collections.abc import Callable
from typing import Any


def timed(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    """Return ``(best wall time in s, last result)`` over ``repeat`` calls of ``fn``."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def peak_mb(fn: Callable[[], Any]) -> float:
    """Return the peak Python-heap allocation (MB, via tracemalloc) of one call of ``fn``.

    tracemalloc sees numpy buffers too (numpy reports them to it), but not memory
    that C libraries allocate behind numpy's back; whole-process peaks are
    measured with ``resource.getrusage`` in subprocesses where that matters.
    """
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


def peak_rss_mb() -> float:
    """Peak resident memory of this process (MB): ``VmHWM`` from ``/proc/self/status``.

    Not ``resource.getrusage(RUSAGE_SELF).ru_maxrss``: Linux carries that high-water
    mark across fork and exec, so a fresh worker started from a large parent (such
    as ``run_all.py`` after other benchmarks) reports the parent's peak, not its own.
    ``VmHWM`` belongs to the process's current address space and starts afresh at exec.
    Falls back to ``ru_maxrss`` where ``/proc`` is absent.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux
