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
from . import volumes as vol

# Indices of the settings vector.
(S_CLOUD_STEP, S_GROWTH, S_ATM_STEPS, S_T_MIN, S_FULL, S_AMBIENT, S_CLOUDS, S_ATMOSPHERE, S_EXACT_SHADOW,
 S_SHADOW_STEP, S_GROUND, S_SKIP_STEP, S_SUN_DISK) = range(13)
N_SETTINGS = 13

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


@njit(cache=True)
def cloud_optical_depth(px, py, pz, dx, dy, dz, sig, mus, occ, meta, w2i, lo, hi, step, skip_step):
    """Optical depth of the clouds from p along d, to the edge of the volumes' box."""
    t0, t1 = ray_box(px, py, pz, dx, dy, dz, lo, hi)
    if t1 <= 0.0 or t0 > t1:
        return 0.0
    t = max(t0, 0.0)
    tau = 0.0
    while t < t1:
        x, y, z = px + t * dx, py + t * dy, pz + t * dz
        if not vol.occupied(occ, meta, w2i, x, y, z):
            t += skip_step
            continue
        dt = min(step, t1 - t)
        s, _ = vol.sample(sig, mus, meta, w2i, px + (t + 0.5 * dt) * dx, py + (t + 0.5 * dt) * dy,
                          pz + (t + 0.5 * dt) * dz)
        tau += s * dt
        t += dt
    return tau


@njit(cache=True)
def shadow_lookup(shadow, s_lo, s_hi, x, y, z, sx, sy, sz):
    """Cloud transmittance towards the sun from the shadow volume; points outside it take the value where their
    sun ray enters it (1 if it never does)."""
    if not (s_lo[0] <= x <= s_hi[0] and s_lo[1] <= y <= s_hi[1] and s_lo[2] <= z <= s_hi[2]):
        t0, t1 = ray_box(x, y, z, sx, sy, sz, s_lo, s_hi)
        if t1 <= 0.0 or t0 > t1:
            return 1.0
        t = max(t0, 0.0)
        x, y, z = x + t * sx, y + t * sy, z + t * sz
    nx, ny, nz = shadow.shape
    fi = (x - s_lo[0]) / (s_hi[0] - s_lo[0]) * (nx - 1)
    fj = (y - s_lo[1]) / (s_hi[1] - s_lo[1]) * (ny - 1)
    fk = (z - s_lo[2]) / (s_hi[2] - s_lo[2]) * (nz - 1)
    fi = min(max(fi, 0.0), nx - 1.000001)
    fj = min(max(fj, 0.0), ny - 1.000001)
    fk = min(max(fk, 0.0), nz - 1.000001)
    i0, j0, k0 = int(fi), int(fj), int(fk)
    ti, tj, tk = fi - i0, fj - j0, fk - k0
    v = 0.0
    for c in range(8):
        di, dj, dk = c & 1, (c >> 1) & 1, (c >> 2) & 1
        w = (ti if di else 1.0 - ti) * (tj if dj else 1.0 - tj) * (tk if dk else 1.0 - tk)
        v += w * shadow[i0 + di, j0 + dj, k0 + dk]
    return min(1.0, max(0.0, v))


@njit(parallel=True, cache=True)
def build_shadow(shadow, s_lo, s_hi, sun, sig, mus, occ, meta, w2i, lo, hi, step, skip_step):
    """Cloud transmittance towards the sun at every node of the shadow volume."""
    nx, ny, nz = shadow.shape
    for n in prange(nx * ny * nz):
        i, rem = n // (ny * nz), n % (ny * nz)
        j, k = rem // nz, rem % nz
        x = s_lo[0] + (s_hi[0] - s_lo[0]) * i / max(nx - 1, 1)
        y = s_lo[1] + (s_hi[1] - s_lo[1]) * j / max(ny - 1, 1)
        z = s_lo[2] + (s_hi[2] - s_lo[2]) * k / max(nz - 1, 1)
        tau = cloud_optical_depth(x, y, z, sun[0], sun[1], sun[2], sig, mus, occ, meta, w2i, lo, hi, step,
                                  skip_step)
        shadow[i, j, k] = math.exp(-tau)


@njit(cache=True)
def _sun_cloud_transmittance(x, y, z, sun, st, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi):
    if st[S_CLOUDS] == 0.0 or meta.shape[0] == 0:
        return 1.0
    if st[S_EXACT_SHADOW] != 0.0:
        return math.exp(-cloud_optical_depth(x, y, z, sun[0], sun[1], sun[2], sig, mus, occ, meta, w2i, lo, hi,
                                             st[S_SHADOW_STEP], st[S_SKIP_STEP]))
    return shadow_lookup(shadow, s_lo, s_hi, x, y, z, sun[0], sun[1], sun[2])


