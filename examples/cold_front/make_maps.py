"""Write the cold front's coverage maps and terrain (the committed PNGs were made by this script).

    .venv/bin/python examples/cold_front/make_maps.py

The maps stand in for maps an artist paints: each genre's coverage as a band at a distance ahead of (+) or
behind (-) the front line, broken up by low-pass noise.  They cover x from -600 to 60 km and y from -60 to
60 km at 1 km per pixel, in the frame that the wind carries east at 6.25 m/s (540 km a day, as the paper's
front); at hour 0 the front line is at x = -270 km, at hour 12 it crosses the middle of the landscape.
The cumulus and the cumulonimbus are keyed at hours 0, 12 and 24: they grow in the afternoon and decay.
"""
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))

from addon.core import bundled, maps  # noqa: E402

EXTENT_X = (-600.0, 60.0)       # km
EXTENT_Y = (-60.0, 60.0)
FRONT_X = -270.0                # km, the front line at hour 0 (y = 0)


def grid():
    x = np.arange(EXTENT_X[0], EXTENT_X[1]) + 0.5
    y = np.arange(EXTENT_Y[1], EXTENT_Y[0], -1.0) - 0.5          # rows top (+y) to bottom
    return np.meshgrid(x, y)


def distance_ahead(x, y):
    line = FRONT_X + 0.15 * y + 8.0 * np.sin(y / 22.0)
    return x - line


def ramp(d, lo, hi, soft):
    """1 between lo and hi (km ahead of the front), easing to 0 over ``soft`` km on each side."""
    def s(t):
        t = np.clip(t, 0.0, 1.0)
        return t * t * (3 - 2 * t)
    return s((d - lo) / soft + 0.5) * s((hi - d) / soft + 0.5)


def patches(shape, scale_px, amount, seed):
    """Smooth blotches covering about ``amount`` of the map, as a soft brush leaves them."""
    rng = np.random.default_rng(seed)
    field = maps.gaussian_filter(rng.standard_normal(shape), scale_px)
    t = np.quantile(field, 1.0 - amount)
    width = field.std() * 0.35
    return np.clip((field - t) / width + 0.5, 0.0, 1.0)


def storm_cells(x, y, strength, ys=(-38.0, -8.0, 24.0)):
    d = distance_ahead(x, y)
    out = np.zeros_like(x)
    for yc, s in zip(ys, strength):
        out = np.maximum(out, s * np.exp(-0.5 * (d ** 2 + (y - yc) ** 2) / 6.0 ** 2))
    return out


def coverage_maps():
    x, y = grid()
    d = distance_ahead(x, y)
    shape = x.shape
    out = {
        "cirrus": ramp(d, 150.0, 300.0, 40.0) * patches(shape, 6.0, 0.55, 1),
        "cirrostratus": 0.9 * ramp(d, 80.0, 200.0, 30.0),
        "altostratus": ramp(d, 15.0, 115.0, 25.0) * (0.6 + 0.4 * patches(shape, 8.0, 0.7, 2)),
        "altocumulus": ramp(d, -50.0, 55.0, 20.0) * patches(shape, 4.0, 0.5, 3),
        "stratocumulus": ramp(d, -170.0, -45.0, 30.0) * patches(shape, 5.0, 0.6, 4),
    }
    cumulus = ramp(d, -230.0, -15.0, 25.0)
    for hour, amount in ((0, 0.25), (12, 0.6), (24, 0.2)):
        out[f"cumulus_{hour:02d}"] = cumulus * patches(shape, 2.5, amount, 5)
    for hour, strength in ((0, (0.55, 0.0, 0.6)), (12, (1.0, 0.9, 1.0)), (24, (0.0, 0.55, 0.0))):
        out[f"cumulonimbus_{hour:02d}"] = storm_cells(x, y, strength)
    return {k: np.clip(v, 0.0, 1.0) for k, v in out.items()}


def terrain():
    """Heights (0 to 1 of the sky file's range) over the 100 km landscape: a ridge and rolling hills."""
    n = 256
    u, v = np.meshgrid(np.linspace(-50, 50, n), np.linspace(50, -50, n))
    ridge = np.exp(-((u + 0.3 * v - 18.0) / 9.0) ** 2) * (0.7 + 0.3 * np.sin(v / 7.0))
    hills = maps.gaussian_filter(np.random.default_rng(9).standard_normal((n, n)), 6.0)
    return np.clip(0.75 * ridge + 0.25 + 1.5 * hills, 0.0, 1.0)


def write_png(path, array):
    oiio = bundled.openimageio()
    spec = oiio.ImageSpec(array.shape[1], array.shape[0], 1, "uint16")
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    out.write_image(np.ascontiguousarray(np.round(array * 65535.0).astype(np.uint16))[..., None])
    out.close()


def main():
    (HERE / "maps").mkdir(exist_ok=True)
    for name, array in coverage_maps().items():
        write_png(HERE / "maps" / f"{name}.png", array)
    write_png(HERE / "maps" / "terrain.png", terrain())
    print(f"wrote maps to {HERE / 'maps'}")


if __name__ == "__main__":
    main()
