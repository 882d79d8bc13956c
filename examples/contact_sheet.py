"""Render every genre preset (examples/genres/*.toml) and the mixed sky headless, and assemble a contact sheet.

    .venv/bin/python examples/contact_sheet.py out/contact [--width 320 --height 180 --samples 16]

Writes one PNG per sky and contact_sheet.png (labelled tiles) in the output folder.
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bake_and_render as br  # noqa: E402  (sets up an isolated Blender user folder before bpy)

import bpy  # noqa: E402
import numpy as np  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent


def render_sky(sky_file, out_dir, width, height, samples):
    bpy.ops.wm.read_homefile(use_empty=True)          # a clean scene; preferences (the extension) stay
    scene = bpy.context.scene
    if bpy.ops.multigenre.load_sky(filepath=str(sky_file)) != {"FINISHED"}:
        raise RuntimeError(f"could not load {sky_file}")
    s = scene.multigenre_sky
    s.output_path = str(out_dir / f"{sky_file.stem}.vdb")
    if bpy.ops.multigenre.bake() != {"FINISHED"}:
        raise RuntimeError(f"could not bake {sky_file}")
    (x0, x1), (y0, y1) = s.x_range, s.y_range
    top = max(layer_top(g) for g in s.genres)
    base = min(g.base_m for g in s.genres)
    # From the ground south of the clouds, looking north and up at the middle of the genre's band.
    camera = ((x0 + x1) / 2, y0 + 0.02 * (y1 - y0), 120.0)
    target = ((x0 + x1) / 2, y0 + 0.6 * (y1 - y0), (base + top) / 2)
    br.setup_render(scene, width, height, samples, camera=camera, target=target)
    scene.view_settings.view_transform = "AgX"
    png = out_dir / f"{sky_file.stem}.png"
    scene.render.filepath = str(png)
    bpy.ops.render.render(write_still=True)
    return png


def layer_top(g):
    return g.top_m if g.genre == "cumulonimbus" else g.base_m + g.thickness_m


def assemble(tiles, path, columns=4):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = -(-len(tiles) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.0 * rows))
    for ax in np.ravel(axes):
        ax.axis("off")
    for ax, (label, png) in zip(np.ravel(axes), tiles):
        ax.imshow(plt.imread(png))
        ax.set_title(label.replace("_", " "), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=180)
    ap.add_argument("--samples", type=int, default=16)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    br.enable_extension()
    skies = sorted((EXAMPLES / "genres").glob("*.toml"))
    if (EXAMPLES / "mixed_sky.toml").exists():
        skies.append(EXAMPLES / "mixed_sky.toml")
    tiles = []
    for sky_file in skies:
        tiles.append((sky_file.stem, render_sky(sky_file, args.out, args.width, args.height, args.samples)))
        print(f"rendered {sky_file.stem}", flush=True)
    assemble(tiles, args.out / "contact_sheet.png")
    print(f"wrote {args.out / 'contact_sheet.png'}")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
