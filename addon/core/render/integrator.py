"""The ray-marching kernels: equations 3-5 of Cortial et al. 2017.

    L(o, w) = T(o, s) R(s) + J_atm + J_cl,  T = T_atm * T_cl                                        (3)
    J_atm = int T(o, p) sigma_s_atm(p) P_atm(theta) T(p, sun) L_sun_atm dp                          (4)
    J_cl  = int T(o, p) sigma_s_cl(p) (P_cl(theta) T_cl(p, sun) L_sun_cl + mu(p) A) dp              (5)

``trace`` is equation 3 for one ray, ``step`` one step of the integrals 4 and 5, exact for coefficients constant
over the step (Hillaire 2016, eq. 17): J += T (S - S exp(-sigma_t dt)) / sigma_t, then T *= exp(-sigma_t dt).
In *full* mode the atmosphere's sun rays are shadowed by the clouds; in *simplified* mode they are not, and cloud
work is skipped where sigma = 0.  With the planet's curvature on, every cloud lookup of a camera ray is made in the
clouds' frame (``cloud_frame``).  The kernels take the records of ``records.py``.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit, prange
from numba.core import types
from numba.extending import overload

from .. import interpolate, levels
from .. import model as model_mod
from . import atmosphere as atm
from . import phase as ph
from . import records
from . import volumes as vol
from .records import Media, Scene

if TYPE_CHECKING:
    from ..model import Model
    from ..render.records import Camera, Clouds, Ground, Lighting, Media, Phase, Scene, Settings, ShadowVolume

# Secondary rays stop once the optical depth passes this (transmittance below 1e-6).
TAU_MAX = 14.0
# Within clouds the air's coefficients are re-evaluated only after this distance (they vary over kilometres).
AIR_REUSE_M = 250.0
# With the planet's curvature no skip through empty bricks is longer than this: how far a ray can bend from its
# tangent over a skip (cloud_frame_bend) grows with it (by 49 m at this length).
CURVED_SKIP_M = 25e3
# A ray's air steps (outside the clouds' box) are spread AIR_MASS_SHARE by the air's mass and the rest by length,
# so that they crowd where the air is dense: uniform steps left the lowest kilometres, where the Mie haze and the
# clouds' shadows are, a few steps on a ray that goes on to the atmosphere's top (README, Render benchmark: at the
# same steps the clear sky's error 4.5-5x lower, with clouds 3.3-3.6x).  The mass is summed over AIR_MASS_NODES
# pieces, shorter towards the denser end; RAYLEIGH_SHARE is Rayleigh's share of sea-level extinction at 550 nm.
AIR_MASS_SHARE = 0.75
AIR_MASS_NODES = 8
RAYLEIGH_SHARE = 13.558 / (13.558 + 4.440)


class Ray(NamedTuple):
    origin: tuple
    direction: tuple
    p_rayleigh: float           # the phase functions at the ray's scattering angle, the same all along it
    p_mie: float
    p_cl: float


class Air(NamedTuple):
    """The air's coefficients where they were last evaluated along the ray (1/m, RGB)."""
    rayleigh_scattering: tuple
    mie_scattering: float
    extinction: tuple
    sun_transmittance: tuple    # T_atm(p, sun)
    multiple: tuple             # Psi_ms(p), the radiance of the air's orders >= 2 per unit sun irradiance
    at: float                   # the distance along the ray where they were evaluated


class Path(NamedTuple):
    """What the march has gathered from the ray's origin o to the current point p."""
    j_atm: tuple                # equation 4 so far (RGB)
    j_cl: tuple                 # equation 5 so far
    transmittance: tuple        # T(o, p) = T_atm T_cl
    cloud_transmittance: float  # T_cl(o, p)
    air: Air


NO_AIR = Air((0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), -math.inf)
START = Path((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 1.0, NO_AIR)
# The channels of a rendered image: linear RGB radiance, then these.
CLOUD_TRANSMITTANCE, DEPTH = 3, 4
IMAGE_CHANNELS = 5


@njit(inline="always", cache=True)
def _point(ray: Ray, t: float) -> tuple[float, float, float]:
    o, d = ray.origin, ray.direction
    return o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]


@njit(cache=True)
def camera_ray(camera: Camera, width: int, height: int, i: int, j: int) -> tuple[float, float, float]:
    """World direction of pixel (i, j); j = 0 is the bottom row, as in Blender's render result."""
    if camera.equirectangular:
        lon = ((i + 0.5) / width - 0.5) * 2.0 * math.pi
        lat = ((j + 0.5) / height - 0.5) * math.pi
        cx, cy, cz = math.sin(lon) * math.cos(lat), math.sin(lat), -math.cos(lon) * math.cos(lat)
    else:
        d = height if camera.fit_vertical else width
        big = max(width, height)
        u = (i + 0.5 - 0.5 * width) / d + camera.shift[0] * big / d
        v = (j + 0.5 - 0.5 * height) / d + camera.shift[1] * big / d
        cx, cy, cz = u * camera.scale, v * camera.scale, -1.0
    r = camera.rotation
    dx = r[0, 0] * cx + r[0, 1] * cy + r[0, 2] * cz
    dy = r[1, 0] * cx + r[1, 1] * cy + r[1, 2] * cz
    dz = r[2, 0] * cx + r[2, 1] * cy + r[2, 2] * cz
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx / n, dy / n, dz / n


@njit(cache=True)
def ray_box(o: tuple[float, float, float], d: tuple[float, float, float], lo: tuple[float, float, float] | np.ndarray,
            hi: tuple[float, float, float] | np.ndarray) -> tuple[float, float]:
    """Entry and exit distances of a ray and an axis-aligned box ((inf, -inf) when it misses)."""
    t0, t1 = -math.inf, math.inf
    for a in range(3):
        if abs(d[a]) < 1e-300:
            if o[a] < lo[a] or o[a] > hi[a]:
                return math.inf, -math.inf
        else:
            ta = (lo[a] - o[a]) / d[a]
            tb = (hi[a] - o[a]) / d[a]
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
    if t0 > t1:
        return math.inf, -math.inf
    return t0, t1


