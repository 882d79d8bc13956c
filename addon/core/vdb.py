"""Writing a bake to OpenVDB: grids ``density`` (sigma, 1/m) and ``mu``, world-space metres, atomic."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from . import atomic, bundled
from . import bake as bake_mod

if TYPE_CHECKING:
    from .bake import BakeResult
    from .sky import Sky


GENERATOR = "Multigenre Clouds"


def metadata(result: BakeResult) -> dict[str, float | str]:
    sky = result.sky
    return {
        "generator": GENERATOR,
        "units": "m",
        "model_version": bake_mod.MODEL_VERSION,
        "seed": int(sky.seed),
        "time_s": float(sky.time_s),
        "frame": float(sky.current_frame),
        "genres": ",".join(result.genres),
        "params_hash": result.params_hash,
        "voxel_size_m": float(sky.domain.voxel_size),
        "sky_name": sky.name,
    }


def _grid(vdb: ModuleType, name: str, origins: np.ndarray, bricks: np.ndarray, sky: Sky) -> object:
    grid = vdb.FloatGrid(0.0)
    for (ox, oy, oz), brick in zip(origins, bricks):
        grid.copyFromArray(brick, ijk=(int(ox), int(oy), int(oz)), tolerance=0.0)
    grid.prune(0.0)
    h = sky.domain.voxel_size
    transform = vdb.createLinearTransform(voxelSize=h)
    transform.postTranslate(tuple(float(o + 0.5 * h) for o in sky.domain.origin))
    grid.transform = transform
    grid.name = name
    grid.gridClass = vdb.GridClass.FOG_VOLUME
    return grid


def check_output(path: Path | str) -> Path:
    """Refuse, before any work, an output that is not a ``.vdb`` name, that would replace a file other than a VDB
    this add-on wrote, or whose folder cannot be written."""
    path = Path(path)
    if path.suffix.lower() != ".vdb":
        raise ValueError(f"{path}: a bake output must be a .vdb file")
    if path.is_dir():
        raise ValueError(f"{path} is a folder: give the bake a file name ending in .vdb")
    if path.exists():
        try:
            generator = bundled.openvdb().readMetadata(str(path)).get("generator")
        except Exception:
            generator = None
        if generator != GENERATOR:
            raise ValueError(f"{path} exists and is not a VDB written by {GENERATOR}: it is left alone (choose "
                             f"another output, or remove the file first)")
    try:
        atomic.check_writable(path)
    except atomic.OutputError as exc:
        raise ValueError(str(exc)) from None
    return path


def write(result: BakeResult, path: Path, _write: Callable | None = None) -> Path:
    """Write ``result`` to ``path`` atomically (``atomic.replace``): the file is read back and its grids' active
    voxels counted before it replaces ``path``; on any failure an existing ``path`` is left as it was."""
    path = check_output(path)
    vdb = bundled.openvdb()
    grids = [_grid(vdb, "density", result.origins, result.sigma, result.sky),
             _grid(vdb, "mu", result.origins, result.mu, result.sky)]
    expected = {g.name: g.activeVoxelCount() for g in grids}

    def write_to(tmp: Path) -> None:
        (_write or vdb.write)(str(tmp), grids=grids, metadata=metadata(result))

    def check(tmp: Path) -> None:
        try:
            written, _ = vdb.readAll(str(tmp))
        except Exception as exc:
            raise atomic.OutputError(f"cannot write {path}: the written file does not read back ({exc}); "
                                     f"is the disk full?") from exc
        counts = {g.name: g.activeVoxelCount() for g in written}
        if counts != expected:
            raise atomic.OutputError(f"cannot write {path}: the written file holds {counts}, not {expected}; "
                                     f"is the disk full?")
    return atomic.replace(path, write_to, check)


def read_dense(path: Path, shape: tuple[int, int, int] | None = None) -> tuple[dict[str, np.ndarray],
               dict[str, float | str]]:
    """Read ``density`` and ``mu`` back as dense arrays indexed from voxel (0, 0, 0), and the file metadata."""
    vdb = bundled.openvdb()
    grids, meta = vdb.readAll(str(path))
    out = {}
    for g in grids:
        if shape is None:
            lo, hi = g.evalActiveVoxelBoundingBox()
            dims = tuple(int(h) + 1 for h in hi) if g.activeVoxelCount() else (1, 1, 1)
        else:
            dims = shape
        arr = np.zeros(dims, np.float32)
        g.copyToArray(arr, ijk=(0, 0, 0))
        out[g.name] = arr
    return out, meta
