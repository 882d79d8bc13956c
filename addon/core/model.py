"""The paper's model at a point, equation 1:

    (sigma, mu) = F(p, e) = F_cb(p, e) + sum_t C_t(x, y) F_t(p, e)

F_t is ``layer.term`` for the layer genres and F_cb ``cumulonimbus.term`` summed over the cells; mu is the
sigma-weighted mean of the terms' mu (``ambient_modulation``).  The bake evaluates the same terms at voxel
centres, brick by brick, one genre at a time (``layer.evaluate_bricks``, ``cumulonimbus.evaluate_bricks``) so
that a frame-range bake can reuse the genres that did not change, and sums them per brick (``bake._merge``).
``F`` evaluates the sum anywhere, in double precision: the renderer's reference from the model itself.  Coverage
and terrain, which the model defines per voxel column, are interpolated bilinearly between column centres.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

from . import cumulonimbus, layer
from .grid import VoxelGrid, of_domain
from .interpolate import bilinear_columns

if TYPE_CHECKING:
    from .bake import BakePlan



class Model(NamedTuple):
    """Everything F needs, gathered from a bake plan (flat, so that parallel kernels can take it)."""
    x0: float                   # the voxel grid the per-column fields are given on (a VoxelGrid)
    y0: float
    z0: float
    voxel: float
    nx: int
    ny: int
    nz: int
    zoff: np.ndarray            # (nx, ny) filtered terrain elevation e~ at the voxel columns
    layer_params: np.ndarray    # the layer genres: layer.LayerGenres' fields
    layer_offsets: np.ndarray
    layer_coverage: np.ndarray
    layer_shifts: np.ndarray
    cell_params: np.ndarray     # the cumulonimbus cells: cumulonimbus.Cells' fields
    cell_centres: np.ndarray
    cell_offsets: np.ndarray
    cell_boxes: np.ndarray
    cell_shifts: np.ndarray
    cell_coverage: np.ndarray
    upper_wind: np.ndarray


def of_plan(plan: BakePlan) -> Model:
    """The model of a bake plan (``core.bake.plan``)."""
    if plan.cells is not None:
        cells = plan.cells.record(plan.sky.wind.upper_velocity)
    else:
        cells = cumulonimbus.Cells(np.zeros((0, len(cumulonimbus._ORDER))), np.zeros((0, 2)),
                                   np.zeros((0, cumulonimbus.N_STREAMS, cumulonimbus.MAX_OCTAVES, 3)),
                                   np.zeros((0, 6)), np.zeros((0, 2)), np.zeros((1, 1), np.float32), np.zeros(2))
    c = np.ascontiguousarray
    g = plan.layer_genres()         # (the model is level 0's, every octave: its detail_m is not needed)
    return Model(*of_domain(plan.sky.domain), c(plan.zoff, np.float64), c(g.params), c(g.offsets), c(g.coverage),
                 c(g.shifts), *(c(a) for a in cells))


@njit(inline="always", cache=True)
def _grid(m: Model) -> VoxelGrid:
    return VoxelGrid(m.x0, m.y0, m.z0, m.voxel, m.nx, m.ny, m.nz)


@njit(inline="always", cache=True)
def _cells(m: Model) -> cumulonimbus.Cells:
    return cumulonimbus.Cells(m.cell_params, m.cell_centres, m.cell_offsets, m.cell_boxes, m.cell_shifts,
                              m.cell_coverage, m.upper_wind)


@njit(inline="always", cache=True)
def ambient_modulation(sigma: float, sigma_mu: float) -> float:
    """mu from the accumulated sigma and sigma * mu of the terms: their sigma-weighted mean, in [0, 1]."""
    if sigma > 0.0:
        return min(1.0, max(0.0, sigma_mu / sigma))
    return 0.0


@njit(cache=True)
def finish_mu(sigma: np.ndarray, sigma_mu: np.ndarray) -> None:
    """In place over flat arrays: sigma * mu becomes mu."""
    for n in range(sigma.shape[0]):
        sigma_mu[n] = ambient_modulation(sigma[n], sigma_mu[n])


@njit(cache=True)
def F(model: Model, x: float, y: float, z: float) -> tuple[float, float]:
    """(sigma, mu) of the model at a world point (0, 0 outside the domain)."""
    g = _grid(model)
    if (x < g.x0 or y < g.y0 or z < g.z0 or x > g.x0 + g.nx * g.voxel or y > g.y0 + g.ny * g.voxel
            or z > g.z0 + g.nz * g.voxel):
        return 0.0, 0.0
    terrain = bilinear_columns(model.zoff, g, x, y)
    sigma = 0.0
    sigma_mu = 0.0
    for t in range(model.layer_params.shape[0]):
        c = bilinear_columns(model.layer_coverage[t], g, x, y)
        if c <= 0.0:
            continue
        prm, off = model.layer_params[t], model.layer_offsets[t]
        gx, gy = x - model.layer_shifts[t, 0], y - model.layer_shifts[t, 1]
        base, thickness = layer.column_bounds(gx, gy, terrain, prm, off)
        s, s_mu = layer.term(gx, gy, z, (z - base) / thickness, c, prm, off)
        sigma += s
        sigma_mu += s_mu
    if model.cell_params.shape[0] > 0:
        cov = bilinear_columns(model.cell_coverage, g, x, y)
        if cov > 0.0:
            cells = _cells(model)
            for k in range(cells.params.shape[0]):
                lift = cells.params[k, cumulonimbus.TERRAIN_FOLLOW] * terrain
                s, s_mu = cumulonimbus.term(x - cells.shifts[k, 0], y - cells.shifts[k, 1], z - lift, cov, cells, k)
                sigma += s
                sigma_mu += s_mu
    return sigma, ambient_modulation(sigma, sigma_mu)