@njit(inline="always", cache=True)
def cloud_frame(settings: Settings, x: float, y: float, z: float) -> tuple[float, float, float]:
    """The clouds' frame at a world point.  With the planet's curvature on, the point's radial projection onto the
    plane tangent to the planet at the origin (x, y; straight lines stay straight) and its altitude (z), so the
    clouds, baked flat, follow the curved ground; the world itself when it is off.  The clouds, their shadow volume
    and the light solve live in this frame and the sun lights them there from one direction; the air and the
    planet's sphere live in the world."""
    if not settings.curvature:
        return x, y, z
    zc = z + atm.R_GROUND
    s = atm.R_GROUND / zc
    return x * s, y * s, math.sqrt(x * x + y * y + zc * zc) - atm.R_GROUND


@njit(inline="always", cache=True)
def cloud_frame_direction(settings: Settings, x: float, y: float, z: float, altitude: float, dx: float, dy: float,
                          dz: float) -> tuple[float, float, float]:
    """The derivative of cloud_frame along a world direction d at a world point (``altitude``: its cloud_frame z):
    the direction a ray has there in the clouds' frame (not of unit length: distances along it are the ray's
    own)."""
    if not settings.curvature:
        return dx, dy, dz
    zc = z + atm.R_GROUND
    s = atm.R_GROUND / (zc * zc)
    return s * (dx * zc - x * dz), s * (dy * zc - y * dz), (x * dx + y * dy + zc * dz) / (altitude + atm.R_GROUND)


@njit(inline="always", cache=True)
def cloud_frame_bend(settings: Settings, z: float, dx: float, dy: float, dz_world: float,
                     length: float) -> tuple[float, float, float]:
    """How much steeper, per metre, than its direction (dx, dy in the clouds' frame, cloud_frame_direction) a
    ray's path there can become over the next ``length`` metres: its curvature in that frame times length / 2, so
    the path lies between its tangent and the line this much steeper (vol.brick_skip).  The altitude's second
    derivative is (1 - h'^2) / r, at most 1/R, upwards; the projection's is -2 dz x' / (z + R) (dz the world
    direction's)."""
    if not settings.curvature:
        return 0.0, 0.0, 0.0
    a = -dz_world / (z + atm.R_GROUND) * length
    return a * dx, a * dy, 0.5 * length / atm.R_GROUND


@njit(inline="always", cache=True)
def world_box(settings: Settings, lo: np.ndarray | tuple, hi: np.ndarray | tuple) -> tuple[tuple, tuple]:
    """A world box holding the clouds'-frame box [lo, hi] (cloud_frame): itself when flat; with the curvature,
    reaching down to where its bottom falls at its farthest corner and out by its top's larger radius."""
    if not settings.curvature:
        return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])
    r = atm.R_GROUND
    out = (r + max(hi[2], 0.0)) / r
    far = math.sqrt(max(lo[0] * lo[0], hi[0] * hi[0]) + max(lo[1] * lo[1], hi[1] * hi[1]) + r * r)
    return ((min(lo[0], lo[0] * out), min(lo[1], lo[1] * out), (r + lo[2]) * r / far - r),
            (max(hi[0], hi[0] * out), max(hi[1], hi[1] * out), hi[2]))


@njit(inline="always", cache=True)
def shell_span(settings: Settings, o: tuple[float, float, float], d: tuple[float, float, float], lo_z: float,
               hi_z: float) -> tuple[float, float]:
    """With the curvature on, the distances along a ray from its first to its last point between the altitudes
    lo_z and hi_z (the clouds' frame's z; (inf, -inf) if it has none); everything when flat.  world_box reaches
    down to where the clouds' bottom falls at their farthest corner, kilometres below the ground near the middle
    of a wide sky, and a ray to the ground there would march the clouds' empty bricks instead of the air."""
    if not settings.curvature:
        return -math.inf, math.inf
    a0, a1 = atm.ray_sphere(o[0], o[1], o[2], d[0], d[1], d[2], atm.R_GROUND + hi_z)
    if a0 == math.inf or a1 < 0.0:
        return math.inf, -math.inf
    first = max(a0, 0.0)
    zc = o[2] + atm.R_GROUND
    if math.sqrt(o[0] * o[0] + o[1] * o[1] + zc * zc) - atm.R_GROUND < lo_z:
        first = max(first, atm.ray_sphere(o[0], o[1], o[2], d[0], d[1], d[2], atm.R_GROUND + lo_z)[1])
    return first, a1


def cloud_values(clouds: Clouds, model: Model | None, x: float, y: float, z: float) -> tuple[float, float]:
    """Cloud sigma and mu at a point: from the model itself (``model`` a core.model.Model), or the grids (None)."""


@overload(cloud_values, inline="always")
def _cloud_values(clouds, model, x, y, z):  # noqa: ANN001, ANN202
    # Chosen when the kernel is compiled, from the type of ``model``: grid renders carry no test at all
    # (a run-time test here slowed grid renders by about 40 %).  No annotations: numba requires this function's
    # parameters to be exactly those of the implementations it returns.
    if isinstance(model, types.NoneType):
        return lambda clouds, model, x, y, z: vol.sample(clouds, x, y, z)
    return lambda clouds, model, x, y, z: model_mod.F(model, x, y, z)


@njit(cache=True, _nrt=False)
def cloud_optical_depth(p: tuple[float, float, float], d: tuple[float, float, float], clouds: Clouds,
                        model: Model | None, step_voxels: float, skip_step: float) -> float:
    """Optical depth of the clouds from p along d, to the edge of the volumes' box, in steps of ``step_voxels``
    voxels of the volume sampled."""
    t0, t1 = ray_box(p, d, clouds.box_min, clouds.box_max)
    if t1 <= 0.0 or t0 > t1:
        return 0.0
    px, py, pz = p
    dx, dy, dz = d
    t = max(t0, 0.0)
    tau = 0.0
    while t < t1:
        inside, length = vol.brick_skip(clouds, px + t * dx, py + t * dy, pz + t * dz, dx, dy, dz)
        if not inside:
            t += length + 1e-6 * skip_step
            continue
        dt = min(step_voxels * length, t1 - t)
        tm = t + 0.5 * dt
        s, _ = cloud_values(clouds, model, px + tm * dx, py + tm * dy, pz + tm * dz)
        tau += s * dt
        if tau > TAU_MAX:
            break
        t += dt
    return tau


