"""The cumulonimbus capillatus, F_cb: a one-sheet hyperboloid tower with an anvil and a cirriform corolla.

Around a vertical axis through the cell centre (cx, cy), at altitude z' = z - terrain_follow * e~(x, y):

    r(z') = a * sqrt(1 + ((z' - z_w) / c)^2)        the one-sheet hyperboloid, a = waist radius
    c = (z_w - base) / sqrt((r_base / a)^2 - 1)     below the waist, so that r(base) = base radius
    c = (top - z_w) / sqrt((r_anvil / a)^2 - 1)     above the waist, so that r(top) = anvil radius

clipped between base and top (the tropopause).  Before the test, the point is
moved by domain distortion, D * (2 N(p / lambda) - 1) with three Perlin
streams (vertical distortion fades out towards the flat base), and the axis
is pushed downwind above the waist by the upper-level wind:

    shift(z') = U_upper * anvil_drift_s * ((z' - z_w) / (top - z_w))^2

With rho the horizontal distance to the displaced axis:

    s = clamp((r - rho) / edge, 0, 1)
    d = clamp(s - billow_strength * (1 - T_Worley(p / billow_scale)), 0, 1)   billows from completed Worley
    sigma = C_cb(x, y) * (sigma_cb * d + corolla)

The corolla is a thin cirriform fringe in the anvil layer (top - anvil_thickness .. top), from r to
corolla_factor * r, of density corolla_sigma fading outwards and streaked along the upper wind.
mu rises linearly from mu_bottom at the base to mu_top at the top.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit, prange

from . import genres, noise, streams
from .grid import BRICK

if TYPE_CHECKING:
    from .grid import VoxelGrid
    from .sky import Domain


MAX_OCTAVES = 8
N_STREAMS = 5
STREAM_DX, STREAM_DY, STREAM_DZ, STREAM_BILLOW, STREAM_COROLLA = range(N_STREAMS)

(BASE, TOP, WAIST, WAIST_R, BASE_R, ANVIL_R, ANVIL_T, DRIFT, COROLLA_K, COROLLA_SIGMA, EDGE, DISTORT,
 DISTORT_SCALE, BILLOW_SCALE, BILLOW_OCTAVES, BILLOW_STRENGTH, SIGMA, MU_BOTTOM, MU_TOP, TERRAIN_FOLLOW) = range(20)
_ORDER = ("base_m", "top_m", "waist_m", "waist_radius_m", "base_radius_m", "anvil_radius_m", "anvil_thickness_m",
          "anvil_drift_s", "corolla_factor", "corolla_sigma", "edge_m", "distortion_m", "distortion_scale_m",
          "billow_scale_m", "billow_octaves", "billow_strength", "sigma", "mu_bottom", "mu_top", "terrain_follow")
assert genres.parameter_names("cumulonimbus") == _ORDER, "cumulonimbus.py disagrees with its parameter file"


def check(params: dict[str, float]) -> None:
    """Reject degenerate hyperboloids with a message that says what to change."""
    p = params
    if not p["top_m"] > p["base_m"] + 100.0:
        raise ValueError(f"top_m ({p['top_m']:g}) must be at least 100 m above base_m ({p['base_m']:g})")
    if not p["base_m"] < p["waist_m"] < p["top_m"]:
        raise ValueError(f"waist_m ({p['waist_m']:g}) must lie strictly between base_m ({p['base_m']:g}) "
                         f"and top_m ({p['top_m']:g})")
    for key in ("base_radius_m", "anvil_radius_m"):
        if not p[key] > p["waist_radius_m"]:
            raise ValueError(f"{key} ({p[key]:g}) must be larger than waist_radius_m ({p['waist_radius_m']:g}): "
                             f"the hyperboloid flares from its waist")
    if p["anvil_thickness_m"] > p["top_m"] - p["base_m"]:
        raise ValueError(f"anvil_thickness_m ({p['anvil_thickness_m']:g}) must not exceed the cloud's height "
                         f"({p['top_m'] - p['base_m']:g})")


class Cells(NamedTuple):
    """The cumulonimbus cells of a sky as the kernels take them, one row per cell."""
    params: np.ndarray      # (C, P) in the order of cumulonimbus_parameters.toml
    centres: np.ndarray     # (C, 2) world x, y of each cell's axis
    offsets: np.ndarray     # (C, N_STREAMS, MAX_OCTAVES, 3) noise offsets
    boxes: np.ndarray       # (C, 6) world bounds (x0, x1, y0, y1, z0, z1), for culling
    shifts: np.ndarray      # (C, 2) metres the wind has carried each cell (its noise moves with it)
    coverage: np.ndarray    # (nx, ny) float32, C_cb at the voxel columns (the entries' maximum)
    upper_wind: np.ndarray  # (2,) m/s near the tropopause: pushes the anvils


def offsets_for(seed: int, number: int, cell: int) -> np.ndarray:
    return np.stack([noise.octave_offsets(seed, streams.cell_stream(number, cell, s), MAX_OCTAVES)
                     for s in range(N_STREAMS)])


@njit(cache=True)
def profile_radius(z: float, prm: np.ndarray) -> float:
    """Radius of the hyperboloid at altitude z (before distortion)."""
    a = prm[WAIST_R]
    zw = prm[WAIST]
    if z < zw:
        k = max(prm[BASE_R] / a, 1.0 + 1e-6)
        c = max(zw - prm[BASE], 1e-3) / math.sqrt(k * k - 1.0)
    else:
        k = max(prm[ANVIL_R] / a, 1.0 + 1e-6)
        c = max(prm[TOP] - zw, 1e-3) / math.sqrt(k * k - 1.0)
    t = (z - zw) / c
    return a * math.sqrt(1.0 + t * t)


def reach(params: dict[str, float], upper_wind: tuple[float, float]) -> tuple[float, np.ndarray]:
    """Horizontal half-width (m) beyond the axis that the cell can reach, and its downwind shift (m)."""
    p = params
    radius = max(p["base_radius_m"], p["anvil_radius_m"] * p["corolla_factor"]) + p["distortion_m"] + p["edge_m"]
    shift = np.asarray(upper_wind, float) * p["anvil_drift_s"]
    return radius, shift


@njit(inline="always", cache=True)
def _axis_shift(z: float, prm: np.ndarray) -> float:
    """The downwind push of the axis at altitude z, per unit of upper wind (m / (m/s))."""
    zw = prm[WAIST]
    if z <= zw:
        return 0.0
    t = (z - zw) / max(prm[TOP] - zw, 1e-3)
    return prm[DRIFT] * t * t


@njit(cache=True)
def _beyond_reach(x: float, y: float, z: float, cx: float, cy: float, ux: float, uy: float, prm: np.ndarray) -> bool:
    """Whether no distortion can bring p inside the cell or its corolla: the test before the noise, which most
    points of a cell's culling box fail (the tower is far narrower than its anvil).  Conservative: the
    distorted point lies within d = distortion_m of p on each axis (1.1 d here), so its radius and axis shift
    are bounded by their values at the ends of [z - d, z + d] (both are monotone on either side of the waist,
    where the radius has its minimum)."""
    d = 1.1 * max(prm[DISTORT], 0.0)          # 10 % above the bound of the distortion noise, for rounding
    z_lo, z_hi = max(prm[BASE], z - d), min(prm[TOP], z + d)
    r = max(profile_radius(z_lo, prm), profile_radius(z_hi, prm))
    if prm[COROLLA_SIGMA] > 0.0 and z_hi > prm[TOP] - prm[ANVIL_T]:
        r *= max(prm[COROLLA_K], 1.0)
    s_lo, s_hi = _axis_shift(z_lo, prm), _axis_shift(z_hi, prm)
    s_mid = 0.5 * (s_lo + s_hi)
    half_segment = 0.5 * (s_hi - s_lo) * math.sqrt(ux * ux + uy * uy)
    rx, ry = x - (cx + ux * s_mid), y - (cy + uy * s_mid)
    return math.sqrt(rx * rx + ry * ry) > r + math.sqrt(2.0) * d + half_segment + 1.0


@njit(cache=True)
def cell_density(x: float, y: float, z: float, cx: float, cy: float, ux: float, uy: float, prm: np.ndarray,
                 off: np.ndarray) -> tuple[float, float]:
    """(sigma / coverage, mu) of one cell at p; z is already terrain-corrected."""
    base, top = prm[BASE], prm[TOP]
    if z < base or z > top:
        return 0.0, 0.0
    if _beyond_reach(x, y, z, cx, cy, ux, uy, prm):
        return 0.0, 0.0
    h = (z - base) / (top - base)
    # Domain distortion (vertical part fades to 0 at the base so the base stays flat).
    dx = dy = dz = 0.0
    if prm[DISTORT] > 0.0:
        inv = 1.0 / prm[DISTORT_SCALE]
        qx, qy, qz = x * inv, y * inv, z * inv
        dx = prm[DISTORT] * (2.0 * noise.noise_texture(qx + off[STREAM_DX, 0, 0], qy + off[STREAM_DX, 0, 1],
                                                       qz + off[STREAM_DX, 0, 2]) - 1.0)
        dy = prm[DISTORT] * (2.0 * noise.noise_texture(qx + off[STREAM_DY, 0, 0], qy + off[STREAM_DY, 0, 1],
                                                       qz + off[STREAM_DY, 0, 2]) - 1.0)
        dz = prm[DISTORT] * h * (2.0 * noise.noise_texture(qx + off[STREAM_DZ, 0, 0], qy + off[STREAM_DZ, 0, 1],
                                                           qz + off[STREAM_DZ, 0, 2]) - 1.0)
    px, py, pz = x + dx, y + dy, min(top, max(base, z + dz))
    zw = prm[WAIST]
    sx = sy = 0.0
    if pz > zw:
        t = (pz - zw) / max(top - zw, 1e-3)
        sx = ux * prm[DRIFT] * t * t
        sy = uy * prm[DRIFT] * t * t
    rx, ry = px - (cx + sx), py - (cy + sy)
    rho = math.sqrt(rx * rx + ry * ry)
    r = profile_radius(pz, prm)
    mu = prm[MU_BOTTOM] + (prm[MU_TOP] - prm[MU_BOTTOM]) * h
    sigma = 0.0
    if rho < r:
        s = min(1.0, (r - rho) / prm[EDGE])
        octaves = np.int64(prm[BILLOW_OCTAVES])
        if octaves > 0 and prm[BILLOW_STRENGTH] > 0.0:
            inv = 1.0 / prm[BILLOW_SCALE]
            t_w = noise.worley_turbulence(px * inv, py * inv, pz * inv, octaves, 3.0, 0.33, off[STREAM_BILLOW])
            s -= prm[BILLOW_STRENGTH] * (1.0 - t_w)
        sigma = prm[SIGMA] * min(1.0, max(0.0, s))
    elif prm[COROLLA_SIGMA] > 0.0 and pz > top - prm[ANVIL_T] and rho < prm[COROLLA_K] * r:
        fade = 1.0 - (rho - r) / max((prm[COROLLA_K] - 1.0) * r, 1e-3)
        wind = math.sqrt(ux * ux + uy * uy)
        ax, ay = (ux / wind, uy / wind) if wind > 0.0 else (1.0, 0.0)
        along = (px * ax + py * ay) / (8.0 * prm[ANVIL_R])
        across = (-px * ay + py * ax) / prm[ANVIL_R]
        streak = noise.noise_texture(along * 4.0 + off[STREAM_COROLLA, 0, 0], across * 4.0 + off[STREAM_COROLLA, 0, 1],
                                     pz / prm[ANVIL_T] + off[STREAM_COROLLA, 0, 2])
        sigma = prm[COROLLA_SIGMA] * fade * min(1.0, max(0.0, 2.0 * streak - 0.6))
    return sigma, mu


@njit(cache=True)
def term(x: float, y: float, z: float, cov: float, cells: Cells, c: int) -> tuple[float, float]:
    """Cell c's part of F_cb at p (z already terrain-corrected): (sigma, sigma * mu), with coverage cov."""
    sx, sy = cells.shifts[c, 0], cells.shifts[c, 1]
    s, mu = cell_density(x, y, z, cells.centres[c, 0] - sx, cells.centres[c, 1] - sy, cells.upper_wind[0],
                         cells.upper_wind[1], cells.params[c], cells.offsets[c])
    if s > 0.0:
        return cov * s, cov * s * mu
    return 0.0, 0.0


