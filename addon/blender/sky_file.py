"""Save Sky File: the scene's sky as a sky file (the inverse of Load Sky File), with its painted or keyed coverage
images and its terrain mesh's heights written as 16-bit PNG maps in a folder beside it."""
import math
from pathlib import Path

import bpy
import numpy as np
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper

from ..core import sky_writer
from . import scene_setup, sky_bridge, sun_position
from .engine import export
from .operators import report_error


def save(scene, path):
    """Write the sky file ``path`` (.toml) and its maps (``<name>_maps/``); returns the sky file's path."""
    path = Path(bpy.path.abspath(path))
    if path.suffix.lower() != ".toml":
        raise ValueError(f"a sky file ends in .toml, got {path.name}")
    settings = scene.multigenre_sky
    data = sky_bridge.settings_table(settings, scene)
    maps = _MapFolder(path)
    for item in settings.genres:
        if item.enabled and item.coverage_source in ("IMAGE", "KEYS"):
            data["genres"][item.key]["coverage"] = _coverage_table(item, maps)
    if settings.terrain_object is not None:
        data["terrain"] = _terrain_table(scene, settings, maps)
    if scene.camera is not None and scene.camera.type == "CAMERA":
        data["camera"] = _camera_table(scene)
    irradiance = sun_position.irradiance()
    data["sun"]["irradiance"] = irradiance
    data["render"] = _render_table(scene, irradiance)
    written = maps.write_all()              # only once every table is made: a refused save writes nothing
    try:
        return sky_writer.write(path, _shortest(data))
    except BaseException:
        maps.remove(written)
        raise


def _shortest(value):
    """Blender keeps settings in float32: write 0.45, not 0.44999998807907104, where the float32 is the same."""
    if isinstance(value, dict):
        return {k: _shortest(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_shortest(v) for v in value]
    if isinstance(value, float) and math.isfinite(value) and float(np.float32(value)) == value:
        return float(str(np.float32(value)))
    return value


class _MapFolder:
    """Each image once, as ``<sky>_maps/<image name>.png``, paths relative to the sky file; ``write_all`` writes
    them."""

    def __init__(self, sky_path):
        self.base, self.folder, self.written = sky_path.parent, sky_path.parent / f"{sky_path.stem}_maps", {}
        self.pending = []           # (stem, values, value range)

    def coverage(self, image, what):
        if image is None:
            raise ValueError(f"{what} has no image; set one or remove it")
        if image.name not in self.written:
            stem = bpy.path.clean_name(Path(image.name).stem)       # "cirrus.png" (a loaded map) -> cirrus
            taken = set(self.written.values())
            unique = next(f"{stem}_{n}" if n else stem for n in range(len(taken) + 1)
                          if self._relative(f"{stem}_{n}" if n else stem) not in taken)
            self.written[image.name] = self.write(unique, sky_bridge.image_coverage(image))
        return self.written[image.name]

    def _relative(self, stem):
        return (self.folder / f"{stem}.png").relative_to(self.base).as_posix()

    def write(self, stem, values, value_range=(0.0, 1.0)):
        self.pending.append((stem, values, value_range))
        return self._relative(stem)

    def write_all(self):
        made = [] if self.folder.exists() else [self.folder]
        try:
            for stem, values, value_range in self.pending:
                file = self.folder / f"{stem}.png"
                if not file.exists():
                    made.append(file)
                sky_writer.write_map(file, values, value_range)
        except BaseException:
            self.remove(made)
            raise
        return made

    @staticmethod
    def remove(made):
        for path in reversed(made):
            if path.is_dir():
                path.rmdir() if not any(path.iterdir()) else None
            else:
                path.unlink(missing_ok=True)


def _coverage_table(item, maps):
    table = {"source": "image" if item.coverage_source == "IMAGE" else "keys",
             "outside": item.map_outside.lower()}
    if item.use_map_extent:
        table["extent_x"], table["extent_y"] = list(item.map_extent_x), list(item.map_extent_y)
    if item.coverage_source == "IMAGE":
        table["image"] = maps.coverage(item.coverage_image, f"genre {item.key!r}: coverage 'Image'")
    else:
        table["interpolation"] = item.interpolation.lower()
        table["keys"] = [{"frame": k.frame, "image": maps.coverage(k.image, f"genre {item.key!r}: the key at "
                                                                            f"frame {k.frame}")}
                         for k in item.coverage_keys]
    return table


def _terrain_table(scene, settings, maps):
    heights = sky_bridge.terrain_heights(settings.terrain_object, sky_bridge.domain(settings),
                                         scene.unit_settings.scale_length,
                                         bpy.context.evaluated_depsgraph_get())
    lo, hi = float(heights.min()), float(heights.max())
    hi = hi if hi > lo else lo + 1.0
    return {"source": "image", "image": maps.write("terrain", heights, (lo, hi)), "height_range": [lo, hi],
            "filter_radius_m": settings.terrain_filter_radius}


def _camera_table(scene):
    cam = export.camera(scene, scene.camera, 1, 1)
    euler = scene.camera.matrix_world.to_euler("XYZ")
    return {"type": cam.type, "position": list(cam.position), "rotation_deg": [math.degrees(a) for a in euler],
            "focal_mm": cam.focal_mm, "sensor_mm": cam.sensor_mm, "sensor_fit": cam.sensor_fit,
            "shift": list(cam.shift), "clip": list(cam.clip)}


def _render_table(scene, irradiance):
    p = scene.multigenre_render
    exposure = scene.view_settings.exposure - scene_setup.ENGINE_EXPOSURE + math.log2(max(irradiance, 1e-9))
    return {"mode": p.mode.lower(), "quality": p.quality.lower(), "scattering": p.scattering.lower(),
            "curvature": p.curvature.lower(), "phase": p.phase.lower(), "droplet_diameter_um": p.droplet_diameter,
            "g": p.g, "atmosphere": p.atmosphere, "ambient": p.ambient, "ground_albedo": list(p.ground_albedo),
            "exposure_ev": max(-30.0, min(30.0, exposure))}


class MULTIGENRE_OT_save_sky(bpy.types.Operator, ExportHelper):
    """Save the scene's sky as a sky file (.toml), with its coverage images and terrain as PNG maps beside it"""
    bl_idname = "multigenre.save_sky"
    bl_label = "Save Sky File"
    bl_options = {"REGISTER"}

    filename_ext = ".toml"
    filter_glob: StringProperty(default="*.toml", options={"HIDDEN"})

    def execute(self, context):
        try:
            written = save(context.scene, self.filepath)
        except (ValueError, OSError) as exc:
            report_error(self, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Saved {written}")
        return {"FINISHED"}


classes = (MULTIGENRE_OT_save_sky,)