@njit(cache=True, _nrt=False)
def shadow_lookup(shadow: ShadowVolume, x: float, y: float, z: float, in_cloud: bool) -> float:
    """Cloud transmittance towards the sun from the shadow volume.  For a point in a cloud, exp(-optical depth),
    the depth interpolated between nodes: at a lit face the transmittance falls within metres, and interpolating it
    made a side-lit cumulus congestus at 60 m nodes 4 times too bright in single scattering against exact sun rays
    and Cycles.  For a point in the air (or on the ground), along each of the four columns (sun rays) around it
    exp(-optical depth) with the depth interpolated along the column, then the four transmittances interpolated
    across the columns: a beam passing a cloud's edge keeps the mean of its rays' transmittance, and the optical
    depth's mean darkened the air's shadow edges (the mixed sky's `default` image against exact sun rays: 0.94 %
    this way, 1.52 % with optical depth everywhere)."""
    c, fi, fj, fk = _shadow_node(shadow, x, y, z, 0)
    if c < 0:
        return 1.0
    if in_cloud:
        return math.exp(-max(0.0, interpolate.trilinear(shadow.optical_depth[c], fi, fj, fk)))
    depth = shadow.optical_depth[c]
    cascades, nu, nv, nw = shadow.optical_depth.shape
    i0, i1, ti = interpolate.clamped_cell(fi, nu)
    j0, j1, tj = interpolate.clamped_cell(fj, nv)
    k0, k1, tk = interpolate.clamped_cell(fk, nw)
    d00 = max(0.0, depth[i0, j0, k0] * (1.0 - tk) + depth[i0, j0, k1] * tk)
    d01 = max(0.0, depth[i0, j1, k0] * (1.0 - tk) + depth[i0, j1, k1] * tk)
    d10 = max(0.0, depth[i1, j0, k0] * (1.0 - tk) + depth[i1, j0, k1] * tk)
    d11 = max(0.0, depth[i1, j1, k0] * (1.0 - tk) + depth[i1, j1, k1] * tk)
    if d00 == d01 == d10 == d11:            # clear air, or a shadow's inside: one exponential
        return math.exp(-d00)
    t00, t01, t10, t11 = math.exp(-d00), math.exp(-d01), math.exp(-d10), math.exp(-d11)
    return (t00 * (1.0 - tj) + t01 * tj) * (1.0 - ti) + (t10 * (1.0 - tj) + t11 * tj) * ti


@njit(cache=True, _nrt=False)
def shadow_depth(shadow: ShadowVolume, x: float, y: float, z: float, first: int) -> float:
    """Cloud optical depth towards the sun from the shadow volume (cascades from ``first`` on), trilinear."""
    c, fi, fj, fk = _shadow_node(shadow, x, y, z, first)
    if c < 0:
        return 0.0
    return max(0.0, interpolate.trilinear(shadow.optical_depth[c], fi, fj, fk))


@njit(inline="always", cache=True)
def _shadow_node(shadow: ShadowVolume, x: float, y: float, z: float, first: int) -> tuple[int, float, float, float]:
    """The finest cascade of the shadow volume (from ``first`` on) that holds the point, and the point's fractional
    node there; cascade -1 where none does.  A cascade holds the points of its columns short of its sunward end;
    its columns start from the coarser cascades, so it adds the clouds beyond it.  Points beyond the last cascade,
    away from the sun, take the full depth of their column; points beside it or on its sun's side see no
    clouds."""
    cascades, nu, nv, nw = shadow.optical_depth.shape
    a = shadow.axes
    pu = x * a[0, 0] + y * a[0, 1] + z * a[0, 2]
    pv = x * a[1, 0] + y * a[1, 1] + z * a[1, 2]
    pw = x * a[2, 0] + y * a[2, 1] + z * a[2, 2]
    for c in range(first, cascades):
        fi = (pu - shadow.origin[c, 0]) / shadow.cell[c]
        fj = (pv - shadow.origin[c, 1]) / shadow.cell[c]
        fk = (pw - shadow.origin[c, 2]) / shadow.step[c]
        if fi < 0.0 or fj < 0.0 or fi > nu - 1 or fj > nv - 1 or fk >= nw - 1:
            continue
        if fk < 0.0 and c < cascades - 1:
            continue            # clouds of a coarser cascade may lie between the point and this one
        return c, fi, fj, fk
    return -1, 0.0, 0.0, 0.0


@njit(parallel=True, cache=True, _nrt=False)
def build_shadow(values: np.ndarray, cascade: int, shadow: ShadowVolume, clouds: Clouds, model: Model | None) -> None:
    """Fill cascade ``cascade`` of the light-space shadow volume, ``values`` (shadow.optical_depth[cascade] itself:
    numba's parallel loops lose writes made through a record's fields), after the coarser cascades: each column is
    one sun ray, integrated from its sunward end, where it takes the coarser cascades' optical depth."""
    nu, nv, nw = values.shape
    a = shadow.axes
    cell, step = shadow.cell[cascade], shadow.step[cascade]
    u0, v0, w0 = shadow.origin[cascade, 0], shadow.origin[cascade, 1], shadow.origin[cascade, 2]
    for col in prange(nu * nv):
        i, j = col // nv, col % nv
        cu = u0 + i * cell
        cv = v0 + j * cell
        bx = cu * a[0, 0] + cv * a[1, 0]
        by = cu * a[0, 1] + cv * a[1, 1]
        bz = cu * a[0, 2] + cv * a[1, 2]
        w = w0 + (nw - 1) * step
        tau = shadow_depth(shadow, bx + w * a[2, 0], by + w * a[2, 1], bz + w * a[2, 2], cascade + 1)
        values[i, j, nw - 1] = tau
        for k in range(nw - 2, -1, -1):
            w = w0 + (k + 0.5) * step
            x, y, z = bx + w * a[2, 0], by + w * a[2, 1], bz + w * a[2, 2]
            if vol.occupied(clouds, x, y, z):
                s, _ = cloud_values(clouds, model, x, y, z)
                tau += s * step
            values[i, j, k] = tau