@njit(parallel=True, cache=True)
def evaluate_bricks(origins: np.ndarray, cells: Cells, zoff: np.ndarray, grid: VoxelGrid, out_sigma: np.ndarray,
                    out_smu: np.ndarray) -> None:
    """Add the cells' sigma and sigma * mu into bricks (B, 8, 8, 8): ``cells`` a Cells, zoff (nx, ny) the
    filtered terrain, ``grid`` a VoxelGrid."""
    x0, y0, z0, h, nx, ny, nz = grid
    for b in prange(origins.shape[0]):
        ox, oy, oz = origins[b, 0], origins[b, 1], origins[b, 2]
        bx0, by0, bz0 = x0 + ox * h, y0 + oy * h, z0 + oz * h
        bx1, by1, bz1 = bx0 + BRICK * h, by0 + BRICK * h, bz0 + BRICK * h
        for c in range(cells.params.shape[0]):
            box = cells.boxes[c]
            if bx1 < box[0] or bx0 > box[1] or by1 < box[2] or by0 > box[3] or bz1 < box[4] or bz0 > box[5]:
                continue
            sx, sy = cells.shifts[c, 0], cells.shifts[c, 1]
            lift_per_m = cells.params[c, TERRAIN_FOLLOW]
            for i in range(BRICK):
                ix = ox + i
                if ix >= nx:
                    break
                x = x0 + (ix + 0.5) * h - sx
                for j in range(BRICK):
                    iy = oy + j
                    if iy >= ny:
                        break
                    cov = cells.coverage[ix, iy]
                    if cov <= 0.0:
                        continue
                    y = y0 + (iy + 0.5) * h - sy
                    lift = lift_per_m * zoff[ix, iy]
                    for k in range(BRICK):
                        iz = oz + k
                        if iz >= nz:
                            break
                        s, s_mu = term(x, y, z0 + (iz + 0.5) * h - lift, cov, cells, c)
                        if s > 0.0:
                            out_sigma[b, i, j, k] += s
                            out_smu[b, i, j, k] += s_mu


