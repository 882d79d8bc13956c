"""Terrain elevation e(x, y) under the domain, low-pass filtered as the clouds follow it."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from . import maps

if TYPE_CHECKING:
    from .sky import Domain, Terrain



def filtered_elevation(terrain: Terrain, domain: Domain) -> np.ndarray:
    """Filtered terrain elevation (m) at voxel columns, shape (nx, ny); zeros when there is no terrain.

    The filter is a Gaussian whose standard deviation is ``filter_radius_m``,
    so clouds follow the terrain's general contour, not its detail."""
    nx, ny, _ = domain.shape()
    heights = terrain.height_map()
    if heights is None:
        return np.zeros((nx, ny))
    if terrain.extent_x is None and terrain.extent_y is None:
        heights = maps.sample_over_domain(heights, domain)
    else:
        # The extent runs from the first to the last pixel centre (as the renderer lays the height field); the
        # map's pixels cover half a pixel more on each side.
        rows, cols = heights.shape
        x = terrain.extent_x or domain.x
        y = terrain.extent_y or domain.y
        hx, hy = (x[1] - x[0]) / max(cols - 1, 1) / 2, (y[1] - y[0]) / max(rows - 1, 1) / 2
        heights = maps.sample_map(heights, (x[0] - hx, x[1] + hx), (y[0] - hy, y[1] + hy), *maps.column_centres(domain))
    return maps.gaussian_filter(heights, terrain.filter_radius_m / domain.voxel_size)
