"""The zeroed arrays the renderer's large fields are made of (core/memory.py)."""
import sys
from pathlib import Path

import numpy as np
import pytest

from addon.core import memory

THP = Path("/sys/kernel/mm/transparent_hugepage/enabled")


def _huge_bytes_at(address: int) -> int:
    """AnonHugePages of the mapping of this process that holds ``address``, in bytes."""
    inside = False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        head = line.split()[0]
        if "-" in head and not head.endswith(":"):
            start, end = (int(a, 16) for a in head.split("-"))
            inside = start <= address < end
        elif inside and head == "AnonHugePages:":
            return int(line.split()[1]) * 1024
    return 0


def test_zeros_are_zeros_of_the_shape_and_type_asked():
    for shape, dtype in ((7, np.float32), ((3, 4, 5), np.float64), ([2, 3], np.int16)):
        a = memory.zeros(shape, dtype)
        assert a.shape == np.zeros(shape).shape and a.dtype == dtype
        assert not a.any()
    assert memory.zeros((2, 2)).dtype == np.float64


@pytest.mark.skipif(not sys.platform.startswith("linux") or not THP.exists() or "[never]" in THP.read_text(),
                    reason="huge pages are Linux's transparent huge pages")
def test_a_large_zeroed_array_lies_on_huge_pages():
    a = memory.zeros(32 * 2**20, np.float32)          # 128 MB
    assert _huge_bytes_at(a.ctypes.data + a.nbytes // 2) > 0
