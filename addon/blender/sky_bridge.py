"""Between the scene's sky settings and ``core.sky.Sky``."""
import math

import bpy
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from ..core import sky as sky_mod
from . import sun_position


def image_coverage(image):
    """A Blender image's first channel as a coverage array, rows top to bottom (Blender stores bottom first)."""
    w, h = image.size
    if w == 0 or h == 0:
        raise ValueError(f"coverage image {image.name!r} has no pixels (is its file missing?)")
    buf = np.empty(w * h * image.channels, np.float32)
    image.pixels.foreach_get(buf)
    return buf.reshape(h, w, image.channels)[::-1, :, 0].astype(np.float64)


def domain(settings):
    """The settings' domain as a core Domain."""
    return sky_mod.Domain(x=tuple(settings.x_range), y=tuple(settings.y_range), z=tuple(settings.z_range),
                          voxel_size=settings.voxel_size, horizon_km=settings.horizon_km)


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


def settings_table(settings, scene):
    """The settings as a sky file's table (what ``core.sky.from_dict`` reads).  The coverage of a genre painted
    or keyed in images is left at 1.0: ``to_sky`` puts the arrays in, ``sky_file.save`` the image files."""
    data = {
        "name": scene.name, "seed": settings.seed,
        "animation": {"frame_start": scene.frame_start, "frame_end": max(scene.frame_start, scene.frame_end),
                      "start_hour": settings.start_hour, "hours_per_frame": settings.hours_per_frame},
        "domain": {"x": list(settings.x_range), "y": list(settings.y_range), "z": list(settings.z_range),
                   "voxel_size": settings.voxel_size, "horizon_km": settings.horizon_km},
        "sun": _sun_table(settings),
        "wind": {"velocity": list(settings.wind), "upper_velocity": list(settings.upper_wind)},
        "bake": {"memory_budget_gb": settings.memory_budget_gb},
        "genres": {},
    }
    for item in settings.genres:
        if not item.enabled:
            continue
        if item.key in data["genres"]:
            raise sky_mod.SkyFileError(f"genre {item.key!r} is listed twice; remove one")
        entry = {name: getattr(item, name) for name in item.parameter_names()}
        entry["density"] = item.density
        if item.use_own_wind:
            entry["wind"] = list(item.wind)
        if item.genre == "cumulonimbus" and len(item.cells):
            entry["cells"] = [list(c.location) for c in item.cells]
        if item.coverage_source == "CONSTANT":
            entry["coverage"] = item.coverage_value
        elif item.coverage_source == "PROCEDURAL":
            entry["coverage"] = {"source": "procedural", "amount": item.coverage_amount,
                                 "scale_m": item.coverage_scale}
        else:
            entry["coverage"] = 1.0
        data["genres"][item.key] = entry
    return data


def to_sky(settings, name="sky", scene=None, frame=None, images=None, terrain=None):
    """A core Sky from ``scene.multigenre_sky`` at ``frame`` (default: the current frame).

    Raises SkyFileError with the property's name on bad values.  ``images`` (a dict) caches coverage
    arrays by image name and ``terrain`` a height array, across the frames of a range bake."""
    scene = scene or bpy.context.scene
    frame = scene.frame_current if frame is None else frame
    images = {} if images is None else images
    data = settings_table(settings, scene)
    data["name"] = name
    sky = sky_mod.from_dict(data)
    sky.frame = frame
    for n, item in enumerate(settings.genres):
        if not item.enabled:
            continue
        layer = sky.layer(item.key)
        path, value = ((f"multigenre_sky.genres[{n}].wind", item.wind) if item.use_own_wind
                       else ("multigenre_sky.wind", settings.wind))
        layer.shift = _wind_shift(scene, path, tuple(value), sky.animation, frame)
        if item.coverage_source in ("IMAGE", "KEYS"):
            layer.coverage = _coverage_maps(item, images)
    if settings.terrain_object is not None:
        sky.terrain.source = "array"
        sky.terrain.filter_radius_m = settings.terrain_filter_radius
        sky.terrain.array = terrain if terrain is not None else terrain_heights(
            settings.terrain_object, sky.domain, scene.unit_settings.scale_length,
            bpy.context.evaluated_depsgraph_get())
    return sky


def _sun_table(settings):
    where = sun_position.place(settings)
    if where is None:
        return {"elevation_deg": math.degrees(settings.sun_elevation),
                "azimuth_deg": math.degrees(settings.sun_azimuth)}
    return {"latitude_deg": round(where.latitude_deg, 6), "longitude_deg": round(where.longitude_deg, 6),
            "date": where.date, "utc_offset_h": where.utc_offset_h}


