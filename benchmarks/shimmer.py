"""Shimmering of a coarse level between frames (not a test): does leaving out the octaves finer than half a voxel
(levels.DETAIL, ``Domain.detail_m``) calm the frame-to-frame flicker of clouds carried by the wind?

    .venv/bin/python benchmarks/shimmer.py [--voxels 200 800]

Per genre and voxel size, 8 frames a minute apart of an 80 km sky moved 120 m a frame by the wind, rendered from
above at 96x64 (`default`, `paper`, so no light-solve noise): the RMS of the frames' second difference in time
(rigid motion under a pixel changes smoothly and leaves little there; aliasing flickers) and of the first
difference, both relative to the mean radiance, with the octaves left out and with all of them.  Prints a table
and writes benchmarks/results/shimmer.json.
"""
import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from addon.core import bake, levels  # noqa: E402
from addon.core import sky as sky_mod  # noqa: E402
from addon.core.render import renderer as R  # noqa: E402
from addon.core.render import volumes as V  # noqa: E402

GENRES = ("stratocumulus", "altocumulus", "cumulus_humilis")
CAMERA = R.Camera.look_at((0.0, -30000.0, 6000.0), (0.0, 10000.0, 2000.0), focal_mm=35.0)


def sky(genre: str, voxel: float) -> sky_mod.Sky:
    return sky_mod.from_dict({
        "seed": 5, "genres": {genre: {"coverage": 1.0}},
        "domain": {"x": [-40000.0, 40000.0], "y": [-40000.0, 40000.0], "z": [0.0, 6000.0], "voxel_size": voxel},
        "animation": {"frame_start": 1, "frame_end": 40, "start_hour": 12.0, "hours_per_frame": 1.0 / 60.0},
        "wind": {"velocity": [2.0, 0.5], "upper_velocity": [2.0, 0.5]},
        "sun": {"elevation_deg": 40.0, "azimuth_deg": 200.0}})


def flicker(s: sky_mod.Sky, detail_m: float, frames: int = 8) -> dict:
    images = []
    for frame in range(1, frames + 1):
        f = s.at_frame(frame)
        f = dataclasses.replace(f, domain=dataclasses.replace(f.domain, detail_m=detail_m))
        scene = R.RenderScene(CAMERA, f.current_sun, [V.from_bake(bake.bake(f))])
        out = R.render(scene, R.RenderSettings(quality="default", scattering="paper"), 96, 64)
        images.append(out.rgb.mean(axis=2))
    a = np.array(images)
    second = a[2:] - 2.0 * a[1:-1] + a[:-2]
    return {"flicker": float(np.sqrt((second ** 2).mean()) / a.mean()),
            "change": float(np.sqrt((np.diff(a, axis=0) ** 2).mean()) / a.mean())}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--voxels", type=float, nargs="+", default=[200.0, 800.0])
    args = parser.parse_args()
    rows = []
    print("| genre | voxel | flicker, octaves left out | flicker, all octaves | change, left out | change, all |")
    print("|---|---|---|---|---|---|")
    for genre in GENRES:
        for voxel in args.voxels:
            s = sky(genre, voxel)
            cut, whole = flicker(s, levels.DETAIL * voxel), flicker(s, 0.0)
            rows.append({"genre": genre, "voxel_m": voxel, "octaves_left_out": cut, "all_octaves": whole})
            print(f"| {genre} | {voxel:.0f} m | {cut['flicker']:.4f} | {whole['flicker']:.4f} | {cut['change']:.4f} "
                  f"| {whole['change']:.4f} |", flush=True)
    out = ROOT / "benchmarks" / "results" / "shimmer.json"
    out.write_text(json.dumps({"rows": rows}, indent=1))


if __name__ == "__main__":
    main()
