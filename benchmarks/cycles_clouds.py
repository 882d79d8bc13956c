"""Cloud scenes against converged Cycles path tracing: the engine's ``paper`` and ``multiple`` models and Cycles on
the same VDB file, sun only (black world, no air, no ground), Henyey-Greenstein g = 0.85, no absorption.

    .venv/bin/python benchmarks/cycles_clouds.py [--quick] [--scenes sphere,cumulus_mediocris,...]

(128 x 72 pixels; --quick: 64 samples, volume bounces 0, 16, 64; else 256 samples (512 for the cumulus
mediocris), 256 volume bounces, and the convergence in bounces for the side light: 0, 16, 64, 256, and 1024 for the
cumulus mediocris.)

Scenes, each lit from the side, the front (sun behind the camera) and the back (sun behind the clouds), sun 30 deg
high: a cumulus mediocris field in a 4 km box (40 m voxels), the scene the light solve's filter was chosen on; held
out from every choice: a homogeneous sphere (1 km radius, optical diameter 40), cumulus congestus, a stratocumulus
deck and a nimbostratus seen from below, and a cumulonimbus.  Cycles renders are cached as .npy beside a JSON of
their settings in benchmarks/results/cycles/, keyed by the grids' values (not the file's bytes: a VDB file has a
new UUID every time it is written), and reused while the scene and settings match.

Errors are over cloud pixels (the engine's cloud transmittance below 0.95), on 4 x 4 pixel block means (Cycles' own
noise is large per pixel), for all of them and split into the lit side (blocks where the sun's single scattering,
the ``paper`` model without ambient light, is above a quarter of its 90th percentile), the shadow side (the
rest) and the base (blocks whose nearest cloud, at the depth pass, lies in the lowest 15 % of the clouds' height).
Cycles' time to the engine's error: Cycles at 16 and 64 samples (another seed) against the reference give its
error as a * samples^-1/2 and its time as t0 + k * samples, solved for the engine's RMSE, both errors less the
reference's own noise (cycles_time_to).
Cycles stops at 1024 volume bounces, too few for the thick decks and towers, so the converged reference is the
project's own path tracer (benchmarks/path_tracer.py: unbounded paths, 1024 samples, cached in
benchmarks/results/path_tracer/); each row says how it stands against Cycles (its paths cut at Cycles' 256
bounces against Cycles' mean) and how far Cycles at 256 and 1024 bounces is from it, and gives the engine's errors
against it too.
Writes benchmarks/results/cycles_clouds.json, cycles_clouds.png and a picture per scene (engine paper | engine
multiple | Cycles | path tracer).
"""
from __future__ import annotations

import argparse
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

from addon.core import bake, bundled, vdb  # noqa: E402
from addon.core import sky as sky_mod  # noqa: E402
from addon.core.render import image, integrator  # noqa: E402
from addon.core.render import phase as ph  # noqa: E402
from addon.core.render import renderer as R  # noqa: E402
from addon.core.render import volumes as V  # noqa: E402
from benchmarks import path_tracer  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
CACHE = RESULTS / "cycles"
PATH_TRACED = RESULTS / "path_tracer"
G = 0.85
WIDTH, HEIGHT = 128, 72
LIGHTS = {"side": 90.0, "front": 180.0, "back": 0.0}     # sun azimuth from the camera's view direction (north)
CYCLES_VERSION = 3          # 3: every voxel in the volume's bounds (Clipping 0)
PATH_TRACER_VERSION = 2
PATH_TRACER_SAMPLES = 1024
FITTED = ("cumulus_mediocris",)


@dataclasses.dataclass(frozen=True)
class Scene:
    """A cloud VDB to write and the camera that frames it: ``genre`` with its preset over ``box`` (x, y, z ranges)
    at ``voxel``, or (genre None) the homogeneous sphere; the camera looks along +y at the clouds' active box
    from ``distance`` times its width, at ``height`` (m) or level with its middle."""
    name: str
    genre: str | None
    box: tuple = ((-2000.0, 2000.0), (-2000.0, 2000.0), (0.0, 3500.0))
    voxel: float = 40.0
    distance: float = 1.75
    height: float | None = None
    samples: int = 256          # Cycles' samples per pixel for the reference (and each seed)


