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
    heights = maps.sample_over_domain(heights, domain)
    return maps.gaussian_filter(heights, terrain.filter_radius_m / domain.voxel_size)
