"""Noise kernels that reproduce Blender's Noise Texture and Voronoi Texture.

The scalar functions follow the definitions Blender uses for its 3-D Perlin
noise (Jenkins lookup3 hash, quintic fade, gradient set of 12 directions,
scale 0.9820, period 100000 per axis) and for Voronoi F1 (one jittered point
per unit cell, 3x3x3 search, Euclidean distance), so a node group built from
those nodes shows the same field as the Python evaluator.  Octave sums (fBm,
completed-Worley turbulence) are ours.

Everything here is compiled with numba; the ``*_points`` functions are the
vectorised entry points over arrays of points.  Each point is evaluated
independently, so results are bit-identical whatever the thread count.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit, prange

from . import streams

_M32 = 0xFFFFFFFF
_PERLIN_PERIOD = 100000.0
# The mean of completed Worley noise (1 - F1, clamped): measured over 4 million uniform points, 0.4796
# (tests/test_levels.py measures it again).
COMPLETED_WORLEY_MEAN = 0.4796
_PERLIN_SCALE_3D = 0.9820
_INV_2POW31 = 1.0 / 2147483648.0


@njit(inline="always", cache=True)
def _rot(x: int, k: int) -> int:
    return ((x << k) | (x >> (32 - k))) & _M32


@njit(inline="always", cache=True)
def _final(a: int, b: int, c: int) -> int:
    c ^= b
    c = (c - _rot(b, 14)) & _M32
    a ^= c
    a = (a - _rot(c, 11)) & _M32
    b ^= a
    b = (b - _rot(a, 25)) & _M32
    c ^= b
    c = (c - _rot(b, 16)) & _M32
    a ^= c
    a = (a - _rot(c, 4)) & _M32
    b ^= a
    b = (b - _rot(a, 14)) & _M32
    c ^= b
    c = (c - _rot(b, 24)) & _M32
    return c


@njit(inline="always", cache=True)
def _mix(a: int, b: int, c: int) -> tuple[int, int, int]:
    a = (a - c) & _M32
    a ^= _rot(c, 4)
    c = (c + b) & _M32
    b = (b - a) & _M32
    b ^= _rot(a, 6)
    a = (a + c) & _M32
    c = (c - b) & _M32
    c ^= _rot(b, 8)
    b = (b + a) & _M32
    a = (a - c) & _M32
    a ^= _rot(c, 16)
    c = (c + b) & _M32
    b = (b - a) & _M32
    b ^= _rot(a, 19)
    a = (a + c) & _M32
    c = (c - b) & _M32
    c ^= _rot(b, 4)
    b = (b + a) & _M32
    return a, b, c


@njit(cache=True)
def hash_uint3(kx: int, ky: int, kz: int) -> int:
    """Jenkins lookup3 hash of three 32-bit integers (negative ones wrap)."""
    a = (0xDEADBEEF + (3 << 2) + 13 + (kx & _M32)) & _M32
    b = (0xDEADBEEF + (3 << 2) + 13 + (ky & _M32)) & _M32
    c = (0xDEADBEEF + (3 << 2) + 13 + (kz & _M32)) & _M32
    return _final(a, b, c)


@njit(cache=True)
def hash_uint2(kx: int, ky: int) -> int:
    """Jenkins lookup3 hash of two 32-bit integers: Blender's hash behind the Random Value node."""
    init = 0xDEADBEEF + (2 << 2) + 13
    a = (init + (kx & _M32)) & _M32
    b = (init + (ky & _M32)) & _M32
    return _final(a, b, init)


@njit(cache=True)
def hash_uint4(kx: int, ky: int, kz: int, kw: int) -> int:
    init = 0xDEADBEEF + (4 << 2) + 13
    a = (init + (kx & _M32)) & _M32
    b = (init + (ky & _M32)) & _M32
    c = (init + (kz & _M32)) & _M32
    a, b, c = _mix(a, b, c)
    a = (a + (kw & _M32)) & _M32
    return _final(a, b, c)


@njit(inline="always", cache=True)
def _fade(t: float) -> float:
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


