"""Render every genre preset (examples/genres/*.toml) and the mixed sky headless, and assemble a contact sheet.

    .venv/bin/python examples/contact_sheet.py out/contact [--engine own|cycles] [--width 320 --height 180]
        [--skies nimbostratus,stratus] [--bounces 16]

Writes one PNG per sky and contact_sheet.png (labelled tiles of every sky's PNG in the output folder, so that
``--skies`` re-renders some tiles of an earlier sheet).  ``--engine own`` (the
default) uses the add-on's own renderer (multiple scattering, the default); ``cycles`` bakes and renders through
Blender with Cycles (the sun and sky of *Match World and Sun*, a ground of the engine's albedo, ``--bounces``
volume bounces: a nimbostratus deck lets almost no light through at the default 16, and needs about 1024).
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import bake_and_render as br  # noqa: E402  (sets up an isolated Blender user folder before bpy)
import bpy  # noqa: E402
import numpy as np  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent
FOCAL_MM = 18.0


def render_sky(sky_file, out_dir, width, height, samples, bounces):
    bpy.ops.wm.read_homefile(use_empty=True)          # a clean scene; preferences (the extension) stay
    scene = bpy.context.scene
    if bpy.ops.multigenre.load_sky(filepath=str(sky_file)) != {"FINISHED"}:
        raise RuntimeError(f"could not load {sky_file}")
    s = scene.multigenre_sky
    s.output_path = str(out_dir / f"{sky_file.stem}.vdb")
    if bpy.ops.multigenre.bake() != {"FINISHED"}:
        raise RuntimeError(f"could not bake {sky_file}")
    camera, target = camera_for(min(g.base_m for g in s.genres), max(layer_top(g) for g in s.genres),
                                s.x_range, s.y_range)
    # The engine's view settings, sun and sky: Match World and Sun's sunlight and Sky Texture, the engine's
    # ground albedo on a plane past the horizon, and the own engine's lens.
    br.setup_render(scene, width, height, samples, camera=camera, target=target, engine="MULTIGENRE_SKY")
    for light in [o for o in scene.objects if o.type == "LIGHT"]:
        bpy.data.objects.remove(light)
    bpy.ops.multigenre.setup_world()
    br.add_ground(scene, size_m=2.0e6)
    scene.camera.data.lens = FOCAL_MM
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples = "CPU", samples
    scene.cycles.volume_bounces = scene.cycles.max_bounces = bounces
    scene.render.filepath = str(out_dir / f"{sky_file.stem}.png")
    bpy.ops.render.render(write_still=True)


def camera_for(base, top, x_range, y_range):
    """From the ground south of the clouds, looking north and up at the middle of the genre's band."""
    (x0, x1), (y0, y1) = x_range, y_range
    return ((x0 + x1) / 2, y0 + 0.02 * (y1 - y0), 120.0), ((x0 + x1) / 2, y0 + 0.6 * (y1 - y0), (base + top) / 2)


def render_own(sky_file, out_dir, width, height):
    from addon.core import sky as sky_mod
    from addon.core.render import from_sky, image, renderer
    s = sky_mod.load(sky_file)
    tops = [g.params["top_m"] if g.kind == "cumulonimbus" else g.params["base_m"] + g.params["thickness_m"]
            for g in s.genres]
    position, target = camera_for(min(g.params["base_m"] for g in s.genres), max(tops), s.domain.x, s.domain.y)
    scene = from_sky.scene(s)
    scene.camera = renderer.Camera.look_at(position, target, focal_mm=FOCAL_MM)
    out = renderer.render(scene, from_sky.settings(s, quality="default"), width, height)
    image.write(out, out_dir / f"{sky_file.stem}.png", irradiance=s.sun.irradiance)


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
    ap.add_argument("--samples", type=int, default=16, help="Cycles samples")
    ap.add_argument("--engine", choices=("own", "cycles"), default="own")
    ap.add_argument("--bounces", type=int, default=16, help="Cycles volume bounces")
    ap.add_argument("--skies", help="comma-separated sky names to render (default: all)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.engine == "cycles":
        bpy.ops.wm.read_factory_settings(use_empty=True)
        br.enable_extension()
    skies = sorted((EXAMPLES / "genres").glob("*.toml"))
    if (EXAMPLES / "mixed_sky.toml").exists():
        skies.append(EXAMPLES / "mixed_sky.toml")
    chosen = args.skies.split(",") if args.skies else [s.stem for s in skies]
    unknown = set(chosen) - {s.stem for s in skies}
    if unknown:
        ap.error(f"unknown skies {sorted(unknown)} (known: {', '.join(s.stem for s in skies)})")
    for sky_file in [s for s in skies if s.stem in chosen]:
        if args.engine == "own":
            render_own(sky_file, args.out, args.width, args.height)
        else:
            render_sky(sky_file, args.out, args.width, args.height, args.samples, args.bounces)
        print(f"rendered {sky_file.stem}", flush=True)
    tiles = [(s.stem, args.out / f"{s.stem}.png") for s in skies if (args.out / f"{s.stem}.png").exists()]
    assemble(tiles, args.out / "contact_sheet.png")
    print(f"wrote {args.out / 'contact_sheet.png'}")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
