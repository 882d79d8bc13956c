"""Levels of detail benchmark (not a test): the mixed sky's genres over 40, 100, 200 and 400 km.

    .venv/bin/python benchmarks/levels.py [--quick | --alternate ROUNDS]

Each case runs in its own process (its peak memory is the process's): bake time, peak resident memory, active
voxels over all levels, and the 1360x960 `default` render time from the sky's own camera and from the ground
looking at the horizon, with its precomputation (light solves, shadow volume) apart.  Quick cases compile or load
the kernels first.  Prints a table and the widest sky's times over the narrowest's, writes
benchmarks/results/levels.json and docs/horizon_400km.png (the 400 km sky from the ground).
"""
import argparse
import json
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

RESULTS = ROOT / "benchmarks" / "results"
SKY = ROOT / "examples" / "mixed_sky.toml"
# Widths of the sky (km) and the horizon_km that gives them around the 40 km domain: levels double its 20 km
# half-width until it reaches the horizon.
CASES = {40: 0.0, 100: 50.0, 200: 100.0, 400: 200.0}
GROUND = {"position": (0.0, -15000.0, 2.0), "target": (0.0, 30000.0, 2.0 + 30000.0 * 0.14), "focal_mm": 14.0}


def case(width_km: int, size: tuple[int, int], picture: str | None) -> dict:
    """One case, in this process."""
    from addon.core import bake
    from addon.core import sky as sky_mod
    from addon.core.render import from_sky, image
    from addon.core.render import renderer as R
    sky = sky_mod.load(SKY)
    sky.domain.horizon_km = CASES[width_km]
    t0 = time.perf_counter()
    result = bake.bake(sky)
    bake_s = time.perf_counter() - t0
    results = [result] + [r for _, r in result.levels]
    row = {"width_km": width_km, "horizon_km": CASES[width_km], "levels": len(results), "bake_s": bake_s,
           "active_voxels": int(sum(int((r.sigma > 0).sum()) for r in results))}
    scene = from_sky.scene(sky, baked=result)
    settings = from_sky.settings(sky, quality="default")
    for view in ("sky_camera", "ground"):
        if view == "ground":
            scene.camera = R.Camera.look_at(GROUND["position"], GROUND["target"], focal_mm=GROUND["focal_mm"])
        scene.pack_cache.clear()            # each view's time is a whole render's, its packing included
        t0, c0 = time.perf_counter(), time.process_time()
        out = R.render(scene, settings, *size)
        row[f"render_{view}_s"] = time.perf_counter() - t0
        row[f"cpu_{view}_s"] = time.process_time() - c0        # both cores' seconds (as noisy here as the wall time)
        row[f"precompute_{view}_s"] = out.stats["precompute_seconds"]      # the light solves, the shadow volume
        if view == "ground" and picture:
            image.write(out, picture, exposure_ev=sky.render.exposure_ev)
    row["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20
    return row


def alternate(rounds: int, size: tuple[int, int]) -> None:
    """The 400 km sky's render time over the 40 km sky's, measured in turn in one process, so that the machine's
    slow and fast spells (+-30 % between runs here) fall on both: each round renders both views of each sky with
    its light solves and packing anew; prints every round's ratios and their medians."""
    from addon.core import bake
    from addon.core import sky as sky_mod
    from addon.core.render import from_sky
    from addon.core.render import renderer as R
    skies = {}
    for width in (40, 400):
        sky = sky_mod.load(SKY)
        sky.domain.horizon_km = CASES[width]
        skies[width] = (from_sky.scene(sky, baked=bake.bake(sky)), from_sky.settings(sky, quality="default"))
    ground = R.Camera.look_at(GROUND["position"], GROUND["target"], focal_mm=GROUND["focal_mm"])
    cameras = {width: {"sky_camera": scene.camera, "ground": ground} for width, (scene, _) in skies.items()}
    R.render(skies[40][0], skies[40][1], 34, 24)                   # the kernels loaded before the first round
    rounds_out = []
    for n in range(rounds):
        seconds = {}
        for width, (scene, settings) in skies.items():
            for view, camera in cameras[width].items():
                scene.camera = camera
                scene.pack_cache.clear()
                scene.light_cache.clear()
                t0 = time.perf_counter()
                out = R.render(scene, settings, *size)
                seconds[f"{width}_{view}"] = (time.perf_counter() - t0, out.stats["precompute_seconds"])
        ratios = {view: seconds[f"400_{view}"][0] / seconds[f"40_{view}"][0] for view in ("sky_camera", "ground")}
        rounds_out.append({"seconds": seconds, "ratios": ratios})
        print(f"round {n + 1}: " + ", ".join(f"{k} {t:.1f} s (precomputation {p:.1f} s)" for k, (t, p) in
                                             seconds.items())
              + " | 400 km over 40 km: " + ", ".join(f"{v} {r:.2f}x" for v, r in ratios.items()), flush=True)
    medians = {view: float(np.median([r["ratios"][view] for r in rounds_out])) for view in ("sky_camera", "ground")}
    print("medians: " + ", ".join(f"{v} {r:.2f}x" for v, r in medians.items()))
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "levels_alternating.json").write_text(json.dumps(
        {"machine": f"{platform.machine()} {platform.processor() or ''}".strip(), "size": size,
         "rounds": rounds_out, "median_ratios": medians}, indent=1))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="340 x 240 renders, 40 and 100 km only")
    parser.add_argument("--case", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--picture", help=argparse.SUPPRESS)
    parser.add_argument("--alternate", type=int, metavar="ROUNDS",
                        help="only the render times: the 40 and 400 km skies in one process, in turn, ROUNDS times")
    args = parser.parse_args()
    size = (340, 240) if args.quick else (1360, 960)
    if args.case is not None:
        print(json.dumps(case(args.case, size, args.picture)))
        return
    if args.alternate:
        alternate(args.alternate, size)
        return
    for width in (40, 100):     # compile (or load) the kernels first, else the first case's times hold the compile
        subprocess.run([sys.executable, __file__, "--case", str(width), "--quick"], capture_output=True, check=True)
    rows = []
    for width in CASES:
        if args.quick and width > 100:
            continue
        picture = str(ROOT / "docs" / "horizon_400km.png") if width == 400 and not args.quick else None
        command = [sys.executable, __file__, "--case", str(width)] + (["--quick"] if args.quick else [])
        out = subprocess.run(command + (["--picture", picture] if picture else []), capture_output=True, text=True,
                             check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"{r['width_km']:>4} km  levels {r['levels']}  bake {r['bake_s']:6.1f} s  peak {r['peak_rss_gb']:5.2f} GB"
              f"  active voxels {r['active_voxels']:>11,}  render (sky camera) {r['render_sky_camera_s']:6.1f} s"
              f"  (ground) {r['render_ground_s']:6.1f} s  of which precomputation {r['precompute_sky_camera_s']:5.1f}"
              f" / {r['precompute_ground_s']:5.1f} s", flush=True)
    first, last = rows[0], rows[-1]

    def ratio(view: str, camera_pass: bool) -> float:
        def seconds(r: dict) -> float:
            return r[f"render_{view}_s"] - (r[f"precompute_{view}_s"] if camera_pass else 0.0)
        return seconds(last) / seconds(first)
    print("against the narrowest sky: " + ", ".join(
        f"{view} {ratio(view, False):.2f}x (camera pass {ratio(view, True):.2f}x)"
        for view in ("sky_camera", "ground")))
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / ("levels_quick.json" if args.quick else "levels.json")).write_text(json.dumps(
        {"machine": f"{platform.machine()} {platform.processor() or ''}".strip(), "size": size, "rows": rows},
        indent=1))


if __name__ == "__main__":
    main()