@njit(inline="always", cache=True)
def sun_cloud_transmittance(x: float, y: float, z: float, exact: bool, in_cloud: bool, settings: Settings,
                            lighting: Lighting, shadow: ShadowVolume, clouds: Clouds, model: Model | None) -> float:
    """T_cl(p, sun) at a point in a cloud or not: an exact secondary ray, or the shadow volume (cloud, air and
    ground samples each have their own setting, ``exact``)."""
    if not settings.clouds or clouds.layout.shape[0] == 0:
        return 1.0
    if exact:
        s = lighting.sun_direction
        return math.exp(-cloud_optical_depth((x, y, z), (s[0], s[1], s[2]), clouds, model, settings.shadow_step_voxels,
                                             settings.skip_step))
    return shadow_lookup(shadow, x, y, z, in_cloud)


@njit(cache=True)
def air_sun_transmittance(lighting: Lighting, x: float, y: float, z: float) -> tuple[float, float, float]:
    """T_atm(p, sun) from the table, which agrees with ray-marched transmittance to about 1e-3
    (tests/test_render.py); every preset uses it."""
    s = lighting.sun_direction
    return atm.sun_transmittance(lighting.air_transmittance, x, y, z, s[0], s[1], s[2])


@njit(cache=True)
def _air(altitude: float, x: float, y: float, z: float, t: float, multiple: bool, lighting: Lighting) -> Air:
    rayleigh, mie, extinction = atm.air_at(altitude)
    s = lighting.sun_direction
    h, cos_sun = atm.sun_angle(x, y, z, s[0], s[1], s[2])        # one place in both tables
    psi = atm.table_at(lighting.air_multiple, h, cos_sun) if multiple else (0.0, 0.0, 0.0)
    return Air(rayleigh, mie, extinction, atm.table_at(lighting.air_transmittance, h, cos_sun), psi, t)


@njit(inline="always", cache=True)
def j_atm_source(c: int, ray: Ray, air: Air, t_cl_sun: float, cloud_light: tuple[float, float, float],
                 lighting: Lighting) -> float:
    """The integrand of equation 4 (J_atm) at p, channel c, without T(o, p): the air's single scattering of the
    sunlight, sigma_s_atm(p) P_atm(theta) T(p, sun) L_sun_atm, with T(p, sun) = T_atm(p, sun) T_cl(p, sun)
    (``t_cl_sun`` is 1 in simplified mode); in the multiple-scattering model, plus sigma_s_atm(p) times the mean
    radiance of the light the clouds scattered (``cloud_light``, ``air_scattered_in``: isotropic, so the phase
    functions integrate to 1 against it) and the air's own orders >= 2, sigma_s_atm(p) Psi_ms(p) E_sun, shadowed
    by the clouds as the first order is (they come from the sunlit air about p)."""
    sigma_s = air.rayleigh_scattering[c] + air.mie_scattering
    return ((air.rayleigh_scattering[c] * ray.p_rayleigh + air.mie_scattering * ray.p_mie)
            * air.sun_transmittance[c] * t_cl_sun * lighting.sun_irradiance[c]
            + sigma_s * (cloud_light[c] + air.multiple[c] * t_cl_sun * lighting.sun_irradiance[c]))


@njit(inline="always", cache=True)
def j_cl_source(c: int, ray: Ray, sigma_cl: float, diffuse: tuple[float, float, float], t_cl_sun: float,
                lighting: Lighting) -> float:
    """The integrand of equation 5 (J_cl) at p, channel c, without T(o, p):
    sigma_s_cl(p) (P_cl(theta) T_cl(p, sun) L_sun_cl + D(p)), the diffuse light D being the paper's mu(p) A or, in
    the multiple-scattering model, the light solve's J(p) (``scattered_in``)."""
    return sigma_cl * (ray.p_cl * t_cl_sun * lighting.l_sun_cl[c] + diffuse[c])


@njit(inline="always", cache=True)
def scattered_in(lighting: Lighting, x: float, y: float, z: float) -> tuple[float, float, float]:
    """The light solve's scattered light towards the camera at p, per unit sigma (RGB), trilinear between the
    coarse cells' centres (light_solve.py), each level's field by levels.light_weight."""
    return light_field(lighting.scattered, 1, False, lighting, x, y, z)


@njit(inline="always", cache=True)
def air_scattered_in(lighting: Lighting, x: float, y: float, z: float) -> tuple[float, float, float]:
    """The mean radiance of the light the clouds scattered, at p (RGB), 0 outside the light solve's boxes."""
    return light_field(lighting.scattered_air, records.AIR_CELLS, True, lighting, x, y, z)


@njit(inline="always", cache=True)
def light_field(fields: np.ndarray, cells: int, inside_only: bool, lighting: Lighting, x: float, y: float,
                z: float) -> tuple[float, float, float]:
    """One of the light solve's fields (F, nx, ny, nz, 3), in cubes of ``cells``^3 of its cells, at p: trilinear
    between their centres, each level's field weighted by levels.light_weight; beyond a field's box its edge
    value, or nothing (``inside_only``)."""
    r, g, b = 0.0, 0.0, 0.0
    for f in range(lighting.scattered_dims.shape[0]):
        d = lighting.scattered_dims[f]
        nx, ny, nz = (d[0] + cells - 1) // cells, (d[1] + cells - 1) // cells, (d[2] + cells - 1) // cells
        o, cell = lighting.scattered_origin[f], lighting.scattered_cell[f] * cells
        u, v, s = (x - o[0]) / cell, (y - o[1]) / cell, (z - o[2]) / cell
        if inside_only and (u < 0.0 or v < 0.0 or s < 0.0 or u > nx or v > ny or s > nz):
            continue            # the box test first: most air samples lie outside every box
        w = levels.light_weight(lighting.scattered_level[f], x, y)
        if w <= 0.0:
            continue
        fr, fg, fb = interpolate.trilinear_rgb(fields[f, :nx, :ny, :nz], u - 0.5, v - 0.5, s - 0.5)
        r, g, b = r + w * fr, g + w * fg, b + w * fb
        if w >= 1.0:
            break               # the levels' weights sum to 1, finest first: the others are 0 here
    return r, g, b