def cell_boxes(params_list: list[dict[str, float]], centres: list[tuple[float, float]], upper_wind: tuple[float, float],
               zoff_range: tuple[float, float]) -> np.ndarray:
    """World bounds of each cell, for brick culling (conservative)."""
    boxes = []
    for p, (cx, cy) in zip(params_list, centres):
        radius, shift = reach(p, upper_wind)
        lo_z = p["base_m"] + p["terrain_follow"] * zoff_range[0] - 1.0
        hi_z = p["top_m"] + p["terrain_follow"] * zoff_range[1] + 1.0
        boxes.append((cx - radius + min(0.0, shift[0]), cx + radius + max(0.0, shift[0]),
                      cy - radius + min(0.0, shift[1]), cy + radius + max(0.0, shift[1]), lo_z, hi_z))
    return np.array(boxes, np.float64).reshape(-1, 6)


def cells_from_coverage(coverage: np.ndarray, domain: Domain, min_distance_m: float, max_cells: int = 8,
                        threshold: float = 0.5) -> list[tuple[float, float]]:
    """Cell centres at the peaks of a coverage map (nx, ny), at least ``min_distance_m`` apart."""
    xs = domain.x[0] + (np.arange(coverage.shape[0]) + 0.5) * domain.voxel_size
    ys = domain.y[0] + (np.arange(coverage.shape[1]) + 0.5) * domain.voxel_size
    work = np.array(coverage, np.float64)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    cells = []
    while len(cells) < max_cells:
        i, j = np.unravel_index(np.argmax(work), work.shape)
        if work[i, j] < threshold:
            break
        cells.append((float(xs[i]), float(ys[j])))
        work[(gx - xs[i]) ** 2 + (gy - ys[j]) ** 2 < min_distance_m ** 2] = 0.0
    return cells
