"""An independent Monte Carlo of the clear sky: the engine's atmosphere (atmosphere.py's constants: Rayleigh, Mie
with the Cornette-Shanks phase function, ozone, a spherical planet with a Lambertian ground) with every order of
scattering, the reference for the air's multiple-scattering table.

Per wavelength (the engine's three channels): free flights by delta tracking against the atmosphere's largest
extinction, the sun's transmittance by ratio tracking, next-event estimation of the sun (a point, unit irradiance)
at every collision and every ground bounce.  Each estimate is split into the first order of scattering and the
orders after it.  It shares no code with the engine but its constants (its own densities, tracking, sampling and
random numbers: those of benchmarks/path_tracer.py).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from addon.core.render import atmosphere as atm
from benchmarks.path_tracer import _around, _hg, _mix, _random

MAX_ORDERS = 64
OZONE = (atm.OZONE_CENTRE, atm.OZONE_HALF_WIDTH)


@njit(cache=True)
def _medium(c: int, x: float, y: float, z: float, rayleigh: np.ndarray, ozone: np.ndarray) -> tuple[float, float,
                                                                                                      float]:
    """Rayleigh scattering, Mie scattering and extinction of channel c at a point (1/m)."""
    h = math.sqrt(x * x + y * y + (z + atm.R_GROUND) ** 2) - atm.R_GROUND
    s_r = rayleigh[c] * math.exp(-h / atm.RAYLEIGH_HEIGHT)
    density_m = math.exp(-h / atm.MIE_HEIGHT)
    o = ozone[c] * max(0.0, 1.0 - abs(h - OZONE[0]) / OZONE[1])
    return s_r, atm.MIE_SCATTERING * density_m, s_r + atm.MIE_EXTINCTION * density_m + o


@njit(cache=True)
def _sphere_exit(x: float, y: float, z: float, dx: float, dy: float, dz: float, radius: float) -> float:
    """Distance to the far side of a sphere about the planet's centre (from inside it), or to its near side from
    outside (inf if the ray misses it or leaves it)."""
    zc = z + atm.R_GROUND
    b = x * dx + y * dy + zc * dz
    c = x * x + y * y + zc * zc - radius * radius
    disc = b * b - c
    if disc < 0.0:
        return math.inf
    s = math.sqrt(disc)
    if c < 0.0:
        return -b + s
    t = -b - s
    return t if t > 0.0 else math.inf


@njit(cache=True)
def _sun_transmittance(c: int, x: float, y: float, z: float, sun: np.ndarray, majorant: float, rayleigh: np.ndarray,
                       ozone: np.ndarray, state: np.uint64) -> tuple[float, np.uint64]:
    if _sphere_exit(x, y, z, sun[0], sun[1], sun[2], atm.R_GROUND - 1e-3) != math.inf:
        return 0.0, state
    end = _sphere_exit(x, y, z, sun[0], sun[1], sun[2], atm.R_TOP)
    through, t = 1.0, 0.0
    while True:
        state, u = _random(state)
        t -= math.log(u) / majorant
        if t >= end:
            return through, state
        _, _, ext = _medium(c, x + t * sun[0], y + t * sun[1], z + t * sun[2], rayleigh, ozone)
        through *= 1.0 - ext / majorant


@njit(cache=True, parallel=True)
def _radiance(c: int, eye: np.ndarray, view: np.ndarray, sun: np.ndarray, albedo: float, paths: int, seed: int,
              rayleigh: np.ndarray, ozone: np.ndarray, majorant: float, out: np.ndarray) -> None:
    """out[n, 0], out[n, 1]: the n-th chunk's sums of the first order and of the higher orders (paths per chunk).
    Each chunk is a call: with the paths' loop written inside the parallel loop, numba 0.68 summed them wrong."""
    for chunk in prange(out.shape[0]):
        state = _mix(_mix(np.uint64(seed)) ^ (np.uint64(chunk * 8 + c) * np.uint64(0xD1B54A32D192ED03)))
        out[chunk, 0], out[chunk, 1] = _chunk(c, eye, view, sun, albedo, paths, state, rayleigh, ozone, majorant)


