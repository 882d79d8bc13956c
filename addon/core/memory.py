"""The machine's memory, for the budgets that refuse work before it is allocated."""
from __future__ import annotations

import os


def physical_bytes() -> float:
    """Physical memory of this machine in bytes (infinite where the system does not say)."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):     # Windows has no sysconf
        return float("inf")
