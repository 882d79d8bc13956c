"""Levels of detail: a sky's domain continued to its horizon by rings of coarser voxels.

Level 0 is the sky's own domain.  Level k is the domain's rectangle scaled 2^k times about its centre, of voxels
2^k times the domain's, over the same heights: each level has as many voxels across as the domain and 2^k times
fewer heights, so the bake's cost grows with the number of levels, the logarithm of the extent.
``[domain] horizon_km`` asks for levels until the nearest edge is that far from the centre.

Where two levels meet they are cross-faded over a band just inside the inner level's edge (BLEND of its smaller
half-width, MIN_BAND_VOXELS of its voxels at least): the inner level's sigma is multiplied by 1 - w and the outer
level's by w, w rising from 0 to 1 across the band, so the sum the renderer reads has no seam; the outer level is
0 inside the band.  The last level fades out over its whole ring, so the sky thins out towards the horizon instead
of ending at an edge.

A coarse level cannot hold the noise's finest octaves: octaves with features under DETAIL of its voxel count as
their mean (``Domain.detail_m``, read by ``layer.density``), and each voxel averages min(2^k, 8) heights and
ACROSS x ACROSS points across (a box filter over the voxel), so a layer thinner than the voxel keeps its optical
depth instead of falling between the voxel centres, and a cloud about a voxel wide does not blink as the wind
carries it between them.  tests/test_levels.py and benchmarks/shimmer.py measure what this keeps of the mean
density and of the flicker between frames.
"""
from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

from .grid import BRICK

if TYPE_CHECKING:
    from .bake import BakeResult
    from .sky import Sky

BLEND = 0.125           # the band where two levels cross-fade, as a fraction of the inner level's half-width
# ... and at least this many of the inner level's voxels: it ends 2 of them inside the edge, and the outer level's
# voxels are twice as large, so a band of ~2 voxels (a domain ~32 voxels across) was a step in the summed clouds.
MIN_BAND_VOXELS = 12.0     # every shipped sky (200 voxels across or more) has a wider band already
DETAIL = 0.5            # a coarse level leaves out noise features under this fraction of its voxel
MAX_LEVELS = 12
# A coarse level's voxel averages ACROSS x ACROSS points across (and its heights, ``samples``).  Clouds about a
# voxel wide, sampled at the voxel centres alone, blink as the wind carries them between centres: cumulus humilis
# at 800 m voxels flickered 0.042 between frames with one point across, 0.014 with 2 x 2 (0.043 -> 0.028 at
# 200 m), for four times the level's bake (README, Levels of detail: Shimmer).
ACROSS = 2
REACH = 0.5             # a level's light solve spans its rectangle and this fraction of its half-width around it
# Each level's light solve beyond level 0 traces this fraction of the inner level's photons, and smooths the ratio
# of its two tallies (light_solve.filtered) RATIO_PASSES times instead of once.  0.5 photons once until the sun's
# photons aimed at the columns where a level's light is read (light_solve.read_columns), which lowered levels 1-3's
# noise as 1.2-1.6 times the photons would have; then 0.42, their noise what it was.  A second pass of the filter
# over the outer levels (whose cells are seen from further away) let them trace 0.25: on the 400 km sky the
# pixels beyond level 0 spread 6-36 % more from seed to seed, still less than level 0's, the images' means within
# 0.1 %, and the precomputation took 20.0 s against 25.3 s (docs/measurements.md).
PHOTONS = 0.25
RATIO_PASSES = 2
# A level's light (its light solve's field) hands over to the next level's across a band from BLEND inside its
# edge to LIGHT_OUT of its half-width outside it (inside its solve's box: LIGHT_OUT < REACH), wider than the
# clouds' band: the two fields differ by their cells, and across the clouds' band alone that made a 4-8 % step.
LIGHT_OUT = 0.25


class Level(NamedTuple):
    number: int
    sky: Sky                            # the sky over this level's domain (name "<name>_lod<k>" beyond level 0)
    inner: tuple | None                 # (x0, x1, y0, y1) of the level inside it; None for level 0
    fade_out: bool                      # whether it fades out at its own edge (every level, when there are levels)
    last: bool = False                  # the outermost level, which fades out over its whole ring


