"""Rendering frames of a sky to numbered images, so that a re-run or another machine can take over.

A :class:`FrameJob` is everything a render of frames needs (picklable: a farm's workers receive it).  Each image
records in its metadata the job's *stamp* (a hash of the sky file, every file it reads, the render settings and
the program's sources) and its frame; a frame whose image exists, reads back whole and carries the same stamp and
frame is up to date and is not rendered again.  :func:`render_chunk` renders a contiguous run of frames in order,
reusing each genre's bake from the frame before while its inputs do not change; a frame that fails is recorded
with its error and the next frames go on.
"""
from __future__ import annotations

import dataclasses
import hashlib
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .core import atomic, bundled, sequence, sources_digest
from .core import bake as bake_mod
from .core import sky as sky_mod

STAMP_ATTRIBUTE = "multigenre:stamp"
FRAME_ATTRIBUTE = "multigenre:frame"


@dataclass(frozen=True)
class FrameJob:
    sky_path: Path
    pattern: str                        # output path with a run of # for the frame number (.exr or .png)
    frames: tuple                       # the frames asked for, in order
    width: int = 960
    height: int = 540
    mode: str = None                    # None: the sky file's [render]
    quality: str = None
    scattering: str = None
    procedural: bool = False
    overwrite: bool = False             # render frames that are up to date, too
    part_folder: str = None             # a folder of genre parts shared by all workers (core.bake.PartFolder)

    def bake_cache(self) -> bake_mod.BakeCache:
        return bake_mod.PartFolder(self.part_folder) if self.part_folder else bake_mod.BakeCache()

    def path(self, frame: int) -> Path:
        return sequence.frame_path(self.pattern, frame, len(self.frames))

    def stamp(self) -> str:
        """What an image of this job depends on, as a hash (the same on every machine with the same files)."""
        sky = sky_mod.load(self.sky_path)
        h = hashlib.sha256(b"multigenre-frames-1\0" + sources_digest().encode())
        settings = (self.width, self.height, self.mode, self.quality, self.scattering, self.procedural)
        h.update(repr(settings).encode())
        for path in [Path(self.sky_path)] + input_files(sky):
            h.update(b"\0" + Path(path).read_bytes())
        return h.hexdigest()[:32]


@dataclass
class FrameRecord:
    frame: int
    path: str
    status: str                         # rendered | up to date | failed
    seconds: float = 0.0                # bake, render and write
    bake_seconds: float = 0.0
    bakes_reused: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    error: str = ""                     # the failure, one line
    details: str = ""                   # its traceback


def input_files(sky: sky_mod.Sky) -> list[Path]:
    """Every file a sky reads besides the sky file: coverage maps and keys, the terrain, external volumes."""
    found = set()

    def walk(value: object) -> None:
        if isinstance(value, Path):
            found.add(value)
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            for f in dataclasses.fields(value):
                if f.name != "source":
                    walk(getattr(value, f.name))
        elif isinstance(value, (list, tuple)):
            for v in value:
                walk(v)
    walk(sky)
    return sorted(p for p in found if p.is_file())


def is_up_to_date(path: Path, stamp: str, frame: int) -> bool:
    """Whether ``path`` is a whole image of this job's ``frame`` (its metadata says so and its pixels read)."""
    if not Path(path).is_file():
        return False
    oiio = bundled.openimageio()
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        oiio.geterror()
        return False
    try:
        spec = inp.spec()
        if spec.getattribute(STAMP_ATTRIBUTE) != stamp or spec.getattribute(FRAME_ATTRIBUTE) != str(frame):
            return False
        return inp.read_image("float") is not None
    finally:
        inp.close()


def frames_to_render(job: FrameJob, stamp: str) -> list[int]:
    """The job's frames that are not up to date (all of them with ``overwrite``)."""
    if job.overwrite:
        return list(job.frames)
    return [f for f in job.frames if not is_up_to_date(job.path(f), stamp, f)]


def render_chunk(job: FrameJob, frames: list[int], stamp: str, on_frame: Callable | None = None,
                 progress: Callable | None = None) -> list[FrameRecord]:
    """Render ``frames`` (consecutive frames of the job, in order) and write each image with the job's stamp.

    Frames that are up to date are skipped (unless ``job.overwrite``); a frame that fails is recorded and the
    next one is rendered.  ``on_frame(record)`` after each frame; ``progress(frame, fraction)`` while rendering.
    """
    from .core.render import from_sky
    bundled.load_blender_libraries()
    sky = sky_mod.load(job.sky_path)
    settings = from_sky.settings(sky, mode=job.mode, quality=job.quality, scattering=job.scattering)
    settings.procedural = job.procedural
    cache = job.bake_cache()
    records = []
    for frame in frames:
        path = job.path(frame)
        t0 = time.perf_counter()
        if not job.overwrite and is_up_to_date(path, stamp, frame):
            record = FrameRecord(frame, str(path), "up to date")
        else:
            try:
                record = _render_frame(job, sky.at_frame(frame), settings, stamp, cache, progress)
            except (KeyboardInterrupt, SystemExit, bake_mod.BakeCancelled):
                raise
            except Exception as exc:            # recorded: the other frames go on
                cache = job.bake_cache()
                record = FrameRecord(frame, str(path), "failed", error=_one_line(exc),
                                     details=traceback.format_exc())
            record.seconds = time.perf_counter() - t0
        records.append(record)
        if on_frame is not None:
            on_frame(record)
    return records


def _render_frame(job: FrameJob, sky: sky_mod.Sky, settings: object, stamp: str, cache: bake_mod.BakeCache,
                  progress: Callable | None) -> FrameRecord:
    """Bake (reusing ``cache``), render and write one frame."""
    from .core.render import from_sky, image, renderer
    frame = sky.current_frame
    baked = bake_mod.bake(sky, cache=cache) if sky.genres else None
    scene = from_sky.scene(sky, baked=baked, procedural=job.procedural)
    out = renderer.render(scene, settings, job.width, job.height,
                          progress=(lambda f: progress(frame, f)) if progress else None)
    if not np.isfinite(out.rgb).all():
        raise ValueError("the render produced non-finite values")
    path = image.write(out, job.path(frame), exposure_ev=sky.render.exposure_ev, irradiance=sky.sun.irradiance,
                       attributes={STAMP_ATTRIBUTE: stamp, FRAME_ATTRIBUTE: str(frame)})
    reused = list(baked.stats["parts_reused"]) if baked is not None else []
    return FrameRecord(frame, str(path), "rendered", bake_seconds=baked.stats["seconds"] if baked else 0.0,
                       bakes_reused=reused,
                       warnings=[w for v in scene.volumes for w in v.warnings])


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if isinstance(exc, (ValueError, OSError)) else f"{type(exc).__name__}: {text}"


def chunks(frames: list[int], size: int) -> list[list[int]]:
    """Runs of consecutive frames of at most ``size`` frames each (a gap starts a new chunk)."""
    out = []
    for f in frames:
        if out and f == out[-1][-1] + 1 and len(out[-1]) < size:
            out[-1].append(f)
        else:
            out.append([f])
    return out


def frame_ranges(frames: list[int]) -> str:
    """``[1, 2, 3, 7]`` as ``1-3, 7``."""
    runs = chunks(sorted(frames), len(frames))
    return ", ".join(f"{c[0]}-{c[-1]}" if len(c) > 1 else f"{c[0]}" for c in runs)


def check_outputs(job: FrameJob) -> None:
    """Refuse, before any work, outputs that cannot be written (a folder, a path under a file)."""
    for f in job.frames:
        atomic.check_writable(job.path(f))
