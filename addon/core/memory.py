"""The machine's memory: its size, for the budgets that refuse work before it is allocated, and zeroed arrays
the system may back with huge pages."""
from __future__ import annotations

import os

import numpy as np


def physical_bytes() -> float:
    """Physical memory of this machine in bytes (infinite where the system does not say)."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):     # Windows has no sysconf
        return float("inf")


def zeros(shape: int | tuple[int, ...] | list[int], dtype: type | np.dtype = np.float64) -> np.ndarray:
    """np.zeros that the system may back with huge pages (Linux): numpy advises them for its large np.empty
    arrays, not for the zeroed memory it takes from calloc.  The light solve's tally buffer (512 MB on the 400 km
    sky) was faulted in 4 kB at a time by the photons' first touches: a frame's page faults 370k against 123k
    on huge pages, its system time 2.5-2.8 s against 1.6 s (docs/measurements.md)."""
    out = np.empty(shape, dtype)
    out.fill(0)
    return out
