"""Adaptive refinement of the camera pass: trace one pixel in four, and the others only where their neighbours differ.

The engine's image has no noise, and away from edges it varies slowly: a cloud voxel or a light-solve cell spans many
pixels at the distances a sky is seen from (100 m voxels fill 26 pixels of a 1360-pixel, 60-degree image 5 km
away), and the clear air changes over degrees.  So the pixels of the lattice (even rows and columns, and the last
row and column, so that every other pixel lies between lattice pixels) are traced, and each other pixel is the mean
of the two or four lattice pixels around it where those agree within ``refine_tolerance`` of the quality preset:
their radiance spread at most that fraction of their mean (in each channel, against a floor of 2 % of the
brightest channel), their cloud transmittance within that much, their depth within that fraction (or all
infinite).  Elsewhere (a cloud's silhouette, the horizon, the sun's disc, a shadow's edge) it is traced.  A feature
narrower than a pixel lying wholly between agreeing lattice pixels is missed; benchmarks/render.py measures what the
refinement costs against tracing every pixel.

The lattice is the image's, not a band's, and a pixel's choice reads only lattice pixels: the image does not depend
on how the render is cut into bands (the Blender engine's and the command line's differ).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .integrator import CLOUD_TRANSMITTANCE, DEPTH

CHANNEL_FLOOR = 0.02        # a dim channel's spread is judged against this share of the brightest channel


def lattice(n: int) -> np.ndarray:
    """Of n rows (or columns), those of the lattice: the even ones and the last."""
    index = np.arange(n)
    return (index % 2 == 0) | (index == n - 1)


def render_band(image: np.ndarray, traced: np.ndarray, row0: int, row1: int, tolerance: float,
                trace: Callable[[np.ndarray], None]) -> int:
    """Fill rows row0..row1-1 of ``image`` (H, W, channels as integrator.render_pixels writes them): trace their
    lattice pixels and the next lattice row's (``traced`` marks what is done), then each other pixel, by the mean
    of its lattice neighbours where they agree, else by tracing it.  ``trace(pixels)`` traces an (N, 2) array of
    (row, column).  Returns how many pixels it traced."""
    height, width = traced.shape
    rows, cols = lattice(height), lattice(width)
    band = np.arange(row0, min(row1 + 1, height))
    jj, ii = np.meshgrid(band[rows[band]], np.flatnonzero(cols), indexing="ij")
    todo = ~traced[jj, ii]
    count = _trace(trace, traced, jj[todo], ii[todo])
    j, i = np.nonzero(~traced[row0:row1])
    j = j + row0
    dj, di = np.where(rows[j], 0, 1), np.where(cols[i], 0, 1)
    around = np.stack([image[j - dj, i - di], image[j - dj, i + di], image[j + dj, i - di], image[j + dj, i + di]])
    same = agree(around, tolerance)
    with np.errstate(invalid="ignore"):
        image[j[same], i[same]] = around[:, same].mean(axis=0)
    return count + _trace(trace, traced, j[~same], i[~same])


def agree(around: np.ndarray, tolerance: float) -> np.ndarray:
    """Per pixel, whether its lattice neighbours (4, N, channels) agree within ``tolerance`` (the module's rule)."""
    rgb = around[..., :3]
    mean = rgb.mean(axis=0)
    floor = CHANNEL_FLOOR * mean.max(axis=-1, keepdims=True)
    spread = rgb.max(axis=0) - rgb.min(axis=0)
    same = (spread <= tolerance * np.maximum(mean, floor)).all(axis=-1)
    cloud = around[..., CLOUD_TRANSMITTANCE]
    same &= cloud.max(axis=0) - cloud.min(axis=0) <= tolerance
    depth = around[..., DEPTH]
    near, far = depth.min(axis=0), depth.max(axis=0)
    with np.errstate(invalid="ignore"):
        same &= np.isinf(near) | (far - near <= tolerance * near)
    return same


def _trace(trace: Callable[[np.ndarray], None], traced: np.ndarray, j: np.ndarray, i: np.ndarray) -> int:
    if j.size:
        trace(np.ascontiguousarray(np.stack([j, i], axis=1), np.int64))
        traced[j, i] = True
    return int(j.size)
