"""Frame ranges: parsing ``A-B``, numbering output paths, and baking a range into a VDB sequence.

Output paths number frames as Blender does: a run of ``#`` is replaced by
the frame number padded to that many digits (``sky_####.vdb`` -> ``sky_0007.vdb``),
which is the name pattern Blender's Volume objects play as a sequence.
"""
from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from . import bake as bake_mod
from . import vdb

if TYPE_CHECKING:
    from .bake import BakeResult
    from .sky import Sky

_HASHES = re.compile(r"#+")


def parse_frames(text: str) -> range:
    """``"A-B"`` (inclusive) or ``"A"`` as a range of frames; raises ValueError with the reason."""
    m = re.fullmatch(r"\s*(-?\d+)\s*(?:(?:-|\.\.)\s*(-?\d+)\s*)?", str(text))
    if not m:
        raise ValueError(f"frames must look like A-B or A (whole numbers), got {text!r}")
    first = int(m.group(1))
    last = int(m.group(2)) if m.group(2) is not None else first
    if last < first:
        raise ValueError(f"frames {text!r}: the last frame must not be before the first")
    return range(first, last + 1)


def frame_path(pattern: str, frame: float, frame_count: int = 2) -> Path:
    """The path of one frame; a pattern without ``#`` is only allowed for a single frame."""
    pattern = str(pattern)
    runs = _HASHES.findall(Path(pattern).name)
    if not runs:
        if frame_count > 1:
            raise ValueError(f"output {pattern!r} has no #### for the frame number; use e.g. sky_####.vdb")
        return Path(pattern)
    if len(runs) > 1:
        raise ValueError(f"output {pattern!r}: use one run of # for the frame number")
    parent, name = Path(pattern).parent, Path(pattern).name
    width = len(runs[0])
    number = f"{frame:0{width}d}" if frame >= 0 else f"-{-frame:0{width}d}"
    return parent / _HASHES.sub(number, name)


def baked_frames(skies: list[tuple[float, Sky]], progress: Callable | None = None,
                 should_cancel: Callable[[], bool] | None = None) -> Iterator[tuple[float, Sky, BakeResult]]:
    """Bake (frame, sky) pairs in order, yielding (frame, sky, result); each genre whose inputs did not change
    is reused from the frame before.  ``progress(fraction, message)`` covers the whole range."""
    cache = bake_mod.BakeCache()
    for n, (frame, sky) in enumerate(skies):
        def frame_progress(fraction: float, message: str, n: int = n, frame: float = frame) -> None:
            if progress is not None:
                progress((n + fraction) / len(skies), f"frame {frame}: {message}")
        yield frame, sky, bake_mod.bake(sky, progress=frame_progress, should_cancel=should_cancel, cache=cache,
                                        velocity=sky.export.velocity)


def bake_frames(sky: Sky, frames: list[int], pattern: str, progress: Callable | None = None,
                should_cancel: Callable[[], bool] | None = None, on_frame: Callable | None = None) -> list[dict]:
    """Bake each frame of a sky and write it; see :func:`bake_skies`."""
    return bake_skies([(f, sky.at_frame(f)) for f in frames], pattern, progress, should_cancel, on_frame)


def bake_skies(skies: list[tuple[float, Sky]], pattern: str, progress: Callable | None = None,
               should_cancel: Callable[[], bool] | None = None, on_frame: Callable | None = None) -> list[dict]:
    """Bake (frame, sky) pairs (:func:`baked_frames`) and write each to its numbered path.

    ``on_frame(frame, path, result)`` after each write.  Returns a list of per-frame records (frame, path,
    seconds, parts evaluated and reused)."""
    paths = [vdb.check_output(frame_path(pattern, f, len(skies))) for f, _ in skies]
    records = []
    for (frame, sky, result), path in zip(baked_frames(skies, progress, should_cancel), paths):
        t0 = time.perf_counter()
        vdb.write(result, path, export=sky.export)
        records.append({"frame": frame, "path": str(path),
                        "seconds": result.stats["seconds"] + time.perf_counter() - t0,
                        "evaluated": result.stats["parts_evaluated"], "reused": result.stats["parts_reused"],
                        "voxels_active": result.stats["voxels_active"]})
        if on_frame is not None:
            on_frame(frame, path, result)
    return records
