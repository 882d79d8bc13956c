"""The atmosphere of a spherical planet: Rayleigh and Mie scattering with exponential profiles and an ozone
absorption layer.  Constants: Hillaire 2020 ("A Scalable and Production Ready Sky and Atmosphere Rendering
Technique", EGSR 2020; the values of its reference implementation's Earth setup), at 680, 550 and 440 nm.

Coordinates are the model's: metres, z up from sea level; the planet's centre is at (0, 0, -R_ground).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .. import interpolate

R_GROUND = 6360.0e3
R_TOP = 6460.0e3
RAYLEIGH_SCATTERING = np.array([5.802e-6, 13.558e-6, 33.1e-6])     # 1/m at sea level
RAYLEIGH_HEIGHT = 8000.0
MIE_SCATTERING = 3.996e-6
MIE_EXTINCTION = 4.440e-6
MIE_HEIGHT = 1200.0
MIE_G = 0.8                                                         # Cornette-Shanks
OZONE_ABSORPTION = np.array([0.650e-6, 1.881e-6, 0.085e-6])        # 1/m at the peak
OZONE_CENTRE, OZONE_HALF_WIDTH = 25000.0, 15000.0

LUT_HEIGHTS, LUT_ANGLES = 128, 256


@njit(cache=True)
def altitude(x: float, y: float, z: float) -> float:
    """Height above the ground sphere."""
    zc = z + R_GROUND
    return math.sqrt(x * x + y * y + zc * zc) - R_GROUND


@njit(cache=True)
def ray_sphere(ox: float, oy: float, oz: float, dx: float, dy: float, dz: float, radius: float) -> tuple[float, float]:
    """Distances (t0, t1) along a unit ray to a sphere about the planet's centre; (inf, inf) if it misses."""
    oz2 = oz + R_GROUND
    b = ox * dx + oy * dy + oz2 * dz
    c = ox * ox + oy * oy + oz2 * oz2 - radius * radius
    disc = b * b - c
    if disc < 0.0:
        return math.inf, math.inf
    s = math.sqrt(disc)
    # Stable roots.
    q = -b - s if b > 0.0 else -b + s
    t0, t1 = c / q if q != 0.0 else -b, q
    if t0 > t1:
        t0, t1 = t1, t0
    return t0, t1


@njit(cache=True)
def air_at(h: float) -> tuple[tuple[float, float, float], float, tuple[float, float, float]]:
    """The air at height h: Rayleigh scattering (RGB), Mie scattering, extinction (RGB), in 1/m."""
    h = max(h, 0.0)
    dr = math.exp(-h / RAYLEIGH_HEIGHT)
    dm = math.exp(-h / MIE_HEIGHT)
    do = max(0.0, 1.0 - abs(h - OZONE_CENTRE) / OZONE_HALF_WIDTH)
    r = RAYLEIGH_SCATTERING
    rayleigh = (r[0] * dr, r[1] * dr, r[2] * dr)
    mie_ext = MIE_EXTINCTION * dm
    o = OZONE_ABSORPTION
    extinction = (rayleigh[0] + mie_ext + o[0] * do, rayleigh[1] + mie_ext + o[1] * do,
                  rayleigh[2] + mie_ext + o[2] * do)
    return rayleigh, MIE_SCATTERING * dm, extinction


@njit(cache=True)
def coefficients(h: float, out_scat_r: np.ndarray, out_ext: np.ndarray) -> float:
    """``air_at`` into arrays: Rayleigh scattering into out_scat_r, extinction into out_ext; returns Mie."""
    rayleigh, mie, extinction = air_at(h)
    for c in range(3):
        out_scat_r[c] = rayleigh[c]
        out_ext[c] = extinction[c]
    return mie


@njit(cache=True)
def optical_depth(ox: float, oy: float, oz: float, dx: float, dy: float, dz: float, length: float, steps: int,
                  out: np.ndarray) -> None:
    """Optical depth (RGB) of the air along a segment, midpoint rule."""
    scat = np.empty(3)
    ext = np.empty(3)
    out[:] = 0.0
    dt = length / steps
    for i in range(steps):
        t = (i + 0.5) * dt
        coefficients(altitude(ox + t * dx, oy + t * dy, oz + t * dz), scat, ext)
        for c in range(3):
            out[c] += ext[c] * dt


