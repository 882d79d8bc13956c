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

Each layer genre (and the cumulonimbus cells together) is evaluated as its
own part, and the parts are summed brick by brick.  A :class:`BakeCache`
keeps the parts of the last bake: baking the next frame of an animation
re-evaluates only the genres whose inputs changed (coverage, wind shift,
parameters), which is what makes frame-range bakes cheap when few genres move.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import atomic, cumulonimbus, layer, levels, memory, model, terrain
from . import coverage as coverage_mod
from . import genres as genre_table
from .grid import BRICK, of_domain

if TYPE_CHECKING:
    from .cumulonimbus import Cells
    from .layer import LayerGenres
    from .sky import Coverage, Domain, GenreLayer, Sky


MODEL_VERSION = "2"          # 2: noise offsets from the Random Value hash (node-group parity)
_BRICK_BYTES = BRICK ** 3 * 4 * 2          # sigma and mu, float32
_WRITE_FACTOR = 2.5                        # result arrays, VDB trees and the written copy


class BakeCancelled(Exception):
    """The bake was cancelled; nothing was written."""


class BakeRefused(Exception):
    """The bake would exceed the memory budget or a bound on its work; the message says how to make it fit."""


MAX_CELL_OVERLAP = 32       # cumulonimbus cells that may reach one point (nature shows a few; see _check_cell_overlap)