@njit(cache=True)
def _atm_sun(lut, x, y, z, sun, out):
    # The table agrees with ray-marched transmittance to about 1e-3 (tests/test_render.py); every preset uses it.
    atm.lut_transmittance(lut, x, y, z, sun[0], sun[1], sun[2], out)


@njit(cache=True)
def _step(ox, oy, oz, dx, dy, dz, t, dt, cos_theta, sun, sun_e, st, lut, phase_kind, phase_prm, phase_cos,
          phase_val, l_sun_cl, ambient, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi, in_clouds,
          radiance, trans, scratch):
    """One energy-conserving step of length dt, coefficients at its midpoint.  Returns the cloud sigma there."""
    tm = t + 0.5 * dt
    x, y, z = ox + tm * dx, oy + tm * dy, oz + tm * dz
    scat_r = scratch[0:3]
    ext = scratch[3:6]
    t_sun = scratch[6:9]
    sigma_cl = 0.0
    mu = 0.0
    if in_clouds and st[S_CLOUDS] != 0.0:
        sigma_cl, mu = vol.sample(sig, mus, meta, w2i, x, y, z)
    t_cl_sun = 1.0
    need_cloud_sun = sigma_cl > 0.0 or (st[S_FULL] != 0.0 and st[S_ATMOSPHERE] != 0.0)
    if need_cloud_sun:
        t_cl_sun = _sun_cloud_transmittance(x, y, z, sun, st, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi)
    if st[S_ATMOSPHERE] != 0.0:
        scat_m = atm.coefficients(atm.altitude(x, y, z), scat_r, ext)
        _atm_sun(lut, x, y, z, sun, t_sun)
        p_r = ph.rayleigh(cos_theta)
        p_m = ph.cornette_shanks(cos_theta, atm.MIE_G)
        shadow_air = t_cl_sun if st[S_FULL] != 0.0 else 1.0
    else:
        scat_m = 0.0
        for c in range(3):
            scat_r[c] = 0.0
            ext[c] = 0.0
            t_sun[c] = 0.0
        p_r = p_m = shadow_air = 0.0
    p_cl = ph.evaluate(phase_kind, phase_prm, phase_cos, phase_val, cos_theta) if sigma_cl > 0.0 else 0.0
    amb = st[S_AMBIENT] * mu
    for c in range(3):
        source = (scat_r[c] * p_r + scat_m * p_m) * t_sun[c] * shadow_air * sun_e[c]
        source += sigma_cl * (p_cl * t_cl_sun * l_sun_cl[c] + amb * ambient[c])
        sigma_t = ext[c] + sigma_cl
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
def _march_air(ox, oy, oz, dx, dy, dz, t0, t1, steps, cos_theta, sun, sun_e, st, lut, pk, pp, pc, pv, l_sun_cl,
               ambient, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi, radiance, trans, scratch):
    if t1 <= t0:
        return
    dt = (t1 - t0) / steps
    for n in range(steps):
        _step(ox, oy, oz, dx, dy, dz, t0 + n * dt, dt, cos_theta, sun, sun_e, st, lut, pk, pp, pc, pv, l_sun_cl,
              ambient, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi, False, radiance, trans, scratch)


