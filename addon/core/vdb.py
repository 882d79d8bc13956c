"""Writing a bake to OpenVDB: grids ``density`` (sigma, 1/m) and ``mu``, world-space metres, atomic."""
from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from . import bake as bake_mod
from . import bundled

if TYPE_CHECKING:
    from .bake import BakeResult
    from .sky import Sky


GENERATOR = "Multigenre Clouds"
_UMASK = os.umask(0o022)
os.umask(_UMASK)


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


def write(result: BakeResult, path: Path, _write: Callable | None = None) -> Path:
    """Write ``result`` to ``path`` atomically: a temporary file in the same folder, then a rename.

    On any failure the temporary file is removed and an existing ``path`` is left as it was."""
    vdb = bundled.openvdb()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        grids = [_grid(vdb, "density", result.origins, result.sigma, result.sky),
                 _grid(vdb, "mu", result.origins, result.mu, result.sky)]
        (_write or vdb.write)(tmp, grids=grids, metadata=metadata(result))
        del grids
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)       # mkstemp makes it private; the file is for other tools too
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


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
