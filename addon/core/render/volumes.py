"""Cloud volumes for the renderer: dense sigma and mu grids with an index-to-world transform and brick occupancy.

Any number of volumes are packed into flat arrays so the kernels can take them together.  A volume comes from a
bake result, or from any ``.vdb`` file with a ``density`` grid (``mu`` is optional and defaults to 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from .. import bundled, memory
from ..grid import BRICK
from ..sky import UNITS
from ..vdb import GENERATOR
from .records import VOLUME_LAYOUT, Clouds

if TYPE_CHECKING:
    from ..bake import BakeResult


SUPER = 4                   # bricks per super-brick along each axis
# Peak bytes per voxel of a volume held dense, from reading it to a packed render: sigma and mu as read, their
# packed copies and the occupancy temporaries.  Measured 23 above the bake's own peak (a 600 x 600 x 175 sky,
# draft, both scattering models); the light solve and the shadow volume stay within their own caps.
DENSE_BYTES_PER_VOXEL = 32


def check_dense_memory(dims: tuple[int, ...], budget_gb: float, what: str,
                       advice: str = "crop the volume, coarsen its voxels") -> None:
    """Refuse a volume whose dense grids would not fit ``budget_gb``, before they are allocated."""
    needed = float(np.prod(dims, dtype=float)) * DENSE_BYTES_PER_VOXEL
    machine = memory.physical_bytes()
    if needed <= min(machine, budget_gb * 2 ** 30):
        return
    over = (f"more than this machine's memory ({machine / 2 ** 30:.1f} GiB); {advice}" if needed > machine else
            f"above the memory budget of {budget_gb:g} GiB; {advice}, or raise the budget (bake.memory_budget_gb)")
    raise ValueError(f"{what}: its voxels span {' x '.join(map(str, dims))}, which the renderer holds dense: "
                     f"about {needed / 2 ** 30:.1f} GiB, {over}")


@dataclass
class CloudVolume:
    sigma: np.ndarray           # (nx, ny, nz) float32, 1/m; index (i, j, k) is a voxel centre
    mu: np.ndarray              # same shape, in [0, 1]
    index_to_world: np.ndarray  # (4, 4) affine: world = M @ (i, j, k, 1), metres
    name: str = "volume"
    warnings: list[str] = field(default_factory=list)   # what was read under a stated rule (e.g. clipped)

    def world_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned world box (min xyz, max xyz) where the trilinear sigma can be above 0: one voxel beyond
        the outer voxel centres (index -1 to n)."""
        n = np.array(self.sigma.shape, float)
        corners = np.array([[x, y, z, 1.0] for x in (-1.0, n[0]) for y in (-1.0, n[1]) for z in (-1.0, n[2])])
        w = corners @ self.index_to_world.T
        return w[:, :3].min(axis=0), w[:, :3].max(axis=0)

    def min_voxel_size(self) -> float:
        return float(np.linalg.norm(self.index_to_world[:3, :3], axis=0).min())

    def axis_voxel_size(self) -> np.ndarray:
        """World extent of one voxel along x, y and z."""
        return np.abs(self.index_to_world[:3, :3]).sum(axis=1)


SKY_ADVICE = "use coarser voxels (domain.voxel_size) or a smaller domain"


def from_bake(result: BakeResult, budget_gb: float = 8.0) -> CloudVolume:
    check_dense_memory(result.shape, budget_gb, f"the sky {result.sky.name!r}", SKY_ADVICE)
    sigma, mu = result.dense()
    d = result.sky.domain
    m = np.eye(4)
    m[:3, :3] *= d.voxel_size
    m[:3, 3] = np.array(d.origin) + 0.5 * d.voxel_size
    return CloudVolume(np.ascontiguousarray(sigma), np.ascontiguousarray(mu), m, result.sky.name)


def _scalar_float_grid(grid: object, path: Path | str, name: str) -> None:
    """Refuse a grid the renderer cannot read as sigma or mu, naming the file, the grid and its type."""
    kind = type(grid).__name__
    if kind not in ("FloatGrid", "DoubleGrid"):
        raise ValueError(f"{path}: the '{name}' grid is a {kind}; the renderer reads a scalar float grid "
                         f"(FloatGrid) there")


