"""An independent reference for slabs: Monte Carlo transport in a plane-parallel, non-absorbing, homogeneous slab
with the exact Henyey-Greenstein phase function (no delta-scaling, no grid), by next-event estimation of the
radiance leaving it in one direction.

Photons of a sun of unit irradiance across its beam enter the top at elevation e; at every collision each adds
p(w_in . w_view) exp(-tau_out / mu_view) / mu_view of its power, tau_out the optical depth to the face the viewer
sees (the top for reflected light, the bottom for transmitted light).  The direct beam is not counted: these are
the scattered radiances, single scattering included.  Cross-checks in tests/test_scattering.py: single scattering
alone against its analytic form, and the two-stream reflectance of a thick slab.  It deliberately shares no code
with the engine (its phase sampling and rotation are its own): a fault in the light solve's would show here.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True)
def _hg(cos_theta: float, g: float) -> float:
    d = 1.0 + g * g - 2.0 * g * cos_theta
    return (1.0 - g * g) / (4.0 * math.pi * d * math.sqrt(d))


@njit(cache=True)
def _hg_cos(g: float, xi: float) -> float:
    if abs(g) < 1e-4:
        return 1.0 - 2.0 * xi
    s = (1.0 - g * g) / (1.0 - g + 2.0 * g * xi)
    return max(-1.0, min(1.0, (1.0 + g * g - s * s) / (2.0 * g)))


@njit(cache=True)
def _turn(dx: float, dy: float, dz: float, cos_t: float, phi: float) -> tuple[float, float, float]:
    if abs(dz) < 0.9:
        ux, uy, uz = -dy, dx, 0.0
    else:
        ux, uy, uz = 0.0, -dz, dy
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / n, uy / n, uz / n
    vx, vy, vz = dy * uz - dz * uy, dz * ux - dx * uz, dx * uy - dy * ux
    s = math.sqrt(max(0.0, 1.0 - cos_t * cos_t))
    a, b = s * math.cos(phi), s * math.sin(phi)
    x, y, z = cos_t * dx + a * ux + b * vx, cos_t * dy + a * uy + b * vy, cos_t * dz + a * uz + b * vz
    m = math.sqrt(x * x + y * y + z * z)
    return x / m, y / m, z / m


@njit(parallel=True, cache=True)
def _run(tau: float, g: float, sun_elevation: float, views: np.ndarray, photons: int, max_order: int,
         seed: int, out: np.ndarray) -> None:
    """out[batch, v, 0]: reflected radiance towards views[v] (unit vectors, z > 0: leaving the top); out[batch,
    v, 1]: transmitted radiance towards -views[v] mirrored (leaving the bottom); also the escaping fluxes."""
    batches = out.shape[0]
    mu0 = math.sin(sun_elevation)
    sx, sz = -math.cos(sun_elevation), -mu0          # propagation of the sunlight, azimuth 0
    per = photons // batches
    nv = views.shape[0]
    for b in prange(batches):
        np.random.seed(seed * 7919 + b)
        for _ in range(per):
            dx, dy, dz = sx, 0.0, sz
            depth = 0.0                               # optical depth below the top
            order = 0
            while True:
                step = -math.log(1.0 - np.random.random())
                depth_next = depth - dz * step        # dz < 0 goes down: depth grows
                if depth_next < 0.0:
                    out[b, nv, 0] += 1.0              # reflected flux (counts of photons)
                    break
                if depth_next > tau:
                    out[b, nv, 1] += 1.0
                    break
                depth = depth_next
                order += 1
                if order <= max_order:
                    for v in range(nv):
                        wx, wy, wz = views[v, 0], views[v, 1], views[v, 2]
                        # reflected: leaves the top along w (wz > 0)
                        p = _hg(dx * wx + dy * wy + dz * wz, g)
                        out[b, v, 0] += p * math.exp(-depth / wz) / wz
                        # transmitted: leaves the bottom along (wx, wy, -wz)
                        p = _hg(dx * wx + dy * wy - dz * wz, g)
                        out[b, v, 1] += p * math.exp(-(tau - depth) / wz) / wz
                dx, dy, dz = _turn(dx, dy, dz, _hg_cos(g, np.random.random()), 2.0 * math.pi * np.random.random())


def slab_radiance(tau: float, g: float, sun_elevation_deg: float, views: np.ndarray, photons: int = 1_000_000,
                  max_order: int = 1_000_000, seed: int = 1, batches: int = 64) -> dict:
    """Scattered radiance leaving a slab of optical depth tau lit by a sun of unit irradiance (across the beam):
    'reflected'[v] towards views[v] (leaving the top), 'transmitted'[v] towards views[v] mirrored below the slab,
    each with its standard error from the batches; 'reflectance' and 'transmittance' (diffuse plus direct)."""
    views = np.asarray(views, float).reshape(-1, 3)
    out = np.zeros((batches, len(views) + 1, 2))
    _run(float(tau), float(g), math.radians(sun_elevation_deg), views, int(photons), int(max_order), int(seed), out)
    per = photons // batches
    mu0 = math.sin(math.radians(sun_elevation_deg))
    # Each photon carries mu0 of power per unit horizontal area (unit irradiance across the beam).
    estimates = out[:, :-1, :] * mu0 / per
    mean, error = estimates.mean(axis=0), estimates.std(axis=0) / math.sqrt(batches)
    fluxes = out[:, -1, :].sum(axis=0) / (per * batches)
    direct = math.exp(-tau / mu0)
    return {"reflected": mean[:, 0], "reflected_error": error[:, 0], "transmitted": mean[:, 1],
            "transmitted_error": error[:, 1], "reflectance": fluxes[0], "transmittance": fluxes[1],
            "direct_transmittance": direct}