@njit(inline="always", cache=True)
def _grad3(h: int, x: float, y: float, z: float) -> float:
    h &= 15
    u = x if h < 8 else y
    vt = x if (h == 12 or h == 14) else z
    v = y if h < 4 else vt
    if h & 1:
        u = -u
    if h & 2:
        v = -v
    return u + v


@njit(inline="always", cache=True)
def _lerp(a: float, b: float, t: float) -> float:
    return (1.0 - t) * a + t * b


@njit(cache=True)
def _perlin_unscaled(x: float, y: float, z: float) -> float:
    fx0 = math.floor(x)
    fy0 = math.floor(y)
    fz0 = math.floor(z)
    X = np.int64(fx0)
    Y = np.int64(fy0)
    Z = np.int64(fz0)
    fx = x - fx0
    fy = y - fy0
    fz = z - fz0
    u = _fade(fx)
    v = _fade(fy)
    w = _fade(fz)
    g000 = _grad3(hash_uint3(X, Y, Z), fx, fy, fz)
    g100 = _grad3(hash_uint3(X + 1, Y, Z), fx - 1.0, fy, fz)
    g010 = _grad3(hash_uint3(X, Y + 1, Z), fx, fy - 1.0, fz)
    g110 = _grad3(hash_uint3(X + 1, Y + 1, Z), fx - 1.0, fy - 1.0, fz)
    g001 = _grad3(hash_uint3(X, Y, Z + 1), fx, fy, fz - 1.0)
    g101 = _grad3(hash_uint3(X + 1, Y, Z + 1), fx - 1.0, fy, fz - 1.0)
    g011 = _grad3(hash_uint3(X, Y + 1, Z + 1), fx, fy - 1.0, fz - 1.0)
    g111 = _grad3(hash_uint3(X + 1, Y + 1, Z + 1), fx - 1.0, fy - 1.0, fz - 1.0)
    bottom = _lerp(_lerp(g000, g100, u), _lerp(g010, g110, u), v)
    top = _lerp(_lerp(g001, g101, u), _lerp(g011, g111, u), v)
    return _lerp(bottom, top, w)


@njit(cache=True)
def perlin(x: float, y: float, z: float) -> float:
    """Blender's signed 3-D Perlin noise, roughly in [-1, 1].

    Coordinates repeat every 100000 units, as in Blender (C fmod keeps the
    sign, so negative coordinates stay negative)."""
    # Blender adds half a cell beyond 1e6, where float32 coordinates land on lattice points.
    x = np.fmod(x, _PERLIN_PERIOD) + (0.5 if abs(x) >= 1.0e6 else 0.0)
    y = np.fmod(y, _PERLIN_PERIOD) + (0.5 if abs(y) >= 1.0e6 else 0.0)
    z = np.fmod(z, _PERLIN_PERIOD) + (0.5 if abs(z) >= 1.0e6 else 0.0)
    return _perlin_unscaled(x, y, z) * _PERLIN_SCALE_3D


@njit(cache=True)
def noise_texture(x: float, y: float, z: float) -> float:
    """Fac of Blender's Noise Texture (3D, Perlin, Detail 0, Distortion 0, Normalize on), in [0, 1]."""
    return 0.5 * perlin(x, y, z) + 0.5


@njit(inline="always", cache=True)
def _wrap_i32(v: int) -> int:
    return ((v + 0x80000000) & _M32) - 0x80000000


@njit(cache=True)
def hash_pcg3d_i(x: int, y: int, z: int) -> tuple[int, int, int]:
    """Blender's signed-integer PCG 3-D hash (Jarzynski and Olano 2020, as modified for OSL):
    wrap-around int32 arithmetic, arithmetic shift, result masked to 31 bits."""
    x = _wrap_i32(x * 1664525 + 1013904223)
    y = _wrap_i32(y * 1664525 + 1013904223)
    z = _wrap_i32(z * 1664525 + 1013904223)
    x = _wrap_i32(x + y * z)
    y = _wrap_i32(y + z * x)
    z = _wrap_i32(z + x * y)
    x ^= x >> 16
    y ^= y >> 16
    z ^= z >> 16
    x = _wrap_i32(x + y * z)
    y = _wrap_i32(y + z * x)
    z = _wrap_i32(z + x * y)
    return x & 0x7FFFFFFF, y & 0x7FFFFFFF, z & 0x7FFFFFFF