SCENES = {s.name: s for s in (
    Scene("cumulus_mediocris", "cumulus_mediocris", samples=512),
    Scene("sphere", None, voxel=25.0),
    Scene("cumulus_congestus", "cumulus_congestus", ((-3000.0, 3000.0), (-3000.0, 3000.0), (0.0, 6000.0)), 60.0),
    Scene("stratocumulus", "stratocumulus", ((-3000.0, 3000.0), (-3000.0, 3000.0), (0.0, 2500.0)), 50.0,
          distance=0.6, height=100.0),
    Scene("nimbostratus", "nimbostratus", ((-4000.0, 4000.0), (-4000.0, 4000.0), (0.0, 5000.0)), 100.0,
          distance=0.6, height=100.0),
    Scene("cumulonimbus", "cumulonimbus", ((-14000.0, 6000.0), (-10000.0, 10000.0), (0.0, 12000.0)), 100.0),
)}


def write_vdb(scene: Scene, folder: Path) -> Path:
    path = folder / f"{scene.name}.vdb"
    if scene.genre is None:
        return write_sphere(path, scene.voxel)
    sky = sky_mod.load(ROOT / "examples" / "genres" / f"{scene.genre}.toml")
    x, y, z = scene.box
    domain = dataclasses.replace(sky.domain, x=x, y=y, z=z, voxel_size=scene.voxel, horizon_km=0.0)
    return vdb.write(bake.bake(dataclasses.replace(sky, domain=domain)), path)


def write_sphere(path: Path, voxel: float, radius: float = 1000.0, sigma: float = 0.02,
                 centre: tuple = (0.0, 0.0, 2000.0)) -> Path:
    n = int(np.ceil(2 * radius / voxel)) + 4
    index = (np.arange(n) - (n - 1) / 2) * voxel
    x, y, z = np.meshgrid(index, index, index, indexing="ij")
    density = np.where(x * x + y * y + z * z <= radius * radius, sigma, 0.0).astype(np.float32)
    openvdb = bundled.openvdb()
    grids = []
    for name, values in (("density", density), ("mu", (density > 0).astype(np.float32))):
        grid = openvdb.FloatGrid(0.0)
        grid.copyFromArray(values)
        grid.prune(0.0)
        transform = openvdb.createLinearTransform(voxelSize=voxel)
        transform.postTranslate(tuple(float(c - (n - 1) / 2 * voxel) for c in centre))
        grid.transform, grid.name, grid.gridClass = transform, name, openvdb.GridClass.FOG_VOLUME
        grids.append(grid)
    openvdb.write(str(path), grids=grids)
    return path


def camera(scene: Scene, volume: V.CloudVolume) -> R.Camera:
    lo, hi = active_box(volume)
    centre, width = (lo + hi) / 2, float(max(hi[0] - lo[0], hi[2] - lo[2]))
    eye = (centre[0], lo[1] - scene.distance * width, centre[2] if scene.height is None else scene.height)
    return R.Camera.look_at(eye, tuple(centre), focal_mm=35.0)


def active_box(volume: V.CloudVolume) -> tuple[np.ndarray, np.ndarray]:
    corners = np.concatenate([volume.origins, volume.origins + V.BRICK])
    w = np.c_[corners, np.ones(len(corners))] @ volume.index_to_world.T
    return w[:, :3].min(axis=0), w[:, :3].max(axis=0)


def sun(light: str) -> R.Sun:
    return R.Sun(30.0, LIGHTS[light], irradiance=1.0)


def engine(volume: V.CloudVolume, cam: R.Camera, light: str, scattering: str,
           quality: str) -> tuple[R.RenderOutput, float]:
    settings = R.RenderSettings(atmosphere=False, ambient=False, ground=False, sun_disk=False, quality=quality,
                                scattering=scattering, phase=ph.Phase("henyey_greenstein", g=G))
    t = time.perf_counter()
    out = R.render(R.RenderScene(cam, sun(light), [volume]), settings, WIDTH, HEIGHT)
    return out, time.perf_counter() - t