@njit(inline="always", cache=True)
def step(ray: Ray, path: Path, t: float, dt: float, in_clouds: bool, settings: Settings, lighting: Lighting,
         shadow: ShadowVolume, clouds: Clouds, model: Model | None) -> tuple[Path, float]:
    """One step of equations 4 and 5, from t to t + dt, with the sources at the step's midpoint p:

        S_atm = (sigma_s_rayleigh P_rayleigh + sigma_s_mie P_mie) T_atm(p, sun) [T_cl(p, sun), full mode] E_sun
                [+ (sigma_s_rayleigh + sigma_s_mie) (L_cloud light + Psi_ms [T_cl(p, sun)] E_sun), multiple model]
        S_cl  = sigma_cl (P_cl T_cl(p, sun) L_sun_cl + mu A)
        J += T (S - S exp(-sigma_t dt)) / sigma_t,  T *= exp(-sigma_t dt),  sigma_t = sigma_t_atm + sigma_cl

    Returns the path to t + dt, and sigma_cl(p)."""
    tm = t + 0.5 * dt
    x, y, z = _point(ray, tm)
    cx, cy, cz = cloud_frame(settings, x, y, z)
    sigma_cl = 0.0
    mu = 0.0
    if in_clouds and settings.clouds:
        sigma_cl, mu = cloud_values(clouds, model, cx, cy, cz)
    t_cl_sun = 1.0
    if sigma_cl > 0.0 or (settings.atmosphere and settings.full):
        exact = settings.exact_cloud_shadow if sigma_cl > 0.0 else settings.exact_air_shadow
        t_cl_sun = sun_cloud_transmittance(cx, cy, cz, exact, sigma_cl > 0.0, settings, lighting, shadow, clouds,
                                           model)
    air = path.air
    if settings.atmosphere and (not in_clouds or abs(tm - air.at) > AIR_REUSE_M):
        # with the curvature the clouds' frame has the altitude already
        air = _air(cz if settings.curvature else atm.altitude(x, y, z), x, y, z, tm, settings.multiple, lighting)
    t_cl_sun_air = t_cl_sun if settings.full else 1.0
    cloud_light = (0.0, 0.0, 0.0)
    if settings.multiple and settings.atmosphere and settings.clouds:
        cloud_light = air_scattered_in(lighting, cx, cy, cz)
    diffuse = (0.0, 0.0, 0.0)
    if sigma_cl > 0.0:
        if settings.multiple:
            diffuse = scattered_in(lighting, cx, cy, cz)
        elif settings.ambient:
            a = lighting.ambient
            diffuse = (mu * a[0], mu * a[1], mu * a[2])
    j_atm, j_cl, transmittance = path.j_atm, path.j_cl, path.transmittance
    for c in range(3):
        s_atm = 0.0
        sigma_t = sigma_cl
        if settings.atmosphere:
            s_atm = j_atm_source(c, ray, air, t_cl_sun_air, cloud_light, lighting)
            sigma_t = air.extinction[c] + sigma_cl
        s_cl = j_cl_source(c, ray, sigma_cl, diffuse, t_cl_sun, lighting)
        tau = sigma_t * dt
        if tau > 1e-12:
            step_t = math.exp(-tau)
            source_length = (1.0 - step_t) / sigma_t
        else:
            step_t = 1.0 - tau
            source_length = dt
        j_atm = _set(j_atm, c, j_atm[c] + transmittance[c] * s_atm * source_length)
        j_cl = _set(j_cl, c, j_cl[c] + transmittance[c] * s_cl * source_length)
        transmittance = _set(transmittance, c, transmittance[c] * step_t)
    return Path(j_atm, j_cl, transmittance, path.cloud_transmittance * math.exp(-sigma_cl * dt), air), sigma_cl


@njit(inline="always", cache=True)
def _set(rgb: tuple[float, float, float], c: int, value: float) -> tuple[float, float, float]:
    """The RGB tuple with channel c replaced."""
    if c == 0:
        return (value, rgb[1], rgb[2])
    if c == 1:
        return (rgb[0], value, rgb[2])
    return (rgb[0], rgb[1], value)


@njit(inline="always", cache=True)
def _air_density(ray: Ray, t: float) -> float:
    """The air's extinction at 550 nm at distance t along the ray, relative to sea level's."""
    x, y, z = _point(ray, t)
    h = max(atm.altitude(x, y, z), 0.0)
    return (RAYLEIGH_SHARE * math.exp(-h / atm.RAYLEIGH_HEIGHT)
            + (1.0 - RAYLEIGH_SHARE) * math.exp(-h / atm.MIE_HEIGHT))


@njit(inline="always", cache=True)
def _air_node(t0: float, t1: float, denser_first: bool, k: int) -> float:
    """Node k of AIR_MASS_NODES pieces over [t0, t1], closer together towards the denser end (quadratically)."""
    s = k / AIR_MASS_NODES
    if denser_first:
        return t0 + (t1 - t0) * s * s
    return t1 - (t1 - t0) * (1.0 - s) * (1.0 - s)


@njit(inline="always", cache=True)
def _piece_mass(d0: float, d1: float, length: float) -> float:
    """The air mass of a piece whose ends have relative densities d0 and d1, the density exponential between
    them (trapezoids put 8 % too much in a vertical ray's lowest piece)."""
    if abs(d0 - d1) <= 1e-6 * max(d0, d1):
        return 0.5 * (d0 + d1) * length
    return (d0 - d1) * length / math.log(d0 / d1)


