"""Cloud scenes against converged Cycles path tracing: the engine's ``paper`` and ``multiple`` models and Cycles on
the same baked VDB, sun only (black world, no air, no ground), Henyey-Greenstein g = 0.85, no absorption.

    .venv/bin/python benchmarks/cycles_clouds.py [--quick]

(128 x 72 pixels; --quick: 64 samples, 0, 16 and 64 volume bounces; else 512 samples, 0, 16, 64 and 256.)

Scenes: a cumulus mediocris field in a 4 km box (40 m voxels), lit from the side, the front (sun behind the
camera) and the back (sun behind the clouds).  Cycles renders are cached as .npy beside a JSON of their settings in
benchmarks/results/cycles/ and reused while the scene and settings match.  Errors are over cloud pixels (the
engine's cloud transmittance below 0.95), on 4 x 4 pixel block means (Cycles' own noise is large per pixel).
Writes benchmarks/results/cycles_clouds.json and a picture per scene (engine paper | engine multiple | Cycles).
"""
from __future__ import annotations

import atexit
import dataclasses
import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
if "BLENDER_USER_RESOURCES" not in os.environ:
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="multigenre-user-")
    atexit.register(shutil.rmtree, os.environ["BLENDER_USER_RESOURCES"], True)

import numpy as np  # noqa: E402

from addon.core import bake, vdb  # noqa: E402
from addon.core import sky as sky_mod  # noqa: E402
from addon.core.render import image  # noqa: E402
from addon.core.render import phase as ph  # noqa: E402
from addon.core.render import renderer as R  # noqa: E402
from addon.core.render import volumes as V  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
CACHE = RESULTS / "cycles"
G = 0.85
WIDTH, HEIGHT = 128, 72
LIGHTS = {"side": 90.0, "front": 180.0, "back": 0.0}     # sun azimuth from the camera's view direction (north)
CYCLES_VERSION = 1


def cumulus_sky() -> sky_mod.Sky:
    sky = sky_mod.load(ROOT / "examples" / "genres" / "cumulus_mediocris.toml")
    domain = dataclasses.replace(sky.domain, x=(-2000.0, 2000.0), y=(-2000.0, 2000.0), voxel_size=40.0)
    return dataclasses.replace(sky, domain=domain)


def camera() -> R.Camera:
    return R.Camera.look_at((0.0, -7000.0, 1200.0), (0.0, 0.0, 1300.0), focal_mm=35.0)


def sun(light: str) -> R.Sun:
    return R.Sun(30.0, LIGHTS[light], irradiance=1.0)


def engine(volume: V.CloudVolume, light: str, scattering: str, quality: str) -> tuple[R.RenderOutput, float]:
    settings = R.RenderSettings(atmosphere=False, ambient=False, ground=False, sun_disk=False, quality=quality,
                                scattering=scattering, phase=ph.Phase("henyey_greenstein", g=G))
    t = time.perf_counter()
    out = R.render(R.RenderScene(camera(), sun(light), [volume]), settings, WIDTH, HEIGHT)
    return out, time.perf_counter() - t


