"""Writing a bake to OpenVDB: grids ``density`` (sigma, 1/m) and ``mu``, world-space metres, atomic.

``Export`` options write for other tools instead: density scaled to a chosen maximum, lengths in centimetres,
a ``velocity`` grid from the winds; the metadata says what was done (``units``, ``density_scale``), and the
add-on's own reader undoes it (``render.volumes.from_vdb``)."""
from __future__ import annotations

import struct
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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
MAGIC = 0x56444220              # "VDB " at the start of every OpenVDB file
UUID_VERSION = 218              # the first file version with today's header (a 36-character UUID)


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
    density scale, and replaces them all or none (a full disk had left new levels beside an old level 0)."""
    path = check_output(path)
    if export.units not in UNITS:
        raise ValueError(f"export units must be one of {', '.join(UNITS)}, got {export.units!r}")
    outputs = [(outer, check_output(levels.level_path(path, level.number)), level) for level, outer in result.levels]
    sigma_max = max((float(r.sigma.max()) for r in [result] + [o for o, _, _ in outputs] if r.sigma.size),
                    default=0.0)
    scale = export.density_scale(sigma_max)
    files = [_output(outer, level_file, _write, export, scale, level) for outer, level_file, level in outputs]
    return atomic.replace_all([_output(result, path, _write, export, scale, result.level), *files])[0]


def _output(result: BakeResult, path: Path, _write: Callable | None, export: Export, scale: float,
            level: levels.Level | None = None) -> atomic.Output:
    """The (path, write, check) of one level's file for atomic.replace_all.  Its grids are built when it is
    written and dropped after, so that a bake's levels are not all held as OpenVDB grids at once."""
    vdb = bundled.openvdb()
    if export.velocity and result.velocity is None:
        raise ValueError("a velocity grid needs the bake's winds: bake with velocity=True")
    expected: dict[str, int] = {}

    def write_to(tmp: Path) -> None:
        grids = [_grid(vdb, "density", result.origins, result.sigma * np.float32(scale), result.sky, export.units),
                 _grid(vdb, "mu", result.origins, result.mu, result.sky, export.units)]
        if export.velocity:
            grids.append(_grid(vdb, "velocity", result.origins, result.velocity * np.float32(UNITS[export.units]),
                               result.sky, export.units, vector=True))
        expected.update({g.name: g.activeVoxelCount() for g in grids})
        meta = metadata(result, export, scale)
        if level is not None:
            meta.update(levels.metadata(level))
        (_write or vdb.write)(str(tmp), grids=grids, metadata=meta)

    def check(tmp: Path) -> None:
        try:
            written, _ = read_all(tmp)
        except ValueError as exc:
            raise atomic.OutputError(f"cannot write {path}: the written file does not read back ({exc}); "
                                     f"is the disk full?") from exc
        counts = {g.name: g.activeVoxelCount() for g in written}
        if counts != expected:
            raise atomic.OutputError(f"cannot write {path}: the written file holds {counts}, not {expected}; "
                                     f"is the disk full?")
    return path, write_to, check


@contextmanager
def _short_errors() -> Iterator[None]:
    """OpenVDB's exceptions as a ValueError with a short reason (its messages can quote what it read)."""
    try:
        yield
    except Exception as exc:
        raise ValueError(str(exc)[:300]) from exc


def read_all(path: Path | str) -> tuple[list, dict]:
    """OpenVDB's readAll of ``path`` (its grids and metadata), once its layout holds (check_layout).  Raises
    ValueError, with a short reason, for a file that does not read."""
    check_layout(path)
    with _short_errors():
        return bundled.openvdb().readAll(str(path))


def read_headers(path: Path | str) -> tuple[dict[str, dict], dict]:
    """Each grid's metadata by name, its statistics among them (``file_mem_bytes``: its size once read), and the
    file's metadata, from the file's headers alone, once its layout holds (check_layout)."""
    check_layout(path)
    ov = bundled.openvdb()
    with _short_errors():
        return ({g.name: dict(g.metadata) for g in ov.readAllGridMetadata(str(path))},
                dict(ov.readMetadata(str(path))))


def read_grid(path: Path | str, name: str) -> object:
    """The grid ``name`` of the file, its other grids left unread."""
    with _short_errors():
        return bundled.openvdb().read(str(path), name)


def check_layout(path: Path | str) -> None:
    """Raise ValueError unless every length and offset in the file's header and grid descriptors lies inside the
    file.  OpenVDB's reader trusts them: a file cut short by a full disk held a name of 1.4 GB, which the reader
    spent 40 s and as much memory allocating before it failed.  Files older than UUID_VERSION, or written without
    grid offsets (streamed), are left to the reader."""
    size = Path(path).stat().st_size
    with open(path, "rb") as f:
        def take(n: int) -> bytes:
            data = f.read(n)
            if len(data) < n:
                raise ValueError(f"the file ends at byte {size}, inside its header")
            return data

        def number(form: str) -> int:
            return struct.unpack("<" + form, take(struct.calcsize(form)))[0]

        def skip_sized() -> None:           # a string or a metadata value: its uint32 size, then its bytes
            n = number("I")
            if n > size - f.tell():
                raise ValueError(f"a length of {n} bytes at byte {f.tell() - 4} runs past the file's end ({size})")
            f.seek(n, 1)

        if number("q") != MAGIC:
            raise ValueError("not an OpenVDB file")
        version, _, _ = number("I"), number("I"), number("I")      # file version, library major and minor
        has_offsets = take(1)[0]
        if version < UUID_VERSION or not has_offsets:
            return
        take(36)                                                    # the file's UUID
        for _ in range(number("i")):                                # metadata: name, type name, value
            skip_sized(), skip_sized(), skip_sized()
        for _ in range(number("i")):                                # grids: name, type, instance parent, offsets
            skip_sized(), skip_sized(), skip_sized()
            grid, block, end = number("q"), number("q"), number("q")
            if not f.tell() <= grid <= block <= end <= size:
                raise ValueError(f"a grid's offsets {grid}-{end} do not lie between its header and the file's "
                                 f"end ({size} bytes)")
            f.seek(end)


def read_dense(path: Path, shape: tuple[int, int, int] | None = None) -> tuple[dict[str, np.ndarray],
               dict[str, float | str]]:
    """Read ``density`` and ``mu`` back as dense arrays indexed from voxel (0, 0, 0), and the file metadata."""
    grids, meta = read_all(path)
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
