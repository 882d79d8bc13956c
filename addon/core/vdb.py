"""Writing a bake to OpenVDB: grids ``density`` (sigma, 1/m) and ``mu``, world-space metres, atomic.

``Export`` options write for other tools instead: density scaled to a chosen maximum, lengths in centimetres,
a ``velocity`` grid from the winds; the metadata says what was done (``units``, ``density_scale``), and the
add-on's own reader undoes it (``render.volumes.from_vdb``)."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from . import atomic, bundled, levels
from . import bake as bake_mod
from .sky import UNITS, Export

if TYPE_CHECKING:
    from .bake import BakeResult
    from .sky import Sky


GENERATOR = "Multigenre Clouds"


def metadata(result: BakeResult, export: Export = Export(), density_scale: float = 1.0) -> dict[str, float | str]:
    sky = result.sky
    return {
        "generator": GENERATOR,
        "units": export.units,
        "density_scale": float(density_scale),
        "density_units": "normalised" if export.density_max > 0.0 else f"1/{export.units}",
        "model_version": bake_mod.MODEL_VERSION,
        "seed": int(sky.seed),
        "time_s": float(sky.time_s),
        "frame": float(sky.current_frame),
        "genres": ",".join(result.genres),
        "params_hash": result.params_hash,
        "voxel_size_m": float(sky.domain.voxel_size),
        "domain_voxels": ",".join(str(int(n)) for n in result.shape),
        "sky_name": sky.name,
    }


def _grid(vdb: ModuleType, name: str, origins: np.ndarray, bricks: np.ndarray, sky: Sky, units: str = "m",
          vector: bool = False) -> object:
    grid = vdb.Vec3SGrid((0.0, 0.0, 0.0)) if vector else vdb.FloatGrid(0.0)
    tolerance = (0.0, 0.0, 0.0) if vector else 0.0
    for (ox, oy, oz), brick in zip(origins, bricks):
        grid.copyFromArray(brick, ijk=(int(ox), int(oy), int(oz)), tolerance=tolerance)
    grid.prune(tolerance)
    scale = UNITS[units]
    h = sky.domain.voxel_size * scale
    transform = vdb.createLinearTransform(voxelSize=h)
    transform.postTranslate(tuple(float(o * scale + 0.5 * h) for o in sky.domain.origin))
    grid.transform = transform
    grid.name = name
    grid.gridClass = vdb.GridClass.UNKNOWN if vector else vdb.GridClass.FOG_VOLUME
    if vector:                  # cell-centred, world-space velocity (transforms like a displacement)
        grid.vectorType = vdb.VectorType.CONTRAVARIANT_RELATIVE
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


def write(result: BakeResult, path: Path, _write: Callable | None = None, export: Export = Export()) -> Path:
    """Write ``result`` to ``path`` atomically (``atomic.replace``): the file is read back and its grids' active
    voxels counted before it replaces ``path``; on any failure an existing ``path`` is left as it was.  A bake
    with levels of detail writes each level beside it (``levels.level_path``: sky.lod1.vdb, ...), all with one
    density scale."""
    path = check_output(path)
    if export.units not in UNITS:
        raise ValueError(f"export units must be one of {', '.join(UNITS)}, got {export.units!r}")
    outputs = [(outer, check_output(levels.level_path(path, level.number)), level) for level, outer in result.levels]
    sigma_max = max((float(r.sigma.max()) for r in [result] + [o for o, _, _ in outputs] if r.sigma.size),
                    default=0.0)
    scale = export.density_scale(sigma_max)
    for outer, level_file, level in outputs:
        _write_one(outer, level_file, _write, export, scale, level)
    return _write_one(result, path, _write, export, scale, result.level)


def _write_one(result: BakeResult, path: Path, _write: Callable | None, export: Export, scale: float,
               level: levels.Level | None = None) -> Path:
    vdb = bundled.openvdb()
    grids = [_grid(vdb, "density", result.origins, result.sigma * np.float32(scale), result.sky, export.units),
             _grid(vdb, "mu", result.origins, result.mu, result.sky, export.units)]
    if export.velocity:
        if result.velocity is None:
            raise ValueError("a velocity grid needs the bake's winds: bake with velocity=True")
        grids.append(_grid(vdb, "velocity", result.origins, result.velocity * np.float32(UNITS[export.units]),
                           result.sky, export.units, vector=True))
    expected = {g.name: g.activeVoxelCount() for g in grids}

    def write_to(tmp: Path) -> None:
        meta = metadata(result, export, scale)
        if level is not None:
            meta.update(levels.metadata(level))
        (_write or vdb.write)(str(tmp), grids=grids, metadata=meta)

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
