"""Shared helpers for the benchmarks: best-of-N timing and the machine line for tables."""
import os
import platform
import time


def best_time(fn, repeats=5):
    """Best wall time of fn() over repeats (seconds): the least disturbed run on a shared machine."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def machine():
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import locomo
    return f"{cpu}, {os.cpu_count()} cores, locomo built for {locomo.SIMD}"
