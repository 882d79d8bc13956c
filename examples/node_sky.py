"""The node-group sky and the Cycles path, headless: pictures and the node sky's evaluation time.

    .venv/bin/python examples/node_sky.py out/node_sky [--sky examples/mixed_sky.toml] [--docs]

1. Loads the sky, adds the node sky (Geometry Nodes modifier) and times its evaluation at the preview voxel
   size (4x the final, and 8x), then renders it at the preview voxel size with the engine (what the viewport
   shows).
2. Bakes the comparison sky (``--compare``, default the quickstart), sets up the matched world and sun and a
   ground of the engine's albedo, and renders the same view with the engine (multiple scattering by default)
   and with Cycles (path-traced), side by side.
Writes node_sky_preview.png, engine_vs_cycles.png and timings.json; ``--docs`` copies the pictures to docs/.
"""
import argparse
import json
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bake_and_render as br  # noqa: E402  (sets up an isolated Blender user folder before bpy)
import bpy  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

REPO = Path(__file__).resolve().parent.parent


def evaluation_seconds(obj, voxel_m):
    """Seconds to evaluate the node sky in the viewport with preview voxels of ``voxel_m``."""
    mod = obj.modifiers["Multigenre Sky Nodes"]
    ident = mod.node_group.interface.items_tree["Preview Voxel Size"].identifier
    mod[ident] = voxel_m
    obj.data.update_tag()
    t0 = time.perf_counter()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    depsgraph.update()
    obj.evaluated_get(depsgraph).data.grids.load()
    return time.perf_counter() - t0


def render(scene, path, engine):
    scene.render.engine = engine
    scene.render.filepath = str(path)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - t0


def side_by_side(left, right, out, labels):
    from PIL import Image, ImageDraw
    a, b = Image.open(left).convert("RGB"), Image.open(right).convert("RGB")
    sheet = Image.new("RGB", (a.width + b.width, a.height))
    sheet.paste(a, (0, 0))
    sheet.paste(b, (a.width, 0))
    draw = ImageDraw.Draw(sheet)
    for x, text in zip((8, a.width + 8), labels):
        draw.text((x, 6), text, fill=(255, 255, 255))
    sheet.save(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path)
    p.add_argument("--sky", type=Path, default=REPO / "examples" / "mixed_sky.toml")
    p.add_argument("--compare", type=Path, default=REPO / "examples" / "quickstart.toml")
    p.add_argument("--width", type=int, default=480)
    p.add_argument("--height", type=int, default=270)
    p.add_argument("--samples", type=int, default=64, help="Cycles samples")
    p.add_argument("--docs", action="store_true")
    args = p.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    core_sky = __import__("addon.core.sky", fromlist=["sky"])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    br.enable_extension()
    timings = {"sky": args.sky.stem, "compare": args.compare.stem}

    # 1. The node sky at preview resolution.
    scene = load(args.sky)
    s = scene.multigenre_sky
    t0 = time.perf_counter()
    bpy.ops.multigenre.add_node_sky()
    timings["build_groups_s"] = time.perf_counter() - t0
    node_obj = s.node_sky_object
    mod = node_obj.modifiers["Multigenre Sky Nodes"]
    items = mod.node_group.interface.items_tree
    final = items["Voxel Size"].default_value
    timings["voxel_m"] = final
    timings["evaluate_preview_s"] = {f"{k * final:g} m": evaluation_seconds(node_obj, k * final) for k in (8, 4)}
    mod[items["Voxel Size"].identifier] = 4 * final            # the render shows what the viewport shows
    (x0, x1), (y0, y1) = s.x_range, s.y_range
    outside = ((x0 + x1) / 2, y0 - 0.55 * (y1 - y0), 2500.0)          # south of the domain, above the haze
    br.setup_render(scene, args.width, args.height, args.samples, camera=outside,
                    target=((x0 + x1) / 2, (y0 + y1) / 2, 1500.0), engine="MULTIGENRE_SKY")
    timings["engine_render_of_preview_s"] = render(scene, out / "node_sky_preview.png", "MULTIGENRE_SKY")

    # 2. The engine and Cycles on one baked scene with the matched world and sun.
    scene = load(args.compare)
    scene.multigenre_sky.output_path = str(out / f"{args.compare.stem}.vdb")
    bpy.ops.multigenre.bake()
    sky = core_sky.load(args.compare)
    br.setup_render(scene, args.width, args.height, args.samples, camera=sky.camera.position,
                    target=sky.camera.target, engine="MULTIGENRE_SKY")
    bpy.data.objects.remove(next(o for o in scene.objects if o.type == "LIGHT"))   # the matched sun replaces it
    bpy.ops.multigenre.setup_world()
    timings["engine_render_s"] = render(scene, out / "engine.png", "MULTIGENRE_SKY")
    br.add_ground(scene)
    scene.cycles.device, scene.cycles.samples = "CPU", args.samples
    scene.cycles.volume_bounces, scene.cycles.max_bounces = 16, 16
    timings["cycles_render_s"] = render(scene, out / "cycles.png", "CYCLES")
    side_by_side(out / "engine.png", out / "cycles.png", out / "engine_vs_cycles.png",
                 ("Multigenre Clouds engine (multiple scattering)",
                  f"Cycles ({args.samples} samples, 16 volume bounces)"))
    (out / "timings.json").write_text(json.dumps(timings, indent=2))
    print(json.dumps(timings, indent=2))
    if args.docs:
        for name in ("node_sky_preview.png", "engine_vs_cycles.png"):
            shutil.copy(out / name, REPO / "docs" / name)
    return 0


def load(sky_file):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    if bpy.ops.multigenre.load_sky(filepath=str(sky_file.resolve())) != {"FINISHED"}:
        sys.exit(f"could not load {sky_file}")
    return scene


if __name__ == "__main__":
    sys.exit(main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]))
