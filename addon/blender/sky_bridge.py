"""Between the scene's sky settings and ``core.sky.Sky``."""
import bpy
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from ..core import sky as sky_mod


def image_coverage(image):
    """A Blender image's first channel as a coverage array, rows top to bottom (Blender stores bottom first)."""
    w, h = image.size
    if w == 0 or h == 0:
        raise ValueError(f"coverage image {image.name!r} has no pixels (is its file missing?)")
    buf = np.empty(w * h * image.channels, np.float32)
    image.pixels.foreach_get(buf)
    return buf.reshape(h, w, image.channels)[::-1, :, 0].astype(np.float64)


def terrain_heights(obj, domain, metres_per_unit, depsgraph, resolution=256):
    """Heights (m) of a mesh object over the domain, rows top (+y) to bottom, by rays cast straight down.

    Columns where the ray misses the mesh are at sea level (0 m)."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mw = evaluated.matrix_world
        tree = BVHTree.FromPolygons([mw @ v.co for v in mesh.vertices], [tuple(p.vertices) for p in mesh.polygons])
    finally:
        evaluated.to_mesh_clear()
    nx, ny, _ = domain.shape()
    cols, rows = min(resolution, nx), min(resolution, ny)
    xs = np.linspace(domain.x[0], domain.x[1], cols + 1)[:-1] + (domain.x[1] - domain.x[0]) / cols / 2
    ys = np.linspace(domain.y[1], domain.y[0], rows + 1)[:-1] - (domain.y[1] - domain.y[0]) / rows / 2
    top = 1.0e7 / metres_per_unit
    heights = np.zeros((rows, cols))
    down = Vector((0.0, 0.0, -1.0))
    for r, y in enumerate(ys):
        for c, x in enumerate(xs):
            hit = tree.ray_cast(Vector((x / metres_per_unit, y / metres_per_unit, top)), down)[0]
            if hit is not None:
                heights[r, c] = hit.z * metres_per_unit
    return heights


def to_sky(settings, name="sky", scene=None):
    """A core Sky from ``scene.multigenre_sky``; raises SkyFileError with the property's name on bad values."""
    data = {
        "name": name, "seed": settings.seed,
        "domain": {"x": list(settings.x_range), "y": list(settings.y_range), "z": list(settings.z_range),
                   "voxel_size": settings.voxel_size},
        "sun": {"elevation_deg": settings.sun_elevation, "azimuth_deg": settings.sun_azimuth},
        "wind": {"velocity": list(settings.wind), "upper_velocity": list(settings.upper_wind)},
        "bake": {"memory_budget_gb": settings.memory_budget_gb},
        "genres": {},
    }
    arrays = {}
    for item in settings.genres:
        if not item.enabled:
            continue
        if item.key in data["genres"]:
            raise sky_mod.SkyFileError(f"genre {item.key!r} is listed twice; remove one")
        entry = {name: getattr(item, name) for name in item.parameter_names()}
        entry["density"] = item.density
        if item.genre == "cumulonimbus" and len(item.cells):
            entry["cells"] = [list(c.location) for c in item.cells]
        if item.coverage_source == "CONSTANT":
            entry["coverage"] = item.coverage_value
        elif item.coverage_source == "PROCEDURAL":
            entry["coverage"] = {"source": "procedural", "amount": item.coverage_amount,
                                 "scale_m": item.coverage_scale}
        else:
            if item.coverage_image is None:
                raise sky_mod.SkyFileError(f"genre {item.genre!r}: coverage is 'Image' but no image is set")
            arrays[item.key] = image_coverage(item.coverage_image)
            entry["coverage"] = 1.0
        data["genres"][item.key] = entry
    sky = sky_mod.from_dict(data)
    if settings.terrain_object is not None:
        scene = scene or bpy.context.scene
        sky.terrain.source = "array"
        sky.terrain.filter_radius_m = settings.terrain_filter_radius
        sky.terrain.array = terrain_heights(settings.terrain_object, sky.domain, scene.unit_settings.scale_length,
                                            bpy.context.evaluated_depsgraph_get())
    for genre, array in arrays.items():
        cov = sky.layer(genre).coverage
        cov.source, cov.array = "array", array
    return sky


def from_sky(sky, settings, load_image):
    """Fill ``scene.multigenre_sky`` from a core Sky (``load_image(path)`` returns a bpy Image)."""
    d = sky.domain
    settings.seed = sky.seed
    settings.x_range, settings.y_range, settings.z_range = d.x, d.y, d.z
    settings.voxel_size = d.voxel_size
    settings.sun_elevation, settings.sun_azimuth = sky.sun.elevation_deg, sky.sun.azimuth_deg
    settings.wind = sky.wind.velocity
    settings.upper_wind = sky.wind.upper_velocity
    settings.memory_budget_gb = sky.memory_budget_gb
    settings.genres.clear()
    for layer in sky.genres:
        item = settings.genres.add()
        item.genre = layer.genre
        item.species = layer.species or "NONE"
        for name, value in layer.params.items():
            setattr(item, name, value)
        item.density = layer.density
        for x, y in layer.cells:
            item.cells.add().location = (x, y)
        cov = layer.coverage
        if cov.source == "constant":
            item.coverage_source, item.coverage_value = "CONSTANT", cov.value
        elif cov.source == "procedural":
            item.coverage_source = "PROCEDURAL"
            item.coverage_amount, item.coverage_scale = cov.amount, cov.scale_m
        else:
            item.coverage_source, item.coverage_image = "IMAGE", load_image(cov.image)