@njit(cache=True)
def air_mass(ray: Ray, t0: float, t1: float) -> float:
    """The relative air mass between t0 and t1 (metres of sea-level air), summed over the pieces."""
    if t1 <= t0:
        return 0.0
    d0, d1 = _air_density(ray, t0), _air_density(ray, t1)
    first = d0 >= d1
    total, t, d = 0.0, t0, d0
    for k in range(1, AIR_MASS_NODES + 1):
        t_next = _air_node(t0, t1, first, k)
        d_next = d1 if k == AIR_MASS_NODES else _air_density(ray, t_next)
        total += _piece_mass(d, d_next, t_next - t)
        t, d = t_next, d_next
    return total


@njit(cache=True, _nrt=False)
def _march_air(ray: Ray, path: Path, t0: float, t1: float, steps: int, mass: float, media: Media) -> Path:
    """Equation 4 over [t0, t1] in ``steps`` steps, outside the clouds' box: AIR_MASS_SHARE of them spread by
    the air's mass (``mass``, air_mass over the interval), the rest by length."""
    if t1 <= t0:
        return path
    settings, lighting, shadow, clouds, model = media
    mass = max(mass, 1e-30)
    d_end = _air_density(ray, t1)
    da = _air_density(ray, t0)
    first = da >= d_end
    # Walk the pieces; piece k, [ta, tb], holds the share w of the steps: by its length and by its mass.
    k, ta = 1, t0
    tb = _air_node(t0, t1, first, 1)
    db = _air_density(ray, tb)
    w = (1.0 - AIR_MASS_SHARE) * (tb - ta) / (t1 - t0) + AIR_MASS_SHARE * _piece_mass(da, db, tb - ta) / mass
    before = 0.0                # the share of the steps in the pieces before k
    t = t0
    for n in range(1, steps + 1):
        u = n / steps
        while k < AIR_MASS_NODES and before + w < u:
            before += w
            k += 1
            ta, da = tb, db
            tb = _air_node(t0, t1, first, k)
            db = d_end if k == AIR_MASS_NODES else _air_density(ray, tb)
            w = ((1.0 - AIR_MASS_SHARE) * (tb - ta) / (t1 - t0)
                 + AIR_MASS_SHARE * _piece_mass(da, db, tb - ta) / mass)
        t_next = t1 if n == steps else min(t1, ta + (tb - ta) * min(1.0, max(0.0, (u - before) / w)))
        if t_next > t:
            path, _ = step(ray, path, t, t_next - t, False, settings, lighting, shadow, clouds, model)
            t = t_next
    return path


@njit(inline="always", cache=True)
def brick_step(settings: Settings, clouds: Clouds, x: float, y: float, z: float,
               d: tuple[float, float, float]) -> tuple[bool, float]:
    """At a world point of a ray along d: whether a brick there holds cloud, and then the finest voxel size there
    (vol.brick_skip); if not, how far the ray can skip through the empty bricks, just past the next boundary."""
    cx, cy, cz = cloud_frame(settings, x, y, z)
    dx, dy, dz = cloud_frame_direction(settings, x, y, z, cz, d[0], d[1], d[2])
    inside, length = vol.brick_skip(clouds, cx, cy, cz, dx, dy, dz)
    if inside:
        return True, length
    if not settings.curvature:
        return False, length + 1e-6 * settings.skip_step
    # Over the tangent's skip s the path bends from it by at most cloud_frame_bend(s) per metre: it lies between
    # the tangent and the line bent by that much, so the shorter of the two lines' skips is safe (the bend of the
    # longest skip, CURVED_SKIP_M, cut short skips across a brick).  Then past the boundary by that bend: the path
    # falls short of a brick's side or bottom that the tangent meets, and the next skip was a few centimetres
    # (twice the empty steps).
    bx, by, bz = cloud_frame_bend(settings, z, dx, dy, d[2], min(length, CURVED_SKIP_M))
    _, bent = vol.brick_skip(clouds, cx, cy, cz, dx + bx, dy + by, dz + bz)
    length = min(min(length, bent) + 1e-6 * settings.skip_step, CURVED_SKIP_M)
    ex, ey, ez = cloud_frame_bend(settings, z, dx, dy, d[2], length)
    return False, min(length * (1.0 + abs(ex) + abs(ey) + abs(ez)), CURVED_SKIP_M)


@njit(cache=True, _nrt=False)
def _march_clouds(ray: Ray, path: Path, t0: float, t1: float, media: Media) -> tuple[Path, float]:
    """Equations 4 and 5 through the clouds' box, skipping empty bricks; returns the path and where the clouds
    became opaque (cloud transmittance below 1/2; inf if never)."""
    settings, lighting, shadow, clouds, model = media
    d = ray.direction
    t = t0
    opaque_at = math.inf
    while t < t1:
        if max(path.transmittance[0], path.transmittance[1], path.transmittance[2]) < settings.transmittance_min:
            break
        x, y, z = _point(ray, t)
        inside, length = brick_step(settings, clouds, x, y, z, d)
        dt = settings.cloud_step_voxels * length * (1.0 + settings.step_growth * t) if inside else length
        dt = min(dt, t1 - t)
        path, _ = step(ray, path, t, dt, inside, settings, lighting, shadow, clouds, model)
        if opaque_at == math.inf and path.cloud_transmittance < 0.5:
            opaque_at = t + dt
        t += dt
    return path, opaque_at


@njit(cache=True)
def terrain_height(ground: Ground, x: float, y: float) -> float:
    """Bilinear terrain height at (x, y); -inf outside the map."""
    if x < ground.x0 or x > ground.x1 or y < ground.y0 or y > ground.y1:
        return -math.inf
    rows, cols = ground.heights.shape
    column = (x - ground.x0) / (ground.x1 - ground.x0) * (cols - 1)
    row = (ground.y1 - y) / (ground.y1 - ground.y0) * (rows - 1)
    return interpolate.bilinear(ground.heights, row, column)


@njit(inline="always", cache=True)
def _below_terrain(settings: Settings, ground: Ground, o: tuple[float, float, float], d: tuple[float, float, float],
                   t: float) -> bool:
    """Whether the ray's point at t lies below the height field (in the clouds' frame: on the curved ground)."""
    x, y, z = cloud_frame(settings, o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2])
    return z <= terrain_height(ground, x, y)


