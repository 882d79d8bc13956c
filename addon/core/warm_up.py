"""The kernels' first compile: a notice when it is about to happen, and a warm-up that does it ahead of time.

numba compiles the kernels the first time a bake or a render needs them after an install or an update (then
loads them from the cache).  Measured on the project's 2-core machine with an empty cache: the quickstart bake
17.4 s instead of 4.6 s, its 320x180 render 85 s instead of 12.5 s; ``run`` takes about 90 s."""
from __future__ import annotations

from collections.abc import Callable

from . import kernels_compiled

NOTICE = ("compiling the kernels for this version of Multigenre Clouds, once (about 15 s before the first bake and "
          "70 s before the first render on a 2-core machine; `compile` does it ahead of time)")
TINY_SKY = {"domain": {"x": [-400.0, 400.0], "y": [-400.0, 400.0], "z": [0.0, 1200.0], "voxel_size": 100.0},
            "genres": {"stratus": {"coverage": {"source": "procedural"}}, "cumulus": {"coverage": 0.6},
                       "cumulonimbus": {"coverage": 1.0}},
            "camera": {"position": [0.0, -3000.0, 600.0], "target": [0.0, 0.0, 600.0]}}


def notice() -> str | None:
    """The first-compile notice, or None when this version's kernels are already cached."""
    return None if kernels_compiled() else NOTICE


def run(progress: Callable[[str], None] | None = None) -> None:
    """Compile (or load) every kernel a bake and a render use, on a tiny sky: both scattering models, both modes."""
    from . import bake
    from . import sky as sky_mod
    from .render import from_sky
    from .render import renderer as R
    sky = sky_mod.from_dict(TINY_SKY)
    if progress:
        progress("bake")
    scene = from_sky.scene(sky, baked=bake.bake(sky))
    for mode in ("full", "simplified"):
        for scattering in ("multiple", "paper"):
            if progress:
                progress(f"render ({mode}, {scattering} scattering)")
            R.render(scene, from_sky.settings(sky, mode=mode, quality="draft", scattering=scattering), 8, 6)
