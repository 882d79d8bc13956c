"""Writing sky files: the inverse of ``sky.load`` (a table that ``sky.from_dict`` reads, as TOML)."""
from __future__ import annotations

import datetime
from pathlib import Path
from typing import Any

import numpy as np

from . import atomic, bundled, maps
from . import sky as sky_mod


def write(path: Path | str, data: dict[str, Any]) -> Path:
    """Write ``data`` as the sky file ``path`` (atomically).  Paths in it are relative to the file's folder.
    The table is read back as a sky first, so a file that would not load is never written."""
    import tomli_w
    path = Path(path)
    data = _plain(data)
    sky_mod.from_dict(data, base_dir=path.resolve().parent)
    text = "# Written by Multigenre Clouds (Save Sky File); load it with Load Sky File or the command line.\n" + \
        tomli_w.dumps(data)

    def check(tmp: Path) -> None:
        sky_mod.load(tmp)

    return atomic.replace(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), check)


def _plain(value: Any) -> Any:
    """TOML's types: tuples become arrays, numpy scalars Python numbers; dates stay dates."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (bool, int, float, str, datetime.date)):
        return value
    raise TypeError(f"a sky file cannot hold {type(value).__name__}: {value!r}")


def write_map(path: Path | str, values: np.ndarray, value_range: tuple[float, float] = (0.0, 1.0)) -> Path:
    """A 2-D map (rows top to bottom) as a 16-bit grey PNG, ``value_range`` mapped to 0 and 65535 (a coverage
    in [0, 1], or heights with the terrain's height_range).  ``maps.read_image`` reads it back to 1/65535."""
    oiio = bundled.openimageio()
    lo, hi = value_range
    scaled = np.clip((np.asarray(values, np.float64) - lo) / (hi - lo if hi > lo else 1.0), 0.0, 1.0)
    pixels = np.ascontiguousarray((scaled * 65535.0 + 0.5).astype(np.uint16)[..., None])
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 1, "uint16")

    def write_to(tmp: Path) -> None:
        out = oiio.ImageOutput.create("png")
        if out is None or not out.open(str(tmp), spec) or not out.write_image(pixels) or not out.close():
            raise atomic.OutputError(f"cannot write {path}: {oiio.geterror() or 'the PNG writer failed'}")

    def check(tmp: Path) -> None:
        if maps.read_image(str(tmp)).shape != pixels.shape[:2]:
            raise atomic.OutputError(f"cannot write {path}: the written map does not read back")

    return atomic.replace(path, write_to, check)