def from_vdb(path: Path | str, world_from_file: np.ndarray | None = None, density_scale: float = 1.0,
             budget_gb: float = 8.0) -> CloudVolume:
    """Read ``density`` (and ``mu`` if present) from a VDB file; ``world_from_file`` (4x4) places it in metres.

    Errors name the file: one that is not a readable VDB, a density or mu grid that is not a scalar float grid,
    NaN or Inf values, or active voxels spread wider than ``budget_gb`` GiB can hold dense (the renderer holds the
    volume dense)."""
    vdb = bundled.openvdb()
    if not Path(path).is_file():
        raise ValueError(f"{path}: no such VDB file")
    try:
        grids, meta = vdb.readAll(str(path))
    except Exception as exc:
        raise ValueError(f"{path}: not a readable VDB file (truncated or corrupted?): {exc}") from exc
    by_name = {g.name: g for g in grids}
    if "density" not in by_name:
        raise ValueError(f"{path}: no 'density' grid (grids: {', '.join(by_name) or 'none'})")
    density = by_name["density"]
    _scalar_float_grid(density, path, "density")
    if density.activeVoxelCount() == 0:
        lo, hi = (0, 0, 0), (0, 0, 0)
    else:
        lo, hi = density.evalActiveVoxelBoundingBox()
    dims = tuple(int(b - a) + 1 for a, b in zip(lo, hi))
    check_dense_memory(dims, budget_gb, str(path))
    sigma = np.zeros(dims, np.float32)
    density.copyToArray(sigma, ijk=tuple(int(v) for v in lo))
    mu = np.ones(dims, np.float32)
    if "mu" in by_name:
        _scalar_float_grid(by_name["mu"], path, "mu")
        mu[:] = 0.0
        by_name["mu"].copyToArray(mu, ijk=tuple(int(v) for v in lo))
    warnings = []
    for name, values, top in (("density", sigma, np.inf), ("mu", mu, 1.0)):
        if not np.isfinite(values).all():
            raise ValueError(f"{path}: the '{name}' grid holds NaN or Inf values")
        outside = int(np.count_nonzero((values < 0.0) | (values > top)))
        if outside:
            bounds = "[0, 1]" if top == 1.0 else "0 or above"
            warnings.append(f"{path}: {outside} voxels of the '{name}' grid are outside {bounds} (from "
                            f"{values.min():.3g} to {values.max():.3g}); they are read as the nearest bound")
    t = density.transform
    o = np.array(t.indexToWorld(tuple(float(v) for v in lo)))
    m = np.eye(4)
    for axis in range(3):
        e = [float(v) for v in lo]
        e[axis] += 1.0
        m[:3, axis] = np.array(t.indexToWorld(tuple(e))) - o
    m[:3, 3] = o
    # A file the add-on wrote for other tools (sky.Export) says how: back to metres and sigma in 1/m.
    if meta.get("generator") == GENERATOR:
        m[:3, :] /= UNITS.get(str(meta.get("units", "m")), 1.0)
        density_scale /= float(meta.get("density_scale", 1.0)) or 1.0
    if world_from_file is not None:
        m = np.asarray(world_from_file, float) @ m
    return CloudVolume(np.clip(sigma * density_scale, 0.0, None), np.clip(mu, 0.0, 1.0), m, str(path), warnings)


@dataclass
class PackedVolumes:
    """Volumes flattened for the kernels (``clouds``), with what the renderer derives its steps from."""
    clouds: Clouds
    min_voxel: float        # the finest voxel size of any volume
    count: int
    axis_voxel: np.ndarray  # finest voxel extent along each world axis


