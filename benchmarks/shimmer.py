"""Shimmering of a coarse level between frames (not a test): what calms the frame-to-frame flicker of clouds
carried by the wind, leaving out the octaves finer than half a voxel (levels.DETAIL, ``Domain.detail_m``) or
averaging each voxel over its heights and over points across it (levels.samples)?

    .venv/bin/python benchmarks/shimmer.py [--voxels 200 800]

Per genre and voxel size (level k of a 100 m sky: 2^k x 100 m), 8 frames a minute apart of an 80 km sky moved
120 m a frame by the wind, rendered from above at 384x256 (`default`, `paper`, so no light-solve noise; a pixel
is about 100 m where the clouds are, finer than the voxels, so what flickers is the voxels' sampling of the clouds
and not the pixels'): the RMS of the frames' second difference in time (rigid motion under a pixel changes
smoothly and leaves little there; aliasing flickers) relative to the mean radiance, for four bakes of each frame:
all octaves at the voxel centres, the octaves left out at the centres, and the octaves left out with the level's
heights averaged, with one point and with 2 x 2 points across.  Prints a table and writes
benchmarks/results/shimmer.json.
"""
import argparse
import dataclasses
import json
import math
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
SIZE = (384, 256)


def sky(genre: str, voxel: float) -> sky_mod.Sky:
    return sky_mod.from_dict({
        "seed": 5, "genres": {genre: {"coverage": 1.0}},
        "domain": {"x": [-40000.0, 40000.0], "y": [-40000.0, 40000.0], "z": [0.0, 6000.0], "voxel_size": voxel},
        "animation": {"frame_start": 1, "frame_end": 40, "start_hour": 12.0, "hours_per_frame": 1.0 / 60.0},
        "wind": {"velocity": [2.0, 0.5], "upper_velocity": [2.0, 0.5]},
        "sun": {"elevation_deg": 40.0, "azimuth_deg": 200.0}})


def flicker(s: sky_mod.Sky, detail_m: float, per_voxel: tuple[int, int], frames: int = 8) -> float:
    """The flicker of ``frames`` frames, each baked with the octaves under ``detail_m`` left out and ``per_voxel``
    (across, heights) points per voxel."""
    images = []
    for frame in range(1, frames + 1):
        f = s.at_frame(frame)
        f = dataclasses.replace(f, domain=dataclasses.replace(f.domain, detail_m=detail_m))
        result = levels._filtered(levels.Level(1, f, None, False), bake.bake, per_voxel)
        scene = R.RenderScene(CAMERA, f.current_sun, [V.from_bake(result)])
        out = R.render(scene, R.RenderSettings(quality="default", scattering="paper"), *SIZE)
        images.append(out.rgb.mean(axis=2))
    a = np.array(images)
    second = a[2:] - 2.0 * a[1:-1] + a[:-2]
    return float(np.sqrt((second ** 2).mean()) / a.mean())


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--voxels", type=float, nargs="+", default=[200.0, 800.0])
    args = parser.parse_args()
    rows = []
    print("| genre | voxel | all octaves, centres | octaves left out, centres | and the level's heights "
          f"| and {levels.ACROSS} x {levels.ACROSS} across |")
    print("|---|---|---|---|---|---|")
    for genre in GENRES:
        for voxel in args.voxels:
            s = sky(genre, voxel)
            heights = levels.samples(max(1, round(math.log2(voxel / 100.0))))[1]
            cut = levels.DETAIL * voxel
            row = {"genre": genre, "voxel_m": voxel, "heights": heights,
                   "all_octaves": flicker(s, 0.0, (1, 1)), "octaves_left_out": flicker(s, cut, (1, 1)),
                   "heights_averaged": flicker(s, cut, (1, heights)),
                   "across_averaged": flicker(s, cut, (levels.ACROSS, heights))}
            rows.append(row)
            print(f"| {genre} | {voxel:.0f} m | {row['all_octaves']:.4f} | {row['octaves_left_out']:.4f} "
                  f"| {row['heights_averaged']:.4f} | {row['across_averaged']:.4f} |", flush=True)
    out = ROOT / "benchmarks" / "results" / "shimmer.json"
    out.write_text(json.dumps({"size": SIZE, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