@njit(cache=True, _nrt=False)
def terrain_hit(settings: Settings, ground: Ground, o: tuple[float, float, float], d: tuple[float, float, float],
                t_max: float) -> float:
    """First distance where the ray goes below the height field (inf if never before t_max)."""
    if not ground.terrain:
        return math.inf
    lo, hi = world_box(settings, (ground.x0, ground.y0, ground.h_min), (ground.x1, ground.y1, ground.h_max))
    t0, t1 = ray_box(o, d, lo, hi)
    t0, t1 = max(t0, 0.0), min(t1, t_max)
    if t0 > t1:
        return math.inf
    dx, dy, dz = d
    rows, cols = ground.heights.shape
    cell = min((ground.x1 - ground.x0) / (cols - 1), (ground.y1 - ground.y0) / (rows - 1))
    horizontal = math.sqrt(dx * dx + dy * dy)
    dt = 0.5 * cell / max(horizontal, 1e-3)
    dt = min(dt, max((ground.h_max - ground.h_min) / max(abs(dz), 1e-6) / 4.0, 0.5 * cell))
    prev_t = t0
    t = t0
    while True:
        if _below_terrain(settings, ground, o, d, t):
            a, b = prev_t, t                      # refine by bisection
            for _ in range(30):
                m = 0.5 * (a + b)
                if _below_terrain(settings, ground, o, d, m):
                    b = m
                else:
                    a = m
            return b
        if t >= t1:
            return math.inf
        prev_t = t
        t = min(t + dt, t1)                       # the box's far side too: a flat terrain's box is thin


@njit(cache=True)
def terrain_normal(ground: Ground, x: float, y: float) -> tuple[float, float, float]:
    rows, cols = ground.heights.shape
    ex = (ground.x1 - ground.x0) / (cols - 1)
    ey = (ground.y1 - ground.y0) / (rows - 1)
    xa, xb = max(ground.x0, x - ex), min(ground.x1, x + ex)
    ya, yb = max(ground.y0, y - ey), min(ground.y1, y + ey)
    gx = (terrain_height(ground, xb, y) - terrain_height(ground, xa, y)) / max(xb - xa, 1e-9)
    gy = (terrain_height(ground, x, yb) - terrain_height(ground, x, ya)) / max(yb - ya, 1e-9)
    n = math.sqrt(gx * gx + gy * gy + 1.0)
    return -gx / n, -gy / n, 1.0 / n


@njit(cache=True)
def ground_hit(o: tuple[float, float, float], d: tuple[float, float, float], t_max: float, settings: Settings,
               ground: Ground) -> tuple[float, bool]:
    """Distance to the ground (the planet sphere or the terrain, inf if none) and whether it is the terrain."""
    if not settings.ground:
        return math.inf, False
    g0, g1 = atm.ray_sphere(o[0], o[1], o[2], d[0], d[1], d[2], atm.R_GROUND)
    t_ground = g0 if (g0 > 0.0 and g0 != math.inf) else (g1 if (g0 <= 0.0 < g1 and g1 != math.inf) else math.inf)
    t_terrain = terrain_hit(settings, ground, o, d, min(t_ground, t_max))
    if t_terrain < t_ground:
        return t_terrain, True
    return t_ground, False


@njit(cache=True, _nrt=False)
def ground_radiance(p: tuple[float, float, float], on_terrain: bool, media: Media, ground: Ground) -> tuple[float,
                    float, float]:
    """R(s): the Lambertian ground at p, lit by the sun through the air and the clouds and by the sky (RGB)."""
    x, y, z = p
    lighting, settings = media.lighting, media.settings
    cx, cy, cz = cloud_frame(settings, x, y, z)
    sun = lighting.sun_direction
    if on_terrain:
        nx, ny, nz = terrain_normal(ground, cx, cy)
        cos_n = max(0.0, nx * sun[0] + ny * sun[1] + nz * sun[2])
    else:
        zc = z + atm.R_GROUND
        r = math.sqrt(x * x + y * y + zc * zc)
        cos_n = max(0.0, (x * sun[0] + y * sun[1] + zc * sun[2]) / r)
    t_atm_sun = air_sun_transmittance(lighting, x, y, z) if settings.atmosphere else (1.0, 1.0, 1.0)
    t_cl_sun = sun_cloud_transmittance(cx, cy, cz, settings.exact_ground_shadow, False, settings, lighting,
                                       media.shadow, media.clouds, media.model)
    e, a = lighting.sun_irradiance, ground.albedo
    s = ground.sky_irradiance
    sky = ground_scattered(lighting, cx, cy, s) if settings.multiple else (s[0], s[1], s[2])
    return (a[0] / math.pi * (e[0] * cos_n * t_atm_sun[0] * t_cl_sun + sky[0]),
            a[1] / math.pi * (e[1] * cos_n * t_atm_sun[1] * t_cl_sun + sky[1]),
            a[2] / math.pi * (e[2] * cos_n * t_atm_sun[2] * t_cl_sun + sky[2]))


@njit(cache=True, _nrt=False)
def ground_scattered(lighting: Lighting, x: float, y: float, clear: np.ndarray) -> tuple[float, float, float]:
    """The ground's diffuse irradiance in the multiple-scattering model: the light solve's (sky light and light
    scattered by the clouds) over each level's grid, weighted by levels.light_weight, the clear sky's ``clear``
    beyond the grids and for the rest of the weight."""
    r, g, b = 0.0, 0.0, 0.0
    rest = 1.0
    for f in range(lighting.scattered_dims.shape[0]):
        w = levels.light_weight(lighting.scattered_level[f], x, y)
        if w <= 0.0:
            continue
        rest -= w
        nx, ny = lighting.scattered_dims[f, 0], lighting.scattered_dims[f, 1]
        o, cell = lighting.scattered_origin[f], lighting.scattered_cell[f]
        u, v = (x - o[0]) / cell, (y - o[1]) / cell
        if u < 0.0 or v < 0.0 or u > nx or v > ny:
            fr, fg, fb = clear[0], clear[1], clear[2]
        else:
            fr, fg, fb = interpolate.bilinear_rgb(lighting.scattered_ground[f, :nx, :ny], u - 0.5, v - 0.5)
        r, g, b = r + w * fr, g + w * fg, b + w * fb
    rest = max(rest, 0.0)
    return r + rest * clear[0], g + rest * clear[1], b + rest * clear[2]


