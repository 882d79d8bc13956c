"""The ray-marching kernels: equations 3-5 of Cortial et al. 2017.

    L(o, w) = T(o, s) R(s) + J_atm + J_cl,  T = T_atm * T_cl
    J_atm = int T(o, p) sigma_s_atm(p) P_atm(theta) T(p, sun) L_sun_atm dp
    J_cl  = int T(o, p) sigma_s_cl(p) (P_cl(theta) T_cl(p, sun) L_sun_cl + mu(p) A) dp

Each step integrates its source exactly for constant coefficients (Hillaire 2016, eq. 17):
L += T (S - S exp(-sigma_t dt)) / sigma_t, then T *= exp(-sigma_t dt).  In *full* mode the atmosphere's sun rays
are shadowed by the clouds; in *simplified* mode they are not, and cloud work is skipped where sigma = 0.
"""
import math

import numpy as np
from numba import njit, prange

from . import atmosphere as atm
from . import phase as ph
from . import procedural as pr
from . import volumes as vol

# Indices of the settings vector.
(S_CLOUD_STEP, S_GROWTH, S_ATM_STEPS, S_T_MIN, S_FULL, S_AMBIENT, S_CLOUDS, S_ATMOSPHERE, S_EXACT_AIR_SHADOW,
 S_SHADOW_STEP, S_GROUND, S_SKIP_STEP, S_SUN_DISK, S_EXACT_CLOUD_SHADOW, S_EXACT_GROUND_SHADOW) = range(15)
N_SETTINGS = 15
# Secondary rays stop once the optical depth passes this (transmittance below 1e-6).
TAU_MAX = 14.0

# Indices of the camera vector.
(C_POS, C_ROT, C_TYPE, C_SCALE, C_SHIFT_X, C_SHIFT_Y, C_FIT, C_CLIP_START, C_CLIP_END) = (0, 3, 12, 13, 14, 15, 16,
                                                                                       17, 18)
N_CAMERA = 19
PERSPECTIVE, EQUIRECTANGULAR = 0, 1


@njit(cache=True)
def camera_ray(cam, width, height, i, j):
    """World direction of pixel (i, j); j = 0 is the bottom row, as in Blender's render result."""
    if cam[C_TYPE] == EQUIRECTANGULAR:
        lon = ((i + 0.5) / width - 0.5) * 2.0 * math.pi
        lat = ((j + 0.5) / height - 0.5) * math.pi
        cx, cy, cz = math.sin(lon) * math.cos(lat), math.sin(lat), -math.cos(lon) * math.cos(lat)
    else:
        d = width if cam[C_FIT] == 0 else height
        big = max(width, height)
        u = (i + 0.5 - 0.5 * width) / d + cam[C_SHIFT_X] * big / d
        v = (j + 0.5 - 0.5 * height) / d + cam[C_SHIFT_Y] * big / d
        cx, cy, cz = u * cam[C_SCALE], v * cam[C_SCALE], -1.0
    r = cam[C_ROT:C_ROT + 9]
    dx = r[0] * cx + r[1] * cy + r[2] * cz
    dy = r[3] * cx + r[4] * cy + r[5] * cz
    dz = r[6] * cx + r[7] * cy + r[8] * cz
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx / n, dy / n, dz / n


@njit(cache=True)
def ray_box(ox, oy, oz, dx, dy, dz, lo, hi):
    """Entry and exit distances of a ray and an axis-aligned box ((inf, -inf) when it misses)."""
    t0, t1 = -math.inf, math.inf
    o = (ox, oy, oz)
    d = (dx, dy, dz)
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
def _clouds_at(sig, mus, meta, w2i, proc, x, y, z):
    """Cloud sigma and mu at a point: from the procedural model when ``proc`` is one, else the grids.

    ``proc`` is None for grid renders: numba then compiles this branch away, so the grid path is what it
    was before the model path existed (a run-time test here slowed grid renders by about 40 %)."""
    if proc is not None:
        return pr.sample(proc, x, y, z)
    return vol.sample(sig, mus, meta, w2i, x, y, z)


