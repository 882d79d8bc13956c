"""Cloud volumes for the renderer, held sparse: sigma and mu in bricks, with an index-to-world transform.

A volume is a list of blocks of BRICK^3 voxels (a bake's bricks, a VDB file's leaves) inside an index box; memory
follows its clouds, not its box.  Any number of volumes are packed into flat arrays for the kernels
(``records.Clouds``): a pool of stored bricks of APRON^3 values each (a brick's voxels and the first layer of its
neighbours, so a trilinear lookup reads one brick), a brick index per volume, and the occupancy the march skips
empty space by.  A volume comes from a bake result, or from any ``.vdb`` file with a ``density`` grid (``mu`` is
optional and defaults to 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

from .. import levels, memory
from ..grid import BRICK
from ..sky import UNITS
from ..vdb import GENERATOR, read_grid, read_headers
from .records import TILE, VOLUME_LAYOUT, Clouds

if TYPE_CHECKING:
    from ..bake import BakeResult


APRON = BRICK + 1           # values per axis of a stored brick: its voxels and one layer of the next brick's
# Peak bytes per voxel of the blocks a volume is read as, up to a packed render: sigma and mu as read (8) and the
# pool they are packed into (8 x APRON^3 / BRICK^3 for the blocks themselves, more for their neighbours).
BYTES_PER_BLOCK_VOXEL = 24
# A file is read in cubes of this many voxels along each side (one lower internal node of a VDB tree).
READ_CHUNK = 16 * BRICK


def check_memory(blocks: int, budget_gb: float, what: str) -> None:
    """Refuse a volume whose blocks would not fit ``budget_gb`` once packed."""
    needed = float(blocks) * BRICK ** 3 * BYTES_PER_BLOCK_VOXEL
    _refuse_above(needed, budget_gb, f"{what}: its {blocks} blocks of cloud need about {needed / 2 ** 30:.3g} GiB "
                                     f"to render")


def _refuse_above(needed: float, budget_gb: float, need: str) -> None:
    """Raise ValueError, ``need`` first, where ``needed`` bytes exceed the budget or the machine's memory."""
    machine = memory.physical_bytes()
    if needed <= min(machine, budget_gb * 2 ** 30):
        return
    over = (f"more than this machine's memory ({machine / 2 ** 30:.1f} GiB)" if needed > machine else
            f"above the memory budget of {budget_gb:g} GiB; raise the budget (bake.memory_budget_gb) or")
    raise ValueError(f"{need}, {over} use coarser voxels")


