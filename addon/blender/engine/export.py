"""The Blender scene as a render scene: camera, Sun light, Volume objects, all in metres."""
import os
import tempfile

import numpy as np

from ...core import sky as sky_mod
from ...core.render import phase as ph
from ...core.render import renderer as R
from ...core.render import volumes as vol
from .. import sun_position


def metres_per_unit(scene):
    return scene.unit_settings.scale_length


def camera(scene, obj, width, height):
    """The scene camera (perspective or panoramic equirectangular) in metres."""
    if obj is None or obj.type != "CAMERA":
        raise ValueError("the scene has no camera: add one and make it active (Scene properties > Camera)")
    data = obj.data
    m = np.array(obj.matrix_world)
    s = metres_per_unit(scene)
    rotation = m[:3, :3] / np.linalg.norm(m[:3, :3], axis=0)
    kind = "perspective"
    if data.type == "PANO" and getattr(data, "panorama_type", "") == "EQUIRECTANGULAR":
        kind = "equirectangular"
    elif data.type != "PERSP":
        raise ValueError(f"camera '{obj.name}': only perspective and equirectangular panoramic cameras are supported")
    fit = data.sensor_fit
    sensor = data.sensor_height if fit == "VERTICAL" else data.sensor_width
    return sky_mod.Camera(position=tuple(m[:3, 3] * s), rotation=rotation, type=kind, focal_mm=data.lens,
                          sensor_mm=sensor, sensor_fit=fit, shift=(data.shift_x, data.shift_y),
                          clip=(data.clip_start * s, data.clip_end * s))


def sun(scene, depsgraph):
    """The sun: the first Sun light (its +Z axis points at the sun, its strength is the irradiance), else the
    sky settings' Sun Elevation and Azimuth, so a sky without a light is lit as its settings say.  With Time and
    Place on, the place's sun at this frame gives the direction (the light's strength, colour and size stay)."""
    placed = scene.multigenre_sky.use_sun_position
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type == "LIGHT" and obj.data.type == "SUN":
            toward = (sky_mod.Sun(*sun_position.angles_deg(scene)).direction() if placed
                      else inst.matrix_world.to_3x3().col[2])
            return sky_mod.Sun.from_direction(toward, irradiance=obj.data.energy, color=tuple(obj.data.color),
                                              angular_radius=max(obj.data.angle / 2.0, 1e-4))
    return sky_mod.Sun(*sun_position.angles_deg(scene), irradiance=1.0)


def unrendered_lights(depsgraph):
    """Lights the engine does not render (it renders one sun): their names, for a warning."""
    names, suns = [], 0
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type == "LIGHT":
            if obj.data.type == "SUN" and suns == 0:
                suns += 1
            else:
                names.append(f"{obj.name} ({obj.data.type.lower()})")
    return names


def volumes(scene, depsgraph):
    """Every Volume object, read through its VDB file (grids made by nodes are saved to a temporary file)."""
    s = metres_per_unit(scene)
    to_metres = np.diag([s, s, s, 1.0])
    out = []
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type != "VOLUME":
            continue
        grids = obj.data.grids
        if not grids.load():
            raise ValueError(f"volume '{obj.name}': {grids.error_message}")
        if "density" not in {g.name for g in grids}:
            continue
        path = grids.frame_filepath
        tmp = None
        if not path or not os.path.exists(path):
            tmp = tempfile.NamedTemporaryFile(suffix=".vdb", delete=False).name
            grids.save(tmp)
            path = tmp
        try:
            scale = getattr(obj, "multigenre_volume", None)
            density_scale = scale.density_scale if scale is not None else 1.0
            volume = vol.from_vdb(path, world_from_file=to_metres @ np.array(inst.matrix_world),
                                  density_scale=density_scale, budget_gb=scene.multigenre_sky.memory_budget_gb)
            volume.warnings = [w.replace(str(path), f"volume '{obj.name}'") for w in volume.warnings]
            out.append(volume)
        finally:
            if tmp:
                os.unlink(tmp)
    return out


def settings(scene):
    p = scene.multigenre_render
    return R.RenderSettings(mode=p.mode.lower(), quality=p.quality.lower(), scattering=p.scattering.lower(),
                            phase=ph.Phase(p.phase.lower(), g=p.g, diameter_um=p.droplet_diameter),
                            atmosphere=p.atmosphere, ambient=p.ambient, ground=p.ground,
                            ground_albedo=tuple(p.ground_albedo), sun_disk=p.sun_disk,
                            curvature=p.curvature.lower())


def terrain(scene, depsgraph):
    """The sky settings' terrain mesh as a height field over the sky's domain (metres)."""
    settings = scene.multigenre_sky
    if settings.terrain_object is None:
        return None
    from .. import sky_bridge
    domain = sky_bridge.domain(settings)
    heights = sky_bridge.terrain_heights(settings.terrain_object, domain, metres_per_unit(scene), depsgraph)
    # terrain_heights samples cell centres: the height field's nodes are half a cell inside the domain.
    hx = (domain.x[1] - domain.x[0]) / heights.shape[1] / 2
    hy = (domain.y[1] - domain.y[0]) / heights.shape[0] / 2
    return sky_mod.Terrain(source="array", array=heights, extent_x=(domain.x[0] + hx, domain.x[1] - hx),
                           extent_y=(domain.y[0] + hy, domain.y[1] - hy))


def render_scene(scene, depsgraph, width, height):
    clouds = volumes(scene, depsgraph)
    return R.RenderScene(camera(scene, scene.camera.evaluated_get(depsgraph) if scene.camera else None, width,
                                height), sun(scene, depsgraph), clouds, terrain(scene, depsgraph),
                         levels=vol.levels_of(clouds))
