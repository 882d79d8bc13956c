"""Adaptive refinement of the camera pass: trace a coarse lattice of pixels, and the others only where it differs.

The engine's image has no noise, and away from edges it varies slowly: a cloud voxel or a light-solve cell spans many
pixels at the distances a sky is seen from (100 m voxels fill 26 pixels of a 1360-pixel, 60-degree image 5 km
away), and the clear air changes over degrees.  Lattice k holds the rows and columns that are multiples of 2^k, and
the last row and column (so every pixel lies between lattice pixels); the coarsest, LEVELS, is traced.  Then, from
coarse to fine, each pixel of lattice k - 1 not on lattice k is the bilinear mean of the two or four pixels of
lattice k around it where those agree within ``refine_tolerance`` of the quality preset: their radiance spread at
most that fraction of their mean (in each channel, against a floor of 2 % of the brightest channel), their cloud
transmittance within that much, their depth within that fraction (or all infinite).  Elsewhere (a cloud's
silhouette, the horizon, the sun's disc, a shadow's edge) it is traced.  A feature lying wholly between agreeing
lattice pixels is missed.  The README (Rendering) has what it costs and saves against tracing every pixel, which
the ``reference`` preset does.

The lattices are the image's, not a band's, and a pixel's choice reads only coarser lattices: the image does not
depend on how the render is cut into bands (the Blender engine's and the command line's differ).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .integrator import CLOUD_TRANSMITTANCE, DEPTH

LEVELS = 2                  # the coarsest lattice traced: every 2^LEVELS-th row and column
CHANNEL_FLOOR = 0.02        # a dim channel's spread is judged against this share of the brightest channel


def lattice(n: int, level: int = 1) -> np.ndarray:
    """Of n rows (or columns), those of lattice ``level``: the multiples of 2^level and the last."""
    index = np.arange(n)
    return (index % (1 << level) == 0) | (index == n - 1)


def brackets(n: int, level: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row (or column), the nearest rows of lattice ``level`` at or below it and at or above it, and its
    weight towards the upper one."""
    on = lattice(n, level)
    index = np.arange(n)
    below = np.maximum.accumulate(np.where(on, index, 0))
    above = np.minimum.accumulate(np.where(on, index, n - 1)[::-1])[::-1]
    span = above - below
    return below, above, np.divide(index - below, span, out=np.zeros(n), where=span > 0)


class Refinement:
    """The state of one refined render of ``shape`` (height, width): which pixels are done.  With ``levels`` 0
    every pixel is traced."""

    def __init__(self, shape: tuple[int, int], tolerance: float, levels: int = LEVELS) -> None:
        self.done = np.zeros(shape, bool)
        self.tolerance = tolerance
        self.levels = levels
        self.rows = [brackets(shape[0], k) for k in range(levels + 1)]
        self.cols = [brackets(shape[1], k) for k in range(levels + 1)]
        self.on = [(lattice(shape[0], k), lattice(shape[1], k)) for k in range(levels + 1)]

    def band(self, image: np.ndarray, row0: int, row1: int, trace: Callable[[np.ndarray], None]) -> int:
        """Fill rows row0..row1-1 of ``image`` (H, W, channels as integrator.render_pixels writes them), and what
        of the coarser lattices their pixels lie between.  ``trace(pixels)`` traces an (N, 2) array of (row,
        column).  Returns how many pixels it traced."""
        last = [row1 - 1]                   # the last row each lattice needs done, finest first
        for k in range(1, self.levels + 1):
            last.append(int(self.rows[k][1][last[-1]]))
        count = 0
        for k in range(self.levels, -1, -1):
            j, i = np.nonzero(~self.done[row0:last[k] + 1])
            j = j + row0
            keep = self.on[k][0][j] & self.on[k][1][i]
            j, i = j[keep], i[keep]
            if k < self.levels:
                same = self._interpolate(image, j, i, k + 1)
                self.done[j[same], i[same]] = True
                j, i = j[~same], i[~same]
            if j.size:
                trace(np.ascontiguousarray(np.stack([j, i], axis=1), np.int64))
                self.done[j, i] = True
                count += int(j.size)
        return count

    def _interpolate(self, image: np.ndarray, j: np.ndarray, i: np.ndarray, level: int) -> np.ndarray:
        """Set the pixels (j, i) whose lattice-``level`` neighbours agree to their bilinear mean; which did."""
        below, above, t = (a[j] for a in self.rows[level])
        left, right, s = (a[i] for a in self.cols[level])
        around = np.stack([image[below, left], image[below, right], image[above, left], image[above, right]])
        same = agree(around, self.tolerance)
        t, s = t[same, None], s[same, None]
        a = around[:, same]
        with np.errstate(invalid="ignore"):
            mean = (1 - t) * ((1 - s) * a[0] + s * a[1]) + t * ((1 - s) * a[2] + s * a[3])
        mean[np.isinf(a[0, :, DEPTH]), DEPTH] = np.inf      # agreeing depths are all finite or all infinite
        image[j[same], i[same]] = mean
        return same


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
