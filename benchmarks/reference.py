"""The baked grids against the procedural model itself (not a test): how far the grid reference is from it.

    .venv/bin/python benchmarks/reference.py [--sizes 68x48 136x96]

Renders examples/mixed_sky.toml with the `reference` preset twice per size: clouds read from the baked grids
(100 m voxels, trilinear) and clouds evaluated from the model at every sample (`RenderSettings.procedural`).
Writes benchmarks/results/reference.json and prints a table.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from addon.core import sky  # noqa: E402
from addon.core.render import from_sky, renderer  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sizes", nargs="+", default=["68x48", "136x96"])
    ap.add_argument("--sky", type=Path, default=ROOT / "examples" / "mixed_sky.toml")
    args = ap.parse_args(argv)
    s = sky.load(args.sky)
    scene = from_sky.scene(s, procedural=True)
    rows = []
    for size in args.sizes:
        w, h = (int(v) for v in size.split("x"))
        out = {}
        for model in (False, True):
            settings = from_sky.settings(s, mode="full", quality="reference", scattering="paper")
            settings.procedural = model
            t0 = time.perf_counter()
            out[model] = renderer.render(scene, settings, w, h)
            out[model].stats["wall"] = time.perf_counter() - t0
        a, b = out[False].rgb, out[True].rgb
        rows.append({"size": size, "grid_s": out[False].stats["wall"], "model_s": out[True].stats["wall"],
                     "rel_rmse_grid_vs_model": float(np.sqrt(((a - b) ** 2).mean()) / np.sqrt((b ** 2).mean())),
                     "median_abs_rel_pixel": float(np.median(np.abs(a - b).sum(2) / np.maximum(b.sum(2), 1e-12)))})
        print(rows[-1], flush=True)
    print("\n| size | grid reference (s) | model reference (s) | rel. RMSE grid vs model | median pixel difference |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['size']} | {r['grid_s']:.1f} | {r['model_s']:.1f} | {r['rel_rmse_grid_vs_model'] * 100:.2f} % | "
              f"{r['median_abs_rel_pixel'] * 100:.2f} % |")
    (ROOT / "benchmarks" / "results" / "reference.json").write_text(json.dumps(
        {"sky": str(args.sky.relative_to(ROOT)), "voxel_m": s.domain.voxel_size, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