def cycles(vdb_path: Path, light: str, bounces: int, samples: int, seed: int) -> tuple[np.ndarray, float]:
    """Cycles' linear radiance (H, W, 3), rows bottom to top, and its render time; cached."""
    settings = {"vdb": hashlib.sha1(vdb_path.read_bytes()).hexdigest()[:16], "light": light, "bounces": bounces,
                "samples": samples, "seed": seed, "size": [WIDTH, HEIGHT], "g": G, "version": CYCLES_VERSION}
    name = hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    npy, meta = CACHE / f"{name}.npy", CACHE / f"{name}.json"
    if npy.exists() and meta.exists():
        return np.load(npy), json.loads(meta.read_text())["seconds"]
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    volume = bpy.data.volumes.new("clouds")
    volume.filepath = str(vdb_path)
    obj = bpy.data.objects.new("clouds", volume)
    scene.collection.objects.link(obj)
    mat = bpy.data.materials.new("cloud")
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    node = tree.nodes.new("ShaderNodeVolumePrincipled")
    node.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    node.inputs["Absorption Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    node.inputs["Anisotropy"].default_value = G
    node.inputs["Density"].default_value = 1.0
    node.inputs["Density Attribute"].default_value = "density"
    tree.links.new(node.outputs["Volume"], out.inputs["Volume"])
    volume.materials.append(mat)
    s = sun(light)
    lamp = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    lamp.data.energy = 1.0
    lamp.data.angle = 2.0 * s.angular_radius
    from mathutils import Matrix, Vector
    lamp.rotation_euler = (-Vector(s.direction())).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(lamp)
    c = camera()
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    cam.data.lens, cam.data.sensor_width, cam.data.sensor_fit = c.focal_mm, c.sensor_mm, "AUTO"
    cam.data.clip_end = 1e6
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = c.world_rotation(), c.world_position()
    cam.matrix_world = Matrix(m.tolist())
    scene.collection.objects.link(cam)
    scene.camera = cam
    world = bpy.data.worlds.new("black")
    world.use_nodes = True          # deprecated in 5.0 (nodes are always on), still needed by older 4.x
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world
    scene.render.engine = "CYCLES"
    cy = scene.cycles
    cy.device, cy.samples, cy.seed = "CPU", samples, seed
    cy.use_denoising, cy.use_adaptive_sampling = False, False
    cy.max_bounces = cy.volume_bounces = bounces
    cy.diffuse_bounces = cy.glossy_bounces = cy.transmission_bounces = 0
    cy.sample_clamp_direct = cy.sample_clamp_indirect = 0.0
    cy.transparent_max_bounces = 64
    scene.render.resolution_x, scene.render.resolution_y = WIDTH, HEIGHT
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.view_settings.view_transform = "Standard"
    path = Path(tempfile.mkdtemp(prefix="multigenre-cycles-")) / "render.exr"
    scene.render.filepath = str(path)
    t = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    seconds = time.perf_counter() - t
    img = bpy.data.images.load(str(path))
    rgb = np.array(img.pixels[:], np.float32).reshape(HEIGHT, WIDTH, 4)[..., :3]     # bottom row first
    shutil.rmtree(path.parent, ignore_errors=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    np.save(npy, rgb)
    meta.write_text(json.dumps({**settings, "seconds": seconds}, indent=1))
    return rgb, seconds


def blocks(a: np.ndarray, n: int = 4) -> np.ndarray:
    h, w = (a.shape[0] // n) * n, (a.shape[1] // n) * n
    return a[:h, :w].reshape(h // n, n, w // n, n, *a.shape[2:]).mean(axis=(1, 3))


def compare(engine_rgb: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> dict:
    e, r = blocks(engine_rgb.mean(axis=2)), blocks(reference.mean(axis=2))
    m = blocks(mask.astype(float)) > 0.99
    return {"mean_error": float(e[m].mean() / r[m].mean() - 1.0),
            "rmse": float(np.sqrt(((e[m] - r[m]) ** 2).mean()) / r[m].mean())}


def picture(path: Path, images: list[np.ndarray]) -> None:
    from PIL import Image
    scale = 1.0 / max(np.percentile(images[-1], 99.5), 1e-9)
    strip = np.concatenate([np.clip(image.view_transform(i * scale * 0.6), 0.0, 1.0) for i in images], axis=1)
    Image.fromarray((strip[::-1] * 255).astype(np.uint8)).save(path)


def main(quick: bool = False) -> None:
    sky = cumulus_sky()
    result = bake.bake(sky)
    work = Path(tempfile.mkdtemp(prefix="multigenre-bench-"))
    try:
        path = vdb.write(result, work / "cumulus.vdb")
        volume = V.from_bake(result)
        rows = []
        convergence = [0, 16, 64] if quick else [0, 16, 64, 256]
        samples = 64 if quick else 512
        for light in LIGHTS:
            refs = {b: cycles(path, light, b, samples, 1) for b in convergence}
            reference, ref_seconds = refs[convergence[-1]]
            other_seed, _ = cycles(path, light, convergence[-1], samples, 2)
            paper, paper_s = engine(volume, light, "paper", "default")
            mask = paper.transmittance < 0.95
            row = {"scene": f"cumulus_mediocris_{light}", "cycles_seconds": ref_seconds,
                   "cycles_seed_noise": compare(other_seed, reference, mask)["rmse"],
                   "cycles_mean_by_bounces": {str(b): float(refs[b][0].mean(axis=2)[mask].mean())
                                              for b in convergence},
                   "paper_default": {**compare(paper.rgb, reference, mask), "seconds": paper_s},
                   # Cycles with 0 volume bounces is single scattering: the paper's model.
                   "paper_default_against_cycles_single": compare(paper.rgb, refs[0][0], mask)}
            pictures = [paper.rgb]
            for quality in ("draft", "default", "high"):
                out, seconds = engine(volume, light, "multiple", quality)
                row[f"multiple_{quality}"] = {**compare(out.rgb, reference, mask), "seconds": seconds}
                if quality == "default":
                    pictures.append(out.rgb)
            picture(RESULTS / f"cycles_{row['scene']}.png", pictures + [reference])
            rows.append(row)
            print(json.dumps(row, indent=1), flush=True)
        (RESULTS / "cycles_clouds.json").write_text(json.dumps(rows, indent=1))
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