@njit(cache=True)
def cloud_optical_depth(px, py, pz, dx, dy, dz, sig, mus, occ, meta, w2i, proc, lo, hi, step, skip_step):
    """Optical depth of the clouds from p along d, to the edge of the volumes' box."""
    t0, t1 = ray_box(px, py, pz, dx, dy, dz, lo, hi)
    if t1 <= 0.0 or t0 > t1:
        return 0.0
    t = max(t0, 0.0)
    tau = 0.0
    while t < t1:
        x, y, z = px + t * dx, py + t * dy, pz + t * dz
        inside, skip = vol.brick_skip(occ, meta, w2i, x, y, z, dx, dy, dz)
        if not inside:
            t += skip + 1e-6 * skip_step
            continue
        dt = min(step, t1 - t)
        s, _ = _clouds_at(sig, mus, meta, w2i, proc, px + (t + 0.5 * dt) * dx, py + (t + 0.5 * dt) * dy,
                          pz + (t + 0.5 * dt) * dz)
        tau += s * dt
        if tau > TAU_MAX:
            break
        t += dt
    return tau


# The shadow volume lives in light space: axes u and v across the sun's rays, w along them towards the sun.
# frame = (u0, v0, w0, cell, step, U, V, W): node (i, j, k) is at (u0 + i cell) U + (v0 + j cell) V + (w0 + k step) W.
N_FRAME = 14


@njit(cache=True)
def shadow_lookup(shadow, frame, x, y, z):
    """Cloud transmittance towards the sun from the light-space shadow volume (1 outside it, on the sun's side
    or beside it; points beyond it, away from the sun, take the full depth of their column)."""
    nu, nv, nw = shadow.shape
    pu = x * frame[5] + y * frame[6] + z * frame[7]
    pv = x * frame[8] + y * frame[9] + z * frame[10]
    pw = x * frame[11] + y * frame[12] + z * frame[13]
    fi = (pu - frame[0]) / frame[3]
    fj = (pv - frame[1]) / frame[3]
    fk = (pw - frame[2]) / frame[4]
    if fi < 0.0 or fj < 0.0 or fi > nu - 1 or fj > nv - 1 or fk >= nw - 1:
        return 1.0
    fk = max(fk, 0.0)
    i0, j0, k0 = min(int(fi), nu - 2), min(int(fj), nv - 2), min(int(fk), nw - 2)
    ti, tj, tk = fi - i0, fj - j0, fk - k0
    v = 0.0
    for c in range(8):
        di, dj, dk = c & 1, (c >> 1) & 1, (c >> 2) & 1
        w = (ti if di else 1.0 - ti) * (tj if dj else 1.0 - tj) * (tk if dk else 1.0 - tk)
        v += w * shadow[i0 + di, j0 + dj, k0 + dk]
    return min(1.0, max(0.0, v))


@njit(parallel=True, cache=True)
def build_shadow(shadow, frame, sig, mus, occ, meta, w2i, proc):
    """Fill the light-space shadow volume: each column is one sun ray, integrated from its sunward end."""
    nu, nv, nw = shadow.shape
    step = frame[4]
    for col in prange(nu * nv):
        i, j = col // nv, col % nv
        cu = frame[0] + i * frame[3]
        cv = frame[1] + j * frame[3]
        bx = cu * frame[5] + cv * frame[8]
        by = cu * frame[6] + cv * frame[9]
        bz = cu * frame[7] + cv * frame[10]
        tau = 0.0
        shadow[i, j, nw - 1] = 1.0
        for k in range(nw - 2, -1, -1):
            w = frame[2] + (k + 0.5) * step
            x, y, z = bx + w * frame[11], by + w * frame[12], bz + w * frame[13]
            if vol.occupied(occ, meta, w2i, x, y, z):
                s, _ = _clouds_at(sig, mus, meta, w2i, proc, x, y, z)
                tau += s * step
            shadow[i, j, k] = math.exp(-tau)


@njit(cache=True)
def _sun_cloud_transmittance(x, y, z, sun, st, shadow, frame, sig, mus, occ, meta, w2i, proc, lo, hi,
                             exact_setting):
    """Cloud transmittance towards the sun: an exact secondary ray, or the shadow volume (cloud, air and ground
    samples each have their own setting, ``exact_setting``)."""
    if st[S_CLOUDS] == 0.0 or meta.shape[0] == 0:
        return 1.0
    if st[exact_setting] != 0.0:
        return math.exp(-cloud_optical_depth(x, y, z, sun[0], sun[1], sun[2], sig, mus, occ, meta, w2i, proc, lo,
                                             hi, st[S_SHADOW_STEP], st[S_SKIP_STEP]))
    return shadow_lookup(shadow, frame, x, y, z)