@njit(cache=True)
def transmittance_to_space(ox: float, oy: float, oz: float, dx: float, dy: float, dz: float, steps: int,
                           out: np.ndarray) -> None:
    """Transmittance of the air from a point towards a direction, to the top of the atmosphere (0 if the ground
    is in the way)."""
    g0, g1 = ray_sphere(ox, oy, oz, dx, dy, dz, R_GROUND)
    if g0 > 0.0 and g0 != math.inf:
        out[:] = 0.0
        return
    t0, t1 = ray_sphere(ox, oy, oz, dx, dy, dz, R_TOP)
    if t1 == math.inf or t1 <= 0.0:
        out[:] = 1.0
        return
    start = max(t0, 0.0)
    optical_depth(ox + start * dx, oy + start * dy, oz + start * dz, dx, dy, dz, t1 - start, steps, out)
    for c in range(3):
        out[c] = math.exp(-out[c])


@njit(inline="always", cache=True)
def sun_angle(x: float, y: float, z: float, sx: float, sy: float, sz: float) -> tuple[float, float]:
    """Where a point stands in the air's tables: its height above the ground sphere and the cosine between its
    local vertical and the sun (towards (sx, sy, sz))."""
    zc = z + R_GROUND
    r = math.sqrt(x * x + y * y + zc * zc)
    return r - R_GROUND, (x * sx + y * sy + zc * sz) / r


@njit(cache=True)
def table_at(table: np.ndarray, h: float, cos_zenith: float) -> tuple[float, float, float]:
    """An (heights, angles, 3) air table (the sun's transmittance, Psi_ms) at a height and sun cosine, bilinear:
    heights on a square-root scale up to the top of the atmosphere, cosines evenly over [-1, 1]."""
    u = math.sqrt(min(max(h, 0.0), R_TOP - R_GROUND) / (R_TOP - R_GROUND)) * (table.shape[0] - 1)
    v = (min(max(cos_zenith, -1.0), 1.0) * 0.5 + 0.5) * (table.shape[1] - 1)
    return interpolate.bilinear_rgb(table, u, v)


def transmittance_lut(steps: int = 500) -> np.ndarray:
    """Sun transmittance T(h, cos zenith), (LUT_HEIGHTS, LUT_ANGLES, 3), by ray marching each entry."""
    return _build_lut(steps)


@njit(cache=True)
def _build_lut(steps: int) -> np.ndarray:
    lut = np.empty((LUT_HEIGHTS, LUT_ANGLES, 3))
    out = np.empty(3)
    for i in range(LUT_HEIGHTS):
        h = (i / (LUT_HEIGHTS - 1)) ** 2 * (R_TOP - R_GROUND)
        for j in range(LUT_ANGLES):
            cos_zenith = j / (LUT_ANGLES - 1) * 2.0 - 1.0
            sin = math.sqrt(max(0.0, 1.0 - cos_zenith * cos_zenith))
            transmittance_to_space(0.0, 0.0, h, sin, 0.0, cos_zenith, steps, out)
            lut[i, j, :] = out
    return lut


@njit(cache=True)
def sun_transmittance(lut: np.ndarray, x: float, y: float, z: float, sx: float, sy: float, sz: float) -> tuple[float,
                      float, float]:
    """Sun transmittance (RGB) at p from the table."""
    h, cos_zenith = sun_angle(x, y, z, sx, sy, sz)
    return table_at(lut, h, cos_zenith)


@njit(cache=True)
def lut_transmittance(lut: np.ndarray, x: float, y: float, z: float, sx: float, sy: float, sz: float,
                      out: np.ndarray) -> None:
    """``sun_transmittance`` into an array."""
    t = sun_transmittance(lut, x, y, z, sx, sy, sz)
    for c in range(3):
        out[c] = t[c]


# The air's multiple scattering (Hillaire 2020, section 5.5): Psi_ms(h, mu_sun), the radiance that orders >= 2 of
# the sunlight bring to a point, per unit sun irradiance and before the point's own scattering coefficient.  From
# each table node the second order L_2 and the share f_ms of light scattered back to it are integrated over the
# sphere with an isotropic phase function; the higher orders are taken as a geometric series, Psi = L_2 / (1 - f_ms).
MS_HEIGHTS, MS_ANGLES = 32, 32
MS_POLAR, MS_AZIMUTH, MS_STEPS = 16, 8, 64
UNIFORM_PHASE = 1.0 / (4.0 * math.pi)