@njit(cache=True)
def _chunk(c: int, eye: np.ndarray, view: np.ndarray, sun: np.ndarray, albedo: float, paths: int,
           state: np.uint64, rayleigh: np.ndarray, ozone: np.ndarray, majorant: float) -> tuple[float, float]:
    first, higher = 0.0, 0.0
    for _ in range(paths):
        x, y, z = eye[0], eye[1], eye[2]
        dx, dy, dz = view[0], view[1], view[2]
        weight = 1.0
        for order in range(MAX_ORDERS):
            ground = _sphere_exit(x, y, z, dx, dy, dz, atm.R_GROUND)
            top = _sphere_exit(x, y, z, dx, dy, dz, atm.R_TOP)
            end = min(ground, top)
            if end == math.inf:
                break
            t = 0.0
            scattered = False
            while True:
                state, u = _random(state)
                t -= math.log(u) / majorant
                if t >= end:
                    break
                s_r, s_m, ext = _medium(c, x + t * dx, y + t * dy, z + t * dz, rayleigh, ozone)
                state, u = _random(state)
                if u * majorant < ext:
                    scattered = True
                    break
            if not scattered and ground > top:
                break                               # out to space
            if scattered:
                x, y, z = x + t * dx, y + t * dy, z + t * dz
                weight *= (s_r + s_m) / ext
                through, state = _sun_transmittance(c, x, y, z, sun, majorant, rayleigh, ozone, state)
                cos_sun = dx * sun[0] + dy * sun[1] + dz * sun[2]
                phase = (s_r * 3.0 / (16.0 * math.pi) * (1.0 + cos_sun * cos_sun)
                         + s_m * _cornette_shanks(cos_sun)) / (s_r + s_m)
                estimate = weight * phase * through
                state, u = _random(state)
                state, a = _random(state)
                state, b = _random(state)
                if u * (s_r + s_m) < s_r:               # Rayleigh: a uniform direction, weighted
                    cos_t = 1.0 - 2.0 * a
                    weight *= 3.0 / 4.0 * (1.0 + cos_t * cos_t)
                else:                                   # Mie: Henyey-Greenstein, weighted to Cornette-Shanks
                    g = atm.MIE_G
                    s = (1.0 - g * g) / (1.0 - g + 2.0 * g * a)
                    cos_t = max(-1.0, min(1.0, (1.0 + g * g - s * s) / (2.0 * g)))
                    weight *= _cornette_shanks(cos_t) / _hg(cos_t, g)
                dx, dy, dz = _around(dx, dy, dz, cos_t, 2.0 * math.pi * b)
            else:                                       # the ground, Lambertian
                x, y, z = x + ground * dx, y + ground * dy, z + ground * dz
                r = math.sqrt(x * x + y * y + (z + atm.R_GROUND) ** 2)
                nx, ny, nz = x / r, y / r, (z + atm.R_GROUND) / r
                cos_sun = max(0.0, nx * sun[0] + ny * sun[1] + nz * sun[2])
                x, y, z = x + 1e-2 * nx, y + 1e-2 * ny, z + 1e-2 * nz
                through, state = _sun_transmittance(c, x, y, z, sun, majorant, rayleigh, ozone, state)
                estimate = weight * albedo / math.pi * cos_sun * through
                weight *= albedo
                state, a = _random(state)
                state, b = _random(state)
                dx, dy, dz = _around(nx, ny, nz, math.sqrt(a), 2.0 * math.pi * b)
            if order == 0:
                first += estimate
            else:
                higher += estimate
            if weight < 1e-3:                           # Russian roulette
                state, u = _random(state)
                if u > 0.1:
                    break
                weight *= 10.0
            if weight == 0.0:
                break
    return first, higher


@njit(cache=True, inline="always")
def _cornette_shanks(cos_t: float) -> float:
    g = atm.MIE_G
    d = 1.0 + g * g - 2.0 * g * cos_t
    return 3.0 * (1.0 - g * g) * (1.0 + cos_t * cos_t) / (8.0 * math.pi * (2.0 + g * g) * d * math.sqrt(d))


def sky_radiance(eye: np.ndarray, view: np.ndarray, sun: np.ndarray, albedo: float = 0.0, paths: int = 100_000,
                 seed: int = 1, chunks: int = 64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The clear sky's radiance from eye (metres, the engine's frame) towards the unit vector ``view`` for a sun
    of unit irradiance towards ``sun``: (first order, higher orders, standard error of their sum), RGB."""
    return sky_spectrum(eye, view, sun, np.asarray(atm.RAYLEIGH_SCATTERING, float),
                        np.asarray(atm.OZONE_ABSORPTION, float), albedo, paths, seed, chunks)


def sky_spectrum(eye: np.ndarray, view: np.ndarray, sun: np.ndarray, rayleigh: np.ndarray, ozone: np.ndarray,
                 albedo: float = 0.0, paths: int = 100_000, seed: int = 1,
                 chunks: int = 64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sky_radiance`` at any wavelengths: one per entry of ``rayleigh`` and ``ozone`` (sea-level Rayleigh
    scattering and peak ozone absorption, 1/m; the Mie haze is the same at every wavelength)."""
    n = len(rayleigh)
    first, higher, error = np.zeros(n), np.zeros(n), np.zeros(n)
    per_chunk = max(1, paths // chunks)
    for c in range(n):
        majorant = float(rayleigh[c] + atm.MIE_EXTINCTION + ozone[c])
        sums = np.zeros((chunks, 2))
        _radiance(c, np.asarray(eye, float), np.asarray(view, float), np.asarray(sun, float), float(albedo),
                  per_chunk, seed, rayleigh, ozone, majorant, sums)
        means = sums / per_chunk
        first[c], higher[c] = means.mean(axis=0)
        error[c] = means.sum(axis=1).std(ddof=1) / math.sqrt(chunks)
    return first, higher, error