@njit(cache=True)
def _atm_sun(lut, x, y, z, sun, out):
    # The table agrees with ray-marched transmittance to about 1e-3 (tests/test_render.py); every preset uses it.
    atm.lut_transmittance(lut, x, y, z, sun[0], sun[1], sun[2], out)


# Layout of the per-ray scratch vector: Rayleigh scattering, extinction, sun transmittance of the air (RGB each),
# then the Mie scattering, the distance where the air was last evaluated, and the ray's phase values.
SC_SCAT_R, SC_EXT, SC_T_SUN, SC_SCAT_M, SC_AIR_AT, SC_P_R, SC_P_M, SC_P_CL = 0, 3, 6, 9, 10, 11, 12, 13
N_SCRATCH = 14
# Within clouds the air's coefficients are re-evaluated only after this distance (they vary over kilometres).
AIR_REUSE_M = 250.0


@njit(cache=True)
def _air(x, y, z, sun, lut, scratch):
    scratch[SC_SCAT_M] = atm.coefficients(atm.altitude(x, y, z), scratch[SC_SCAT_R:SC_SCAT_R + 3],
                                          scratch[SC_EXT:SC_EXT + 3])
    _atm_sun(lut, x, y, z, sun, scratch[SC_T_SUN:SC_T_SUN + 3])


@njit(cache=True)
def _step(ox, oy, oz, dx, dy, dz, t, dt, sun, sun_e, st, lut, l_sun_cl, ambient, shadow, frame, sig, mus,
          occ, meta, w2i, proc, lo, hi, in_clouds, radiance, trans, scratch):
    """One energy-conserving step of length dt, coefficients at its midpoint.  Returns the cloud sigma there."""
    tm = t + 0.5 * dt
    x, y, z = ox + tm * dx, oy + tm * dy, oz + tm * dz
    sigma_cl = 0.0
    mu = 0.0
    if in_clouds and st[S_CLOUDS] != 0.0:
        sigma_cl, mu = _clouds_at(sig, mus, meta, w2i, proc, x, y, z)
    air = st[S_ATMOSPHERE] != 0.0
    t_cl_sun = 1.0
    if sigma_cl > 0.0 or (air and st[S_FULL] != 0.0):
        t_cl_sun = _sun_cloud_transmittance(x, y, z, sun, st, shadow, frame, sig, mus, occ, meta, w2i, proc, lo, hi,
                                            S_EXACT_CLOUD_SHADOW if sigma_cl > 0.0 else S_EXACT_AIR_SHADOW)
    if air and (not in_clouds or abs(tm - scratch[SC_AIR_AT]) > AIR_REUSE_M):
        _air(x, y, z, sun, lut, scratch)
        scratch[SC_AIR_AT] = tm
    shadow_air = t_cl_sun if st[S_FULL] != 0.0 else 1.0
    amb = st[S_AMBIENT] * mu
    p_r, p_m, p_cl = scratch[SC_P_R], scratch[SC_P_M], scratch[SC_P_CL]
    for c in range(3):
        source = 0.0
        ext = 0.0
        if air:
            source = ((scratch[SC_SCAT_R + c] * p_r + scratch[SC_SCAT_M] * p_m) * scratch[SC_T_SUN + c]
                      * shadow_air * sun_e[c])
            ext = scratch[SC_EXT + c]
        source += sigma_cl * (p_cl * t_cl_sun * l_sun_cl[c] + amb * ambient[c])
        sigma_t = ext + sigma_cl
        tau = sigma_t * dt
        if tau > 1e-12:
            step_t = math.exp(-tau)
            radiance[c] += trans[c] * source * (1.0 - step_t) / sigma_t
        else:
            step_t = 1.0 - tau
            radiance[c] += trans[c] * source * dt
        trans[c] *= step_t
    trans[3] *= math.exp(-sigma_cl * dt)
    return sigma_cl


