"""Headless: enable the extension, load a sky file, bake it, render it with the Multigenre Clouds engine.

    .venv/bin/python examples/bake_and_render.py examples/quickstart.toml out [--cycles]

writes out/<name>.vdb and out/<name>.png (``--cycles`` renders with Cycles instead).  Works the same under a
Blender binary: ``blender -b --python examples/bake_and_render.py -- SKY.toml OUTDIR``.
"""
import atexit
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# Isolate Blender's preferences and extensions from the user's before bpy starts (and remove them at exit).
if "BLENDER_USER_RESOURCES" not in os.environ:
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="multigenre-user-")
    atexit.register(shutil.rmtree, os.environ["BLENDER_USER_RESOURCES"], True)

import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402


def enable_extension():
    """Link this checkout into a local extensions repository and enable it (its kernels in the shared cache)."""
    sys.path.insert(0, str(REPO))
    import dev
    dev.link_checkout_as_extension(bpy, os.environ["BLENDER_USER_RESOURCES"])


def sun_vector(elevation_deg, azimuth_deg):
    """Towards the sun, as the add-on's sky describes it."""
    sky = __import__("bl_ext.dev.multigenre_clouds.addon.core.sky", fromlist=["sky"])
    return Vector(sky.Sun(elevation_deg, azimuth_deg).direction())


def setup_render(scene, width, height, samples, camera=None, target=None, engine="CYCLES"):
    """Sun from the sky settings, a camera (default: south of the domain looking north), and the render engine:
    Cycles with a blue world, or the add-on's own engine (its sky is the atmosphere itself)."""
    settings = scene.multigenre_sky
    (x0, x1), (y0, y1), (z0, z1) = settings.x_range, settings.y_range, settings.z_range
    sun = bpy.data.objects.get("Multigenre Sun")     # Load Sky File's, if it ran: a second sun would add light
    if sun is None:
        sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
        scene.collection.objects.link(sun)
    sun.data.energy = 4.0
    sun.data.angle = math.radians(0.53)
    toward_sun = sun_vector(math.degrees(settings.sun_elevation), math.degrees(settings.sun_azimuth))
    sun.rotation_mode = "XYZ"
    sun.rotation_euler = (-toward_sun).to_track_quat("-Z", "Y").to_euler()

    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.lens = 24.0
    cam.data.clip_end = 1.0e6
    cam.location = camera or ((x0 + x1) / 2, y0 - 0.45 * (y1 - y0), z0 + 0.35 * (z1 - z0))
    target = Vector(target or ((x0 + x1) / 2, (y0 + y1) / 2, z0 + 0.3 * (z1 - z0)))
    cam.rotation_euler = (target - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam

    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    if engine == "MULTIGENRE_SKY":
        sun.data.energy = 1.0                 # irradiance at the top of the atmosphere
        scene.render.engine = engine
        scene.view_settings.view_transform = "AgX"
        scene.view_settings.exposure = 3.0    # the command line's fixed exposure (x8)
        return

    world = bpy.data.worlds.new("Sky")
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.25, 0.45, 0.9, 1.0)
    bg.inputs["Strength"].default_value = 0.6
    scene.world = world

    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.volume_bounces = 2


def add_ground(scene, albedo=0.1, size_m=400000.0):
    """A grey ground plane for Cycles of the engine's ground albedo (the engine draws its own planet ground)."""
    mesh = bpy.data.meshes.new("ground")
    h = size_m / 2 / scene.unit_settings.scale_length
    mesh.from_pydata([(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [], [(0, 1, 2, 3)])
    mat = bpy.data.materials.new("ground")
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (albedo, albedo, albedo, 1)
    mat.node_tree.nodes["Principled BSDF"].inputs["Roughness"].default_value = 1.0
    mesh.materials.append(mat)
    obj = bpy.data.objects.new("ground", mesh)
    scene.collection.objects.link(obj)
    return obj


def main(argv):
    cycles = "--cycles" in argv
    argv = [a for a in argv if a != "--cycles"]
    if len(argv) != 2:
        sys.exit("usage: bake_and_render.py SKY.toml OUTDIR [--cycles]")
    sky_file, out_dir = Path(argv[0]).resolve(), Path(argv[1]).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    enable_extension()
    scene = bpy.context.scene
    if bpy.ops.multigenre.load_sky(filepath=str(sky_file)) != {"FINISHED"}:
        sys.exit(f"could not load {sky_file}")
    vdb_path = out_dir / f"{sky_file.stem}.vdb"
    scene.multigenre_sky.output_path = str(vdb_path)
    if bpy.ops.multigenre.bake() != {"FINISHED"}:
        sys.exit("bake failed")
    sky = __import__("bl_ext.dev.multigenre_clouds.addon.core.sky", fromlist=["sky"]).load(sky_file)
    camera = sky.camera.position
    target = sky.camera.target
    setup_render(scene, width=480, height=270, samples=16, camera=camera, target=target,
                 engine="CYCLES" if cycles else "MULTIGENRE_SKY")
    png = out_dir / f"{sky_file.stem}.png"
    scene.render.filepath = str(png)
    bpy.ops.render.render(write_still=True)
    print(f"wrote {vdb_path}\nwrote {png}")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
