"""Terrain elevation e(x, y) under the domain, low-pass filtered as the clouds follow it."""
import numpy as np

from . import maps


def filtered_elevation(terrain, domain):
    """Filtered terrain elevation (m) at voxel columns, shape (nx, ny); zeros when there is no terrain.

    The filter is a Gaussian whose standard deviation is ``filter_radius_m``,
    so clouds follow the terrain's general contour, not its detail."""
    nx, ny, _ = domain.shape()
    if terrain.source == "none":
        return np.zeros((nx, ny))
    if terrain.source == "array":
        heights = np.asarray(terrain.array, np.float64)
        label = "terrain height map"
    else:
        lo, hi = terrain.height_range
        heights = lo + (hi - lo) * maps.read_image(terrain.image)
        label = f"terrain image {terrain.image}"
    if heights.ndim != 2 or heights.size == 0 or not np.isfinite(heights).all():
        raise ValueError(f"{label} must be a finite, non-empty 2-D map")
    heights = maps.sample_over_domain(heights, domain)
    return maps.gaussian_filter(heights, terrain.filter_radius_m / domain.voxel_size)