@njit(cache=True)
def _march_air(ox, oy, oz, dx, dy, dz, t0, t1, steps, sun, sun_e, st, lut, l_sun_cl, ambient, shadow, frame,
               sig, mus, occ, meta, w2i, proc, lo, hi, radiance, trans, scratch):
    if t1 <= t0:
        return
    dt = (t1 - t0) / steps
    for n in range(steps):
        _step(ox, oy, oz, dx, dy, dz, t0 + n * dt, dt, sun, sun_e, st, lut, l_sun_cl, ambient, shadow, frame,
              sig, mus, occ, meta, w2i, proc, lo, hi, False, radiance, trans, scratch)


# terrain_frame = (x0, y0, x1, y1, h_min, h_max, enabled): heights[r, c] with row 0 at y1 (a map's top), column 0 at x0.
N_TERRAIN = 7


@njit(cache=True)
def terrain_height(heights, tf, x, y):
    """Bilinear terrain height at (x, y); -inf outside the map."""
    rows, cols = heights.shape
    if x < tf[0] or x > tf[2] or y < tf[1] or y > tf[3]:
        return -math.inf
    u = (x - tf[0]) / (tf[2] - tf[0]) * (cols - 1)
    v = (tf[3] - y) / (tf[3] - tf[1]) * (rows - 1)
    c0, r0 = min(int(u), cols - 2), min(int(v), rows - 2)
    fu, fv = u - c0, v - r0
    return ((heights[r0, c0] * (1 - fu) + heights[r0, c0 + 1] * fu) * (1 - fv)
            + (heights[r0 + 1, c0] * (1 - fu) + heights[r0 + 1, c0 + 1] * fu) * fv)


@njit(cache=True)
def terrain_hit(heights, tf, ox, oy, oz, dx, dy, dz, t_max):
    """First distance where the ray goes below the height field (inf if never before t_max)."""
    if tf[6] == 0.0:
        return math.inf
    lo = np.array([tf[0], tf[1], tf[4]])
    hi = np.array([tf[2], tf[3], tf[5]])
    t0, t1 = ray_box(ox, oy, oz, dx, dy, dz, lo, hi)
    t0, t1 = max(t0, 0.0), min(t1, t_max)
    if t0 > t1:
        return math.inf
    rows, cols = heights.shape
    cell = min((tf[2] - tf[0]) / (cols - 1), (tf[3] - tf[1]) / (rows - 1))
    horizontal = math.sqrt(dx * dx + dy * dy)
    step = 0.5 * cell / max(horizontal, 1e-3)
    step = min(step, max((tf[5] - tf[4]) / max(abs(dz), 1e-6) / 4.0, 0.5 * cell))
    prev_t = t0
    t = t0
    while t <= t1:
        z = oz + t * dz
        if z <= terrain_height(heights, tf, ox + t * dx, oy + t * dy):
            a, b = prev_t, t                      # refine by bisection
            for _ in range(30):
                m = 0.5 * (a + b)
                if oz + m * dz <= terrain_height(heights, tf, ox + m * dx, oy + m * dy):
                    b = m
                else:
                    a = m
            return b
        prev_t = t
        t += step
    return math.inf


@njit(cache=True)
def terrain_normal(heights, tf, x, y):
    rows, cols = heights.shape
    ex = (tf[2] - tf[0]) / (cols - 1)
    ey = (tf[3] - tf[1]) / (rows - 1)
    xa, xb = max(tf[0], x - ex), min(tf[2], x + ex)
    ya, yb = max(tf[1], y - ey), min(tf[3], y + ey)
    gx = (terrain_height(heights, tf, xb, y) - terrain_height(heights, tf, xa, y)) / max(xb - xa, 1e-9)
    gy = (terrain_height(heights, tf, x, yb) - terrain_height(heights, tf, x, ya)) / max(yb - ya, 1e-9)
    n = math.sqrt(gx * gx + gy * gy + 1.0)
    return -gx / n, -gy / n, 1.0 / n


