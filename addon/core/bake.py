"""The sparse bake: evaluate the model brick by brick, skipping what the sky does not need.

Culling, coarse to fine:
1. a genre with zero coverage everywhere or zero density is dropped;
2. a brick (8^3 voxels, one VDB leaf) is kept for a genre only when that
   genre's coverage is positive somewhere over the brick's footprint and the
   brick's altitude overlaps the genre's band (noise modulation and terrain
   offset over the footprint included);
3. inside a kept brick, columns with zero coverage or outside the band are
   skipped, then voxels are evaluated.
Only bricks with a non-zero voxel are kept in the result.
"""
import hashlib
import json
import time
from dataclasses import dataclass, field

import numpy as np

from . import coverage as coverage_mod
from . import genres as genre_table
from . import layer, terrain

MODEL_VERSION = "1"
BRICK = layer.BRICK
_BRICK_BYTES = BRICK ** 3 * 4 * 2          # sigma and mu, float32
_WRITE_FACTOR = 2.5                        # result arrays, VDB trees and the written copy


class BakeCancelled(Exception):
    """The bake was cancelled; nothing was written."""


class BakeRefused(Exception):
    """The bake would exceed the memory budget; the message says how to make it fit."""


@dataclass
class BakePlan:
    sky: object
    layers: list                # GenreLayer per evaluated genre, in evaluation order
    params: np.ndarray          # (G, P)
    offsets: np.ndarray         # (G, streams, octaves, 3)
    coverage: np.ndarray        # (G, nx, ny) float32
    zoff: np.ndarray            # (G, nx, ny) float64, filtered terrain elevation
    origins: np.ndarray         # (B, 3) int64, candidate bricks
    masks: np.ndarray           # (B, G) bool
    shape: tuple                # voxels (nx, ny, nz)
    memory_bytes: int
    warnings: list = field(default_factory=list)

    @property
    def brick_count_total(self):
        return int(np.prod([-(-n // BRICK) for n in self.shape]))


@dataclass
class BakeResult:
    sky: object
    shape: tuple
    origins: np.ndarray         # (M, 3) voxel index of each non-empty brick
    sigma: np.ndarray           # (M, 8, 8, 8) float32, 1/m
    mu: np.ndarray              # (M, 8, 8, 8) float32 in [0, 1]
    genres: list                # names of the genres present
    params_hash: str
    stats: dict
    warnings: list

    def dense(self):
        """sigma and mu as dense (nx, ny, nz) arrays (small domains only: tests, previews)."""
        nx, ny, nz = self.shape
        pad = [-(-n // BRICK) * BRICK for n in self.shape]
        sigma = np.zeros(pad, np.float32)
        mu = np.zeros(pad, np.float32)
        for (ox, oy, oz), s, m in zip(self.origins, self.sigma, self.mu):
            sigma[ox:ox + BRICK, oy:oy + BRICK, oz:oz + BRICK] = s
            mu[ox:ox + BRICK, oy:oy + BRICK, oz:oz + BRICK] = m
        return sigma[:nx, :ny, :nz], mu[:nx, :ny, :nz]


def params_hash(sky):
    """SHA-256 of everything that determines the grids (genres, coverage sources, domain, seed, terrain)."""
    def cov(c):
        d = {k: v for k, v in vars(c).items() if k not in ("image", "array")}
        if c.image is not None:
            d["image_sha256"] = hashlib.sha256(c.image.read_bytes()).hexdigest()
        if c.array is not None:
            d["array_sha256"] = hashlib.sha256(np.ascontiguousarray(c.array, np.float64).tobytes()).hexdigest()
        return d
    doc = {
        "model": MODEL_VERSION, "seed": sky.seed, "domain": vars(sky.domain),
        "terrain": {k: str(v) for k, v in vars(sky.terrain).items()},
        "genres": [{"genre": g.genre, "species": g.species, "density": g.density, "params": g.params,
                    "coverage": cov(g.coverage)} for g in sky.genres],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def _upper_bound_bytes(sky):
    nx, ny, nz = sky.domain.shape()
    n_genres = max(1, len(sky.genres))
    bricks = -(-nx // BRICK) * -(-ny // BRICK) * -(-nz // BRICK)
    return nx * ny * n_genres * 12 + bricks * n_genres * 2


def _check_budget(sky, needed):
    budget = sky.memory_budget_gb * 2 ** 30
    if needed > budget:
        raise BakeRefused(
            f"the bake needs about {needed / 2**30:.2f} GiB, above the memory budget of "
            f"{sky.memory_budget_gb:g} GiB: use coarser voxels (domain.voxel_size, now {sky.domain.voxel_size:g} m), "
            f"a smaller domain, less coverage, or raise bake.memory_budget_gb")


def plan(sky):
    """Coverage, terrain offsets and the list of candidate bricks, with a memory estimate.

    Raises BakeRefused before allocating anything large if the sky cannot fit the budget."""
    _check_budget(sky, _upper_bound_bytes(sky))
    dom = sky.domain
    shape = dom.shape()
    nx, ny, nz = shape
    h = dom.voxel_size
    warnings = []
    elevation = terrain.filtered_elevation(sky.terrain, dom)

    kept, covs, zoffs = [], [], []
    for g in sky.genres:
        number = genre_table.modelled_genres()[g.genre].number
        if g.params["sigma"] * g.density <= 0.0:
            continue
        c = coverage_mod.sample(g.coverage, dom, sky.seed, number * 16 + 15, warnings)
        if not (c > 0).any():
            continue
        kept.append(g)
        covs.append(c)
        zoffs.append(elevation)

    nbx, nby, nbz = (-(-n // BRICK) for n in shape)
    n_genres = len(kept)
    if n_genres == 0:
        empty = np.zeros((0, 3), np.int64)
        return BakePlan(sky, [], np.zeros((0, len(genre_table.parameter_names()))), np.zeros((0, 1, 1, 3)),
                        np.zeros((0, nx, ny), np.float32), np.zeros((0, nx, ny)), empty,
                        np.zeros((0, 0), bool), shape, 0, warnings)

    params = np.stack([genre_table.pack(dict(g.params, sigma=g.params["sigma"] * g.density)) for g in kept])
    offsets = np.stack([layer.offsets_for(sky.seed, genre_table.modelled_genres()[g.genre].number) for g in kept])
    coverage = np.stack(covs)
    zoff = np.stack(zoffs)

    # Per brick column and genre: is coverage positive anywhere, and the terrain offset range.
    pad_x, pad_y = nbx * BRICK - nx, nby * BRICK - ny
    cov_pad = np.pad(coverage, ((0, 0), (0, pad_x), (0, pad_y)))
    foot = cov_pad.reshape(n_genres, nbx, BRICK, nby, BRICK).max(axis=(2, 4)) > 0
    z_pad = np.pad(zoff, ((0, 0), (0, pad_x), (0, pad_y)), mode="edge").reshape(n_genres, nbx, BRICK, nby, BRICK)
    zmin, zmax = z_pad.min(axis=(2, 4)), z_pad.max(axis=(2, 4))

    brick_lo = dom.z[0] + np.arange(nbz) * BRICK * h
    brick_hi = brick_lo + BRICK * h
    masks = np.zeros((nbx, nby, nbz, n_genres), bool)
    for gi, g in enumerate(kept):
        low, high = genre_table.band(g.params)
        follow = g.params["terrain_follow"]
        lo = low + follow * zmin[gi]                   # (nbx, nby)
        hi = high + follow * zmax[gi]
        overlap = (brick_lo[None, None, :] <= hi[..., None]) & (brick_hi[None, None, :] >= lo[..., None])
        masks[..., gi] = overlap & foot[gi][..., None]
    any_genre = masks.any(axis=3)
    bx, by, bz = np.nonzero(any_genre)
    origins = np.stack([bx, by, bz], axis=1).astype(np.int64) * BRICK
    brick_masks = masks[bx, by, bz]

    memory = (coverage.nbytes + zoff.nbytes + masks.nbytes + origins.nbytes
              + int(len(origins) * _BRICK_BYTES * _WRITE_FACTOR))
    return BakePlan(sky, kept, params, offsets, coverage, zoff, origins, brick_masks, shape, memory, warnings)


def dense_plan(sky):
    """The same plan without culling: every brick evaluates every genre at every voxel (tests, benchmarks)."""
    p = plan(sky)
    nbx, nby, nbz = (-(-n // BRICK) for n in p.shape)
    grid = np.stack(np.meshgrid(np.arange(nbx), np.arange(nby), np.arange(nbz), indexing="ij"), -1).reshape(-1, 3)
    p.origins = grid.astype(np.int64) * BRICK
    p.masks = np.ones((len(grid), len(p.layers)), bool)
    return p


def bake(sky, progress=None, should_cancel=None, dense=False, chunk_bricks=1024):
    """Evaluate the sky.  ``progress(fraction, message)`` is called between chunks;
    ``should_cancel()`` returning True raises BakeCancelled.  ``dense`` turns all culling off."""
    t0 = time.perf_counter()
    p = dense_plan(sky) if dense else plan(sky)
    _check_budget(sky, p.memory_bytes)
    dom = sky.domain
    nx, ny, nz = p.shape
    keep_o, keep_s, keep_m = [], [], []
    n = len(p.origins)
    for start in range(0, max(n, 1), chunk_bricks):
        if should_cancel is not None and should_cancel():
            raise BakeCancelled("bake cancelled")
        stop = min(n, start + chunk_bricks)
        if stop <= start:
            break
        o = np.ascontiguousarray(p.origins[start:stop])
        sig = np.empty((stop - start, BRICK, BRICK, BRICK), np.float32)
        mu = np.empty_like(sig)
        layer.evaluate_bricks(o, np.ascontiguousarray(p.masks[start:stop]), p.params, p.offsets, p.coverage,
                              p.zoff, dom.x[0], dom.y[0], dom.z[0], dom.voxel_size, nx, ny, nz, sig, mu,
                              not dense)
        nonempty = sig.reshape(len(sig), -1).max(axis=1) > 0
        keep_o.append(o[nonempty])
        keep_s.append(sig[nonempty])
        keep_m.append(mu[nonempty])
        if progress is not None:
            progress(stop / n, f"{stop}/{n} bricks")
    if should_cancel is not None and should_cancel():
        raise BakeCancelled("bake cancelled")
    origins = np.concatenate(keep_o) if keep_o else np.zeros((0, 3), np.int64)
    sigma = np.concatenate(keep_s) if keep_s else np.zeros((0, BRICK, BRICK, BRICK), np.float32)
    mu = np.concatenate(keep_m) if keep_m else np.zeros_like(sigma)
    seconds = time.perf_counter() - t0
    stats = {
        "bricks_total": p.brick_count_total, "bricks_evaluated": n, "bricks_nonempty": len(origins),
        "voxels_active": int((sigma > 0).sum()), "seconds": seconds, "memory_estimate_bytes": p.memory_bytes,
    }
    return BakeResult(sky, p.shape, origins, sigma, mu, [g.genre for g in p.layers], params_hash(sky), stats,
                      p.warnings)
