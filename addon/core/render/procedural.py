"""Clouds evaluated directly from the procedural model, for the renderer's reference mode.

``pack(plan)`` gathers what the bake evaluates at voxel centres (each genre's parameters, noise offsets,
coverage and wind shift; the cumulonimbus cells) so that ``sample`` evaluates sigma and mu at any point,
in double precision, with no grid.  Coverage and terrain, which the model defines per column, are
interpolated bilinearly between the column centres.  The baked grids still tell the renderer where the
clouds are (their brick occupancy); only the values come from the model.
"""
import numpy as np
from numba import njit

from .. import cumulonimbus, layer


def pack(plan):
    """The procedural clouds of a bake plan (``core.bake.plan``) as a tuple of arrays for the kernels."""
    d = plan.sky.domain
    nx, ny, nz = plan.shape
    grid = np.array([d.x[0], d.y[0], d.z[0], d.voxel_size, nx, ny, nz])
    c = plan.cells
    cells = ((c.params, c.centres, c.offsets, c.shifts, c.coverage) if c is not None else
             (np.zeros((0, 20)), np.zeros((0, 2)), np.zeros((0, cumulonimbus.N_STREAMS, cumulonimbus.MAX_OCTAVES, 3)),
              np.zeros((0, 2)), np.zeros((1, 1), np.float32)))
    return (grid, np.ascontiguousarray(plan.params), np.ascontiguousarray(plan.offsets),
            np.ascontiguousarray(plan.coverage), np.ascontiguousarray(plan.shifts, np.float64),
            np.ascontiguousarray(plan.zoff, np.float64), np.ascontiguousarray(cells[0], np.float64),
            np.ascontiguousarray(cells[1], np.float64), np.ascontiguousarray(cells[2], np.float64),
            np.ascontiguousarray(cells[3], np.float64), np.ascontiguousarray(cells[4], np.float32),
            np.asarray(plan.sky.wind.upper_velocity, np.float64))


@njit(cache=True)
def _columns(field, grid, x, y):
    """Bilinear value of a per-column field (nx, ny) at (x, y), clamped to the edge columns; -1 outside."""
    x0, y0, h, nx, ny = grid[0], grid[1], grid[3], int(grid[4]), int(grid[5])
    if x < x0 or y < y0 or x > x0 + nx * h or y > y0 + ny * h:
        return -1.0
    fi = min(max((x - x0) / h - 0.5, 0.0), nx - 1.0)
    fj = min(max((y - y0) / h - 0.5, 0.0), ny - 1.0)
    i0, j0 = min(int(fi), max(nx - 2, 0)), min(int(fj), max(ny - 2, 0))
    i1, j1 = min(i0 + 1, nx - 1), min(j0 + 1, ny - 1)
    ti, tj = fi - i0, fj - j0
    return ((field[i0, j0] * (1 - ti) + field[i1, j0] * ti) * (1 - tj)
            + (field[i0, j1] * (1 - ti) + field[i1, j1] * ti) * tj)


@njit(cache=True)
def sample(proc, x, y, z):
    """(sigma, mu) of the procedural model at a world point: the bake's sum over genres, with no grid."""
    grid, params, offsets, coverage, shifts, zoff, c_params, c_centres, c_offsets, c_shifts, c_cov, upper = proc
    x0, y0, z0, h = grid[0], grid[1], grid[2], grid[3]
    if (x < x0 or y < y0 or z < z0 or x > x0 + grid[4] * h or y > y0 + grid[5] * h
            or z > z0 + grid[6] * h):
        return 0.0, 0.0
    terrain = _columns(zoff, grid, x, y)
    sigma = 0.0
    smu = 0.0
    for g in range(params.shape[0]):
        c = _columns(coverage[g], grid, x, y)
        if c <= 0.0:
            continue
        prm, off = params[g], offsets[g]
        gx, gy = x - shifts[g, 0], y - shifts[g, 1]
        base, thickness = layer.column_bounds(gx, gy, terrain, prm, off)
        rel = (z - base) / thickness
        d = layer.density(gx, gy, z, rel, prm, off)
        if d > 0.0:
            s = c * prm[layer.SIGMA] * d
            sigma += s
            smu += s * (prm[layer.MU_BOTTOM] + (prm[layer.MU_TOP] - prm[layer.MU_BOTTOM]) * rel)
    if c_params.shape[0] > 0:
        cov = _columns(c_cov, grid, x, y)
        if cov > 0.0:
            for k in range(c_params.shape[0]):
                prm = c_params[k]
                sx, sy = c_shifts[k, 0], c_shifts[k, 1]
                s, mu = cumulonimbus.cell_density(x - sx, y - sy, z - prm[cumulonimbus.TERRAIN_FOLLOW] * terrain,
                                                  c_centres[k, 0] - sx, c_centres[k, 1] - sy, upper[0], upper[1],
                                                  prm, c_offsets[k])
                if s > 0.0:
                    sigma += cov * s
                    smu += cov * s * mu
    return sigma, (min(1.0, max(0.0, smu / sigma)) if sigma > 0.0 else 0.0)