def plan(sky: Sky) -> list[Level]:
    """The sky's levels, level 0 first; only level 0 without ``domain.horizon_km``."""
    d = sky.domain
    horizon = 1000.0 * d.horizon_km
    if horizon <= 0.0 or not sky.genres:
        return [Level(0, sky, None, False)]
    cx, cy = 0.5 * (d.x[0] + d.x[1]), 0.5 * (d.y[0] + d.y[1])
    hx, hy = 0.5 * (d.x[1] - d.x[0]), 0.5 * (d.y[1] - d.y[0])
    pinned = _pin_maps(sky)
    levels = [Level(0, pinned, None, False)]
    k = 0
    while min(hx, hy) * 2 ** k < horizon:
        k += 1
        if k > MAX_LEVELS:
            raise ValueError(f"domain.horizon_km = {horizon / 1000.0:g} needs more than {MAX_LEVELS} levels around "
                             f"this domain; widen the domain or bring the horizon nearer")
        s = 2.0 ** k
        domain = dataclasses.replace(d, x=(cx - s * hx, cx + s * hx), y=(cy - s * hy, cy + s * hy),
                                     voxel_size=d.voxel_size * s, horizon_km=0.0,
                                     detail_m=DETAIL * d.voxel_size * s)
        inner = (cx - s * hx / 2, cx + s * hx / 2, cy - s * hy / 2, cy + s * hy / 2)
        levels.append(Level(k, dataclasses.replace(pinned, domain=domain, name=f"{sky.name}_lod{k}"), inner, False))
    return [level._replace(fade_out=True, last=level is levels[-1]) for level in levels]


def _pin_maps(sky: Sky) -> Sky:
    """The sky with its maps' extents made explicit: a map without an extent covers the level-0 domain, not every
    level's (the coverage beyond a map follows its ``outside`` rule)."""
    d = sky.domain
    genres = []
    for g in sky.genres:
        c = g.coverage
        if c.source in ("image", "array", "keys") and (c.extent_x is None or c.extent_y is None):
            c = dataclasses.replace(c, extent_x=c.extent_x or tuple(d.x), extent_y=c.extent_y or tuple(d.y))
        genres.append(dataclasses.replace(g, coverage=c))
    terrain = sky.terrain
    if terrain.source != "none" and (terrain.extent_x is None or terrain.extent_y is None):
        terrain = dataclasses.replace(terrain, extent_x=terrain.extent_x or tuple(d.x),
                                      extent_y=terrain.extent_y or tuple(d.y))
    return dataclasses.replace(sky, genres=genres, terrain=terrain, domain=dataclasses.replace(d, horizon_km=0.0))


# A level's place as the kernels read it: its rectangle, whether it fades out at its edge, its voxel, and the
# rectangle of the level inside it (if any) with that level's voxel.
(X0, X1, Y0, Y1, FADE_OUT, VOXEL, HAS_INNER, INNER_X0, INNER_X1, INNER_Y0, INNER_Y1, INNER_VOXEL) = range(12)
RECORD_SIZE = 12
# The last level fades out over its whole ring (from the level inside it to its edge), not a narrow band: seen
# from the ground, a sheet's end then thins out over degrees above the horizon instead of drawing a line.
LAST_FADE = 0.5
WHOLE = np.zeros(RECORD_SIZE)           # a single level: weight 1 everywhere


def record(level: Level) -> np.ndarray:
    d = level.sky.domain
    r = np.zeros(RECORD_SIZE)
    r[[X0, X1, Y0, Y1]] = d.x[0], d.x[1], d.y[0], d.y[1]
    # FADE_OUT: the width of the band it fades out over, as a fraction of its smaller half-width (0: none).
    r[FADE_OUT], r[VOXEL] = (LAST_FADE if level.last else BLEND) if level.fade_out else 0.0, d.voxel_size
    if level.inner is not None:
        r[HAS_INNER] = 1.0
        r[[INNER_X0, INNER_X1, INNER_Y0, INNER_Y1]] = level.inner
        r[INNER_VOXEL] = d.voxel_size / 2.0
    return r


def photons(number: int) -> float:
    """The fraction of the quality preset's photons that level ``number``'s light solve traces.  Equal photons
    give every level the noise of level 0 (its cells are as many), but a level beyond is seen from further away
    and covers less of the image, and its light is smoothed more (ratio_passes): what fewer photons changed, and
    saved, is measured in docs/measurements.md (Levels of detail: render time)."""
    return PHOTONS ** number