def pack(volumes: list[CloudVolume]) -> PackedVolumes:
    """The volumes as one Clouds record."""
    sig, mus, occs, layout, inv = [], [], [], [], []
    offset = occ_offset = 0
    for v in volumes:
        s = np.ascontiguousarray(v.sigma, np.float32)
        if not np.isfinite(s).all():
            raise ValueError(f"{v.name}: sigma contains NaN or Inf")
        nx, ny, nz = s.shape
        b = [-(-n // BRICK) for n in s.shape]
        padded = np.zeros([n * BRICK for n in b], np.float32)
        padded[:nx, :ny, :nz] = s
        # A brick is occupied when sigma > 0 anywhere within one voxel of it (trilinear reach).
        occ = padded.reshape(b[0], BRICK, b[1], BRICK, b[2], BRICK).max(axis=(1, 3, 5)) > 0
        near = np.pad(padded > 0, 1)
        for axis in range(3):
            near = near | np.roll(near, 1, axis) | np.roll(near, -1, axis)
        near = near[1:-1, 1:-1, 1:-1]
        occ = near.reshape(b[0], BRICK, b[1], BRICK, b[2], BRICK).any(axis=(1, 3, 5)) | occ
        # Super-bricks of SUPER^3 bricks, stored after the bricks, let the march leap over large empty regions.
        sb = [-(-n // SUPER) for n in b]
        padded_occ = np.zeros([n * SUPER for n in sb], bool)
        padded_occ[:b[0], :b[1], :b[2]] = occ
        sup = padded_occ.reshape(sb[0], SUPER, sb[1], SUPER, sb[2], SUPER).any(axis=(1, 3, 5))
        sig.append(s.ravel())
        mus.append(np.ascontiguousarray(v.mu, np.float32).ravel())
        occs.append(np.concatenate([occ.astype(np.uint8).ravel(), sup.astype(np.uint8).ravel()]))
        layout.append((offset, nx, ny, nz, occ_offset, b[0], b[1], b[2], occ_offset + occ.size, sb[0], sb[1], sb[2]))
        inv.append(np.linalg.inv(v.index_to_world)[:3, :])
        offset += s.size
        occ_offset += occ.size + sup.size
    if volumes:
        bounds = [v.world_bounds() for v in volumes]
        box_min = np.min([b[0] for b in bounds], axis=0)
        box_max = np.max([b[1] for b in bounds], axis=0)
        min_voxel = min(v.min_voxel_size() for v in volumes)
        axis_voxel = np.min([v.axis_voxel_size() for v in volumes], axis=0)
    else:
        box_min, box_max, min_voxel, axis_voxel = np.zeros(3), np.zeros(3), 1.0, np.ones(3)

    def cat(parts: list[np.ndarray], dt: type) -> np.ndarray:
        return np.concatenate(parts).astype(dt) if parts else np.zeros(1, dt)
    clouds = Clouds(cat(sig, np.float32), cat(mus, np.float32), cat(occs, np.uint8),
                    np.array(layout, VOLUME_LAYOUT), np.array(inv, np.float64).reshape(-1, 3, 4),
                    np.array([v.min_voxel_size() for v in volumes], np.float64),
                    np.asarray(box_min, float), np.asarray(box_max, float))
    return PackedVolumes(clouds, min_voxel, len(volumes), axis_voxel)


@njit(inline="always", cache=True)
def _index(m: np.ndarray, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Fractional voxel index of a world point, through one volume's world-to-index transform."""
    return (m[0, 0] * x + m[0, 1] * y + m[0, 2] * z + m[0, 3],
            m[1, 0] * x + m[1, 1] * y + m[1, 2] * z + m[1, 3],
            m[2, 0] * x + m[2, 1] * y + m[2, 2] * z + m[2, 3])


@njit(cache=True)
def sample(clouds: Clouds, x: float, y: float, z: float) -> tuple[float, float]:
    """Total sigma and sigma-weighted mu at a world point, trilinear, over all volumes (0 outside)."""
    total = 0.0
    weighted = 0.0
    for k in range(clouds.layout.shape[0]):
        fi, fj, fk = _index(clouds.world_to_index[k], x, y, z)
        v = clouds.layout[k]
        nx, ny, nz = v.nx, v.ny, v.nz
        if fi < -1.0 or fj < -1.0 or fk < -1.0 or fi > nx or fj > ny or fk > nz:
            continue
        i0, j0, k0 = int(np.floor(fi)), int(np.floor(fj)), int(np.floor(fk))
        ti, tj, tk = fi - i0, fj - j0, fk - k0
        s = 0.0
        sm = 0.0
        for c in range(8):         # the 8 corners; those outside the volume count as 0
            di, dj, dk = c & 1, (c >> 1) & 1, (c >> 2) & 1
            ii, jj, kk = i0 + di, j0 + dj, k0 + dk
            if ii < 0 or jj < 0 or kk < 0 or ii >= nx or jj >= ny or kk >= nz:
                continue
            w = (ti if di else 1.0 - ti) * (tj if dj else 1.0 - tj) * (tk if dk else 1.0 - tk)
            idx = v.voxel_offset + (ii * ny + jj) * nz + kk
            sigma = clouds.sigma[idx]
            s += w * sigma
            sm += w * sigma * clouds.mu[idx]
        total += s
        weighted += sm
    return total, (weighted / total if total > 0.0 else 0.0)


@njit(inline="always", cache=True)
def _brick_of(f: float, n: int, size: int) -> int:
    """The brick (or super-brick) of ``size`` cells holding shifted index f in [-0.5, n + 0.5]: the margin of one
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


@njit(cache=True)
def brick_skip(clouds: Clouds, x: float, y: float, z: float, dx: float, dy: float, dz: float) -> tuple[bool, float]:
    """Whether any volume's brick at a world point holds cloud, and then the finest voxel size of those volumes
    (the march steps by it, so a volume of fine voxels does not slow the march through coarse ones); if none
    does, the distance along d to the nearest brick boundary (or volume entry) of any volume, which the march
    can skip without missing a cloud.

    A volume reaches one voxel beyond its outer voxel centres, where trilinear sigma falls to 0: shifted index
    f = index + 0.5 in [-0.5, n + 0.5]; the edge bricks hold that margin."""
    skip = np.inf
    voxel = np.inf
    occ = clouds.occupancy
    for k in range(clouds.layout.shape[0]):
        m = clouds.world_to_index[k]
        fx, fy, fz = _index(m, x, y, z)
        fx, fy, fz = fx + 0.5, fy + 0.5, fz + 0.5
        gx = m[0, 0] * dx + m[0, 1] * dy + m[0, 2] * dz
        gy = m[1, 0] * dx + m[1, 1] * dy + m[1, 2] * dz
        gz = m[2, 0] * dx + m[2, 1] * dy + m[2, 2] * dz
        v = clouds.layout[k]
        nx, ny, nz = v.nx, v.ny, v.nz
        if fx < -0.5 or fy < -0.5 or fz < -0.5 or fx > nx + 0.5 or fy > ny + 0.5 or fz > nz + 0.5:
            # Distance to enter this volume's reach.
            t0, t1 = 0.0, np.inf
            for f, g, n in ((fx, gx, nx), (fy, gy, ny), (fz, gz, nz)):
                if abs(g) < 1e-300:
                    if f < -0.5 or f > n + 0.5:
                        t0, t1 = np.inf, -np.inf
                else:
                    ta, tb = (-0.5 - f) / g, (n + 0.5 - f) / g
                    if ta > tb:
                        ta, tb = tb, ta
                    t0, t1 = max(t0, ta), min(t1, tb)
            if t0 <= t1:
                skip = min(skip, t0)
            continue
        size = BRICK * SUPER
        si, sj, sk = _brick_of(fx, nx, size), _brick_of(fy, ny, size), _brick_of(fz, nz, size)
        if occ[v.super_offset + (si * v.sy + sj) * v.sz + sk]:
            bi, bj, bk = _brick_of(fx, nx, BRICK), _brick_of(fy, ny, BRICK), _brick_of(fz, nz, BRICK)
            if occ[v.brick_offset + (bi * v.by + bj) * v.bz + bk]:
                voxel = min(voxel, clouds.voxel_size[k])
                continue
            size = BRICK
        else:
            bi, bj, bk = si, sj, sk
        skip = min(skip, _cell_exit(fx, gx, nx, bi, size), _cell_exit(fy, gy, ny, bj, size),
                   _cell_exit(fz, gz, nz, bk, size))
    if voxel < np.inf:
        return True, voxel
    return False, skip


@njit(cache=True)
def occupied(clouds: Clouds, x: float, y: float, z: float) -> bool:
    """Whether any volume's brick at a world point holds cloud."""
    for k in range(clouds.layout.shape[0]):
        fi, fj, fk = _index(clouds.world_to_index[k], x, y, z)
        fi, fj, fk = fi + 0.5, fj + 0.5, fk + 0.5
        v = clouds.layout[k]
        if fi < -0.5 or fj < -0.5 or fk < -0.5 or fi > v.nx + 0.5 or fj > v.ny + 0.5 or fk > v.nz + 0.5:
            continue            # beyond the trilinear reach (see brick_skip)
        bi, bj, bk = _brick_of(fi, v.nx, BRICK), _brick_of(fj, v.ny, BRICK), _brick_of(fk, v.nz, BRICK)
        if clouds.occupancy[v.brick_offset + (bi * v.by + bj) * v.bz + bk]:
            return True
    return False