@njit(inline="always", cache=True)
def _u31_to_unit(h: int) -> float:
    # float(h) / float(0x7FFFFFFF) in float32, where float(0x7FFFFFFF) rounds to 2**31.
    return np.float32(h) * _INV_2POW31


@njit(cache=True)
def worley_f1(x: float, y: float, z: float) -> float:
    """Distance to the nearest feature point, as Blender's Voronoi Texture (3D, F1, Euclidean, Randomness 1).

    One feature point per unit cell at cell + hash_pcg3d_i(cell); the 27 cells
    around the point are searched."""
    cx = math.floor(x)
    cy = math.floor(y)
    cz = math.floor(z)
    lx = x - cx
    ly = y - cy
    lz = z - cz
    ix = np.int64(cx)
    iy = np.int64(cy)
    iz = np.int64(cz)
    best = 3.4028234663852886e38
    for k in range(-1, 2):
        for j in range(-1, 2):
            for i in range(-1, 2):
                hx, hy, hz = hash_pcg3d_i(ix + i, iy + j, iz + k)
                dx = i + _u31_to_unit(hx) - lx
                dy = j + _u31_to_unit(hy) - ly
                dz = k + _u31_to_unit(hz) - lz
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                if d < best:
                    best = d
    return best


@njit(cache=True)
def completed_worley(x: float, y: float, z: float) -> float:
    """The paper's completed Worley noise, 1 - F1 clamped to [0, 1]: billows rather than cells."""
    return min(1.0, max(0.0, 1.0 - worley_f1(x, y, z)))


@njit(cache=True)
def fbm_perlin(x: float, y: float, z: float, octaves: int, lacunarity: float, gain: float,
               offsets: np.ndarray, cutoff: float = math.inf) -> float:
    """Normalised fBm of Blender's Noise Texture Fac, in [0, 1].

    ``offsets`` is an (octaves, 3) array added to each octave's coordinates so
    that the lattices of successive octaves do not line up (and so a seed
    changes the field).  Octaves of a frequency above ``cutoff`` (one a coarse
    grid cannot hold) count as their mean, 1/2: the sum keeps its mean."""
    total = 0.0
    norm = 0.0
    amp = 1.0
    freq = 1.0
    for o in range(octaves):
        if freq > cutoff:
            total += amp * 0.5
        else:
            total += amp * noise_texture(x * freq + offsets[o, 0], y * freq + offsets[o, 1], z * freq + offsets[o, 2])
        norm += amp
        amp *= gain
        freq *= lacunarity
    return total / norm


@njit(cache=True)
def worley_turbulence(x: float, y: float, z: float, octaves: int, lacunarity: float, persistence: float,
                      offsets: np.ndarray, cutoff: float = math.inf) -> float:
    """Normalised sum of completed Worley octaves (paper Figure 3 uses lacunarity 3, persistence 0.33), in [0, 1];
    octaves above ``cutoff`` count as their mean (COMPLETED_WORLEY_MEAN), as in ``fbm_perlin``."""
    total = 0.0
    norm = 0.0
    amp = 1.0
    freq = 1.0
    for o in range(octaves):
        if freq > cutoff:
            total += amp * COMPLETED_WORLEY_MEAN
        else:
            total += amp * completed_worley(x * freq + offsets[o, 0], y * freq + offsets[o, 1],
                                            z * freq + offsets[o, 2])
        norm += amp
        amp *= persistence
        freq *= lacunarity
    return total / norm


# ---------------------------------------------------------------- vectorised entry points

@njit(parallel=True, cache=True)
def _map_points(points: np.ndarray, kind: int, out: np.ndarray) -> None:
    for n in prange(points.shape[0]):
        x, y, z = points[n, 0], points[n, 1], points[n, 2]
        if kind == 0:
            out[n] = perlin(x, y, z)
        elif kind == 1:
            out[n] = noise_texture(x, y, z)
        elif kind == 2:
            out[n] = worley_f1(x, y, z)
        else:
            out[n] = completed_worley(x, y, z)


