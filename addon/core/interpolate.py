"""Linear interpolation on regular grids: one helper per dimension for the kernels, and the clamped cell lookup
that the vectorised (numpy) resamplers share.

Fractional indices u (and v, w) are clamped to the grid: beyond the first or last node the edge value holds.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from .grid import VoxelGrid


def clamped_cells(u: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For fractional indices u on n nodes, clamped to [0, n - 1]: the lower and upper nodes and the weight of
    the upper one (numpy arrays; ``clamped_cell`` is the kernels' scalar form)."""
    u = np.clip(u, 0.0, n - 1.0)
    i0 = np.minimum(np.floor(u).astype(np.int64), n - 2 if n > 1 else 0)
    return i0, np.minimum(i0 + 1, n - 1), u - i0


@njit(inline="always", cache=True)
def clamped_cell(u: float, n: int) -> tuple[int, int, float]:
    """Lower node and weight of a fractional index u on n nodes, clamped to [0, n - 1]."""
    u = min(max(u, 0.0), n - 1.0)
    i0 = min(int(u), max(n - 2, 0))
    return i0, min(i0 + 1, n - 1), u - i0


@njit(cache=True)
def bilinear(field: np.ndarray, u: float, v: float) -> float:
    """field[u, v] of a 2-D array, bilinear."""
    i0, i1, ti = clamped_cell(u, field.shape[0])
    j0, j1, tj = clamped_cell(v, field.shape[1])
    return ((field[i0, j0] * (1.0 - tj) + field[i0, j1] * tj) * (1.0 - ti)
            + (field[i1, j0] * (1.0 - tj) + field[i1, j1] * tj) * ti)


@njit(cache=True)
def bilinear_rgb(field: np.ndarray, u: float, v: float) -> tuple[float, float, float]:
    """field[u, v, :] of an (n, m, 3) array, bilinear: three channels that share their cell."""
    i0, i1, ti = clamped_cell(u, field.shape[0])
    j0, j1, tj = clamped_cell(v, field.shape[1])
    a, b, c, d = (1.0 - ti) * (1.0 - tj), (1.0 - ti) * tj, ti * (1.0 - tj), ti * tj
    return (a * field[i0, j0, 0] + b * field[i0, j1, 0] + c * field[i1, j0, 0] + d * field[i1, j1, 0],
            a * field[i0, j0, 1] + b * field[i0, j1, 1] + c * field[i1, j0, 1] + d * field[i1, j1, 1],
            a * field[i0, j0, 2] + b * field[i0, j1, 2] + c * field[i1, j0, 2] + d * field[i1, j1, 2])


@njit(cache=True)
def trilinear(field: np.ndarray, u: float, v: float, w: float) -> float:
    """field[u, v, w] of a 3-D array, trilinear."""
    i0, i1, ti = clamped_cell(u, field.shape[0])
    j0, j1, tj = clamped_cell(v, field.shape[1])
    k0, k1, tk = clamped_cell(w, field.shape[2])
    near = ((field[i0, j0, k0] * (1.0 - tk) + field[i0, j0, k1] * tk) * (1.0 - tj)
            + (field[i0, j1, k0] * (1.0 - tk) + field[i0, j1, k1] * tk) * tj)
    far = ((field[i1, j0, k0] * (1.0 - tk) + field[i1, j0, k1] * tk) * (1.0 - tj)
           + (field[i1, j1, k0] * (1.0 - tk) + field[i1, j1, k1] * tk) * tj)
    return near * (1.0 - ti) + far * ti


@njit(cache=True)
def trilinear_rgb(field: np.ndarray, u: float, v: float, w: float) -> tuple[float, float, float]:
    """field[u, v, w, :] of an (n, m, l, 3) array, trilinear: three channels that share their cell."""
    i0, i1, ti = clamped_cell(u, field.shape[0])
    j0, j1, tj = clamped_cell(v, field.shape[1])
    k0, k1, tk = clamped_cell(w, field.shape[2])
    r, g, b = 0.0, 0.0, 0.0
    for corner in range(8):
        i, wi = (i1, ti) if corner & 1 else (i0, 1.0 - ti)
        j, wj = (j1, tj) if corner & 2 else (j0, 1.0 - tj)
        k, wk = (k1, tk) if corner & 4 else (k0, 1.0 - tk)
        weight = wi * wj * wk
        value = field[i, j, k]
        r += weight * value[0]
        g += weight * value[1]
        b += weight * value[2]
    return r, g, b


@njit(cache=True)
def bilinear_columns(field: np.ndarray, grid: VoxelGrid, x: float, y: float) -> float:
    """A per-column field (nx, ny) of a VoxelGrid at world (x, y), between column centres; -1 outside the grid."""
    if x < grid.x0 or y < grid.y0 or x > grid.x0 + grid.nx * grid.voxel or y > grid.y0 + grid.ny * grid.voxel:
        return -1.0
    return bilinear(field, (x - grid.x0) / grid.voxel - 0.5, (y - grid.y0) / grid.voxel - 0.5)