@njit(cache=True)
def trace(ox, oy, oz, dx, dy, dz, t_clip0, t_clip1, sun, sun_e, st, lut, pk, pp, pc, pv, l_sun_cl, ambient,
          ground, heights, tf, shadow, frame, sig, mus, occ, meta, w2i, proc, lo, hi, radiance, trans, scratch):
    """Radiance along one ray into radiance[0:3]; trans[0:3] the total and trans[3] the cloud transmittance.
    Returns the distance to the first surface or to where the clouds became opaque (inf if none)."""
    for c in range(3):
        radiance[c] = 0.0
        trans[c] = 1.0
    trans[3] = 1.0
    cos_theta = dx * sun[0] + dy * sun[1] + dz * sun[2]
    # The scattering angle is the same all along the ray: the phase functions are evaluated once.
    scratch[SC_P_R] = ph.rayleigh(cos_theta)
    scratch[SC_P_M] = ph.cornette_shanks(cos_theta, atm.MIE_G)
    scratch[SC_P_CL] = ph.evaluate(pk, pp, pc, pv, cos_theta)
    scratch[SC_AIR_AT] = -math.inf
    # Where the ray is inside the atmosphere, and where it meets the ground.
    a0, a1 = atm.ray_sphere(ox, oy, oz, dx, dy, dz, atm.R_TOP)
    g0, g1 = atm.ray_sphere(ox, oy, oz, dx, dy, dz, atm.R_GROUND)
    t_ground = g0 if (g0 > 0.0 and g0 != math.inf) else (g1 if (g0 <= 0.0 < g1 and g1 != math.inf) else math.inf)
    on_terrain = False
    if st[S_GROUND] == 0.0:
        t_ground = math.inf
    else:
        t_terrain = terrain_hit(heights, tf, ox, oy, oz, dx, dy, dz, min(t_ground, t_clip1))
        if t_terrain < t_ground:
            t_ground, on_terrain = t_terrain, True
    t_start = max(t_clip0, a0 if a0 != math.inf else 0.0, 0.0)
    t_end = min(t_clip1, a1 if a1 != math.inf else t_clip1, t_ground)
    hit_ground = t_ground <= t_clip1 and t_ground != math.inf
    if a0 == math.inf:              # outside the atmosphere and missing it
        t_end = t_start
    depth = t_ground if hit_ground else math.inf
    # The clouds' box along the ray.
    c0, c1 = math.inf, -math.inf
    if st[S_CLOUDS] != 0.0 and meta.shape[0] > 0:
        c0, c1 = ray_box(ox, oy, oz, dx, dy, dz, lo, hi)
        c0, c1 = max(c0, t_start), min(c1, t_end)
    atm_steps = int(st[S_ATM_STEPS])
    total = max(t_end - t_start, 1e-9)
    if c0 < c1:
        n0 = max(2, int(math.ceil(atm_steps * (c0 - t_start) / total)))
        _march_air(ox, oy, oz, dx, dy, dz, t_start, c0, n0, sun, sun_e, st, lut, l_sun_cl, ambient, shadow, frame,
                   sig, mus, occ, meta, w2i, proc, lo, hi, radiance, trans, scratch)
        t = c0
        opaque_at = math.inf
        while t < c1:
            if max(trans[0], trans[1], trans[2]) < st[S_T_MIN]:
                break
            x, y, z = ox + t * dx, oy + t * dy, oz + t * dz
            inside, skip = vol.brick_skip(occ, meta, w2i, x, y, z, dx, dy, dz)
            if inside:
                dt = st[S_CLOUD_STEP] * (1.0 + st[S_GROWTH] * t)
            else:
                dt = skip + 1e-6 * st[S_SKIP_STEP]       # exactly to the next brick boundary
            dt = min(dt, c1 - t)
            _step(ox, oy, oz, dx, dy, dz, t, dt, sun, sun_e, st, lut, l_sun_cl, ambient, shadow, frame, sig,
                  mus, occ, meta, w2i, proc, lo, hi, inside, radiance, trans, scratch)
            if opaque_at == math.inf and trans[3] < 0.5:
                opaque_at = t + dt
            t += dt
        depth = min(depth, opaque_at)
        if max(trans[0], trans[1], trans[2]) >= st[S_T_MIN]:
            n1 = max(2, int(math.ceil(atm_steps * (t_end - c1) / total)))
            _march_air(ox, oy, oz, dx, dy, dz, c1, t_end, n1, sun, sun_e, st, lut, l_sun_cl, ambient, shadow, frame,
                       sig, mus, occ, meta, w2i, proc, lo, hi, radiance, trans, scratch)
    else:
        _march_air(ox, oy, oz, dx, dy, dz, t_start, t_end, max(2, atm_steps), sun, sun_e, st, lut, l_sun_cl,
                   ambient, shadow, frame, sig, mus, occ, meta, w2i, proc, lo, hi, radiance, trans, scratch)
    t_sun = scratch[SC_T_SUN:SC_T_SUN + 3]
    if hit_ground and t_ground <= t_end + 1e-6:
        x, y, z = ox + t_ground * dx, oy + t_ground * dy, oz + t_ground * dz
        if on_terrain:
            nx, ny, nz = terrain_normal(heights, tf, x, y)
            cos_n = max(0.0, nx * sun[0] + ny * sun[1] + nz * sun[2])
        else:
            zc = z + atm.R_GROUND
            r = math.sqrt(x * x + y * y + zc * zc)
            cos_n = max(0.0, (x * sun[0] + y * sun[1] + zc * sun[2]) / r)
        if st[S_ATMOSPHERE] != 0.0:
            _atm_sun(lut, x, y, z, sun, t_sun)
        else:
            t_sun[:] = 1.0
        t_cl = _sun_cloud_transmittance(x, y, z, sun, st, shadow, frame, sig, mus, occ, meta, w2i, proc, lo, hi,
                                        S_EXACT_GROUND_SHADOW)
        for c in range(3):
            irradiance = sun_e[c] * cos_n * t_sun[c] * t_cl + ground[3 + c]
            radiance[c] += trans[c] * ground[c] / math.pi * irradiance
    elif st[S_SUN_DISK] != 0.0 and cos_theta >= sun[3] and not hit_ground:
        for c in range(3):
            radiance[c] += trans[c] * sun_e[c] / sun[4]
    return depth


