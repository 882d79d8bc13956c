"""Writing renders: linear EXR (radiance, cloud transmittance, depth) or PNG through a view transform."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import atomic, bundled

if TYPE_CHECKING:
    from .renderer import RenderOutput


def view_transform(rgb: np.ndarray, exposure_ev: float = 0.0, irradiance: float = 1.0) -> np.ndarray:
    """Linear radiance to display sRGB in [0, 1]: a fixed exposure (so frames of an animation match), the ACES
    filmic curve fit of Narkowicz 2015, then the sRGB transfer function."""
    x = np.asarray(rgb, np.float64) * (8.0 / max(irradiance, 1e-12)) * 2.0 ** exposure_ev
    x = np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def write(output: RenderOutput, path: Path | str, exposure_ev: float = 0.0, irradiance: float = 1.0,
          attributes: dict | None = None) -> Path:
    """Write a RenderOutput: ``.exr`` keeps linear radiance plus the passes; ``.png`` applies the view transform.
    ``attributes`` (name: text) go into the file's metadata."""
    oiio = bundled.openimageio()
    path = Path(path)
    rgb = output.rgb[::-1]                               # image files store the top row first
    suffix = path.suffix.lower()
    if suffix == ".exr":
        depth = np.where(np.isfinite(output.depth), output.depth, 1.0e10)[::-1]
        with np.errstate(over="ignore"):                # overflow is refused below, with a reason
            pixels = np.concatenate([rgb, np.ones(rgb.shape[:2] + (1,)), output.transmittance[::-1, :, None],
                                     depth[..., None]], axis=2).astype(np.float32)
        spec = oiio.ImageSpec(rgb.shape[1], rgb.shape[0], 6, "float")
        spec.channelnames = ("R", "G", "B", "A", "cloud_transmittance", "depth")
    elif suffix == ".png":
        pixels = (view_transform(rgb, exposure_ev, irradiance) * 255.0 + 0.5).astype(np.uint8)
        spec = oiio.ImageSpec(rgb.shape[1], rgb.shape[0], 3, "uint8")
    else:
        raise ValueError(f"output must end in .exr or .png, got {path.name}")
    for name, text in (attributes or {}).items():
        spec.attribute(name, str(text))
    if not np.isfinite(pixels).all():
        raise ValueError(f"cannot write {path}: the image holds values that are not finite in {pixels.dtype} "
                         f"(is the sun's irradiance or the exposure far too large?)")

    def write_to(tmp: Path) -> None:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise atomic.OutputError(f"cannot write {path}: {oiio.geterror() or 'the image writer refused it'}")
        written = out.write_image(np.ascontiguousarray(pixels))
        closed = out.close()
        if not (written and closed):
            raise atomic.OutputError(f"cannot write {path}: {oiio.geterror() or 'the image writer failed'} "
                                     f"(is the disk full?)")

    def check(tmp: Path) -> None:
        inp = oiio.ImageInput.open(str(tmp))
        back = None
        if inp is not None:
            back = inp.read_image("float")
            inp.close()
        if back is None or back.shape[:2] != pixels.shape[:2]:
            raise atomic.OutputError(f"cannot write {path}: the written image does not read back (is the disk "
                                     f"full?)")
    return atomic.replace(path, write_to, check)