def ratio_passes(number: int) -> int:
    """How many times level ``number``'s light solve smooths the ratio of its tallies (light_solve.filtered):
    once at level 0, whose lit faces the camera sees from near, RATIO_PASSES beyond."""
    return 1 if number == 0 else RATIO_PASSES


def metadata(level: Level) -> dict[str, int | str]:
    """What a level's VDB file says of its place, so a reader of the files (the Blender engine) renders them as
    levels: its number and its record (metres, in the file's world frame)."""
    return {"lod_level": int(level.number), "lod_place_m": ",".join(repr(float(v)) for v in record(level))}


def from_metadata(meta: dict, world_from_file: np.ndarray | None = None) -> np.ndarray | None:
    """The level record a VDB file's metadata gives (``metadata``), moved by ``world_from_file`` (4 x 4, as
    the file's grids: translation and scale of the ground plane; a rotation takes the rectangles' bounds); None
    for a file that is no level."""
    text = meta.get("lod_place_m")
    if not isinstance(text, str):
        return None
    try:
        r = np.array([float(v) for v in text.split(",")])
    except ValueError:
        return None
    if r.shape != (RECORD_SIZE,) or not np.all(np.isfinite(r)):
        return None
    if world_from_file is not None:
        m = np.asarray(world_from_file, float)
        scale = float(np.linalg.norm(m[:3, 0]))
        for x0, x1, y0, y1 in ((X0, X1, Y0, Y1), (INNER_X0, INNER_X1, INNER_Y0, INNER_Y1)):
            corners = np.array([[r[x], r[y], 0.0, 1.0] for x in (x0, x1) for y in (y0, y1)]) @ m.T
            r[[x0, x1, y0, y1]] = (corners[:, 0].min(), corners[:, 0].max(), corners[:, 1].min(),
                                   corners[:, 1].max())
        r[[VOXEL, INNER_VOXEL]] *= scale
    return r