@njit(cache=True)
def trace(ox, oy, oz, dx, dy, dz, t_clip0, t_clip1, sun, sun_e, st, lut, pk, pp, pc, pv, l_sun_cl, ambient,
          ground, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi, radiance, trans, scratch):
    """Radiance along one ray into radiance[0:3]; trans[0:3] the total and trans[3] the cloud transmittance.
    Returns the distance to the first surface or to where the clouds became opaque (inf if none)."""
    for c in range(3):
        radiance[c] = 0.0
        trans[c] = 1.0
    trans[3] = 1.0
    cos_theta = dx * sun[0] + dy * sun[1] + dz * sun[2]
    # Where the ray is inside the atmosphere, and where it meets the ground.
    a0, a1 = atm.ray_sphere(ox, oy, oz, dx, dy, dz, atm.R_TOP)
    g0, g1 = atm.ray_sphere(ox, oy, oz, dx, dy, dz, atm.R_GROUND)
    t_ground = g0 if (g0 > 0.0 and g0 != math.inf) else (g1 if (g0 <= 0.0 < g1 and g1 != math.inf) else math.inf)
    if st[S_GROUND] == 0.0:
        t_ground = math.inf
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
        _march_air(ox, oy, oz, dx, dy, dz, t_start, c0, n0, cos_theta, sun, sun_e, st, lut, pk, pp, pc, pv,
                   l_sun_cl, ambient, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi, radiance, trans, scratch)
        t = c0
        opaque_at = math.inf
        while t < c1:
            if max(trans[0], trans[1], trans[2]) < st[S_T_MIN]:
                break
            x, y, z = ox + t * dx, oy + t * dy, oz + t * dz
            if vol.occupied(occ, meta, w2i, x, y, z):
                dt = st[S_CLOUD_STEP] * (1.0 + st[S_GROWTH] * t)
                inside = True
            else:
                dt = st[S_SKIP_STEP]
                inside = False
            dt = min(dt, c1 - t)
            _step(ox, oy, oz, dx, dy, dz, t, dt, cos_theta, sun, sun_e, st, lut, pk, pp, pc, pv, l_sun_cl,
                  ambient, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi, inside, radiance, trans, scratch)
            if opaque_at == math.inf and trans[3] < 0.5:
                opaque_at = t + dt
            t += dt
        depth = min(depth, opaque_at)
        if max(trans[0], trans[1], trans[2]) >= st[S_T_MIN]:
            n1 = max(2, int(math.ceil(atm_steps * (t_end - c1) / total)))
            _march_air(ox, oy, oz, dx, dy, dz, c1, t_end, n1, cos_theta, sun, sun_e, st, lut, pk, pp, pc, pv,
                       l_sun_cl, ambient, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi, radiance, trans,
                       scratch)
    else:
        _march_air(ox, oy, oz, dx, dy, dz, t_start, t_end, max(2, atm_steps), cos_theta, sun, sun_e, st, lut, pk,
                   pp, pc, pv, l_sun_cl, ambient, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi, radiance,
                   trans, scratch)
    t_sun = scratch[6:9]
    if hit_ground and t_ground <= t_end + 1e-6:
        x, y, z = ox + t_ground * dx, oy + t_ground * dy, oz + t_ground * dz
        zc = z + atm.R_GROUND
        r = math.sqrt(x * x + y * y + zc * zc)
        cos_n = max(0.0, (x * sun[0] + y * sun[1] + zc * sun[2]) / r)
        if st[S_ATMOSPHERE] != 0.0:
            _atm_sun(lut, x, y, z, sun, t_sun)
        else:
            t_sun[:] = 1.0
        t_cl = _sun_cloud_transmittance(x, y, z, sun, st, shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi)
        for c in range(3):
            irradiance = sun_e[c] * cos_n * t_sun[c] * t_cl + ground[3 + c]
            radiance[c] += trans[c] * ground[c] / math.pi * irradiance
    elif st[S_SUN_DISK] != 0.0 and cos_theta >= sun[3] and not hit_ground:
        for c in range(3):
            radiance[c] += trans[c] * sun_e[c] / sun[4]
    return depth


@njit(parallel=True, cache=True)
def render_rows(row0, row1, width, height, cam, sun, sun_e, st, lut, pk, pp, pc, pv, l_sun_cl, ambient, ground,
                shadow, s_lo, s_hi, sig, mus, occ, meta, w2i, lo, hi, out_rgb, out_trans, out_depth):
    """Render rows row0..row1-1 of the image into out_* (rows bottom to top)."""
    n = (row1 - row0) * width
    for idx in prange(n):
        j = row0 + idx // width
        i = idx % width
        dx, dy, dz = camera_ray(cam, width, height, i, j)
        radiance = np.empty(3)
        trans = np.empty(4)
        scratch = np.empty(9)
        depth = trace(cam[0], cam[1], cam[2], dx, dy, dz, cam[C_CLIP_START], cam[C_CLIP_END], sun, sun_e, st,
                      lut, pk, pp, pc, pv, l_sun_cl, ambient, ground, shadow, s_lo, s_hi, sig, mus, occ, meta,
                      w2i, lo, hi, radiance, trans, scratch)
        for c in range(3):
            out_rgb[j, i, c] = radiance[c]
        out_trans[j, i] = trans[3]
        out_depth[j, i] = depth


@njit(parallel=True, cache=True)
def sky_radiance(ox, oy, oz, dirs, sun, sun_e, st, lut, ground, out):
    """Radiance of the clear sky (no clouds, no sun disk) from a point in many directions: (N, 3)."""
    no_sig = np.zeros(1, np.float32)
    no_occ = np.zeros(1, np.uint8)
    no_meta = np.zeros((0, 8), np.int64)
    no_w2i = np.zeros((0, 3, 4))
    box = np.zeros(3)
    shadow = np.ones((2, 2, 2), np.float32)
    pv = np.zeros(2)
    pp = np.zeros(4)
    l_sun = np.zeros(3)
    amb = np.zeros(3)
    for n in prange(dirs.shape[0]):
        radiance = np.empty(3)
        trans = np.empty(4)
        scratch = np.empty(9)
        trace(ox, oy, oz, dirs[n, 0], dirs[n, 1], dirs[n, 2], 0.0, math.inf, sun, sun_e, st, lut, 0, pp, pv, pv,
              l_sun, amb, ground, shadow, box, box, no_sig, no_sig, no_occ, no_meta, no_w2i, box, box, radiance,
              trans, scratch)
        for c in range(3):
            out[n, c] = radiance[c]
