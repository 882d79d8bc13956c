"""An independent path tracer for the cloud scenes, with as many bounces as a path takes: the reference where Cycles,
which stops at 1024 volume bounces, has not converged (thick decks and towers).

The medium is the VDB's density grid as it is stored (values at voxel centres, trilinear between them), white
(albedo 1), scattering by Henyey-Greenstein of mean cosine g; a sun of unit irradiance with its angular radius,
a black world, no ground.  Free flights by delta tracking and the sun's transmittance by ratio tracking, both over
a majorant per 8^3 block of voxels walked with a 3D DDA; next-event estimation of the sun at every collision.  It
shares no code with the engine (its own camera rays, sampling and random numbers).  tests/test_path_tracer.py
checks it against the plane-parallel Monte Carlo of a slab (benchmarks/plane_parallel.py); benchmarks/
cycles_clouds.py compares it with Cycles with the paths cut at Cycles' bounces.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

BLOCK = 8                       # voxels per majorant block, along each axis
ROULETTE_BELOW = 1e-3           # the sun's transmittance under which ratio tracking plays Russian roulette


class Medium(NamedTuple):
    """The density (1/m) on a grid padded with a layer of zeros, at voxel centres origin + voxel * index, and its
    majorant per BLOCK^3 voxels."""
    density: np.ndarray
    majorant: np.ndarray
    origin: np.ndarray
    voxel: float


class View(NamedTuple):
    """A pinhole camera at eye looking down -z of rotation (world from camera); scale: sensor width / focal."""
    eye: np.ndarray
    rotation: np.ndarray
    scale: float
    width: int
    height: int


class Light(NamedTuple):
    """A sun of unit irradiance towards sun (unit vector) within its angular radius; Henyey-Greenstein g."""
    sun: np.ndarray
    sun_cos_radius: float
    g: float


@njit(cache=True, inline="always")
def _mix(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, inline="always")
def _random(state: np.uint64) -> tuple[np.uint64, float]:
    """splitmix64: the next state and a uniform number in (0, 1)."""
    state = state + np.uint64(0x9E3779B97F4A7C15)
    return state, (float(_mix(state) >> np.uint64(11)) + 0.5) / 9007199254740992.0


@njit(cache=True, inline="always")
def _sigma(grid: np.ndarray, px: float, py: float, pz: float) -> float:
    """Trilinear density at index coordinates p (the padded grid: zero on its outer layer)."""
    nx, ny, nz = grid.shape
    i, j, k = min(int(px), nx - 2), min(int(py), ny - 2), min(int(pz), nz - 2)
    fx, fy, fz = px - i, py - j, pz - k
    c00 = grid[i, j, k] * (1 - fx) + grid[i + 1, j, k] * fx
    c10 = grid[i, j + 1, k] * (1 - fx) + grid[i + 1, j + 1, k] * fx
    c01 = grid[i, j, k + 1] * (1 - fx) + grid[i + 1, j, k + 1] * fx
    c11 = grid[i, j + 1, k + 1] * (1 - fx) + grid[i + 1, j + 1, k + 1] * fx
    return (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz


@njit(cache=True)
def _track(medium: Medium, px: float, py: float, pz: float, dx: float, dy: float, dz: float, state: np.uint64,
           ratio: bool) -> tuple[float, float, np.uint64]:
    """From index point p along the world direction d: delta tracking (ratio False) gives the distance (m) to the
    first collision, inf if the ray leaves the grid; ratio tracking (ratio True) gives the transmittance to the
    grid's edge.  Returns (distance, transmittance, state)."""
    grid, majorant, voxel = medium.density, medium.majorant, medium.voxel
    nx, ny, nz = grid.shape
    hi = (nx - 1.0, ny - 1.0, nz - 1.0)
    d = (dx, dy, dz)
    p = (px, py, pz)
    t_in, t_out = 0.0, math.inf             # in index units along d
    for a in range(3):
        if d[a] == 0.0:
            if p[a] < 0.0 or p[a] > hi[a]:
                return math.inf, 1.0, state
            continue
        t0, t1 = (0.0 - p[a]) / d[a], (hi[a] - p[a]) / d[a]
        t_in, t_out = max(t_in, min(t0, t1)), min(t_out, max(t0, t1))
    if t_in >= t_out:
        return math.inf, 1.0, state
    eps = 1e-6
    x, y, z = px + (t_in + eps) * dx, py + (t_in + eps) * dy, pz + (t_in + eps) * dz
    bx, by, bz = int(x // BLOCK), int(y // BLOCK), int(z // BLOCK)
    step = (1 if dx > 0 else -1, 1 if dy > 0 else -1, 1 if dz > 0 else -1)
    nxt = [math.inf, math.inf, math.inf]
    delta = [math.inf, math.inf, math.inf]
    b = (bx, by, bz)
    q = (x, y, z)
    for a in range(3):
        if d[a] != 0.0:
            edge = (b[a] + (1 if d[a] > 0 else 0)) * BLOCK
            nxt[a] = t_in + eps + (edge - q[a]) / d[a]
            delta[a] = BLOCK / abs(d[a])
    t = t_in
    transmittance = 1.0
    mb = majorant.shape
    while t < t_out:
        seg_end = min(nxt[0], nxt[1], nxt[2], t_out)
        if 0 <= bx < mb[0] and 0 <= by < mb[1] and 0 <= bz < mb[2]:
            m = majorant[bx, by, bz] * voxel        # per index unit
            if m > 0.0:
                while True:
                    state, xi = _random(state)
                    t -= math.log(xi) / m
                    if t >= seg_end:
                        break
                    s = _sigma(grid, px + t * dx, py + t * dy, pz + t * dz) * voxel
                    if ratio:
                        transmittance *= 1.0 - s / m
                        if transmittance < ROULETTE_BELOW:
                            state, xi = _random(state)
                            if xi > 0.5:
                                return math.inf, 0.0, state
                            transmittance *= 2.0
                    else:
                        state, xi = _random(state)
                        if xi * m < s:
                            return t * voxel, 1.0, state
        t = seg_end
        if nxt[0] <= nxt[1] and nxt[0] <= nxt[2]:
            bx += step[0]
            nxt[0] += delta[0]
        elif nxt[1] <= nxt[2]:
            by += step[1]
            nxt[1] += delta[1]
        else:
            bz += step[2]
            nxt[2] += delta[2]
    return math.inf, transmittance, state


@njit(cache=True, inline="always")
def _hg(cos_theta: float, g: float) -> float:
    d = 1.0 + g * g - 2.0 * g * cos_theta
    return (1.0 - g * g) / (4.0 * math.pi * d * math.sqrt(d))


@njit(cache=True, inline="always")
def _frame(dx: float, dy: float, dz: float) -> tuple[float, float, float, float, float, float]:
    """Two unit vectors perpendicular to d and to each other."""
    if abs(dz) < 0.9:
        ux, uy, uz = dy, -dx, 0.0
    else:
        ux, uy, uz = 0.0, dz, -dy
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / n, uy / n, uz / n
    return ux, uy, uz, dy * uz - dz * uy, dz * ux - dx * uz, dx * uy - dy * ux


@njit(cache=True, inline="always")
def _around(dx: float, dy: float, dz: float, cos_t: float, phi: float) -> tuple[float, float, float]:
    ux, uy, uz, vx, vy, vz = _frame(dx, dy, dz)
    sin_t = math.sqrt(max(0.0, 1.0 - cos_t * cos_t))
    a, b = sin_t * math.cos(phi), sin_t * math.sin(phi)
    return a * ux + b * vx + cos_t * dx, a * uy + b * vy + cos_t * dy, a * uz + b * vz + cos_t * dz


@njit(cache=True, parallel=True)
def _render(medium: Medium, view: View, light: Light, samples: int, max_vertices: int, seed: int,
            out: np.ndarray) -> None:
    origin, voxel = medium.origin, medium.voxel
    eye, rotation, scale, width, height = view
    sun, sun_cos_radius, g = light
    for pixel in prange(width * height):
        i, j = pixel % width, pixel // width
        # Each pixel's sequence starts at a scrambled place: starts a multiple of the step apart would make
        # neighbouring pixels draw the same numbers, one draw apart.
        state = _mix(_mix(np.uint64(seed)) ^ (np.uint64(pixel) * np.uint64(0xD1B54A32D192ED03)))
        total = 0.0
        for _ in range(samples):
            state, a = _random(state)
            state, b = _random(state)
            u, v = (i + a - 0.5 * width) / width * scale, (j + b - 0.5 * height) / width * scale
            dx = rotation[0, 0] * u + rotation[0, 1] * v - rotation[0, 2]
            dy = rotation[1, 0] * u + rotation[1, 1] * v - rotation[1, 2]
            dz = rotation[2, 0] * u + rotation[2, 1] * v - rotation[2, 2]
            n = math.sqrt(dx * dx + dy * dy + dz * dz)
            dx, dy, dz = dx / n, dy / n, dz / n
            px, py, pz = (eye[0] - origin[0]) / voxel, (eye[1] - origin[1]) / voxel, (eye[2] - origin[2]) / voxel
            for _vertex in range(max_vertices):
                t, _, state = _track(medium, px, py, pz, dx, dy, dz, state, False)
                if t == math.inf:
                    break
                px, py, pz = px + t / voxel * dx, py + t / voxel * dy, pz + t / voxel * dz
                state, a = _random(state)
                state, b = _random(state)
                sx, sy, sz = _around(sun[0], sun[1], sun[2], 1.0 - a * (1.0 - sun_cos_radius), 2.0 * math.pi * b)
                _, through, state = _track(medium, px, py, pz, sx, sy, sz, state, True)
                total += _hg(dx * sx + dy * sy + dz * sz, g) * through
                state, a = _random(state)
                state, b = _random(state)
                if abs(g) < 1e-4:
                    cos_t = 1.0 - 2.0 * a
                else:
                    s = (1.0 - g * g) / (1.0 - g + 2.0 * g * a)
                    cos_t = max(-1.0, min(1.0, (1.0 + g * g - s * s) / (2.0 * g)))
                dx, dy, dz = _around(dx, dy, dz, cos_t, 2.0 * math.pi * b)
        out[j, i] = total / samples


def majorants(grid: np.ndarray) -> np.ndarray:
    """The largest value each block's trilinear samples can take: over its voxels and the next layer's."""
    nb = [-(-n // BLOCK) for n in grid.shape]
    out = np.zeros(nb, np.float32)
    for bx, by, bz in np.ndindex(*nb):
        out[bx, by, bz] = grid[bx * BLOCK:(bx + 1) * BLOCK + 1, by * BLOCK:(by + 1) * BLOCK + 1,
                               bz * BLOCK:(bz + 1) * BLOCK + 1].max()
    return out


def render(density: np.ndarray, origin: np.ndarray, voxel: float, eye: np.ndarray, rotation: np.ndarray,
           scale: float, width: int, height: int, sun_direction: np.ndarray, sun_angular_radius: float, g: float,
           samples: int, max_bounces: int | None = None, seed: int = 1) -> np.ndarray:
    """Radiance (height, width), rows bottom to top, of a white medium of ``density`` (1/m, values at the voxel
    centres origin + voxel * index) lit by a sun of unit irradiance, through a pinhole camera at ``eye`` looking
    down -z of ``rotation`` (world from camera) with sensor width / focal length ``scale``.  ``max_bounces``
    as Cycles' volume bounces (None: unbounded)."""
    grid = np.zeros([n + 2 for n in density.shape], np.float32)
    grid[1:-1, 1:-1, 1:-1] = density
    out = np.zeros((height, width))
    vertices = 10 ** 9 if max_bounces is None else max_bounces + 1
    medium = Medium(grid, majorants(grid), np.asarray(origin, float) - voxel, float(voxel))
    view = View(np.asarray(eye, float), np.ascontiguousarray(rotation, float), float(scale), int(width), int(height))
    light = Light(np.asarray(sun_direction, float), math.cos(sun_angular_radius), float(g))
    _render(medium, view, light, int(samples), vertices, int(seed), out)
    return out