@njit(cache=True, _nrt=False)
def trace(o: tuple[float, float, float], d: tuple[float, float, float], clip: tuple[float, float], scene: Scene,
          out: np.ndarray) -> float:
    """Equation 3 along one ray: out[0:3] the radiance L, out[3] the clouds' transmittance T_cl.
    Returns the distance to the first surface or to where the clouds became opaque (inf if none)."""
    media, phase = scene.media, scene.phase
    settings, lighting, clouds = media.settings, media.lighting, media.clouds
    sun = lighting.sun_direction
    cos_theta = d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2]
    ray = Ray(o, d, ph.rayleigh(cos_theta), ph.cornette_shanks(cos_theta, atm.MIE_G),
              ph.evaluate(phase.kind, phase.params, phase.cos_table, phase.values, cos_theta))
    path = START
    # Where the ray is inside the atmosphere (t_start, t_end), and where it meets the ground (s).
    a0, a1 = atm.ray_sphere(o[0], o[1], o[2], d[0], d[1], d[2], atm.R_TOP)
    t_ground, on_terrain = ground_hit(o, d, clip[1], settings, scene.ground)
    t_start = max(clip[0], a0 if a0 != math.inf else 0.0, 0.0)
    t_end = min(clip[1], a1 if a1 != math.inf else clip[1], t_ground)
    hit_ground = t_ground <= clip[1] and t_ground != math.inf
    if a0 == math.inf:              # outside the atmosphere and missing it
        t_end = t_start
    depth = t_ground if hit_ground else math.inf
    # The clouds' box along the ray.
    c0, c1 = math.inf, -math.inf
    if settings.clouds and clouds.layout.shape[0] > 0:
        lo, hi = world_box(settings, clouds.box_min, clouds.box_max)
        c0, c1 = ray_box(o, d, lo, hi)
        s0, s1 = shell_span(settings, o, d, clouds.box_min[2], clouds.box_max[2])
        c0, c1 = max(c0, s0, t_start), min(c1, s1, t_end)
    steps = settings.atmosphere_steps
    if c0 < c1:
        # The air's steps between the parts before and after the clouds' box, as _march_air spreads them.
        m0, m1 = air_mass(ray, t_start, c0), air_mass(ray, c1, t_end)
        share0 = ((1.0 - AIR_MASS_SHARE) * (c0 - t_start) / max(c0 - t_start + t_end - c1, 1e-9)
                  + AIR_MASS_SHARE * (m0 / (m0 + m1) if m0 + m1 > 0.0 else 0.5))
        path = _march_air(ray, path, t_start, c0, max(2, int(math.ceil(steps * share0))), m0, media)
        path, opaque_at = _march_clouds(ray, path, c0, c1, media)
        depth = min(depth, opaque_at)
        if max(path.transmittance[0], path.transmittance[1], path.transmittance[2]) >= settings.transmittance_min:
            path = _march_air(ray, path, c1, t_end, max(2, int(math.ceil(steps * (1.0 - share0)))), m1, media)
    else:
        path = _march_air(ray, path, t_start, t_end, max(2, steps), air_mass(ray, t_start, t_end), media)
    # R(s): the ground, or the sun's disc for rays that leave the atmosphere towards it.
    surface = (0.0, 0.0, 0.0)
    if hit_ground and t_ground <= t_end + 1e-6:
        surface = ground_radiance(_point(ray, t_ground), on_terrain, media, scene.ground)
    elif settings.sun_disk and cos_theta >= lighting.sun_cos_radius and not hit_ground:
        e = lighting.sun_irradiance
        surface = (e[0] / lighting.sun_solid_angle, e[1] / lighting.sun_solid_angle, e[2] / lighting.sun_solid_angle)
    transmittance = path.transmittance
    for c in range(3):
        out[c] = transmittance[c] * surface[c] + path.j_atm[c] + path.j_cl[c]
    out[3] = path.cloud_transmittance
    return depth


@njit(parallel=True, cache=True, _nrt=False)
def render_pixels(pixels: np.ndarray, camera: Camera, settings: Settings, lighting: Lighting, shadow: ShadowVolume,
                  ground: Ground, clouds: Clouds, model: Model | None, phase: Phase, image: np.ndarray) -> None:
    """Render the pixels (N, 2) of (row, column) of ``image`` (H, W, IMAGE_CHANNELS), rows bottom to top: the
    radiance, the cloud transmittance and the depth of each pixel (an array, not a record: numba's parallel loops
    lose writes made through a record's fields)."""
    height, width = image.shape[0], image.shape[1]
    for n in prange(pixels.shape[0]):
        j, i = pixels[n, 0], pixels[n, 1]
        scene = Scene(Media(settings, lighting, shadow, clouds, model), ground, phase)
        o = (camera.position[0], camera.position[1], camera.position[2])
        out = image[j, i]
        out[DEPTH] = trace(o, camera_ray(camera, width, height, i, j), (camera.clip_start, camera.clip_end), scene,
                           out)


@njit(parallel=True, cache=True)
def sky_radiance(p: np.ndarray, directions: np.ndarray, settings: Settings, lighting: Lighting, shadow: ShadowVolume,
                 ground: Ground, clouds: Clouds, phase: Phase, out: np.ndarray) -> None:
    """Radiance of the clear sky (``settings`` with clouds and sun disc off) from p in many directions: (N, 3)."""
    for n in prange(directions.shape[0]):
        scene = Scene(Media(settings, lighting, shadow, clouds, None), ground, phase)
        result = np.empty(4)
        trace((p[0], p[1], p[2]), (directions[n, 0], directions[n, 1], directions[n, 2]), (0.0, math.inf), scene,
              result)
        for c in range(3):
            out[n, c] = result[c]
