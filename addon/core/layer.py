"""Density of the layer genres (every genre but the cumulonimbus), evaluated brick by brick.

For a genre with parameters from ``layer_parameters.toml``, at p = (x, y, z):

    z' = z - terrain_follow * e~(x, y)                      (e~: filtered terrain)
    b  = base + base_jitter * (2 N0(x, y) - 1)              base, modulated by noise
    H  = thickness * (1 + top_jitter * (2 N1(x, y) - 1))    thickness, modulated by noise
    h  = (z' - b) / H,   outside [0, 1] the density is 0
    g  = smoothstep(0, bottom_fade, h) * (1 - smoothstep(1 - top_fade, 1, h))
    (u, v) = (x, y) rotated by -streak_angle, u along the streaks
    phi = (1 - shape_worley) * fBm_Perlin(q) + shape_worley * T_Worley(q)
          with q = (u / (shape_scale_xy * stretch), v / shape_scale_xy, z / shape_scale_z),
          then phi = clamp(0.5 + 2 (phi - 0.5), 0, 1)
    s  = (phi * g - (1 - fill)) / fill                      the low-frequency shape
    e  = erosion_strength * ((1 - erosion_worley) * fBm_Perlin(r) + erosion_worley * (1 - T_Worley(r)))
          with r = (u / stretch, v, z) / erosion_scale, octaves of rising frequency
    d  = clamp(s - e, 0, 1)
    sigma = C_t(x, y) * sigma_t * d,   mu = lerp(mu_bottom, mu_top, h)

N0, N1 are Blender Noise Texture (Perlin) octaves over x-y; fBm_Perlin sums
them with lacunarity 2 and gain 0.5; T_Worley is the completed-Worley
turbulence with lacunarity 3 and persistence 0.33 (paper, Figure 3).  Genres
are summed in a fixed order, and mu is the sigma-weighted mean of theirs.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit, prange

from . import genres, noise, streams
from .grid import BRICK

if TYPE_CHECKING:
    from .grid import VoxelGrid

MAX_OCTAVES = 8
N_STREAMS = 6
(STREAM_BASE, STREAM_TOP, STREAM_SHAPE_PERLIN, STREAM_SHAPE_WORLEY,
 STREAM_EROSION_PERLIN, STREAM_EROSION_WORLEY) = range(N_STREAMS)

# Indices into the parameter vector; checked against layer_parameters.toml below.
(BASE, THICKNESS, BASE_JITTER, TOP_JITTER, JITTER_SCALE, BOTTOM_FADE, TOP_FADE, SHAPE_XY, SHAPE_Z,
 STRETCH, STREAK_ANGLE, SHAPE_OCTAVES, SHAPE_WORLEY, FILL, EROSION_SCALE, EROSION_OCTAVES, EROSION_STRENGTH,
 EROSION_WORLEY, SIGMA, MU_BOTTOM, MU_TOP, TERRAIN_FOLLOW) = range(22)
_ORDER = ("base_m", "thickness_m", "base_jitter_m", "top_jitter", "jitter_scale_m", "bottom_fade", "top_fade",
          "shape_scale_xy_m", "shape_scale_z_m", "shape_stretch", "streak_angle_deg", "shape_octaves",
          "shape_worley", "fill", "erosion_scale_m", "erosion_octaves", "erosion_strength", "erosion_worley",
          "sigma", "mu_bottom", "mu_top", "terrain_follow")
assert genres.parameter_names() == _ORDER, "layer.py indices disagree with layer_parameters.toml"

LACUNARITY_PERLIN, GAIN_PERLIN = 2.0, 0.5
# Octave sums normalised to [0, 1] gather around 0.5; the shape is spread over [0, 1] by this contrast.
SHAPE_CONTRAST = 2.0
LACUNARITY_WORLEY, PERSISTENCE_WORLEY = 3.0, 0.33


class LayerGenres(NamedTuple):
    """The layer genres of a sky as the kernels take them, one row per genre."""
    params: np.ndarray      # (G, P) in the order of layer_parameters.toml
    offsets: np.ndarray     # (G, N_STREAMS, MAX_OCTAVES, 3) noise offsets
    coverage: np.ndarray    # (G, nx, ny) float32, C_t at the voxel columns
    shifts: np.ndarray      # (G, 2) metres the wind has carried each genre (its noise moves with its clouds)
    detail_m: float         # the finest feature the grid holds (levels.py): finer octaves count as their mean


def offsets_for(seed: int, genre_number: int) -> np.ndarray:
    """Per-stream, per-octave noise offsets of one genre: shape (N_STREAMS, MAX_OCTAVES, 3)."""
    return np.stack([noise.octave_offsets(seed, streams.layer_stream(genre_number, s), MAX_OCTAVES)
                     for s in range(N_STREAMS)])


@njit(inline="always", cache=True)
def _smoothstep(e0: float, e1: float, x: float) -> float:
    if e1 <= e0:
        return 1.0 if x >= e1 else 0.0
    t = min(1.0, max(0.0, (x - e0) / (e1 - e0)))
    return t * t * (3.0 - 2.0 * t)


@njit(cache=True)
def column_bounds(x: float, y: float, zoff: float, prm: np.ndarray, off: np.ndarray) -> tuple[float, float]:
    """Base altitude and thickness of the layer above column (x, y), terrain offset included."""
    u = x / prm[JITTER_SCALE]
    v = y / prm[JITTER_SCALE]
    n0 = noise.noise_texture(u + off[STREAM_BASE, 0, 0], v + off[STREAM_BASE, 0, 1], off[STREAM_BASE, 0, 2])
    n1 = noise.noise_texture(u + off[STREAM_TOP, 0, 0], v + off[STREAM_TOP, 0, 1], off[STREAM_TOP, 0, 2])
    base = prm[BASE] + prm[BASE_JITTER] * (2.0 * n0 - 1.0) + prm[TERRAIN_FOLLOW] * zoff
    thickness = prm[THICKNESS] * (1.0 + prm[TOP_JITTER] * (2.0 * n1 - 1.0))
    return base, thickness


@njit(inline="always", cache=True)
def _mix_noise(x: float, y: float, z: float, octaves: int, worley_weight: float, perlin_offsets: np.ndarray,
               worley_offsets: np.ndarray, invert_worley: bool, cutoff: float) -> float:
    value = 0.0
    if worley_weight < 1.0:
        value += (1.0 - worley_weight) * noise.fbm_perlin(x, y, z, octaves, LACUNARITY_PERLIN, GAIN_PERLIN,
                                                          perlin_offsets, cutoff)
    if worley_weight > 0.0:
        t = noise.worley_turbulence(x, y, z, octaves, LACUNARITY_WORLEY, PERSISTENCE_WORLEY, worley_offsets,
                                    cutoff)
        value += worley_weight * ((1.0 - t) if invert_worley else t)
    return value


@njit(cache=True)
def density(x: float, y: float, z: float, h: float, prm: np.ndarray, off: np.ndarray, detail_m: float) -> float:
    """Unit density d in [0, 1] of a layer genre at p, given the relative height h in the layer; noise octaves
    finer than ``detail_m`` (a coarse level's resolution, levels.py; 0: none) count as their mean."""
    if h < 0.0 or h > 1.0:
        return 0.0
    g = _smoothstep(0.0, prm[BOTTOM_FADE], h) * (1.0 - _smoothstep(1.0 - prm[TOP_FADE], 1.0, h))
    if g <= 0.0:
        return 0.0
    angle = prm[STREAK_ANGLE] * (np.pi / 180.0)
    ca, sa = np.cos(angle), np.sin(angle)
    u = (x * ca + y * sa) / prm[STRETCH]
    v = -x * sa + y * ca
    sx = u / prm[SHAPE_XY]
    sy = v / prm[SHAPE_XY]
    sz = z / prm[SHAPE_Z]
    # An octave of frequency f has features of 1 / f in noise coordinates: scale / f metres across (heights are
    # box-filtered by the levels' samples instead, levels.py).
    # The first octave is the genre's shape and is always kept: left out, a thresholded shape has no mean.
    cutoff = max(1.0, prm[SHAPE_XY] / detail_m) if detail_m > 0.0 else np.inf
    phi = _mix_noise(sx, sy, sz, np.int64(prm[SHAPE_OCTAVES]), prm[SHAPE_WORLEY],
                     off[STREAM_SHAPE_PERLIN], off[STREAM_SHAPE_WORLEY], False, cutoff)
    phi = min(1.0, max(0.0, 0.5 + SHAPE_CONTRAST * (phi - 0.5)))
    s = (phi * g - (1.0 - prm[FILL])) / prm[FILL]
    if s <= 0.0:
        return 0.0
    erosion = 0.0
    octaves = np.int64(prm[EROSION_OCTAVES])
    if octaves > 0 and prm[EROSION_STRENGTH] > 0.0:
        inv = 1.0 / prm[EROSION_SCALE]
        cutoff = max(1.0, prm[EROSION_SCALE] / detail_m) if detail_m > 0.0 else np.inf
        erosion = prm[EROSION_STRENGTH] * _mix_noise(u * inv, v * inv, z * inv, octaves, prm[EROSION_WORLEY],
                                                     off[STREAM_EROSION_PERLIN], off[STREAM_EROSION_WORLEY], True,
                                                     cutoff)
    return min(1.0, max(0.0, s - erosion))


@njit(cache=True)
def term(x: float, y: float, z: float, h: float, c: float, prm: np.ndarray, off: np.ndarray,
         detail_m: float = 0.0) -> tuple[float, float]:
    """This genre's term of equation 1 at p: (C_t F_t, C_t F_t mu), sigma and sigma * mu, given the coverage c
    and the relative height h in the layer (``column_bounds``)."""
    d = density(x, y, z, h, prm, off, detail_m)
    if d > 0.0 and c > 0.0:
        s = c * prm[SIGMA] * d
        return s, s * (prm[MU_BOTTOM] + (prm[MU_TOP] - prm[MU_BOTTOM]) * h)
    return 0.0, 0.0


@njit(parallel=True, cache=True)
def evaluate_bricks(origins: np.ndarray, masks: np.ndarray, layers: LayerGenres, zoff: np.ndarray, grid: VoxelGrid,
                    out_sigma: np.ndarray, out_smu: np.ndarray, skip_columns: bool = True) -> None:
    """Add sigma and sigma * mu of the layer genres into bricks of 8^3 voxels (B, 8, 8, 8).

    origins (B, 3) voxel index of each brick's first voxel; masks (B, G) which genres to evaluate in each
    brick; ``layers`` a LayerGenres; zoff (nx, ny) filtered terrain elevation; ``grid`` a VoxelGrid.  Voxels
    outside the domain stay 0.  With ``skip_columns`` off, every voxel is evaluated (the dense reference)."""
    x0, y0, z0, h, nx, ny, nz = grid
    n_genres = layers.params.shape[0]
    for b in prange(origins.shape[0]):
        sig = out_sigma[b]
        smu = out_smu[b]
        ox, oy, oz = origins[b, 0], origins[b, 1], origins[b, 2]
        z_lo = z0 + oz * h
        z_hi = z0 + (oz + BRICK) * h
        for g in range(n_genres):
            if not masks[b, g]:
                continue
            prm = layers.params[g]
            off = layers.offsets[g]
            for i in range(BRICK):
                ix = ox + i
                if ix >= nx:
                    break
                x = x0 + (ix + 0.5) * h - layers.shifts[g, 0]
                for j in range(BRICK):
                    iy = oy + j
                    if iy >= ny:
                        break
                    c = layers.coverage[g, ix, iy]
                    if skip_columns and c <= 0.0:
                        continue
                    y = y0 + (iy + 0.5) * h - layers.shifts[g, 1]
                    base, thickness = column_bounds(x, y, zoff[ix, iy], prm, off)
                    if skip_columns and (base > z_hi or base + thickness < z_lo):
                        continue
                    for k in range(BRICK):
                        iz = oz + k
                        if iz >= nz:
                            break
                        z = z0 + (iz + 0.5) * h
                        s, s_mu = term(x, y, z, (z - base) / thickness, c, prm, off, layers.detail_m)
                        if s > 0.0:
                            sig[i, j, k] += s
                            smu[i, j, k] += s_mu
