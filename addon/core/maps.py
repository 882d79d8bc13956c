"""2-D maps over the domain's x-y extent: reading images and sampling them at voxel columns.

Images are laid over the domain as a map is viewed: the first row is the
domain's +y edge, the first column its -x edge.  Sampling is bilinear between
pixel centres, clamped at the edges.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import bundled
from .interpolate import clamped_cells

if TYPE_CHECKING:
    from .sky import Domain



# The largest map read (float64: 512 MiB); checked from the file's header before any pixel is decoded.
MAX_MAP_PIXELS = 2 ** 26


def _read_npy(path: Path, channel: int) -> np.ndarray:
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable .npy array ({exc})") from exc
    if not isinstance(data, np.ndarray):
        data.close()
        raise ValueError(f"{path}: an .npz archive, not a .npy array: save the map with numpy.save")
    if not (np.issubdtype(data.dtype, np.floating) or np.issubdtype(data.dtype, np.integer)
            or data.dtype == np.bool_):
        raise ValueError(f"{path}: a map must hold real numbers, this .npy holds {data.dtype}")
    if data.ndim == 3:
        if not 0 <= channel < data.shape[2]:
            raise ValueError(f"{path}: has {data.shape[2]} channel(s), channel {channel} asked for")
        data = data[..., channel]
    elif channel != 0:
        raise ValueError(f"{path}: a 2-D map has one channel, channel {channel} asked for")
    if data.ndim != 2:
        raise ValueError(f"{path}: a .npy map must be 2-D, got shape {data.shape}")
    return data.astype(np.float64)


def _one_line(text: str) -> str:
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def read_image(path: str, channel: int = 0) -> np.ndarray:
    """One channel of an image file (PNG, EXR, TIFF, ... or a 2-D ``.npy``) as float64, rows top to bottom."""
    path = Path(path)
    if path.suffix.lower() == ".npy":
        return _read_npy(path, channel)
    oiio = bundled.openimageio()
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ValueError(f"{path}: cannot read image: {_one_line(oiio.geterror())}")
    try:
        spec = inp.spec()
        if not 0 <= channel < spec.nchannels:
            raise ValueError(f"{path}: has {spec.nchannels} channel(s), channel {channel} asked for")
        if spec.width * spec.height > MAX_MAP_PIXELS:
            raise ValueError(f"{path}: its header says {spec.width} x {spec.height} pixels, more than the "
                             f"{MAX_MAP_PIXELS} a map may have; scale the map down")
        pixels = inp.read_image(0, 0, channel, channel + 1, "float")
        if pixels is None:
            raise ValueError(f"{path}: cannot read its pixels: {_one_line(oiio.geterror()) or 'truncated or corrupt'}")
    finally:
        inp.close()
    return np.asarray(pixels, np.float64).reshape(spec.height, spec.width)


def column_centres(domain: Domain) -> tuple[np.ndarray, np.ndarray]:
    """x and y of the voxel column centres (1-D arrays)."""
    nx, ny, _ = domain.shape()
    h = domain.voxel_size
    return domain.x[0] + (np.arange(nx) + 0.5) * h, domain.y[0] + (np.arange(ny) + 0.5) * h


def sample_over_domain(image: np.ndarray, domain: Domain) -> np.ndarray:
    """Bilinear samples of a 2-D array laid over the domain, at voxel column centres: shape (nx, ny)."""
    xs, ys = column_centres(domain)
    return sample_map(image, domain.x, domain.y, xs, ys)


def sample_map(image: np.ndarray, extent_x: tuple[float, float], extent_y: tuple[float, float], xs: np.ndarray,
               ys: np.ndarray, outside: str = "zero") -> np.ndarray:
    """Bilinear samples of a 2-D array laid over ``extent_x`` x ``extent_y`` (metres) at the grid xs x ys.

    Inside the extent, samples within half a pixel of the edge take the edge pixels; beyond it they are 0
    (``outside="zero"``) or the map repeats (``"wrap"``).  Returns shape (len(xs), len(ys))."""
    image = np.asarray(image, np.float64)
    rows, cols = image.shape
    xs, ys = np.asarray(xs, np.float64), np.asarray(ys, np.float64)
    u = (xs - extent_x[0]) / (extent_x[1] - extent_x[0]) * cols - 0.5
    v = (extent_y[1] - ys) / (extent_y[1] - extent_y[0]) * rows - 0.5
    if outside == "wrap":
        c0, fu = _wrapped(u, cols)
        r0, fv = _wrapped(v, rows)
        c1, r1 = (c0 + 1) % cols, (r0 + 1) % rows
    else:
        c0, c1, fu = clamped_cells(u, cols)
        r0, r1, fv = clamped_cells(v, rows)
    fu, fv = fu[:, None], fv[None, :]
    top = image[r0[None, :], c0[:, None]] * (1 - fu) + image[r0[None, :], c1[:, None]] * fu
    bottom = image[r1[None, :], c0[:, None]] * (1 - fu) + image[r1[None, :], c1[:, None]] * fu
    out = top * (1 - fv) + bottom * fv
    if outside == "zero":
        inside_x = (xs >= extent_x[0]) & (xs <= extent_x[1])
        inside_y = (ys >= extent_y[0]) & (ys <= extent_y[1])
        out *= inside_x[:, None] & inside_y[None, :]
    return out


def _wrapped(u: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    i = np.floor(u)
    return i.astype(np.int64) % n, u - i


def gaussian_filter(field: np.ndarray, sigma_cells: float) -> np.ndarray:
    """Separable Gaussian low-pass of a 2-D array, edges extended; sigma in cells (0: unchanged)."""
    if sigma_cells <= 0:
        return np.array(field, np.float64)
    radius = int(np.ceil(3 * sigma_cells))
    taps = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma_cells) ** 2)
    taps /= taps.sum()
    out = np.asarray(field, np.float64)
    for axis in (0, 1):
        pad = [(0, 0), (0, 0)]
        pad[axis] = (radius, radius)
        padded = np.pad(out, pad, mode="edge")
        out = np.apply_along_axis(lambda line: np.convolve(line, taps, mode="valid"), axis, padded)
    return out