@dataclass
class BakePlan:
    sky: object
    layers: list                # GenreLayer of each evaluated layer genre, in evaluation order
    params: np.ndarray          # (G, P)
    offsets: np.ndarray         # (G, streams, octaves, 3)
    coverage: np.ndarray        # (G, nx, ny) float32
    shifts: np.ndarray          # (G, 2) metres the wind has carried each genre
    zoff: np.ndarray            # (nx, ny) float64, filtered terrain elevation
    origins: np.ndarray         # (B, 3) int64, candidate bricks
    masks: np.ndarray           # (B, G) bool: layer genres to evaluate in each brick
    shape: tuple                # voxels (nx, ny, nz)
    memory_bytes: int
    cells: object = None        # CumulonimbusCells or None
    warnings: list = field(default_factory=list)

    @property
    def brick_count_total(self) -> int:
        return int(np.prod([-(-n // BRICK) for n in self.shape]))

    @property
    def genres(self) -> list[str]:
        names = [g.key for g in self.layers]
        return names + ([g.key for g in self.cells.layers] if self.cells is not None else [])

    def layer_genres(self, genres: slice = slice(None)) -> LayerGenres:
        """The layer genres (all, or a slice of them) as the kernels take them."""
        return layer.LayerGenres(self.params[genres], self.offsets[genres], self.coverage[genres],
                                 np.ascontiguousarray(self.shifts[genres], np.float64),
                                 float(self.sky.domain.detail_m))


@dataclass
class CumulonimbusCells:
    layers: list                # the cumulonimbus entries
    params: np.ndarray          # (C, P), one row per cell
    centres: np.ndarray         # (C, 2)
    offsets: np.ndarray         # (C, streams, octaves, 3)
    boxes: np.ndarray           # (C, 6)
    shifts: np.ndarray          # (C, 2) metres the wind has carried each cell
    coverage: np.ndarray        # (nx, ny) float32, the entries' coverage combined (max)
    owners: list = field(default_factory=list)  # the key of the entry each cell belongs to

    def record(self, upper_wind: tuple[float, float]) -> Cells:
        """The cells as the kernels take them."""
        return cumulonimbus.Cells(self.params, self.centres, self.offsets, self.boxes,
                                  np.ascontiguousarray(self.shifts, np.float64), self.coverage,
                                  np.asarray(upper_wind, np.float64))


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
    velocity: np.ndarray = None  # (M, 8, 8, 8, 3) float32 m/s, with bake(velocity=True): the winds, by sigma
    # With [domain] horizon_km: this is level 0, and these the coarser levels out to the horizon, each a
    # (levels.Level, BakeResult) pair (levels.py).
    levels: list = field(default_factory=list)
    level: object = None        # with levels: level 0's levels.Level (its place, written to its file)

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """sigma and mu as dense (nx, ny, nz) arrays (small domains only: tests, previews)."""
        nx, ny, nz = self.shape
        pad = [-(-n // BRICK) * BRICK for n in self.shape]
        sigma = np.zeros(pad, np.float32)
        mu = np.zeros(pad, np.float32)
        for (ox, oy, oz), s, m in zip(self.origins, self.sigma, self.mu):
            sigma[ox:ox + BRICK, oy:oy + BRICK, oz:oz + BRICK] = s
            mu[ox:ox + BRICK, oy:oy + BRICK, oz:oz + BRICK] = m
        return sigma[:nx, :ny, :nz], mu[:nx, :ny, :nz]


def params_hash(sky: Sky) -> str:
    """SHA-256 of everything that determines the grids (genres, coverage sources, domain, seed, terrain)."""
    def digest(image: Path | None, array: np.ndarray | None) -> str | None:
        if image is not None:
            return hashlib.sha256(image.read_bytes()).hexdigest()
        if array is not None:
            return hashlib.sha256(np.ascontiguousarray(array, np.float64).tobytes()).hexdigest()
        return None

    def cov(c: Coverage) -> dict:
        d = {k: v for k, v in vars(c).items() if k not in ("image", "array", "keys")}
        d["map_sha256"] = digest(c.image, c.array)
        d["keys"] = [(k.frame, digest(k.image, k.array)) for k in c.keys]
        return d
    terrain_doc = {k: str(v) for k, v in vars(sky.terrain).items() if k != "array"}
    if sky.terrain.array is not None:
        terrain_doc["array_sha256"] = hashlib.sha256(np.ascontiguousarray(sky.terrain.array, np.float64)).hexdigest()
    doc = {
        "model": MODEL_VERSION, "seed": sky.seed, "domain": vars(sky.domain), "terrain": terrain_doc,
        "frame": sky.current_frame, "shifts": [sky.shift_of(g) for g in sky.genres],
        "upper_wind": sky.wind.upper_velocity,
        "genres": [{"key": g.key, "genre": g.genre, "species": g.species, "density": g.density, "params": g.params,
                    "cells": g.cells, "coverage": cov(g.coverage)} for g in sky.genres],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def _upper_bound_bytes(sky: Sky) -> int:
    nx, ny, nz = sky.domain.shape()
    n_genres = max(1, len(sky.genres))
    bricks = -(-nx // BRICK) * -(-ny // BRICK) * -(-nz // BRICK)
    return nx * ny * n_genres * 12 + bricks * n_genres * 2


def _plan_bytes(candidates: int, n_layers: int, columns: int) -> int:
    """The bake's memory for ``candidates`` bricks: the coverage maps and terrain offsets, the candidates'
    origins and masks, and their values with the result arrays and the VDB trees."""
    return (columns * (n_layers * 8 + 8) + candidates * (24 + n_layers)
            + int(candidates * _BRICK_BYTES * _WRITE_FACTOR))


def _check_budget(sky: Sky, needed: int) -> None:
    machine = memory.physical_bytes()
    if needed > machine:
        raise BakeRefused(f"the bake needs about {needed / 2**30:.2f} GiB, more than this machine's memory "
                          f"({machine / 2**30:.1f} GiB): use coarser voxels (domain.voxel_size, now "
                          f"{sky.domain.voxel_size:g} m), a smaller domain or less coverage")
    budget = sky.memory_budget_gb * 2 ** 30
    if needed > budget:
        raise BakeRefused(
            f"the bake needs about {needed / 2**30:.2f} GiB, above the memory budget of "
            f"{sky.memory_budget_gb:g} GiB: use coarser voxels (domain.voxel_size, now {sky.domain.voxel_size:g} m), "
            f"a smaller domain, less coverage, or raise bake.memory_budget_gb")


def plan(sky: Sky) -> BakePlan:
    """Coverage, terrain offsets and the list of candidate bricks, with a memory estimate.

    Raises BakeRefused before allocating anything large if the sky cannot fit the budget."""
    _check_budget(sky, _upper_bound_bytes(sky))
    dom = sky.domain
    shape = dom.shape()
    nx, ny, nz = shape
    warnings = []
    zoff = terrain.filtered_elevation(sky.terrain, dom)

    kept, covs = [], []
    for g in sky.genres:
        if g.params["sigma"] * g.density <= 0.0:
            continue
        c = coverage_mod.sample(g.coverage, dom, sky.seed, g.coverage_stream, warnings,
                                frame=sky.current_frame, shift=sky.shift_of(g))
        if c.max() > 0:
            kept.append(g)
            covs.append(c)
    layers = [(g, c) for g, c in zip(kept, covs) if g.kind == "layer"]
    storms = [(g, c) for g, c in zip(kept, covs) if g.kind == "cumulonimbus"]
    cells = _cumulonimbus_cells(sky, storms, zoff, warnings) if storms else None
    if cells is not None:
        _check_cell_overlap(cells, dom, shape)
    nbx, nby, nbz = (-(-n // BRICK) for n in shape)
    # The brick masks (and their temporaries), then the candidates: checked before either is allocated.
    _check_budget(sky, nbx * nby * nbz * (len(layers) + 4)
                  + _plan_bytes(_candidate_bound(layers, cells, zoff, dom, shape), len(layers), nx * ny))
    any_brick = np.zeros((nbx, nby, nbz), bool)
    n_params = len(genre_table.parameter_names("layer"))
    params = np.zeros((len(layers), n_params))
    offsets = np.zeros((len(layers), layer.N_STREAMS, layer.MAX_OCTAVES, 3))
    coverage = np.zeros((len(layers), nx, ny), np.float32)
    shifts = np.array([sky.shift_of(g) for g, _ in layers], np.float64).reshape(len(layers), 2)
    masks = np.zeros((nbx, nby, nbz, len(layers)), bool)
    for gi, (g, c) in enumerate(layers):
        params[gi] = genre_table.pack(dict(g.params, sigma=g.params["sigma"] * g.density))
        offsets[gi] = layer.offsets_for(sky.seed, g.number)
        coverage[gi] = c
        masks[..., gi] = _layer_bricks(g, c, zoff, dom, shape)
    any_brick |= masks.any(axis=3)
    if cells is not None:
        any_brick |= _box_bricks(cells.boxes, dom, shape)
    bx, by, bz = np.nonzero(any_brick)
    origins = np.stack([bx, by, bz], axis=1).astype(np.int64) * BRICK
    memory = masks.nbytes + _plan_bytes(len(origins), len(layers), nx * ny)
    return BakePlan(sky, [g for g, _ in layers], params, offsets, coverage, shifts, zoff, origins,
                    masks[bx, by, bz], shape, memory, cells, warnings)


def _check_cell_overlap(cells: CumulonimbusCells, dom: Domain, shape: tuple[int, int, int]) -> None:
    """Refuse cumulonimbus cells piled deeper than MAX_CELL_OVERLAP: every cell is evaluated at every voxel of
    its reach, so the bake's cost follows the overlap (10,000 cells over 40 km would take hours)."""
    depth = _box_columns(cells.boxes, dom, shape)
    deepest = int(depth.max())
    if deepest <= MAX_CELL_OVERLAP:
        return
    i, j = np.unravel_index(int(depth.argmax()), depth.shape)
    x, y = (dom.x[0] + (i + 0.5) * BRICK * dom.voxel_size, dom.y[0] + (j + 0.5) * BRICK * dom.voxel_size)
    reach = 0.5 * float(np.max(cells.boxes[:, 1] - cells.boxes[:, 0]))
    raise BakeRefused(f"{len(cells.params)} cumulonimbus cells: {deepest} of them reach the point ({x:.0f}, "
                      f"{y:.0f}) m, and at most {MAX_CELL_OVERLAP} may overlap anywhere (the bake evaluates each "
                      f"cell at every voxel it reaches, up to {reach:.0f} m from its axis); place fewer cells or "
                      f"spread them further apart")


def _footprints(field2d: np.ndarray, shape: tuple[int, int, int], reduce: Callable,
                pad_mode: str = "constant") -> np.ndarray:
    """Reduce a (nx, ny) field over each brick column's 8 x 8 footprint: (nbx, nby)."""
    nx, ny, _ = shape
    nbx, nby = -(-nx // BRICK), -(-ny // BRICK)
    padded = np.pad(field2d, ((0, nbx * BRICK - nx), (0, nby * BRICK - ny)), mode=pad_mode)
    return reduce(padded.reshape(nbx, BRICK, nby, BRICK), axis=(1, 3))


def _brick_z(dom: Domain, shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    nbz = -(-shape[2] // BRICK)
    lo = dom.z[0] + np.arange(nbz) * BRICK * dom.voxel_size
    return lo, lo + BRICK * dom.voxel_size


def _layer_columns(g: GenreLayer, cov: np.ndarray, zoff: np.ndarray,
                   shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Brick columns (nbx, nby) where a layer genre has coverage, and the band's bottom and top there (m)."""
    foot = _footprints(cov, shape, np.max) > 0
    follow = g.params["terrain_follow"]
    low, high = genre_table.band(g.params)
    lo = low + follow * _footprints(zoff, shape, np.min, "edge")
    hi = high + follow * _footprints(zoff, shape, np.max, "edge")
    return foot, lo, hi


def _layer_bricks(g: GenreLayer, cov: np.ndarray, zoff: np.ndarray, dom: Domain,
                  shape: tuple[int, int, int]) -> np.ndarray:
    """Bricks (nbx, nby, nbz) where a layer genre has coverage over the footprint and its band overlaps."""
    foot, lo, hi = _layer_columns(g, cov, zoff, shape)
    z_lo, z_hi = _brick_z(dom, shape)
    overlap = (z_lo[None, None, :] <= hi[..., None]) & (z_hi[None, None, :] >= lo[..., None])
    return overlap & foot[..., None]


def _candidate_bound(layers: list[tuple[GenreLayer, np.ndarray]], cells: CumulonimbusCells | None,
                     zoff: np.ndarray, dom: Domain, shape: tuple[int, int, int]) -> int:
    """An upper bound of the candidate bricks, from the brick columns alone (nothing of the 3-D size)."""
    z_lo, z_hi = _brick_z(dom, shape)
    total = 0
    for g, cov in layers:
        foot, lo, hi = _layer_columns(g, cov, zoff, shape)
        # Bricks k with z_lo[k] <= hi and z_hi[k] >= lo, per column.
        count = np.searchsorted(z_lo, hi, side="right") - np.searchsorted(z_hi, lo, side="left")
        total += int(np.clip(count, 0, None)[foot].sum())
    if cells is not None:
        total += sum(int(np.prod([r.stop - r.start for r in rng])) for rng in _box_slices(cells.boxes, dom, shape))
    return min(total, int(np.prod([-(-n // BRICK) for n in shape])))


def _box_slices(boxes: np.ndarray, dom: Domain, shape: tuple[int, int, int]) -> list[tuple[slice, slice, slice]]:
    """The bricks that each world-space box (x0, x1, y0, y1, z0, z1) overlaps, as index slices."""
    nbx, nby, nbz = (-(-n // BRICK) for n in shape)
    size = BRICK * dom.voxel_size
    out = []
    for x0, x1, y0, y1, z0, z1 in boxes:
        rng = []
        for lo, hi, origin, n in ((x0, x1, dom.x[0], nbx), (y0, y1, dom.y[0], nby), (z0, z1, dom.z[0], nbz)):
            a = max(0, int(np.floor((lo - origin) / size)))
            b = min(n, int(np.floor((hi - origin) / size)) + 1)
            rng.append(slice(a, max(a, b)))
        out.append(tuple(rng))
    return out


def _box_bricks(boxes: np.ndarray, dom: Domain, shape: tuple[int, int, int]) -> np.ndarray:
    """Bricks (nbx, nby, nbz) that overlap any of the world-space boxes."""
    out = np.zeros([-(-n // BRICK) for n in shape], bool)
    for rng in _box_slices(boxes, dom, shape):
        out[rng] = True
    return out


def _box_columns(boxes: np.ndarray, dom: Domain, shape: tuple[int, int, int]) -> np.ndarray:
    """How many of the boxes overlap each brick column: (nbx, nby)."""
    out = np.zeros([-(-n // BRICK) for n in shape[:2]], np.int32)
    for rng in _box_slices(boxes, dom, shape):
        out[rng[:2]] += 1
    return out


def _cumulonimbus_cells(sky: Sky, storms: list[tuple[GenreLayer, np.ndarray]], zoff: np.ndarray,
                        warnings: list[str]) -> CumulonimbusCells:
    dom = sky.domain
    rows, centres, offsets, per_cell, shifts, owners = [], [], [], [], [], []
    combined = np.zeros(storms[0][1].shape, np.float32)
    for g, cov in storms:
        combined = np.maximum(combined, cov)
        shift = sky.shift_of(g)
        cells = [(x + shift[0], y + shift[1]) for x, y in g.cells]     # given at frame_start, carried by the wind
        if not cells and g.coverage.source == "constant":
            cells = [((dom.x[0] + dom.x[1]) / 2, (dom.y[0] + dom.y[1]) / 2)]
        elif not cells:
            cells = cumulonimbus.cells_from_coverage(cov, dom, 2.0 * g.params["anvil_radius_m"])
            if not cells:
                warnings.append(f"{g.key}: no coverage peak above 0.5, so no cell was placed")
        p = dict(g.params, sigma=g.params["sigma"] * g.density,
                 corolla_sigma=g.params["corolla_sigma"] * g.density)
        for ci, centre in enumerate(cells):
            rows.append(genre_table.pack(p, "cumulonimbus"))
            centres.append(centre)
            offsets.append(cumulonimbus.offsets_for(sky.seed, g.number, ci))
            per_cell.append(p)
            shifts.append(shift)
            owners.append(g.key)
    if not rows:
        return None
    boxes = cumulonimbus.cell_boxes(per_cell, centres, sky.wind.upper_velocity, (zoff.min(), zoff.max()))
    return CumulonimbusCells([g for g, _ in storms], np.array(rows), np.array(centres, np.float64),
                             np.array(offsets), boxes, np.array(shifts, np.float64), combined, owners)


def dense_plan(sky: Sky) -> BakePlan:
    """The same plan without culling: every brick evaluates every genre at every voxel (tests, benchmarks)."""
    p = plan(sky)
    nbx, nby, nbz = (-(-n // BRICK) for n in p.shape)
    grid = np.stack(np.meshgrid(np.arange(nbx), np.arange(nby), np.arange(nbz), indexing="ij"), -1).reshape(-1, 3)
    p.origins = grid.astype(np.int64) * BRICK
    p.masks = np.ones((len(grid), len(p.layers)), bool)
    if p.cells is not None:
        p.cells.boxes = np.tile([-np.inf, np.inf], 3)[None, :].repeat(len(p.cells.params), 0)
    return p


@dataclass
class _Part:
    """One genre's contribution: its non-empty bricks with sigma and sigma * mu (not yet divided)."""
    origins: np.ndarray
    sigma: np.ndarray
    smu: np.ndarray


class BakeCache:
    """The parts of the last bake, by a hash of their inputs; pass the same cache to each frame's bake."""

    def __init__(self) -> None:
        self.parts = {}
        self.children = {}

    def child(self, name: str) -> BakeCache:
        """The cache of another domain of the same sky (a level of detail's, ``levels.py``), kept beside this one."""
        if name not in self.children:
            self.children[name] = self._new()
        return self.children[name]

    def _new(self) -> BakeCache:
        return BakeCache()

    def nbytes(self) -> int:
        return (sum(p.sigma.nbytes + p.smu.nbytes for p in self.parts.values())
                + sum(c.nbytes() for c in self.children.values()))

    def get(self, key: str) -> _Part | None:
        return self.parts.get(key)

    def keep(self, parts: dict[str, _Part]) -> None:
        """The parts of the bake just done, for the next one."""
        self.parts = parts


class PartFolder(BakeCache):
    """A BakeCache that also keeps every part in a folder, by its hash, so that other processes (a farm's workers
    on a shared file system) reuse parts they did not bake.  Files are written whole or not at all."""

    def __init__(self, folder: Path | str) -> None:
        super().__init__()
        self.folder = Path(folder)

    def _new(self) -> BakeCache:
        return PartFolder(self.folder)

    def get(self, key: str) -> _Part | None:
        part = super().get(key)
        path = self.folder / f"{key}.npz"
        if part is None and path.is_file():
            try:
                with np.load(path) as f:
                    part = _Part(f["origins"], f["sigma"], f["smu"])
            except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
                return None             # a file that is not whole (copied half-way, a full disk): bake again
        return part

    def keep(self, parts: dict[str, _Part]) -> None:
        super().keep(parts)
        self.folder.mkdir(parents=True, exist_ok=True)
        for key, part in parts.items():
            path = self.folder / f"{key}.npz"
            if not path.exists():
                atomic.replace(path, lambda tmp, part=part: np.savez(tmp, origins=part.origins, sigma=part.sigma,
                                                                     smu=part.smu),
                               lambda tmp: np.load(tmp).close())


def _digest(*arrays_and_values) -> str:
    h = hashlib.sha256()
    for a in arrays_and_values:
        h.update(np.ascontiguousarray(a).tobytes() if isinstance(a, np.ndarray) else repr(a).encode())
        h.update(b"|")
    return h.hexdigest()


class _Unit:
    """A part to evaluate: one layer genre, or all the cumulonimbus cells."""

    def __init__(self, name: str, key: str | None, origins: np.ndarray, evaluate: Callable,
                 wind: tuple[float, float]) -> None:
        self.name, self.key, self.origins, self.evaluate, self.wind = name, key, origins, evaluate, wind


def _units(p: BakePlan, dense: bool, keyed: bool) -> list[_Unit]:
    """The parts to evaluate; with ``keyed`` each carries a hash of its inputs (for a BakeCache), else None."""
    grid = of_domain(p.sky.domain)
    digest = _digest if keyed else (lambda *inputs: None)
    common = (tuple(grid), dense, digest(p.zoff))
    units = []
    for gi, g in enumerate(p.layers):
        genre = p.layer_genres(slice(gi, gi + 1))

        def run(o: np.ndarray, sig: np.ndarray, smu: np.ndarray, genre: layer.LayerGenres = genre) -> None:
            layer.evaluate_bricks(o, np.ones((len(o), 1), bool), genre, p.zoff, grid, sig, smu, not dense)
        key = digest("layer", common, p.params[gi], p.offsets[gi], p.coverage[gi], p.shifts[gi])
        units.append(_Unit(g.key, key, p.origins[p.masks[:, gi]], run, p.sky.wind_of(g)))
    if p.cells is not None:
        c = p.cells
        cells = c.record(p.sky.wind.upper_velocity)
        o = p.origins
        if not dense:
            o = o[_box_bricks(c.boxes, p.sky.domain, p.shape)[tuple((o // BRICK).T)]]

        def run(o: np.ndarray, sig: np.ndarray, smu: np.ndarray) -> None:
            cumulonimbus.evaluate_bricks(o, cells, p.zoff, grid, sig, smu)
        key = digest("cumulonimbus", common, c.params, c.centres, c.offsets, c.boxes, c.shifts, c.coverage,
                     cells.upper_wind)
        units.append(_Unit(",".join(g.key for g in c.layers), key, o, run, p.sky.wind_of(c.layers[0])))
    return units


def _evaluate(unit: _Unit, chunk_bricks: int, done: int, total: int, progress: Callable | None,
              should_cancel: Callable | None) -> tuple[_Part, int]:
    keep_o, keep_s, keep_m = [], [], []
    n = len(unit.origins)
    for start in range(0, n, chunk_bricks):
        if should_cancel is not None and should_cancel():
            raise BakeCancelled("bake cancelled")
        o = np.ascontiguousarray(unit.origins[start:start + chunk_bricks])
        sig = np.zeros((len(o), BRICK, BRICK, BRICK), np.float32)
        smu = np.zeros_like(sig)
        unit.evaluate(o, sig, smu)
        nonempty = sig.reshape(len(sig), -1).max(axis=1) > 0
        keep_o.append(o[nonempty])
        keep_s.append(sig[nonempty])
        keep_m.append(smu[nonempty])
        if progress is not None:
            done += len(o)
            progress(done / total, f"{unit.name}: {done}/{total} bricks")
    if not keep_o:
        empty = np.zeros((0, BRICK, BRICK, BRICK), np.float32)
        return _Part(np.zeros((0, 3), np.int64), empty, empty.copy()), done
    return _Part(np.concatenate(keep_o), np.concatenate(keep_s), np.concatenate(keep_m)), done


def _merge(parts: list[_Part], shape: tuple[int, int, int], winds: list | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Sum the parts brick by brick, in part order; bricks sorted by their position.  With ``winds`` (one per
    part) also the velocity, each part's wind weighted by its sigma."""
    if not parts:
        empty = np.zeros((0, BRICK, BRICK, BRICK), np.float32)
        velocity = None if winds is None else np.zeros(empty.shape + (3,), np.float32)
        return np.zeros((0, 3), np.int64), empty, empty.copy(), velocity
    nby, nbz = -(-shape[1] // BRICK), -(-shape[2] // BRICK)
    all_origins = np.concatenate([q.origins for q in parts])
    b = all_origins // BRICK
    ids = (b[:, 0] * nby + b[:, 1]) * nbz + b[:, 2]
    unique, inverse = np.unique(ids, return_inverse=True)
    sigma = np.zeros((len(unique), BRICK, BRICK, BRICK), np.float32)
    smu = np.zeros_like(sigma)
    velocity = None if winds is None else np.zeros(sigma.shape + (3,), np.float32)
    start = 0
    for n, q in enumerate(parts):
        rows = inverse[start:start + len(q.origins)]     # unique within a part, so += is safe
        sigma[rows] += q.sigma
        smu[rows] += q.smu
        if velocity is not None:
            for axis in range(2):
                velocity[rows, ..., axis] += q.sigma * np.float32(winds[n][axis])
        start += len(q.origins)
    if velocity is not None:
        np.divide(velocity, sigma[..., None], out=velocity, where=sigma[..., None] > 0)
    origins = np.stack([unique // (nby * nbz), unique // nbz % nby, unique % nbz], axis=1).astype(np.int64) * BRICK
    return origins, sigma, smu, velocity


def bake(sky: Sky, progress: Callable | None = None, should_cancel: Callable | None = None, dense: bool = False,
         chunk_bricks: int = 1024, cache: BakeCache | None = None, velocity: bool = False,
         bricks: Callable[[np.ndarray], np.ndarray] | None = None) -> BakeResult:
    """Evaluate the sky.  ``progress(fraction, message)`` is called between chunks;
    ``should_cancel()`` returning True raises BakeCancelled.  ``dense`` turns all culling off.
    ``cache`` (a BakeCache) reuses the parts of the previous bake whose inputs did not change.  ``velocity``
    also returns the winds carrying the clouds (BakeResult.velocity).  With ``[domain] horizon_km`` the result is
    level 0 and holds the coarser levels (BakeResult.levels; levels.py); the cache keeps each level's parts
    beside level 0's.  Without, ``bricks(origins)`` (the bricks' voxel indices, (B, 3)) may say which bricks
    to evaluate (True), the others staying empty: a level of detail leaves out what its weight removes."""
    try:
        if not sky.domain.horizon_km:
            return _bake_domain(sky, progress, should_cancel, dense, chunk_bricks, cache, velocity, bricks)
        return _bake_levels(sky, progress, should_cancel, dense, chunk_bricks, cache, velocity)
    finally:
        coverage_mod.release()


def _bake_levels(sky: Sky, progress: Callable | None, should_cancel: Callable | None, dense: bool,
                 chunk_bricks: int, cache: BakeCache | None, velocity: bool) -> BakeResult:
    """``bake`` of a sky with levels of detail."""
    t0 = time.perf_counter()
    planned = levels.plan(sky)
    first = planned[0].sky.domain
    # Progress goes by each level's voxels times its bakes (levels.bakes): the coarse levels, 8 to 32 shifted bakes
    # each, take most of the time.
    work = {lv.sky.domain.voxel_size: (lv.number, math.prod(lv.sky.domain.shape())) for lv in planned}
    total = sum(voxels * levels.bakes(number) for number, voxels in work.values())
    done = 0.0

    def bake_one(s: Sky, bricks: Callable | None = None) -> BakeResult:
        nonlocal done
        own = s.domain == first
        part_cache = cache if own or cache is None else cache.child(repr(s.domain))
        number, voxels = work[s.domain.voxel_size]
        start, share = done / total, voxels / total
        part_progress = None if progress is None else (
            lambda f, message: progress(start + f * share, f"level {number}: {message}"))
        result = _bake_domain(s, part_progress, should_cancel, dense, chunk_bricks, part_cache, velocity, bricks)
        done += voxels
        return result
    (_, core), *outer = levels.bake(planned, bake_one)
    core.levels, core.level = outer, planned[0]
    core.stats = {**core.stats, "seconds": time.perf_counter() - t0, "levels": len(outer),
                  "voxels_active_levels": [int(np.count_nonzero(r.sigma)) for _, r in outer]}
    if progress is not None:
        progress(1.0, f"{len(core.origins) + sum(len(r.origins) for _, r in outer)} bricks in {len(planned)} levels")
    return core


def _bake_domain(sky: Sky, progress: Callable | None, should_cancel: Callable | None, dense: bool,
                 chunk_bricks: int, cache: BakeCache | None, velocity: bool,
                 bricks: Callable | None = None) -> BakeResult:
    """``bake`` of one domain."""
    t0 = time.perf_counter()
    p = dense_plan(sky) if dense else plan(sky)
    if bricks is not None and len(p.origins):
        keep = bricks(p.origins)
        p = replace(p, origins=p.origins[keep], masks=p.masks[keep])
    _check_budget(sky, p.memory_bytes)
    units = _units(p, dense, keyed=cache is not None)
    known = {u.key: cache.get(u.key) for u in units} if cache is not None else {}
    todo = [u for u in units if known.get(u.key) is None]
    total = max(1, sum(len(u.origins) for u in todo))
    done = 0
    parts = []
    for u in units:
        if u in todo:
            part, done = _evaluate(u, chunk_bricks, done, total, progress, should_cancel)
        else:
            part = known[u.key]
        parts.append(part)
    if should_cancel is not None and should_cancel():
        raise BakeCancelled("bake cancelled")
    if cache is not None:
        cache.keep({u.key: part for u, part in zip(units, parts)})
    origins, sigma, mu, wind = _merge(parts, p.shape, [u.wind for u in units] if velocity else None)
    _finish_mu(sigma, mu)
    if progress is not None:
        progress(1.0, f"{len(origins)} bricks")
    seconds = time.perf_counter() - t0
    stats = {
        "bricks_total": p.brick_count_total, "bricks_evaluated": sum(len(u.origins) for u in todo),
        "bricks_nonempty": len(origins), "voxels_active": int((sigma > 0).sum()), "seconds": seconds,
        "memory_estimate_bytes": p.memory_bytes,
        "parts_evaluated": [u.name for u in todo], "parts_reused": [u.name for u in units if u not in todo],
    }
    return BakeResult(sky, p.shape, origins, sigma, mu, p.genres, params_hash(sky), stats, p.warnings, wind)


def _finish_mu(sigma: np.ndarray, smu: np.ndarray) -> None:
    """Turn the accumulated sigma * mu into mu, in place (``model.ambient_modulation`` at every voxel)."""
    model.finish_mu(sigma.reshape(-1), smu.reshape(-1))