def reach(r: np.ndarray, box_min: np.ndarray, box_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The box of a level's light solve: its rectangle and REACH of its half-width around it, over the clouds'
    heights (``box_min``, ``box_max``).  Light enters a solve's box through its sides unshadowed by the clouds
    beyond them: with only the cross-fade band around it, level 0's scattered light doubled towards the band
    (a sheet's, measured), and a bright seam showed there."""
    margin = REACH * 0.5 * min(r[X1] - r[X0], r[Y1] - r[Y0])
    lo = np.array([max(r[X0] - margin, box_min[0]), max(r[Y0] - margin, box_min[1]), box_min[2]])
    hi = np.array([min(r[X1] + margin, box_max[0]), min(r[Y1] + margin, box_max[1]), box_max[2]])
    return lo, hi


@njit(inline="always", cache=True)
def _ramp(e: float, start: float, end: float) -> float:
    """0 at e <= start, 1 at e >= end, smoothstep between."""
    t = min(1.0, max(0.0, (e - start) / max(end - start, 1e-9)))
    return t * t * (3.0 - 2.0 * t)


@njit(inline="always", cache=True)
def _outside(x: float, y: float, x0: float, x1: float, y0: float, y1: float) -> float:
    """How far (x, y) lies outside a rectangle along the nearer axis (negative inside)."""
    return max(abs(x - 0.5 * (x0 + x1)) - 0.5 * (x1 - x0), abs(y - 0.5 * (y0 + y1)) - 0.5 * (y1 - y0))


@njit(inline="always", cache=True)
def _band(fraction: float, half: float, voxel: float) -> float:
    """The width of a fade inside a rectangle's edge: ``fraction`` of its half-width, MIN_BAND_VOXELS voxels at
    least, half the half-width at most."""
    return min(max(fraction * half, MIN_BAND_VOXELS * voxel), 0.5 * half)


@njit(cache=True, _nrt=False)
def weight(r: np.ndarray, x: float, y: float) -> float:
    """The weight of a level's clouds (and light) at (x, y): it fades in across the band inside the level it
    surrounds and out across the band inside its own edge; each level's clouds reach one of its voxels past its
    last voxel centres, so they are wholly faded by then."""
    w = 1.0
    if r[HAS_INNER] > 0.0:
        band = _band(BLEND, 0.5 * min(r[INNER_X1] - r[INNER_X0], r[INNER_Y1] - r[INNER_Y0]), r[INNER_VOXEL])
        w *= _ramp(_outside(x, y, r[INNER_X0], r[INNER_X1], r[INNER_Y0], r[INNER_Y1]), -band, -2.0 * r[INNER_VOXEL])
    if r[FADE_OUT] > 0.0:
        band = _band(r[FADE_OUT], 0.5 * min(r[X1] - r[X0], r[Y1] - r[Y0]), r[VOXEL])
        w *= 1.0 - _ramp(_outside(x, y, r[X0], r[X1], r[Y0], r[Y1]), -band, -2.0 * r[VOXEL])
    return w


@njit(cache=True, _nrt=False)
def light_weight(r: np.ndarray, x: float, y: float) -> float:
    """The weight of a level's light at (x, y) (LIGHT_OUT); over the last level's rectangle the weights of the
    records ``light_places`` gives sum to 1."""
    w = 1.0
    if r[HAS_INNER] > 0.0:
        half = 0.5 * min(r[INNER_X1] - r[INNER_X0], r[INNER_Y1] - r[INNER_Y0])
        w *= _ramp(_outside(x, y, r[INNER_X0], r[INNER_X1], r[INNER_Y0], r[INNER_Y1]), -BLEND * half,
                   LIGHT_OUT * half)
    if r[FADE_OUT] > 0.0:
        half = 0.5 * min(r[X1] - r[X0], r[Y1] - r[Y0])
        w *= 1.0 - _ramp(_outside(x, y, r[X0], r[X1], r[Y0], r[Y1]), -BLEND * half, LIGHT_OUT * half)
    return w


def light_places(places: list[np.ndarray]) -> list[np.ndarray]:
    """The levels' records as their light's weights read them (light_weight): the last level's light does not
    fade where its clouds do (no level takes over from it)."""
    if len(places) < 2:
        return list(places)
    widest = int(np.argmax([r[X1] - r[X0] for r in places]))
    out = [np.array(r, float) for r in places]
    out[widest][FADE_OUT] = 0.0
    return out


@njit(cache=True)
def column_weights(r: np.ndarray, x: np.ndarray, y: np.ndarray, out: np.ndarray, light: bool = False) -> None:
    """out[m, i, j]: the level's weight (or, ``light``, its light's weight) at (x[m, i], y[m, j])."""
    for m in range(out.shape[0]):
        for i in range(out.shape[1]):
            for j in range(out.shape[2]):
                out[m, i, j] = light_weight(r, x[m, i], y[m, j]) if light else weight(r, x[m, i], y[m, j])


def bake(levels: list[Level], bake_one: Callable[..., BakeResult]) -> list[tuple[Level, BakeResult]]:
    """Every level (``plan``) with its bake, level 0 first, each weighted for its place (``weight``) and each
    coarse level averaged over its voxels' heights; ``bake_one(sky, bricks=...)`` bakes one domain (``bake.bake``)."""
    if len(levels) == 1:
        return [(levels[0], bake_one(levels[0].sky))]
    return [(level, _weighted(_filtered(level, bake_one), level)) for level in levels]


def _brick_weights(level: Level, origins: np.ndarray) -> np.ndarray:
    """(M, 8, 8): the level's weight at the voxel columns of the bricks at ``origins`` (voxel indices in its
    domain)."""
    d = level.sky.domain
    local = (np.arange(BRICK) + 0.5) * d.voxel_size
    x = d.x[0] + origins[:, 0:1] * d.voxel_size + local          # (M, 8) column centres
    y = d.y[0] + origins[:, 1:2] * d.voxel_size + local
    w = np.empty((len(origins), BRICK, BRICK))
    column_weights(record(level), x, y, w)
    return w


def _seen(level: Level) -> Callable[[np.ndarray], np.ndarray]:
    """Which bricks (by origin) the level's weight leaves anything of: the inside of the level it surrounds is
    about a fifth of a ring's bricks, and ``_weighted`` would drop them all.  The weight goes by column, so one
    answer per column of bricks serves the level's shifted bakes, which share its grid's shape."""
    nx, ny, _ = level.sky.domain.shape()
    bx, by = np.meshgrid(np.arange(0, nx, BRICK), np.arange(0, ny, BRICK), indexing="ij")
    columns = np.stack([bx.ravel(), by.ravel(), np.zeros(bx.size, np.int64)], axis=1)
    seen = (_brick_weights(level, columns).reshape(len(columns), -1).max(axis=1) > 0.0).reshape(bx.shape)
    return lambda origins: seen[origins[:, 0] // BRICK, origins[:, 1] // BRICK]


def samples(number: int) -> tuple[int, int]:
    """Samples per voxel of level ``number``, across (each way) and along z: ACROSS across, and as many heights
    as level-0 voxels span it, at most 8; level 0 samples its voxel centres."""
    return (1, 1) if number == 0 else (ACROSS, min(2 ** number, 8))


def bakes(number: int) -> int:
    """How many bakes of shifted grids make level ``number`` (``samples``)."""
    across, heights = samples(number)
    return across * across * heights


def _filtered(level: Level, bake_one: Callable[..., BakeResult],
              per_voxel: tuple[int, int] | None = None) -> BakeResult:
    """The level's bake averaged over samples() points per voxel (or ``per_voxel``, across and heights): bakes of
    the same grid shifted by fractions of a voxel, summed brick by brick (a box filter over the voxel)."""
    across, heights = per_voxel or samples(level.number)
    d = level.sky.domain
    seen = _seen(level)
    if across * heights == 1:
        return bake_one(level.sky, bricks=seen)

    def offset(j: int, n: int) -> float:
        return ((j + 0.5) / n - 0.5) * d.voxel_size
    parts = []
    for i in range(across):
        for j in range(across):
            for k in range(heights):
                dx, dy, dz = offset(i, across), offset(j, across), offset(k, heights)
                domain = dataclasses.replace(d, x=(d.x[0] + dx, d.x[1] + dx), y=(d.y[0] + dy, d.y[1] + dy),
                                             z=(d.z[0] + dz, d.z[1] + dz))
                parts.append(bake_one(dataclasses.replace(level.sky, domain=domain), bricks=seen))
    origins = np.concatenate([p.origins for p in parts])
    keys, where = np.unique(origins, axis=0, return_inverse=True)
    where = where.reshape(-1)
    rows = np.split(where, np.cumsum([len(p.origins) for p in parts])[:-1])
    winds = all(p.velocity is not None for p in parts)      # the winds, weighted by sigma as within a bake
    sigma = np.zeros((len(keys), BRICK, BRICK, BRICK), np.float64)
    sigma_mu = np.zeros_like(sigma)
    velocity = np.zeros(sigma.shape + (3,), np.float64) if winds else None
    for p, r in zip(parts, rows):       # a part's bricks are distinct: plain indexed sums (np.add.at was a
        sigma[r] += p.sigma             # quarter of a 400 km sky's bake)
        sigma_mu[r] += p.sigma * p.mu
        if winds:
            velocity[r] += p.sigma[..., None] * p.velocity
    mu = np.divide(sigma_mu, sigma, out=np.zeros_like(sigma), where=sigma > 0)
    if winds:
        np.divide(velocity, sigma[..., None], out=velocity, where=sigma[..., None] > 0)
        velocity = velocity.astype(np.float32)
    first = parts[0]
    return dataclasses.replace(first, sky=level.sky, origins=keys.astype(first.origins.dtype),
                               sigma=(sigma / len(parts)).astype(np.float32), mu=mu.astype(np.float32),
                               velocity=velocity, stats={**first.stats, "samples_per_voxel": len(parts)},
                               warnings=sorted({w for p in parts for w in p.warnings}))


def _weighted(result: BakeResult, level: Level) -> BakeResult:
    """The bake with sigma multiplied by the level's weight at each voxel column; bricks left empty are dropped."""
    if not len(result.origins):
        return result
    sigma = result.sigma * _brick_weights(level, result.origins).astype(np.float32)[..., None]
    keep = sigma.reshape(len(sigma), -1).max(axis=1) > 0
    return dataclasses.replace(result, origins=result.origins[keep], sigma=np.ascontiguousarray(sigma[keep]),
                               mu=result.mu[keep], velocity=None if result.velocity is None else result.velocity[keep])


def level_path(path: Path, number: int) -> Path:
    """Where level ``number`` of a bake written to ``path`` goes: sky.vdb, sky.lod1.vdb, sky.lod2.vdb, ...; a
    frame's numbered file keeps its number last, where Blender's sequences read it: sky_0007.vdb,
    sky.lod1_0007.vdb, ..."""
    path = Path(path)
    if number == 0:
        return path
    numbered = re.fullmatch(r"(.+?)([_.-])(\d+)", path.stem)
    if numbered:
        head, separator, frame = numbered.groups()
        return path.with_name(f"{head}.lod{number}{separator}{frame}{path.suffix}")
    return path.with_name(f"{path.stem}.lod{number}{path.suffix}")