def grids_hash(path: Path) -> str:
    """The file's grids by value (names, transforms, active voxels), not its bytes."""
    digest = hashlib.sha1()
    grids, _ = bundled.openvdb().readAll(str(path))
    for g in sorted(grids, key=lambda g: g.name):
        lo, hi = g.evalActiveVoxelBoundingBox()
        values = np.zeros([int(h) - int(a) + 1 for a, h in zip(lo, hi)], np.float32)
        g.copyToArray(values, ijk=lo)
        digest.update(f"{g.name}{lo}{g.transform.indexToWorld((0, 0, 0))}{g.transform.voxelSize()}".encode())
        digest.update(values.tobytes())
    return digest.hexdigest()[:16]


def cached(folder: Path, settings: dict, make) -> tuple[np.ndarray, float]:
    """``make()``'s (image, seconds), kept in ``folder`` as .npy beside a JSON of ``settings`` (its key)."""
    name = hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    npy, meta = folder / f"{name}.npy", folder / f"{name}.json"
    if npy.exists() and meta.exists():
        return np.load(npy), json.loads(meta.read_text())["seconds"]
    rgb, seconds = make()
    folder.mkdir(parents=True, exist_ok=True)
    np.save(npy, rgb)
    meta.write_text(json.dumps({**settings, "seconds": seconds}, indent=1))
    return rgb, seconds


def camera_key(c: R.Camera) -> list[float]:
    return [round(float(v), 6) for v in [*c.world_position(), *np.ravel(c.world_rotation()), c.focal_mm]]


def cycles(vdb_path: Path, grids: str, c: R.Camera, light: str, bounces: int, samples: int,
           seed: int) -> tuple[np.ndarray, float]:
    """Cycles' linear radiance (H, W, 3), rows bottom to top, and its render time; cached."""
    settings = {"grids": grids, "camera": camera_key(c), "light": light, "bounces": bounces, "samples": samples,
                "seed": seed, "size": [WIDTH, HEIGHT], "g": G, "version": CYCLES_VERSION}
    return cached(CACHE, settings, lambda: render_cycles(vdb_path, c, light, bounces, samples, seed))


def render_cycles(vdb_path: Path, c: R.Camera, light: str, bounces: int, samples: int,
                  seed: int) -> tuple[np.ndarray, float]:
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    volume = bpy.data.volumes.new("clouds")
    volume.filepath = str(vdb_path)
    volume.render.clipping = 0.0        # Cycles' default 0.001 (1/m here) left thin parts out (cloud_material)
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
    return rgb, seconds


def path_traced(vdb_path: Path, grids: str, c: R.Camera, light: str, bounces: int | None, samples: int,
                seed: int) -> tuple[np.ndarray, float]:
    """The project's own path tracer (benchmarks/path_tracer.py) on the same file, camera and sun: (H, W, 3)
    rows bottom to top, and its time; ``bounces`` None for unbounded paths; cached."""
    settings = {"grids": grids, "camera": camera_key(c), "light": light, "bounces": bounces, "samples": samples,
                "seed": seed, "size": [WIDTH, HEIGHT], "g": G, "version": PATH_TRACER_VERSION}

    def make() -> tuple[np.ndarray, float]:
        density, origin, voxel = dense_density(vdb_path)
        s = sun(light)
        t = time.perf_counter()
        grey = path_tracer.render(density, origin, voxel, c.world_position(), c.world_rotation(),
                                  c.sensor_mm / c.focal_mm, WIDTH, HEIGHT, np.asarray(s.direction(), float),
                                  s.angular_radius, G, samples, bounces, seed)
        return np.repeat(grey[..., None], 3, axis=2).astype(np.float32), time.perf_counter() - t
    return cached(PATH_TRACED, settings, make)


