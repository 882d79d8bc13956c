"""Coverage C_t(x, y) of each genre, sampled at the voxel columns of the domain.

Keyed coverage is interpolated between the maps of the two keys around the
frame (linear, smoothstep, or held constant), before the first key it is the
first map, after the last the last.  The wind carries the map: at a shift s
(wind x elapsed time) the coverage at x is the map's value at x - s.
"""
from __future__ import annotations

import functools
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import maps, noise

if TYPE_CHECKING:
    from .sky import Coverage, CoverageKey, Domain



class CoverageError(ValueError):
    pass


def _procedural(cov: Coverage, domain: Domain, seed: int, stream: int, shift: tuple[float, float]) -> np.ndarray:
    """Perlin fBm over x-y, thresholded so that about ``amount`` of the plane is covered."""
    xs, ys = maps.column_centres(domain)
    return _procedural_columns(float(cov.scale_m), float(cov.amount), float(cov.softness), seed, stream,
                               (float(shift[0]), float(shift[1])), xs.tobytes(), ys.tobytes())


# A coarse level's bakes at heights shifted by fractions of its voxel share their columns (levels._filtered):
# without the cache their coverage took a quarter of a 400 km sky's bake.  bake.bake releases it after each bake.
@functools.lru_cache(maxsize=8)
def _procedural_columns(scale_m: float, amount: float, softness: float, seed: int, stream: int,
                        shift: tuple[float, float], xs: bytes, ys: bytes) -> np.ndarray:
    gx, gy = np.meshgrid((np.frombuffer(xs) - shift[0]) / scale_m, (np.frombuffer(ys) - shift[1]) / scale_m,
                         indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 0.37)], axis=1)
    field = noise.fbm_perlin_points(pts, octaves=4, seed=seed, stream=stream).reshape(gx.shape)
    # The threshold comes from a fixed sample of the noise, so it does not depend on the domain.
    ref = np.random.default_rng(12345).uniform(-500.0, 500.0, (4096, 3))
    ref[:, 2] = 0.37
    ref_field = noise.fbm_perlin_points(ref, octaves=4, seed=seed, stream=stream)
    if amount <= 0.0:
        field = np.zeros_like(field)
    elif amount >= 1.0:
        field = np.ones_like(field)
    else:
        threshold = np.quantile(ref_field, 1.0 - amount)
        t = np.clip((field - threshold) / max(softness * 0.25, 1e-6) + 0.5, 0.0, 1.0)
        field = t * t * (3 - 2 * t)
    field.setflags(write=False)
    return field


def release() -> None:
    """Forget the procedural coverage kept for the bakes of one sky (its levels' shifted bakes)."""
    _procedural_columns.cache_clear()


@functools.lru_cache(maxsize=64)
def _read(path: str, channel: int, mtime_ns: int) -> np.ndarray:
    image = maps.read_image(path, channel)
    image.setflags(write=False)
    return image


def read_map(path: Path, channel: int = 0) -> np.ndarray:
    """A coverage image file as a 2-D array (cached while the file is unchanged)."""
    return _read(str(path), channel, os.stat(path).st_mtime_ns)


def _key_map(key: CoverageKey, channel: int) -> np.ndarray:
    return read_map(key.image, channel) if key.array is None else np.asarray(key.array, np.float64)


def key_weights(keys: list[CoverageKey], frame: float, interpolation: str = "linear") -> tuple[int, int, float]:
    """The keys around ``frame`` and the weight of the second: (i, j, w) with map = (1 - w) K_i + w K_j."""
    frames = [k.frame for k in keys]
    if frame <= frames[0]:
        return 0, 0, 0.0
    if frame >= frames[-1]:
        return len(keys) - 1, len(keys) - 1, 0.0
    j = int(np.searchsorted(frames, frame, side="right"))
    i = j - 1
    t = (frame - frames[i]) / (frames[j] - frames[i])
    if interpolation == "constant":
        t = 0.0
    elif interpolation == "smooth":
        t = t * t * (3.0 - 2.0 * t)
    return i, j, t


def keyed_map(cov: Coverage, frame: float) -> np.ndarray:
    """The coverage map of keyed coverage at a frame (before the wind moves it)."""
    if not cov.keys:
        raise CoverageError("keyed coverage has no keys")
    shapes = {}
    for n, key in enumerate(cov.keys):
        shape = _key_map(key, cov.channel).shape
        shapes.setdefault(shape, n)
        if len(shapes) > 1:
            first = next(iter(shapes))
            raise CoverageError(f"coverage key {n} ({_label(key)}) is {shape[1]}x{shape[0]} pixels but key 0 "
                                f"({_label(cov.keys[0])}) is {first[1]}x{first[0]}: all keys of a genre must "
                                f"have the same size")
    i, j, w = key_weights(cov.keys, frame, cov.interpolation)
    a = _key_map(cov.keys[i], cov.channel)
    return a if w == 0.0 else (1.0 - w) * a + w * _key_map(cov.keys[j], cov.channel)


def _label(key: CoverageKey) -> str:
    return str(key.image) if key.array is None else f"array at frame {key.frame:g}"


def _map_of(cov: Coverage, frame: float) -> tuple[np.ndarray, str]:
    if cov.source == "image":
        return read_map(cov.image, cov.channel), str(cov.image)
    if cov.source == "array":
        return np.asarray(cov.array, float), "array"
    return keyed_map(cov, frame), f"keys at frame {frame:g}"


def sample(cov: Coverage, domain: Domain, seed: int = 0, stream: int = 0, warnings: list[str] | None = None,
           frame: float = 0.0, shift: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Coverage of one genre at voxel columns, shape (nx, ny), float32 in [0, 1].

    ``frame`` picks between keys; ``shift`` (m) is how far the wind has carried the map.  Values outside
    [0, 1] are clamped and reported in ``warnings`` (a list); NaN is an error."""
    nx, ny, _ = domain.shape()
    if cov.source == "constant":
        field = np.full((nx, ny), cov.value)
    elif cov.source in ("image", "array", "keys"):
        img, label = _map_of(cov, frame)
        if img.ndim != 2 or img.size == 0:
            raise CoverageError(f"coverage {label}: must be a non-empty 2-D map, got shape {img.shape}")
        if np.isnan(img).any():
            raise CoverageError(f"coverage {label} contains NaN")
        lo, hi = img.min(), img.max()
        if (lo < 0 or hi > 1) and warnings is not None:
            warnings.append(f"coverage {label}: values from {lo:g} to {hi:g} clamped to [0, 1]")
        xs, ys = maps.column_centres(domain)
        field = maps.sample_map(np.clip(img, 0.0, 1.0), cov.extent_x or domain.x, cov.extent_y or domain.y,
                                xs - shift[0], ys - shift[1], cov.outside)
        if hi > 0 and field.max() <= 0 and warnings is not None:
            # A painted map the wind has carried away leaves an empty sky without a word otherwise.
            why = (f"the wind has carried it {math.hypot(*shift) / 1000:.1f} km by frame {frame:g}, out of the "
                   f"domain (lower the wind or the hours per frame, or lay the map over a larger extent)"
                   if any(shift) else "its extent does not overlap the domain")
            warnings.append(f"coverage {label}: no cloud of this genre is left in the domain: {why}")
    elif cov.source == "procedural":
        field = _procedural(cov, domain, seed, stream, shift)
    else:
        raise CoverageError(f"unknown coverage source {cov.source!r}")
    return np.clip(field, 0.0, 1.0).astype(np.float32)