def _coverage_maps(item, images):
    """The Coverage of an Image or Keyed Images genre, with its map extent."""
    def array(image, what):
        if image is None:
            raise sky_mod.SkyFileError(f"genre {item.key!r}: {what} has no image; set one or remove it")
        if image.name not in images:
            images[image.name] = image_coverage(image)
        return images[image.name]

    cov = sky_mod.Coverage(source="array", outside=item.map_outside.lower())
    if item.use_map_extent:
        cov.extent_x, cov.extent_y = tuple(item.map_extent_x), tuple(item.map_extent_y)
        for axis, (lo, hi) in (("x", cov.extent_x), ("y", cov.extent_y)):
            if not lo < hi:
                raise sky_mod.SkyFileError(f"genre {item.key!r}: map extent {axis} must increase, got {lo:g}, {hi:g}")
    if item.coverage_source == "IMAGE":
        cov.array = array(item.coverage_image, "coverage 'Image'")
        return cov
    if not len(item.coverage_keys):
        raise sky_mod.SkyFileError(f"genre {item.key!r}: coverage is 'Keyed Images' but it has no keys; add one")
    cov.source, cov.interpolation = "keys", item.interpolation.lower()
    cov.keys = [sky_mod.CoverageKey(frame=k.frame, array=array(k.image, f"the key at frame {k.frame}"))
                for k in item.coverage_keys]
    sky_mod.check_key_order(cov.keys, f"genre {item.key!r}: coverage keys")
    sizes = {k.image.name: tuple(k.image.size) for k in item.coverage_keys}
    if len(set(sizes.values())) > 1:
        listed = ", ".join(f"{n} {w}x{h}" for n, (w, h) in sizes.items())
        raise sky_mod.SkyFileError(f"genre {item.key!r}: the key images must have one size, got {listed}")
    return cov


def _fcurve(scene, data_path, index):
    ad = scene.animation_data
    if ad is None or ad.action is None:
        return None
    from bpy_extras import anim_utils
    bag = anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot)
    return bag.fcurves.find(data_path, index=index) if bag is not None else None


def _wind_shift(scene, data_path, value, animation, frame, substeps=4):
    """Metres the wind has carried a genre from the first frame to ``frame``: the wind integrated over time
    (trapezoids, ``substeps`` per frame) when it is keyed, else wind * elapsed time."""
    out = []
    for index in range(2):
        fc = _fcurve(scene, data_path, index)
        if fc is None:
            out.append(value[index] * animation.elapsed_s(frame))
            continue
        n = max(1, int(round(abs(frame - animation.frame_start) * substeps)))
        ts = np.linspace(animation.frame_start, frame, n + 1)
        w = np.array([fc.evaluate(t) for t in ts])
        out.append(float(np.sum((w[1:] + w[:-1]) / 2 * np.diff(ts))) * animation.hours_per_frame * 3600.0)
    return tuple(out)


def from_sky(sky, settings, load_image):
    """Fill ``scene.multigenre_sky`` from a core Sky (``load_image(path)`` returns a bpy Image)."""
    d = sky.domain
    settings.seed = sky.seed
    settings.x_range, settings.y_range, settings.z_range = d.x, d.y, d.z
    settings.voxel_size = d.voxel_size
    settings.horizon_km = d.horizon_km
    settings.sun_elevation = math.radians(sky.sun.elevation_deg)
    settings.sun_azimuth = math.radians(sky.sun.azimuth_deg)
    place = sky.sun.place
    if place is not None:
        settings.latitude, settings.longitude = math.radians(place.latitude_deg), math.radians(place.longitude_deg)
        settings.date = (place.date.year, place.date.month, place.date.day)
        settings.utc_offset = place.utc_offset_h
    settings.use_sun_position = place is not None
    settings.wind = sky.wind.velocity
    settings.upper_wind = sky.wind.upper_velocity
    settings.start_hour = sky.animation.start_hour
    settings.hours_per_frame = sky.animation.hours_per_frame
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
        if layer.wind is not None:
            item.use_own_wind, item.wind = True, layer.wind
        cov = layer.coverage
        if cov.extent_x is not None:
            item.use_map_extent = True
            item.map_extent_x, item.map_extent_y = cov.extent_x, cov.extent_y
        item.map_outside = cov.outside.upper()
        if cov.source == "constant":
            item.coverage_source, item.coverage_value = "CONSTANT", cov.value
        elif cov.source == "procedural":
            item.coverage_source = "PROCEDURAL"
            item.coverage_amount, item.coverage_scale = cov.amount, cov.scale_m
        elif cov.source == "keys":
            item.coverage_source, item.interpolation = "KEYS", cov.interpolation.upper()
            for key in cov.keys:
                k = item.coverage_keys.add()
                k.frame, k.image = int(round(key.frame)), load_image(key.image)
        else:
            item.coverage_source, item.coverage_image = "IMAGE", load_image(cov.image)