@dataclass
class CloudVolume:
    """Clouds in blocks of BRICK^3 voxels at any place in an (nx, ny, nz) index box; the rest of the box is empty.
    Voxel (i, j, k) is centred at index (i, j, k); voxels of a block outside the box are not part of the volume."""
    shape: tuple[int, int, int]
    origins: np.ndarray         # (M, 3) int64: the index of each block's first voxel
    sigma: np.ndarray           # (M, BRICK, BRICK, BRICK) float32, 1/m, >= 0
    mu: np.ndarray              # same shape, in [0, 1]
    index_to_world: np.ndarray  # (4, 4) affine: world = M @ (i, j, k, 1), metres
    name: str = "volume"
    warnings: list[str] = field(default_factory=list)   # what was read under a stated rule (e.g. clipped)
    level: np.ndarray | None = None     # a level of detail's place (levels.record) when the file is one

    @classmethod
    def from_dense(cls, sigma: np.ndarray, mu: np.ndarray, index_to_world: np.ndarray,
                   name: str = "volume") -> CloudVolume:
        """The volume of dense (nx, ny, nz) grids, keeping the blocks that hold cloud."""
        origins, blocks = _blocks_of(np.asarray(sigma, np.float32))
        _, mu_blocks = _blocks_of(np.asarray(mu, np.float32), origins)
        return cls(tuple(int(n) for n in np.shape(sigma)), origins, blocks, mu_blocks,
                   np.asarray(index_to_world, float), name)

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """sigma and mu as dense (nx, ny, nz) arrays (small volumes only: tests, comparisons)."""
        pad = [n + 2 * BRICK for n in self.shape]
        sigma, mu = np.zeros(pad, np.float32), np.zeros(pad, np.float32)
        for origin, s, m in zip(self.origins, self.sigma, self.mu):
            lo = [int(o) + BRICK for o in origin]
            if all(0 <= a and a + BRICK <= n for a, n in zip(lo, pad)):
                sigma[lo[0]:lo[0] + BRICK, lo[1]:lo[1] + BRICK, lo[2]:lo[2] + BRICK] = s
                mu[lo[0]:lo[0] + BRICK, lo[1]:lo[1] + BRICK, lo[2]:lo[2] + BRICK] = m
        crop = tuple(slice(BRICK, BRICK + n) for n in self.shape)
        return sigma[crop], mu[crop]

    def active_voxels(self) -> int:
        return int(np.count_nonzero(self.sigma))

    def world_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned world box (min xyz, max xyz) where the trilinear sigma can be above 0: one voxel beyond
        the outer voxel centres (index -1 to n)."""
        n = np.array(self.shape, float)
        corners = np.array([[x, y, z, 1.0] for x in (-1.0, n[0]) for y in (-1.0, n[1]) for z in (-1.0, n[2])])
        w = corners @ self.index_to_world.T
        return w[:, :3].min(axis=0), w[:, :3].max(axis=0)

    def min_voxel_size(self) -> float:
        return float(np.linalg.norm(self.index_to_world[:3, :3], axis=0).min())

    def axis_voxel_size(self) -> np.ndarray:
        """World extent of one voxel along x, y and z."""
        return np.abs(self.index_to_world[:3, :3]).sum(axis=1)


def _blocks_of(dense: np.ndarray, origins: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The BRICK^3 blocks of a dense grid, from index (0, 0, 0): those holding a value above 0, or those at
    ``origins``."""
    b = [-(-n // BRICK) for n in dense.shape]
    padded = np.zeros([n * BRICK for n in b], np.float32)
    padded[tuple(slice(0, n) for n in dense.shape)] = dense
    blocks = padded.reshape(b[0], BRICK, b[1], BRICK, b[2], BRICK).transpose(0, 2, 4, 1, 3, 5)
    if origins is None:
        origins = np.argwhere(blocks.max(axis=(3, 4, 5)) > 0) * BRICK
    cells = origins // BRICK
    return origins.astype(np.int64), np.ascontiguousarray(blocks[cells[:, 0], cells[:, 1], cells[:, 2]])


def levels_of(volumes: list[CloudVolume]) -> list[np.ndarray]:
    """The places of the levels of detail among ``volumes`` (files that say they are levels), level 0 first
    (finest voxel first); empty when none is."""
    places = [v.level for v in volumes if v.level is not None]
    return sorted(places, key=lambda r: (r[levels.VOXEL], r[levels.X1] - r[levels.X0]))


def from_bake(result: BakeResult, budget_gb: float = 8.0) -> CloudVolume:
    """The bake's bricks in its domain's box (a VDB file of the bake reads back in the same box, ``from_vdb``)."""
    check_memory(len(result.origins), budget_gb, f"the sky {result.sky.name!r}")
    d = result.sky.domain
    m = np.eye(4)
    m[:3, :3] *= d.voxel_size
    m[:3, 3] = np.array(d.origin) + 0.5 * d.voxel_size
    return CloudVolume(tuple(int(n) for n in result.shape), np.asarray(result.origins, np.int64), result.sigma,
                       result.mu, m, result.sky.name)


def _scalar_float_grid(grid: object, path: Path | str, name: str) -> None:
    """Refuse a grid the renderer cannot read as sigma or mu, naming the file, the grid and its type."""
    kind = type(grid).__name__
    if kind not in ("FloatGrid", "DoubleGrid"):
        raise ValueError(f"{path}: the '{name}' grid is a {kind}; the renderer reads a scalar float grid "
                         f"(FloatGrid) there")


class _Range:
    """How many values of a grid were outside its bounds, and the range of those read."""

    def __init__(self, name: str, top: float) -> None:
        self.name, self.top = name, top
        self.outside, self.low, self.high = 0, np.inf, -np.inf

    def add(self, values: np.ndarray, path: Path | str) -> None:
        if not np.isfinite(values).all():
            raise ValueError(f"{path}: the '{self.name}' grid holds NaN or Inf values")
        self.outside += int(np.count_nonzero((values < 0.0) | (values > self.top)))
        self.low, self.high = min(self.low, float(values.min())), max(self.high, float(values.max()))

    def warning(self, path: Path | str) -> list[str]:
        if not self.outside:
            return []
        bounds = "[0, 1]" if self.top == 1.0 else "0 or above"
        return [f"{path}: {self.outside} voxels of the '{self.name}' grid are outside {bounds} (from "
                f"{self.low:.3g} to {self.high:.3g}); they are read as the nearest bound"]


def _chunks(grid: object, lo: tuple[int, ...], hi: tuple[int, ...]):  # noqa: ANN202
    """The READ_CHUNK-aligned cubes of the active box [lo, hi] in which ``grid``'s tree holds nodes or a tile
    other than 0: a probe of the tree's depth at one voxel skips a cube (and the 4096^3 top node around it) that
    the tree leaves to the background."""
    top = 4096
    accessor = grid.getConstAccessor()
    first = [(a // top) * top for a in lo]
    for tx in range(first[0], hi[0] + 1, top):
        for ty in range(first[1], hi[1] + 1, top):
            for tz in range(first[2], hi[2] + 1, top):
                if accessor.getValueDepth((tx, ty, tz)) < 0:
                    continue        # no top node: background over all of it
                for cx in range(max(tx, (lo[0] // READ_CHUNK) * READ_CHUNK), min(tx + top, hi[0] + 1), READ_CHUNK):
                    for cy in range(max(ty, (lo[1] // READ_CHUNK) * READ_CHUNK), min(ty + top, hi[1] + 1),
                                    READ_CHUNK):
                        for cz in range(max(tz, (lo[2] // READ_CHUNK) * READ_CHUNK), min(tz + top, hi[2] + 1),
                                        READ_CHUNK):
                            depth = accessor.getValueDepth((cx, cy, cz))
                            if depth < 0 or (depth <= 1 and accessor.getValue((cx, cy, cz)) == 0.0):
                                continue
                            yield cx, cy, cz


def _read_blocks(density: object, mu_grid: object | None, lo: tuple[int, ...], hi: tuple[int, ...],
                 path: Path | str, budget_gb: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """The blocks (origins relative to ``lo``, sigma, mu) of the active box [lo, hi], a chunk at a time; values
    outside the box are left out (the box bounds what the file holds)."""
    origins, sigmas, mus = [], [], []
    ranges = {"density": _Range("density", np.inf), "mu": _Range("mu", 1.0)}
    count = 0
    for corner in _chunks(density, lo, hi):
        dims = tuple(min(READ_CHUNK, h + 1 - c) for c, h in zip(corner, hi))
        s = np.zeros(dims, np.float32)
        density.copyToArray(s, ijk=corner)
        inside = tuple(slice(max(0, a - c), None) for a, c in zip(lo, corner))
        ranges["density"].add(s[inside], path)
        m = np.ones(dims, np.float32)
        if mu_grid is not None:
            m[:] = 0.0
            mu_grid.copyToArray(m, ijk=corner)
            ranges["mu"].add(m[inside], path)
        outside = np.ones(dims, bool)
        outside[inside] = False
        s[outside] = 0.0
        offsets, blocks = _blocks_of(np.clip(s, 0.0, None))
        if not len(offsets):
            continue
        count += len(offsets)
        check_memory(count, budget_gb, str(path))
        _, mu_blocks = _blocks_of(m, offsets)
        origins.append(offsets + np.array(corner) - np.array(lo))
        sigmas.append(blocks)
        mus.append(np.clip(mu_blocks, 0.0, 1.0))
    warnings = ranges["density"].warning(path) + ranges["mu"].warning(path)
    if not origins:
        return (np.zeros((0, 3), np.int64), np.zeros((0, BRICK, BRICK, BRICK), np.float32),
                np.zeros((0, BRICK, BRICK, BRICK), np.float32), warnings)
    return np.concatenate(origins), np.concatenate(sigmas), np.concatenate(mus), warnings


def _domain_voxels(meta: dict) -> tuple[int, int, int] | None:
    """The bake's domain in voxels from a file's ``domain_voxels`` (vdb.metadata); None without it."""
    try:
        shape = tuple(int(v) for v in str(meta["domain_voxels"]).split(","))
    except (KeyError, ValueError):
        return None
    return shape if len(shape) == 3 and min(shape) > 0 else None


def from_vdb(path: Path | str, world_from_file: np.ndarray | None = None, density_scale: float = 1.0,
             budget_gb: float = 8.0) -> CloudVolume:
    """Read ``density`` (and ``mu`` if present) from a VDB file; ``world_from_file`` (4x4) places it in metres.

    Only those two grids are read, after the file's statistics say they fit ``budget_gb``; they are copied a
    chunk at a time and kept as the blocks that hold cloud, so memory follows their active voxels.  Errors name
    the file: one that is not a readable VDB, a density or mu grid that is not a scalar float
    grid, NaN or Inf values, or more cloud than ``budget_gb`` GiB can render."""
    if not Path(path).is_file():
        raise ValueError(f"{path}: no such VDB file")
    unreadable = f"{path}: not a readable VDB file (truncated or corrupted?)"
    try:
        headers, meta = read_headers(path)
    except ValueError as exc:
        raise ValueError(f"{unreadable}: {exc}") from exc
    if "density" not in headers:
        raise ValueError(f"{path}: no 'density' grid (grids: {', '.join(headers) or 'none'})")
    names = [name for name in ("density", "mu") if name in headers]
    # OpenVDB holds a grid's tree whole once read: a 1.4 GB file of active tiles took 17-19 GB and 31-71 s.
    tree_bytes = float(sum(int(headers[name].get("file_mem_bytes", 0)) for name in names))
    _refuse_above(tree_bytes, budget_gb, f"{path}: its grids {', '.join(names)} need about "
                                         f"{tree_bytes / 2 ** 30:.3g} GiB once read")
    try:
        density = read_grid(path, "density")
        mu_grid = read_grid(path, "mu") if "mu" in headers else None
    except ValueError as exc:
        raise ValueError(f"{unreadable}: {exc}") from exc
    _scalar_float_grid(density, path, "density")
    if mu_grid is not None:
        _scalar_float_grid(mu_grid, path, "mu")
    ours = meta.get("generator") == GENERATOR
    domain = _domain_voxels(meta) if ours else None
    if density.activeVoxelCount() == 0:
        lo, hi = (0, 0, 0), (0, 0, 0)
    elif domain is not None:
        # A bake's file reads back in its domain's box, as the bake renders (the light solve and the shadow
        # volume span the volumes' boxes, and the sparse tables' bricks start at a box's corner).
        lo, hi = (0, 0, 0), tuple(n - 1 for n in domain)
    else:
        lo, hi = (tuple(int(v) for v in corner) for corner in density.evalActiveVoxelBoundingBox())
    origins, sigma, mu, warnings = _read_blocks(density, mu_grid, lo, hi, path, budget_gb)
    t = density.transform
    o = np.array(t.indexToWorld(tuple(float(v) for v in lo)))
    m = np.eye(4)
    for axis in range(3):
        e = [float(v) for v in lo]
        e[axis] += 1.0
        m[:3, axis] = np.array(t.indexToWorld(tuple(e))) - o
    m[:3, 3] = o
    # A file the add-on wrote for other tools (sky.Export) says how: back to metres and sigma in 1/m.
    if ours:
        m[:3, :] /= UNITS.get(str(meta.get("units", "m")), 1.0)
        density_scale /= float(meta.get("density_scale", 1.0)) or 1.0
    if world_from_file is not None:
        m = np.asarray(world_from_file, float) @ m
    shape = tuple(int(b - a) + 1 for a, b in zip(lo, hi))
    if density_scale != 1.0:
        sigma = sigma * np.float32(density_scale)
    place = levels.from_metadata(meta, world_from_file) if ours else None
    return CloudVolume(shape, origins, sigma, mu, m, str(path), warnings, place)


@dataclass
class PackedVolumes:
    """Volumes flattened for the kernels (``clouds``), with what the renderer derives its steps from."""
    clouds: Clouds
    min_voxel: float        # the finest voxel size of any volume
    count: int
    axis_voxel: np.ndarray  # finest voxel extent along each world axis


def stored_dims(shape: tuple[int, ...]) -> tuple[int, ...]:
    """Stored bricks along each axis: brick b serves the lookups whose lower corner i0 has i0 + 1 in
    [b BRICK, (b + 1) BRICK), for i0 from -1 (the margin before voxel 0) to n - 1."""
    return tuple(n // BRICK + 1 for n in shape)


def occupancy_dims(shape: tuple[int, ...]) -> tuple[int, ...]:
    """Occupancy bricks along each axis: brick b covers voxels [b BRICK, (b + 1) BRICK)."""
    return tuple(-(-n // BRICK) for n in shape)


@njit(inline="always", cache=True)
def _voxel(origins: np.ndarray, m: int, n: int, shape: tuple[int, int, int]) -> tuple[int, int, int, int, int, int,
                                                                                        bool]:
    """Voxel n (0 to BRICK^3 - 1) of block m: its place (a, b, c) in the block, its index (i, j, k) in the box,
    and whether it lies inside the box."""
    a, b, c = n // (BRICK * BRICK), (n // BRICK) % BRICK, n % BRICK
    i, j, k = origins[m, 0] + a, origins[m, 1] + b, origins[m, 2] + c
    return a, b, c, i, j, k, 0 <= i < shape[0] and 0 <= j < shape[1] and 0 <= k < shape[2]


@njit(cache=True)
def _touched(origins: np.ndarray, sigma: np.ndarray, shape: tuple[int, int, int], stored: np.ndarray,
             occupied: np.ndarray) -> None:
    """The bricks each block's voxels with sigma > 0 reach, as flat keys over each kind's brick box (-1: none):
    stored (M, 27), the stored bricks holding the voxel (those of shifted index i + 1 from (i + 1 - 1) // BRICK to
    (i + 1) // BRICK: a voxel on a brick's first face is also the brick before's apron); occupied (M, 27), the
    occupancy bricks within one voxel of it (the trilinear reach).  A block reaches 3 bricks of each kind along
    each axis at most, from (origin - 1) // BRICK."""
    nx, ny, nz = shape
    sy, sz = ny // BRICK + 1, nz // BRICK + 1
    bx, by, bz = -(-nx // BRICK), -(-ny // BRICK), -(-nz // BRICK)
    for m in range(origins.shape[0]):
        base = (origins[m, 0] - 1) // BRICK, (origins[m, 1] - 1) // BRICK, (origins[m, 2] - 1) // BRICK
        reach_s = np.zeros((3, 3, 3), np.bool_)
        reach_o = np.zeros((3, 3, 3), np.bool_)
        for n in range(BRICK ** 3):
            a, b, c, i, j, k, inside = _voxel(origins, m, n, shape)
            if not inside or not sigma[m, a, b, c] > 0.0:
                continue
            for si in range(i // BRICK, (i + 1) // BRICK + 1):
                for sj in range(j // BRICK, (j + 1) // BRICK + 1):
                    for sk in range(k // BRICK, (k + 1) // BRICK + 1):
                        reach_s[si - base[0], sj - base[1], sk - base[2]] = True
            for oi in range(max(i - 1, 0) // BRICK, min(i + 1, bx * BRICK - 1) // BRICK + 1):
                for oj in range(max(j - 1, 0) // BRICK, min(j + 1, by * BRICK - 1) // BRICK + 1):
                    for ok in range(max(k - 1, 0) // BRICK, min(k + 1, bz * BRICK - 1) // BRICK + 1):
                        reach_o[oi - base[0], oj - base[1], ok - base[2]] = True
        for n in range(27):
            a, b, c = n // 9, (n // 3) % 3, n % 3
            i, j, k = base[0] + a, base[1] + b, base[2] + c
            stored[m, n] = (i * sy + j) * sz + k if reach_s[a, b, c] else -1
            occupied[m, n] = (i * by + j) * bz + k if reach_o[a, b, c] else -1


def _table(keys: np.ndarray, dims: tuple[int, ...], values: np.ndarray,
           empty: int) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """A two-level table of bricks: tiles of TILE^3 bricks over ``dims`` (each its row of entries, -1 if none of
    its bricks is a key), and the rows, ``values`` at the ``keys`` (flat brick keys, sorted) and ``empty`` at the
    other bricks of each row."""
    tile_dims = tuple(-(-n // TILE) for n in dims)
    tiles = np.full(int(np.prod(tile_dims)), -1, np.int32)
    bricks = np.unravel_index(keys, dims)
    tile_keys = np.ravel_multi_index(tuple(b // TILE for b in bricks), tile_dims)
    used, row = np.unique(tile_keys, return_inverse=True)
    tiles[used] = np.arange(len(used), dtype=np.int32)
    entries = np.full((len(used), TILE ** 3), empty, values.dtype)
    local = ((bricks[0] % TILE) * TILE + bricks[1] % TILE) * TILE + bricks[2] % TILE
    entries[row, local] = values
    return tiles, entries, tile_dims


@njit(inline="always", cache=True)
def _entry(tiles: np.ndarray, entries: np.ndarray, offset: int, tile_y: int, tile_z: int, i: int, j: int,
           k: int) -> int:
    """The table's entry for brick (i, j, k), -1 where its tile has no row."""
    row = tiles[offset + ((i // TILE) * tile_y + j // TILE) * tile_z + k // TILE]
    if row < 0:
        return -1
    return entries[row, ((i % TILE) * TILE + j % TILE) * TILE + k % TILE]


@njit(cache=True)
def _fill(origins: np.ndarray, sigma: np.ndarray, mu: np.ndarray, shape: tuple[int, int, int], tiles: np.ndarray,
          entries: np.ndarray, tile_dims: tuple[int, int, int], base: int, pool_sigma: np.ndarray,
          pool_mu: np.ndarray) -> None:
    """Write each voxel with sigma > 0 into the stored bricks that hold it (``_touched``; the table's entry -
    base), at local index i + 1 - BRICK b along each axis (0 to BRICK)."""
    for m in range(origins.shape[0]):
        for n in range(BRICK ** 3):
            a, b, c, i, j, k, inside = _voxel(origins, m, n, shape)
            s = sigma[m, a, b, c]
            if not inside or not s > 0.0:
                continue
            u = mu[m, a, b, c]
            for bi in range(i // BRICK, (i + 1) // BRICK + 1):
                for bj in range(j // BRICK, (j + 1) // BRICK + 1):
                    for bk in range(k // BRICK, (k + 1) // BRICK + 1):
                        row = _entry(tiles, entries, 0, tile_dims[1], tile_dims[2], bi, bj, bk) - base
                        pool_sigma[row, i + 1 - BRICK * bi, j + 1 - BRICK * bj, k + 1 - BRICK * bk] = s
                        pool_mu[row, i + 1 - BRICK * bi, j + 1 - BRICK * bj, k + 1 - BRICK * bk] = u


class _Packed(NamedTuple):
    """One volume's part of a Clouds record."""
    pool_sigma: np.ndarray
    pool_mu: np.ndarray
    index_tiles: np.ndarray
    index_bricks: np.ndarray
    index_dims: tuple
    occupancy_tiles: np.ndarray
    occupancy: np.ndarray
    occupancy_dims: tuple
    occupied: np.ndarray        # flat keys of the occupancy bricks (over occupancy_dims of the volume's shape)


def _pack_one(v: CloudVolume, base: int) -> _Packed:
    """One volume's stored bricks (numbered from ``base``) and tables."""
    if not np.isfinite(v.sigma).all():
        raise ValueError(f"{v.name}: sigma contains NaN or Inf")
    origins = np.ascontiguousarray(v.origins, np.int64).reshape(-1, 3)
    sigma = np.ascontiguousarray(v.sigma, np.float32).reshape(-1, BRICK, BRICK, BRICK)
    shape = tuple(int(n) for n in v.shape)
    stored = np.empty((len(origins), 27), np.int64)
    occupied = np.empty((len(origins), 27), np.int64)
    _touched(origins, sigma, shape, stored, occupied)
    stored = np.unique(stored[stored >= 0])
    occupied = np.unique(occupied[occupied >= 0])
    index_tiles, index_bricks, index_dims = _table(stored, stored_dims(shape),
                                                   base + np.arange(len(stored), dtype=np.int32), -1)
    occupancy_tiles, occupancy, tile_dims = _table(occupied, occupancy_dims(shape), np.ones(len(occupied), np.uint8),
                                                   0)
    pool_sigma = np.zeros((len(stored), APRON, APRON, APRON), np.float32)
    pool_mu = np.zeros_like(pool_sigma)
    _fill(origins, sigma, np.ascontiguousarray(v.mu, np.float32).reshape(sigma.shape), shape, index_tiles,
          index_bricks, index_dims, base, pool_sigma, pool_mu)
    return _Packed(pool_sigma, pool_mu, index_tiles, index_bricks, index_dims, occupancy_tiles, occupancy,
                   tile_dims, occupied)


def _alone_columns(volumes: list[CloudVolume], parts: list[_Packed]) -> list[np.ndarray]:
    """Per volume, its tile columns (ox, oy) over which no later volume has an occupied brick (Clouds.alone): 1
    there.  A brick counts over the columns its box (with the margin of its edge voxels) covers in any height."""
    corners = np.array([[i, j, c] for i in (0, 1) for j in (0, 1) for c in (0, 1)])
    out = []
    for k, (v, part) in enumerate(zip(volumes, parts)):
        ox, oy = part.occupancy_dims[0], part.occupancy_dims[1]
        shared = np.zeros((ox + 1, oy + 1), np.int64)     # a 2-D difference array of the columns covered
        to_index = np.linalg.inv(v.index_to_world)
        for w, later in zip(volumes[k + 1:], parts[k + 1:]):
            b = np.stack(np.unravel_index(later.occupied, occupancy_dims(w.shape)), axis=1)
            index = (BRICK * b[:, None, :] - 1 + corners * (BRICK + 1)).astype(float)  # each brick's box corners
            m = to_index @ w.index_to_world
            f = index @ m[:3, :3].T + m[:3, 3] + 0.5          # in volume k's shifted index
            lo, hi = f.min(axis=1)[:, :2], f.max(axis=1)[:, :2]
            n = np.array(v.shape[:2])
            keep = np.all((hi >= -0.5) & (lo <= n + 0.5), axis=1)
            x0, y0 = (np.clip(np.floor(lo[keep]), 0, n - 1).astype(np.int64) // (BRICK * TILE)).T
            x1, y1 = (np.clip(np.floor(hi[keep]), 0, n - 1).astype(np.int64) // (BRICK * TILE)).T
            np.add.at(shared, (x0, y0), 1)
            np.add.at(shared, (x1 + 1, y0), -1)
            np.add.at(shared, (x0, y1 + 1), -1)
            np.add.at(shared, (x1 + 1, y1 + 1), 1)
        covered = shared.cumsum(axis=0).cumsum(axis=1)[:ox, :oy]
        out.append((covered == 0).astype(np.uint8).ravel())
    return out


def pack(volumes: list[CloudVolume]) -> PackedVolumes:
    """The volumes as one Clouds record.  Memory follows the blocks: the pool of stored bricks, and 8 bytes per
    TILE^3 bricks (32^3 voxels) of each box for its tables' tiles."""
    parts, layout, inv = [], [], []
    base = index_offset = occupancy_offset = alone_offset = rows = occupancy_rows = 0
    for v in volumes:
        part = _pack_one(v, base)
        # The tables' rows are numbered across volumes, as are the stored bricks.
        part = part._replace(index_tiles=np.where(part.index_tiles >= 0, part.index_tiles + rows, -1),
                             occupancy_tiles=np.where(part.occupancy_tiles >= 0,
                                                      part.occupancy_tiles + occupancy_rows, -1))
        parts.append(part)
        layout.append((*v.shape, index_offset, *part.index_dims, occupancy_offset, *part.occupancy_dims,
                       alone_offset))
        alone_offset += part.occupancy_dims[0] * part.occupancy_dims[1]
        inv.append(np.linalg.inv(v.index_to_world)[:3, :])
        base += len(part.pool_sigma)
        rows += len(part.index_bricks)
        occupancy_rows += len(part.occupancy)
        index_offset += part.index_tiles.size
        occupancy_offset += part.occupancy_tiles.size
    if volumes:
        bounds = [v.world_bounds() for v in volumes]
        box_min = np.min([b[0] for b in bounds], axis=0)
        box_max = np.max([b[1] for b in bounds], axis=0)
        min_voxel = min(v.min_voxel_size() for v in volumes)
        axis_voxel = np.min([v.axis_voxel_size() for v in volumes], axis=0)
    else:
        box_min, box_max, min_voxel, axis_voxel = np.zeros(3), np.zeros(3), 1.0, np.ones(3)

    def cat(name: str, dt: type, row: int = 0) -> np.ndarray:
        arrays = [getattr(p, name).reshape(-1, *([row] if row else [])) for p in parts]
        if not arrays or not sum(len(a) for a in arrays):
            return np.zeros((1, row) if row else 1, dt)
        return np.ascontiguousarray(np.concatenate(arrays), dt)
    clouds = Clouds(cat("pool_sigma", np.float32), cat("pool_mu", np.float32), cat("index_tiles", np.int32),
                    cat("index_bricks", np.int32, TILE ** 3), cat("occupancy_tiles", np.int32),
                    cat("occupancy", np.uint8, TILE ** 3), np.array(layout, VOLUME_LAYOUT),
                    np.array(inv, np.float64).reshape(-1, 3, 4),
                    np.array([v.min_voxel_size() for v in volumes], np.float64),
                    np.asarray(box_min, float), np.asarray(box_max, float),
                    np.concatenate(_alone_columns(volumes, parts)) if volumes else np.zeros(1, np.uint8))
    return PackedVolumes(clouds, min_voxel, len(volumes), axis_voxel)


@njit(inline="always", cache=True)
def _index(m: np.ndarray, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Fractional voxel index of a world point, through one volume's world-to-index transform."""
    return (m[0, 0] * x + m[0, 1] * y + m[0, 2] * z + m[0, 3],
            m[1, 0] * x + m[1, 1] * y + m[1, 2] * z + m[1, 3],
            m[2, 0] * x + m[2, 1] * y + m[2, 2] * z + m[2, 3])


@njit(inline="always", cache=True)
def _alone(clouds: Clouds, v: np.void, fx: float, fy: float) -> bool:
    """Whether no volume after v holds cloud over the tile column of shifted index (fx, fy) (Clouds.alone)."""
    size = BRICK * TILE
    return clouds.alone[v.alone_offset + _brick_of(fx, v.nx, size) * v.oy + _brick_of(fy, v.ny, size)] != 0


@njit(inline="always", cache=True)
def _trilinear(clouds: Clouds, v: np.void, fi: float, fj: float, fk: float) -> tuple[float, float]:
    """sigma and sigma times mu at fractional index (fi, fj, fk) of volume v, trilinear (0 where not stored)."""
    i0, j0, k0 = int(np.floor(fi)), int(np.floor(fj)), int(np.floor(fk))
    if i0 >= v.nx or j0 >= v.ny or k0 >= v.nz:
        return 0.0, 0.0             # on the far face: every corner lies outside
    ti, tj, tk = fi - i0, fj - j0, fk - k0
    p, q, r = i0 + 1, j0 + 1, k0 + 1
    brick = _entry(clouds.index_tiles, clouds.index_bricks, v.index_offset, v.iy, v.iz, p // BRICK, q // BRICK,
                   r // BRICK)
    if brick < 0:
        return 0.0, 0.0
    first = ((brick * APRON + p % BRICK) * APRON + q % BRICK) * APRON + r % BRICK
    s = 0.0
    sm = 0.0
    for c in range(8):         # the 8 corners, all in the stored brick (0 where there is no cloud)
        di, dj, dk = c & 1, (c >> 1) & 1, (c >> 2) & 1
        w = (ti if di else 1.0 - ti) * (tj if dj else 1.0 - tj) * (tk if dk else 1.0 - tk)
        idx = first + (di * APRON + dj) * APRON + dk
        sigma = clouds.sigma[idx]
        s += w * sigma
        sm += w * sigma * clouds.mu[idx]
    return s, sm


@njit(cache=True, _nrt=False)
def sample(clouds: Clouds, x: float, y: float, z: float) -> tuple[float, float]:
    """Total sigma and sigma-weighted mu at a world point, trilinear, over the volumes (0 outside) up to the first
    that holds the point's column alone; voxels not stored count as 0."""
    total = 0.0
    weighted = 0.0
    for k in range(clouds.layout.shape[0]):
        fi, fj, fk = _index(clouds.world_to_index[k], x, y, z)
        v = clouds.layout[k]
        if fi < -1.0 or fj < -1.0 or fk < -1.0 or fi > v.nx or fj > v.ny or fk > v.nz:
            continue
        s, sm = _trilinear(clouds, v, fi, fj, fk)
        total += s
        weighted += sm
        if _alone(clouds, v, fi + 0.5, fj + 0.5):
            break
    return total, (weighted / total if total > 0.0 else 0.0)


@njit(inline="always", cache=True)
def _brick_of(f: float, n: int, size: int) -> int:
    """The brick (or tile) of ``size`` cells holding shifted index f in [-0.5, n + 0.5]: the margin of one
    voxel's trilinear reach beyond the volume belongs to the edge brick."""
    return min(max(int(f), 0), n - 1) // size


@njit(inline="always", cache=True)
def _cell_exit(f: float, g: float, n: int, cell: int, size: int) -> float:
    """Distance along the ray (g: shifted index per metre) to leave cell ``cell`` of ``size`` along one axis; the
    edge cells reach over the margin, to -0.5 and n + 0.5."""
    lo = cell * size if cell > 0 else -0.5
    hi = (cell + 1) * size if (cell + 1) * size < n else n + 0.5
    if g > 1e-300:
        return (hi - f) / g
    if g < -1e-300:
        return (lo - f) / g
    return np.inf


@njit(inline="always", cache=True)
def _reach_entry(f: tuple[float, float, float], g: tuple[float, float, float], n: tuple[int, int, int]) -> float:
    """Distance along the ray (g: shifted index per metre) to enter a volume's reach from shifted index f outside
    it (inf if it never does)."""
    t0, t1 = 0.0, np.inf
    for a in range(3):
        if abs(g[a]) < 1e-300:
            if f[a] < -0.5 or f[a] > n[a] + 0.5:
                return np.inf
        else:
            ta, tb = (-0.5 - f[a]) / g[a], (n[a] + 0.5 - f[a]) / g[a]
            if ta > tb:
                ta, tb = tb, ta
            t0, t1 = max(t0, ta), min(t1, tb)
    return t0 if t0 <= t1 else np.inf


@njit(inline="always", cache=True)
def _brick_exit(f: tuple[float, float, float], g: tuple[float, float, float], n: tuple[int, int, int],
                b: tuple[int, int, int], size: int) -> float:
    """Distance along the ray to leave the brick (or tile) b of ``size`` cells."""
    return min(_cell_exit(f[0], g[0], n[0], b[0], size), _cell_exit(f[1], g[1], n[1], b[1], size),
               _cell_exit(f[2], g[2], n[2], b[2], size))


@njit(cache=True, _nrt=False)
def brick_skip(clouds: Clouds, x: float, y: float, z: float, dx: float, dy: float,
               dz: float) -> tuple[bool, float]:
    """Whether any volume's brick at a world point holds cloud, and then the finest voxel size of those volumes
    (the march steps by it, so a volume of fine voxels does not slow the march through coarse ones); if none
    does, the distance along d to the nearest brick boundary (or volume entry) of any volume, which the march
    can skip without missing a cloud.  The volumes after one that holds the point's column alone
    (Clouds.alone) are not looked at: a skip ends inside that volume's tile, where they hold no cloud.  A ray that
    bends (the planet's curvature) takes the shorter skip of two lines (integrator.brick_step).

    A volume reaches one voxel beyond its outer voxel centres, where trilinear sigma falls to 0: shifted index
    f = index + 0.5 in [-0.5, n + 0.5]; the edge bricks hold that margin."""
    skip = np.inf
    voxel = np.inf
    occ = clouds.occupancy
    for k in range(clouds.layout.shape[0]):
        m = clouds.world_to_index[k]
        fx, fy, fz = _index(m, x, y, z)
        f = (fx + 0.5, fy + 0.5, fz + 0.5)
        g = (m[0, 0] * dx + m[0, 1] * dy + m[0, 2] * dz, m[1, 0] * dx + m[1, 1] * dy + m[1, 2] * dz,
             m[2, 0] * dx + m[2, 1] * dy + m[2, 2] * dz)
        v = clouds.layout[k]
        n = (v.nx, v.ny, v.nz)
        if f[0] < -0.5 or f[1] < -0.5 or f[2] < -0.5 or f[0] > n[0] + 0.5 or f[1] > n[1] + 0.5 or f[2] > n[2] + 0.5:
            skip = min(skip, _reach_entry(f, g, n))
            continue
        alone = _alone(clouds, v, f[0], f[1])
        bi, bj, bk = _brick_of(f[0], n[0], BRICK), _brick_of(f[1], n[1], BRICK), _brick_of(f[2], n[2], BRICK)
        row = clouds.occupancy_tiles[v.occupancy_offset + ((bi // TILE) * v.oy + bj // TILE) * v.oz + bk // TILE]
        if row >= 0:
            if occ[row, ((bi % TILE) * TILE + bj % TILE) * TILE + bk % TILE]:
                voxel = min(voxel, clouds.voxel_size[k])
                if alone:
                    break
                continue
            size = BRICK
        else:               # the whole tile is empty: skip to its boundary
            bi, bj, bk, size = bi // TILE, bj // TILE, bk // TILE, BRICK * TILE
        skip = min(skip, _brick_exit(f, g, n, (bi, bj, bk), size))
        if alone:
            break
    if voxel < np.inf:
        return True, voxel
    return False, skip


@njit(cache=True, _nrt=False)
def occupied(clouds: Clouds, x: float, y: float, z: float) -> bool:
    """Whether any volume's brick at a world point holds cloud (up to the first that holds its column alone)."""
    for k in range(clouds.layout.shape[0]):
        fi, fj, fk = _index(clouds.world_to_index[k], x, y, z)
        fi, fj, fk = fi + 0.5, fj + 0.5, fk + 0.5
        v = clouds.layout[k]
        if fi < -0.5 or fj < -0.5 or fk < -0.5 or fi > v.nx + 0.5 or fj > v.ny + 0.5 or fk > v.nz + 0.5:
            continue            # beyond the trilinear reach (see brick_skip)
        bi, bj, bk = _brick_of(fi, v.nx, BRICK), _brick_of(fj, v.ny, BRICK), _brick_of(fk, v.nz, BRICK)
        if _entry(clouds.occupancy_tiles, clouds.occupancy, v.occupancy_offset, v.oy, v.oz, bi, bj, bk) > 0:
            return True
        if _alone(clouds, v, fi, fj):
            break
    return False
