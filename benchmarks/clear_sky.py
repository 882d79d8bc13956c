"""The clear sky against Blender's Sky Texture (multiple scattering, the world that *Match World and Sun* sets up).

    .venv/bin/python benchmarks/clear_sky.py

For the sun at 10, 30 and 60 deg: the engine's clear sky (``multiple``: the air's single scattering and its
multiple-scattering table; ``paper``: single scattering alone) and Cycles' render of Blender's Sky Texture, in 10
directions (the zenith; 5, 20 and 45 deg up
towards the sun, across it and away from it), each a 4 x 4 pixel render through a 500 mm lens.  The two sky models
differ in their constants and colour handling, so each is divided by its own zenith luminance: what is compared is
the sky's brightness and colour relative to its zenith.  Writes benchmarks/results/clear_sky.json and prints a
table.
"""
from __future__ import annotations

import atexit
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
if "BLENDER_USER_RESOURCES" not in os.environ:
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="multigenre-user-")
    atexit.register(shutil.rmtree, os.environ["BLENDER_USER_RESOURCES"], True)

import numpy as np  # noqa: E402

from addon.core.render import renderer as R  # noqa: E402
from addon.core.sky import Camera, Sun  # noqa: E402

ELEVATIONS = (10.0, 30.0, 60.0)
AZIMUTH = 180.0
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
SCATTERING = ("multiple", "paper")


def directions(sun_azimuth: float) -> dict[str, np.ndarray]:
    out = {"zenith": np.array([0.0, 1e-3, 1.0])}
    for name, offset in (("towards", 0.0), ("across", 90.0), ("away", 180.0)):
        for up in (5.0, 20.0, 45.0):
            out[f"{name} {up:g}"] = Sun(up, sun_azimuth + offset).direction()
    return out


def engine(elevation: float, direction: np.ndarray, scattering: str) -> np.ndarray:
    camera = Camera.look_at((0.0, 0.0, 1.0), tuple(np.array([0.0, 0.0, 1.0]) + 1000.0 * direction), focal_mm=500.0)
    scene = R.RenderScene(camera, Sun(elevation, AZIMUTH, 1.0), [], None)
    settings = R.RenderSettings(sun_disk=False, ground=False, scattering=scattering)
    return R.render(scene, settings, 4, 4).rgb.reshape(-1, 3).mean(axis=0)


def main() -> None:
    import bpy

    from addon.blender import world_setup
    bpy.ops.wm.read_factory_settings(use_empty=True)
    rows = []
    for elevation in ELEVATIONS:
        world = world_setup.sky_world(elevation, AZIMUTH)
        found = {"multiple": {}, "paper": {}, "cycles": {}}
        for name, d in directions(AZIMUTH).items():
            for model in SCATTERING:
                found[model][name] = engine(elevation, d, model)
            found["cycles"][name] = world_setup.render_world_radiance(world, tuple(d), samples=16)
        relative = {m: {n: v / float(found[m]["zenith"] @ LUMINANCE) for n, v in found[m].items()} for m in found}
        row = {"sun_elevation": elevation, "cycles_zenith_luminance": float(found["cycles"]["zenith"] @ LUMINANCE)}
        for model in SCATTERING:
            error = {n: relative[model][n] / relative["cycles"][n] - 1.0 for n in found[model]}
            off_zenith = np.array([e for n, e in error.items() if n != "zenith"])
            row[model] = {"mean_abs_error": float(np.abs(off_zenith).mean()),
                          "max_abs_error": float(np.abs(off_zenith).max()),
                          "zenith_colour_error": error["zenith"].tolist(),
                          "by_direction": {n: e.tolist() for n, e in error.items()},
                          "zenith_luminance": float(found[model]["zenith"] @ LUMINANCE)}
        rows.append(row)
    (ROOT / "benchmarks" / "results" / "clear_sky.json").write_text(json.dumps(rows, indent=1))
    print("| sun | scattering | mean abs. error (RGB, 9 directions) | max | zenith colour error (R, G, B) "
          "| zenith luminance / Blender's |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        for model in SCATTERING:
            m = r[model]
            zen = ", ".join(f"{e:+.0%}" for e in m["zenith_colour_error"])
            print(f"| {r['sun_elevation']:g}° | {model} | {m['mean_abs_error']:.1%} | {m['max_abs_error']:.0%} | "
                  f"{zen} | {m['zenith_luminance'] / r['cycles_zenith_luminance']:.3f} |")
    for r in rows:
        for model in SCATTERING:
            print(r["sun_elevation"], model,
                  {n: [round(x, 2) for x in v] for n, v in r[model]["by_direction"].items()})


if __name__ == "__main__":
    main()