def multiple_scattering_lut(transmittance: np.ndarray, ground_albedo: np.ndarray) -> np.ndarray:
    """Psi_ms over (height, cosine of the sun's zenith angle), (MS_HEIGHTS, MS_ANGLES, 3), for a Lambertian ground
    of ``ground_albedo`` (RGB); ``transmittance`` is ``transmittance_lut()``."""
    return _build_ms_lut(transmittance, np.asarray(ground_albedo, np.float64))


@njit(cache=True)
def _ms_node(h: float) -> float:
    return (h / (MS_HEIGHTS - 1)) ** 2 * (R_TOP - R_GROUND)


@njit(parallel=True, cache=True)
def _build_ms_lut(transmittance: np.ndarray, albedo: np.ndarray) -> np.ndarray:
    lut = np.empty((MS_HEIGHTS, MS_ANGLES, 3))
    for n in prange(MS_HEIGHTS * MS_ANGLES):
        i, j = n // MS_ANGLES, n % MS_ANGLES
        mu_sun = j / (MS_ANGLES - 1) * 2.0 - 1.0
        sun = (math.sqrt(max(0.0, 1.0 - mu_sun * mu_sun)), 0.0, mu_sun)
        l2, f_ms = _second_order(_ms_node(i), sun, transmittance, albedo)
        for c in range(3):
            lut[i, j, c] = l2[c] / (1.0 - f_ms[c])
    return lut


@njit(cache=True)
def _second_order(h: float, sun: tuple[float, float, float], transmittance: np.ndarray,
                  albedo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """L_2 and f_ms at height h: the sphere's directions in MS_POLAR bands of equal solid angle, MS_AZIMUTH
    azimuths over the half the sun's plane mirrors, MS_STEPS steps along each ray, denser near the point."""
    l2, f_ms = np.zeros(3), np.zeros(3)
    scat, ext = np.empty(3), np.empty(3)
    weight = UNIFORM_PHASE * 4.0 * math.pi / (MS_POLAR * MS_AZIMUTH)
    for a in range(MS_POLAR):
        dz = 1.0 - 2.0 * (a + 0.5) / MS_POLAR
        sin = math.sqrt(max(0.0, 1.0 - dz * dz))
        for b in range(MS_AZIMUTH):
            phi = math.pi * (b + 0.5) / MS_AZIMUTH
            dx, dy = sin * math.cos(phi), sin * math.sin(phi)
            g0, g1 = ray_sphere(0.0, 0.0, h, dx, dy, dz, R_GROUND)
            hits_ground = g0 != math.inf and g1 > 1e-3          # from the ground itself too (h = 0, g0 = 0)
            length = max(g0, 0.0) if hits_ground else ray_sphere(0.0, 0.0, h, dx, dy, dz, R_TOP)[1]
            path = np.ones(3)
            t = 0.0
            for k in range(MS_STEPS):
                dt = length * (2 * k + 1) / (MS_STEPS * MS_STEPS)
                x, y, z = (t + 0.5 * dt) * dx, (t + 0.5 * dt) * dy, h + (t + 0.5 * dt) * dz
                mie = coefficients(altitude(x, y, z), scat, ext)
                t_sun = sun_transmittance(transmittance, x, y, z, sun[0], sun[1], sun[2])
                for c in range(3):
                    s = scat[c] + mie
                    step_t = math.exp(-ext[c] * dt)
                    # the step's scattering, exact for constant coefficients over it
                    scattered = path[c] * s * (1.0 - step_t) / max(ext[c], 1e-30)
                    l2[c] += weight * scattered * UNIFORM_PHASE * t_sun[c]
                    f_ms[c] += weight * scattered
                    path[c] *= step_t
                t += dt
            if hits_ground:
                x, y, z = length * dx, length * dy, h + length * dz
                zc = z + R_GROUND
                r = math.sqrt(x * x + y * y + zc * zc)
                cos_sun = max(0.0, (x * sun[0] + y * sun[1] + zc * sun[2]) / r)
                t_sun = sun_transmittance(transmittance, x, y, z, sun[0], sun[1], sun[2])
                for c in range(3):
                    l2[c] += weight * path[c] * t_sun[c] * cos_sun * albedo[c] / math.pi
    return l2, f_ms