def dense_density(vdb_path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """The file's density over its active box, the world position of that box's first voxel, the voxel size."""
    grid = next(g for g in bundled.openvdb().readAll(str(vdb_path))[0] if g.name == "density")
    lo, hi = grid.evalActiveVoxelBoundingBox()
    values = np.zeros([int(h) - int(a) + 1 for a, h in zip(lo, hi)], np.float32)
    grid.copyToArray(values, ijk=lo)
    return values, np.array(grid.transform.indexToWorld(tuple(int(v) for v in lo))), grid.transform.voxelSize()[0]


def blocks(a: np.ndarray, n: int = 4) -> np.ndarray:
    h, w = (a.shape[0] // n) * n, (a.shape[1] // n) * n
    return a[:h, :w].reshape(h // n, n, w // n, n, *a.shape[2:]).mean(axis=(1, 3))


def compare(engine_rgb: np.ndarray, reference: np.ndarray, mask: np.ndarray, share: float = 0.99,
            cloud: np.ndarray | None = None) -> dict:
    """Mean error and relative RMSE of 4 x 4 block means over the blocks with more than ``share`` of their pixels
    in ``mask`` (and, given ``cloud``, all of them cloud)."""
    e, r = blocks(engine_rgb.mean(axis=2)), blocks(reference.mean(axis=2))
    m = blocks(mask.astype(float)) > share
    if cloud is not None:
        m &= blocks(cloud.astype(float)) > 0.99
    if m.sum() < 4 or r[m].mean() <= 0.0:
        return {"mean_error": None, "rmse": None, "blocks": int(m.sum())}
    return {"mean_error": float(e[m].mean() / r[m].mean() - 1.0),
            "rmse": float(np.sqrt(((e[m] - r[m]) ** 2).mean()) / r[m].mean()), "blocks": int(m.sum())}


def regions(cloud: np.ndarray, single: np.ndarray, depth: np.ndarray, cam: R.Camera,
            volume: V.CloudVolume) -> dict[str, np.ndarray]:
    """Cloud pixels, and the lit side, shadow side and base among them (see the module's docstring)."""
    rec = R.camera_record(cam, WIDTH, HEIGHT)
    lo, hi = active_box(volume)
    up = np.array([[integrator.camera_ray(rec, WIDTH, HEIGHT, i, j)[2] for i in range(WIDTH)]
                   for j in range(HEIGHT)])
    z = cam.world_position()[2] + np.where(np.isfinite(depth), depth, 0.0) * up
    base = cloud & (z < lo[2] + 0.15 * (hi[2] - lo[2]))
    value = single.mean(axis=2)
    lit = cloud & ~base & (value > 0.25 * np.percentile(value[cloud], 90) if cloud.any() else False)
    return {"all": cloud, "lit": lit, "shadow": cloud & ~base & ~lit, "base": base}


def cycles_time_to(error: float, points: list[tuple[int, float, float]], seed_noise: float) -> dict:
    """Cycles' samples and time to reach the engine's relative RMSE ``error`` against the reference, from
    (samples, rmse, seconds) at a few sample counts.  Both errors hold the reference's own noise (seed_noise /
    sqrt 2, two references differing by seed_noise), taken out in quadrature before they are compared; Cycles'
    own error is a * samples^-1/2, its time t0 (loading, building) + k * samples."""
    samples, rmse, seconds = (np.array(c, float) for c in zip(*points))
    floor = seed_noise ** 2 / 2.0
    own = np.sqrt(np.maximum(rmse ** 2 - floor, 1e-12))
    a = float(np.exp(np.mean(np.log(own) + 0.5 * np.log(samples))))
    k, t0 = (float(v) for v in np.polyfit(samples, seconds, 1))
    engine_own = error ** 2 - floor
    if engine_own <= 0.0:           # the engine's error is within the reference's noise: not measurable here
        return {"cycles_samples_to_equal_rmse": None, "cycles_seconds_to_equal_rmse": None}
    n = (a / np.sqrt(engine_own)) ** 2
    return {"cycles_samples_to_equal_rmse": float(n), "cycles_seconds_to_equal_rmse": max(t0, 0.0) + k * n,
            "cycles_sampling_seconds_to_equal_rmse": k * n}


def picture(path: Path, images: list[np.ndarray]) -> None:
    from PIL import Image
    scale = 1.0 / max(np.percentile(images[-1], 99.5), 1e-9)
    strip = np.concatenate([np.clip(image.view_transform(i * scale * 0.6), 0.0, 1.0) for i in images], axis=1)
    Image.fromarray((strip[::-1] * 255).astype(np.uint8)).save(path)


def main(quick: bool = False, names: list[str] | None = None) -> None:
    work = Path(tempfile.mkdtemp(prefix="multigenre-bench-"))
    rows = []
    try:
        for scene in [SCENES[n] for n in names or SCENES]:
            path = write_vdb(scene, work)
            grids = grids_hash(path)
            volume = V.from_vdb(path)
            cam = camera(scene, volume)
            for light in LIGHTS:
                rows.append(measure(scene, light, path, grids, volume, cam, quick))
                print(json.dumps(rows[-1]), flush=True)
            if names is None and not quick:       # saved as it goes: the whole run takes about an hour
                (RESULTS / "cycles_clouds.json").write_text(json.dumps(rows, indent=1))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if names is None and not quick:
        plot(rows)
    table(rows)
    if not quick:
        converged_table(rows)


def measure(scene: Scene, light: str, path: Path, grids: str, volume: V.CloudVolume, cam: R.Camera,
            quick: bool) -> dict:
    samples = 64 if quick else scene.samples
    top = 64 if quick else 256
    convergence = ([0, 16, 64] if quick else [0, 16, 64, top]) if light == "side" else [0, top]
    if light == "side" and scene.name in FITTED and not quick:
        convergence.append(1024)
    refs = {b: cycles(path, grids, cam, light, b, samples, 1) for b in convergence}
    reference, ref_seconds = refs[top]
    paper, paper_s = engine(volume, cam, light, "paper", "default")
    cloud = paper.transmittance < 0.95
    masks = regions(cloud, paper.rgb, paper.depth, cam, volume)
    row = {"scene": scene.name, "light": light, "held_out": scene.name not in FITTED,
           "cycles_seconds": ref_seconds, "cloud_pixels": int(cloud.sum()),
           "cycles_seed_noise": compare(cycles(path, grids, cam, light, top, samples, 2)[0], reference, cloud)["rmse"],
           "cycles_mean_by_bounces": {str(b): float(refs[b][0].mean(axis=2)[cloud].mean()) for b in convergence},
           "paper_default": {**compare(paper.rgb, reference, cloud), "seconds": paper_s},
           # Cycles with 0 volume bounces is single scattering: the paper's model.
           "paper_default_against_cycles_single": compare(paper.rgb, refs[0][0], cloud)}
    converged = None
    if not quick:
        row["cycles_by_samples"] = []
        for n in (16, 64):
            rgb, seconds = cycles(path, grids, cam, light, top, n, 3)
            row["cycles_by_samples"].append((n, compare(rgb, reference, cloud)["rmse"], seconds))
        converged, row["path_tracer"] = converged_reference(path, grids, cam, light, cloud, top)
        row["paper_default"]["against_converged"] = compare(paper.rgb, converged, cloud)
    pictures = [paper.rgb]
    for quality in ("draft", "default", "high"):
        out, seconds = engine(volume, cam, light, "multiple", quality)
        cell = {"seconds": seconds, **compare(out.rgb, reference, cloud),
                # A block counts for a region when three quarters of its pixels are in it (and all are cloud).
                "regions": {k: compare(out.rgb, reference, m, 0.74, cloud)
                            for k, m in masks.items() if k != "all"}}
        if not quick:
            cell.update(cycles_time_to(cell["rmse"], row["cycles_by_samples"], row["cycles_seed_noise"]))
            cell["against_converged"] = compare(out.rgb, converged, cloud)
        row[f"multiple_{quality}"] = cell
        if quality == "default":
            pictures.append(out.rgb)
    picture(RESULTS / f"cycles_{scene.name}_{light}.png",
            pictures + [reference] + ([] if converged is None else [converged]))
    return row


def converged_reference(path: Path, grids: str, cam: R.Camera, light: str, cloud: np.ndarray,
                        top: int) -> tuple[np.ndarray, dict]:
    """The own path tracer's unbounded image, and how it stands against Cycles: its paths cut at Cycles' bounces
    against Cycles' mean there (do the two agree?), and Cycles at each bounce count against it (how far from
    converged is Cycles?); means over the cloud pixels."""
    converged, seconds = path_traced(path, grids, cam, light, None, PATH_TRACER_SAMPLES, 1)
    capped, _ = path_traced(path, grids, cam, light, top, PATH_TRACER_SAMPLES // 4, 2)
    second, _ = path_traced(path, grids, cam, light, None, PATH_TRACER_SAMPLES // 4, 3)
    def cloud_mean(rgb: np.ndarray) -> float:
        return float(rgb.mean(axis=2)[cloud].mean())
    mean = cloud_mean(converged)
    cycles_means = {b: cloud_mean(cycles(path, grids, cam, light, b, 64, 1)[0]) for b in (top, 1024)}
    info = {"mean": mean, "seconds": seconds, "samples": PATH_TRACER_SAMPLES,
            # Two renders of 1024 and 256 samples differ by sqrt(1 + 4) times the first's own noise.
            "noise": compare(second, converged, cloud)["rmse"] / np.sqrt(5.0),
            "capped_against_cycles": cloud_mean(capped) / cycles_means[top] - 1.0,
            "cycles_against": {str(b): m / mean - 1.0 for b, m in cycles_means.items()}}
    return converged, info


def pct(c: dict, key: str = "mean_error") -> str:
    """A table cell: a mean error signed, an RMSE not, "—" where a region had too few blocks."""
    return "—" if c.get(key) is None else f"{c[key]:+.0%}" if key == "mean_error" else f"{c[key]:.0%}"


def table(rows: list[dict]) -> None:
    print("| scene | light | Cycles mean by bounces | Cycles seed noise | paper | multiple draft | multiple default "
          "| default: lit / shadow / base (mean) | Cycles to equal RMSE |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        d = r["multiple_default"]
        bounces = " / ".join(f"{v:.4g}" for v in r["cycles_mean_by_bounces"].values())
        split = " / ".join(pct(d["regions"][k]) for k in ("lit", "shadow", "base"))
        equal, n = d.get("cycles_seconds_to_equal_rmse"), d.get("cycles_samples_to_equal_rmse")
        equal = "—" if equal is None else f"{n:.0f} samples, {equal:.1f} s ({equal / d['seconds']:.0f}×)"
        print(f"| {r['scene']}{'' if r['held_out'] else ' (fitted)'} | {r['light']} | {bounces} "
              f"({r['cycles_seconds']:.0f} s) | {pct(r, 'cycles_seed_noise')} | {pct(r['paper_default'])} / "
              f"{pct(r['paper_default'], 'rmse')} | {pct(r['multiple_draft'])} / {pct(r['multiple_draft'], 'rmse')} "
              f"| {pct(d)} / {pct(d, 'rmse')} ({d['seconds']:.1f} s) | {split} | {equal} |")


def converged_table(rows: list[dict]) -> None:
    print("| scene | light | path tracer: mean (s) | its noise | cut at 256 bounces against Cycles' | Cycles 256 / "
          "1024 bounces against it | paper | multiple draft | multiple default | multiple high |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        pt = r["path_tracer"]
        cyc = " / ".join(f"{v:+.1%}" for v in pt["cycles_against"].values())
        cells = " | ".join(f"{pct(r[k]['against_converged'])} / {pct(r[k]['against_converged'], 'rmse')}"
                           + (f" ({r[k]['seconds']:.1f} s)" if k == "multiple_high" else "")
                           for k in ("paper_default", "multiple_draft", "multiple_default", "multiple_high"))
        print(f"| {r['scene']}{'' if r['held_out'] else ' (fitted)'} | {r['light']} | {pt['mean']:.4g} "
              f"({pt['seconds']:.0f} s) | {pt['noise']:.0%} | {pt['capped_against_cycles']:+.1%} | {cyc} | {cells} |")


def plot(rows: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5), sharey=True)
    for ax, against in zip(axes, ("Cycles (256 bounces)", "the converged path tracer")):
        for (quality, marker), colour in zip((("draft", "s"), ("default", "o"), ("high", "^")), ("C0", "C1", "C2")):
            for held in (False, True):
                sel = [r[f"multiple_{quality}"] for r in rows if r["held_out"] == held]
                if against.startswith("the"):
                    sel = [c["against_converged"] for c in sel]
                ax.scatter([100 * c["mean_error"] for c in sel], [100 * c["rmse"] for c in sel], marker=marker,
                           facecolors="none" if held else colour, edgecolors=colour,
                           label=f"{quality}{' (held out: open)' if held else ' (fitted)'}")
        ax.axvspan(-5, 5, color="green", alpha=0.08)
        ax.axhline(10, color="grey", ls=":", lw=0.8)
        ax.set(xlabel=f"mean cloud radiance error against {against} (%)", title=f"against {against}")
    axes[0].set_ylabel("relative RMSE of 4×4 blocks (%)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(RESULTS / "cycles_clouds.png", dpi=110)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--scenes", help="comma-separated scene names (" + ", ".join(SCENES) + "); not saved")
    args = parser.parse_args()
    main(args.quick, args.scenes.split(",") if args.scenes else None)