@njit(parallel=True, cache=True)
def _octaves_points(points: np.ndarray, kind: int, octaves: int, lacunarity: float, gain: float, offsets: np.ndarray,
                    out: np.ndarray) -> None:
    for n in prange(points.shape[0]):
        x, y, z = points[n, 0], points[n, 1], points[n, 2]
        if kind == 0:
            out[n] = fbm_perlin(x, y, z, octaves, lacunarity, gain, offsets)
        else:
            out[n] = worley_turbulence(x, y, z, octaves, lacunarity, gain, offsets)


def _as_points(points: np.ndarray) -> np.ndarray:
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {np.shape(points)}")
    return pts


def _map(points: np.ndarray, kind: int) -> np.ndarray:
    pts = _as_points(points)
    out = np.empty(pts.shape[0], np.float64)
    _map_points(pts, kind, out)
    return out


def perlin_points(points: np.ndarray) -> np.ndarray:
    """Signed Perlin noise at each row of an (N, 3) array."""
    return _map(points, 0)


def noise_texture_points(points: np.ndarray) -> np.ndarray:
    """Blender Noise Texture Fac (one octave) at each row of an (N, 3) array."""
    return _map(points, 1)


def worley_f1_points(points: np.ndarray) -> np.ndarray:
    """Blender Voronoi Texture F1 distance at each row of an (N, 3) array."""
    return _map(points, 2)


def completed_worley_points(points: np.ndarray) -> np.ndarray:
    return _map(points, 3)


def octave_offsets(seed: int, stream: int, octaves: int) -> np.ndarray:
    """Deterministic per-octave coordinate offsets, in [0, 1000) noise units, for a seed and a stream id.

    Each is what a Random Value node (Float, 0 to 1000) gives for that Seed and the ID
    ``offset_id(stream, octave, axis)``, in float32, so the node groups compute the same offsets live."""
    out = np.empty((octaves, 3), np.float64)
    for o in range(octaves):
        for axis in range(3):
            unit = np.float32(hash_uint2(int(seed), offset_id(stream, o, axis))) / np.float32(4294967296.0)
            out[o, axis] = np.float32(1000.0) * np.float32(unit)
    return out


def offset_id(stream: int, octave: int, axis: int) -> int:
    """The Random Value ID of one offset component: 16 octaves and 3 axes per stream."""
    return (int(stream) * streams.OCTAVES_PER_STREAM + int(octave)) * streams.AXES + int(axis)


def fbm_perlin_points(points: np.ndarray, octaves: float = 4, lacunarity: float = 2.0, gain: float = 0.5, seed: int = 0,
                      stream: int = 0) -> np.ndarray:
    _check_octaves(octaves)
    pts = _as_points(points)
    out = np.empty(pts.shape[0], np.float64)
    _octaves_points(pts, 0, octaves, float(lacunarity), float(gain), octave_offsets(seed, stream, octaves), out)
    return out


def worley_turbulence_points(points: np.ndarray, octaves: int = 3, lacunarity: float = 3.0, persistence: float = 0.33,
                             seed: int = 0, stream: int = 0) -> np.ndarray:
    _check_octaves(octaves)
    pts = _as_points(points)
    out = np.empty(pts.shape[0], np.float64)
    _octaves_points(pts, 1, octaves, float(lacunarity), float(persistence), octave_offsets(seed, stream, octaves), out)
    return out


def _check_octaves(octaves: float) -> None:
    if int(octaves) != octaves or not 1 <= octaves <= 12:
        raise ValueError(f"octaves must be an integer from 1 to 12, got {octaves!r}")


def brick_points(origin: tuple[float, float, float], voxel_size: float, n: int = 8) -> np.ndarray:
    """Voxel centres of an n^3 brick whose first voxel centre is ``origin``: shape (n^3, 3), x slowest."""
    idx = np.arange(n) * float(voxel_size)
    gx, gy, gz = np.meshgrid(origin[0] + idx, origin[1] + idx, origin[2] + idx, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)


def on_brick(function: Callable, origin: tuple[float, float, float], voxel_size: float, n: int = 8, **kw) -> np.ndarray:
    """Any of the ``*_points`` functions evaluated over a whole brick: shape (n, n, n), indexed [i, j, k]."""
    return function(brick_points(origin, voxel_size, n), **kw).reshape(n, n, n)