@njit(parallel=True, cache=True)
def render_rows(row0, row1, width, height, cam, sun, sun_e, st, lut, pk, pp, pc, pv, l_sun_cl, ambient, ground,
                heights, tf, shadow, frame, sig, mus, occ, meta, w2i, proc, lo, hi, out_rgb, out_trans, out_depth):
    """Render rows row0..row1-1 of the image into out_* (rows bottom to top)."""
    n = (row1 - row0) * width
    for idx in prange(n):
        j = row0 + idx // width
        i = idx % width
        dx, dy, dz = camera_ray(cam, width, height, i, j)
        radiance = np.empty(3)
        trans = np.empty(4)
        scratch = np.empty(N_SCRATCH)
        depth = trace(cam[0], cam[1], cam[2], dx, dy, dz, cam[C_CLIP_START], cam[C_CLIP_END], sun, sun_e, st,
                      lut, pk, pp, pc, pv, l_sun_cl, ambient, ground, heights, tf, shadow, frame, sig, mus, occ,
                      meta, w2i, proc, lo, hi, radiance, trans, scratch)
        for c in range(3):
            out_rgb[j, i, c] = radiance[c]
        out_trans[j, i] = trans[3]
        out_depth[j, i] = depth


@njit(parallel=True, cache=True)
def sky_radiance(ox, oy, oz, dirs, sun, sun_e, st, lut, ground, heights, tf, out):
    """Radiance of the clear sky (no clouds, no sun disk) from a point in many directions: (N, 3)."""
    no_sig = np.zeros(1, np.float32)
    no_occ = np.zeros(1, np.uint8)
    no_meta = np.zeros((0, 12), np.int64)
    no_w2i = np.zeros((0, 3, 4))
    box = np.zeros(3)
    frame = np.zeros(N_FRAME)
    shadow = np.ones((2, 2, 2), np.float32)
    pv = np.zeros(2)
    pp = np.zeros(4)
    l_sun = np.zeros(3)
    amb = np.zeros(3)
    for n in prange(dirs.shape[0]):
        radiance = np.empty(3)
        trans = np.empty(4)
        scratch = np.empty(N_SCRATCH)
        trace(ox, oy, oz, dirs[n, 0], dirs[n, 1], dirs[n, 2], 0.0, math.inf, sun, sun_e, st, lut, 0, pp, pv, pv,
              l_sun, amb, ground, heights, tf, shadow, frame, no_sig, no_sig, no_occ, no_meta, no_w2i, None, box,
              box, radiance, trans, scratch)
        for c in range(3):
            out[n, c] = radiance[c]
