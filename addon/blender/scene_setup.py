"""What a scene needs to show a sky on its first render: the sky file's camera, sun and render settings, a clip
end beyond the sky, an exposure for the engine's radiance, and enough Cycles volume bounces for white clouds."""
import math

import bpy
import numpy as np
from mathutils import Matrix

from . import sun_position
from .sun_position import SUN_NAME

CAMERA_NAME = "Multigenre Camera"
CYCLES_VOLUME_BOUNCES = 16      # Cycles' default of 0 renders clouds dark; 16 carries most of their light
ENGINE_EXPOSURE = 3.0           # the command line's fixed x8 (core/render/image.py: view_transform)


def _object(scene, name, data):
    obj = bpy.data.objects.get(name)
    if obj is None:
        obj = bpy.data.objects.new(name, data)
    if obj.name not in scene.collection.all_objects:
        scene.collection.objects.link(obj)
    return obj


def camera(scene, sky):
    """The sky's [camera] as the scene camera (made when the scene has none; the default looks at the domain
    from the south); a camera of the scene's own keeps its framing when the sky file gives no position.  Either
    way the clip end reaches past the sky."""
    s = scene.unit_settings.scale_length
    c = sky.camera.for_domain(sky.domain)
    cam = scene.camera
    if cam is None or cam.type != "CAMERA":
        cam = _object(scene, CAMERA_NAME, bpy.data.cameras.new(CAMERA_NAME))
        scene.camera = cam
        place = True
    else:
        place = sky.camera.position is not None
    if place:
        cam.matrix_world = Matrix.Translation([v / s for v in c.position]) @ Matrix(
            c.world_rotation().tolist()).to_4x4()
        cam.data.lens, cam.data.sensor_width = c.focal_mm, c.sensor_mm
    position = np.array(cam.matrix_world.translation) * s
    cam.data.clip_end = max(cam.data.clip_end, far_distance(sky, position) / s)
    return cam


def far_distance(sky, position):
    """Metres from ``position`` to the domain's farthest corner, with a margin."""
    d = sky.domain
    corners = np.array([[x, y, z] for x in d.x for y in d.y for z in d.z])
    return 1.5 * float(np.linalg.norm(corners - np.asarray(position, float), axis=1).max())


def sun(scene, sky):
    """A Sun light pointing as the sky's [sun] says, strength its irradiance (the engine reads it so)."""
    light = bpy.data.objects.get(SUN_NAME)
    if light is None or light.type != "LIGHT" or light.data.type != "SUN":
        light = _object(scene, SUN_NAME, bpy.data.lights.new(SUN_NAME, "SUN"))
    elif light.name not in scene.collection.all_objects:
        scene.collection.objects.link(light)
    light.data.energy = sky.sun.irradiance
    light.data.angle = 2.0 * sky.sun.angular_radius
    sun_position.aim(light, sky.current_sun.direction())
    return light


def render_settings(scene, sky):
    """The sky's [render] table into the engine's settings, the engine's exposure, and Cycles' volume bounces."""
    r, p = sky.render, scene.multigenre_render
    p.mode, p.quality, p.scattering = r.mode.upper(), r.quality.upper(), r.scattering.upper()
    p.curvature = r.curvature.upper()
    p.phase, p.droplet_diameter, p.g = r.phase.upper(), r.droplet_diameter_um, r.g
    p.atmosphere, p.ambient, p.ground_albedo = r.atmosphere, r.ambient, r.ground_albedo
    if scene.render.engine not in ("CYCLES", "MULTIGENRE_SKY"):
        scene.render.engine = "MULTIGENRE_SKY"      # EEVEE and Workbench do not render the sky itself
    scene.view_settings.view_transform = "AgX"
    scene.view_settings.exposure = ENGINE_EXPOSURE + r.exposure_ev + math.log2(1.0 / max(sky.sun.irradiance, 1e-9))
    cycles = getattr(scene, "cycles", None)
    if cycles is not None:
        cycles.volume_bounces = max(cycles.volume_bounces, CYCLES_VOLUME_BOUNCES)
        cycles.max_bounces = max(cycles.max_bounces, CYCLES_VOLUME_BOUNCES)


def prepare(scene, sky):
    """Everything above; returns what it set, for the operator's report."""
    camera(scene, sky)
    sun(scene, sky)
    render_settings(scene, sky)
    return (f"camera '{scene.camera.name}' (clip end {scene.camera.data.clip_end:.0f}), sun '{SUN_NAME}', "
            f"{scene.render.engine} with exposure {scene.view_settings.exposure:.1f}, Cycles volume bounces "
            f"{scene.cycles.volume_bounces if hasattr(scene, 'cycles') else 'n/a'}")
