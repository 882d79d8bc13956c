"""A world and sun for Cycles that match the add-on's own engine.

The Sun light takes the sky settings' direction.  Its strength stays the irradiance above the atmosphere
(what the engine reads, and attenuates itself); its light nodes scale Cycles' sunlight by the air's
transmittance to the ground (strength and colour), which the engine ignores.  The world is Blender's
Sky Texture (multiple scattering,
no sun disc: the Sun light is the sun) scaled so that its zenith has the engine's zenith radiance, which
a tiny Cycles render of the world measures.  A Cycles render and an engine render of one scene then share
exposure and colour balance, up to the two sky models' differences away from the zenith.
"""
import math
import os
import tempfile

import bpy
import numpy as np
from bpy.props import BoolProperty
from mathutils import Vector

from ..core import bundled
from ..core.render import daylight
from ..core.sky import SUN_ANGULAR_RADIUS, Sun
from . import sun_position
from .sun_position import SUN_NAME

WORLD_NAME = "Multigenre Sky World"


def toward_sun(elevation_deg, azimuth_deg):
    return Vector(Sun(elevation_deg, azimuth_deg).direction())


def sun_object(scene, elevation_deg, azimuth_deg, irradiance):
    obj = bpy.data.objects.get(SUN_NAME)
    if obj is None or obj.type != "LIGHT" or obj.data.type != "SUN":
        obj = bpy.data.objects.new(SUN_NAME, bpy.data.lights.new(SUN_NAME, "SUN"))
    if obj.name not in scene.collection.all_objects:
        scene.collection.objects.link(obj)
    transmitted, colour = daylight.sun_at_ground(elevation_deg, azimuth_deg, 1.0)
    obj.data.energy, obj.data.color = irradiance, (1.0, 1.0, 1.0)
    obj.data.angle = 2.0 * SUN_ANGULAR_RADIUS
    obj.data.use_nodes = True
    emission = next(n for n in obj.data.node_tree.nodes if n.bl_idname == "ShaderNodeEmission")
    emission.inputs["Color"].default_value = (*colour, 1.0)
    emission.inputs["Strength"].default_value = transmitted
    sun_position.aim(obj, Sun(elevation_deg, azimuth_deg).direction())
    return obj


def sky_world(elevation_deg, azimuth_deg, strength=1.0):
    world = bpy.data.worlds.get(WORLD_NAME) or bpy.data.worlds.new(WORLD_NAME)
    tree = world.node_tree
    tree.nodes.clear()
    sky = tree.nodes.new("ShaderNodeTexSky")
    sky.sky_type = "MULTIPLE_SCATTERING"
    sky.sun_disc = False
    sky.sun_elevation = math.radians(elevation_deg)
    sky.sun_rotation = math.radians(azimuth_deg)        # measured: 0 puts the sun at +y, 90 deg at +x
    sky.altitude = 0.0
    bg = tree.nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = strength
    out = tree.nodes.new("ShaderNodeOutputWorld")
    tree.links.new(sky.outputs["Color"], bg.inputs["Color"])
    tree.links.new(bg.outputs["Background"], out.inputs["Surface"])
    sky.location, bg.location, out.location = (-300, 0), (0, 0), (250, 0)
    return world


def render_world_radiance(world, direction, size=4, samples=8):
    """Linear RGB of ``world`` in one direction, from a tiny Cycles render in a throw-away scene."""
    scene = bpy.data.scenes.new("Multigenre calibration")
    cam = bpy.data.objects.new("calibration", bpy.data.cameras.new("calibration"))
    try:
        cam.data.lens = 500.0
        cam.rotation_euler = Vector(direction).to_track_quat("-Z", "Y").to_euler()
        scene.collection.objects.link(cam)
        scene.camera, scene.world = cam, world
        r = scene.render
        r.engine = "CYCLES"
        r.resolution_x = r.resolution_y = size
        r.resolution_percentage = 100
        r.image_settings.file_format = "OPEN_EXR"
        scene.cycles.samples, scene.cycles.device = samples, "CPU"
        scene.cycles.use_denoising = False         # the denoiser is not linear in the radiance
        with tempfile.TemporaryDirectory(prefix="multigenre-") as folder:
            path = os.path.join(folder, "world.exr")
            r.filepath = path
            bpy.ops.render.render(write_still=True, scene=scene.name)
            inp = bundled.openimageio().ImageInput.open(path)
            rgb = np.asarray(inp.read_image(0, 0, 0, 3, "float")).reshape(-1, 3).mean(axis=0)
            inp.close()
        return rgb
    finally:
        bpy.data.objects.remove(cam)
        bpy.data.scenes.remove(scene)


def luminance(rgb):
    return float(np.dot(rgb, (0.2126, 0.7152, 0.0722)))


def setup(scene, calibrate=True):
    """Sun light and world for ``scene`` from its sky settings; returns (sun object, world, world strength)."""
    irradiance = sun_position.irradiance()
    elevation, azimuth = sun_position.angles_deg(scene)
    sun = sun_object(scene, elevation, azimuth, irradiance)
    world = sky_world(elevation, azimuth, 1.0)
    strength = 1.0
    if calibrate:
        target = luminance(daylight.zenith_radiance(elevation, azimuth, irradiance))
        measured = luminance(render_world_radiance(world, (0.0, 0.0, 1.0)))
        strength = target / measured if measured > 0 else 1.0
        world.node_tree.nodes["Background"].inputs["Strength"].default_value = strength
    scene.world = world
    return sun, world, strength


class MULTIGENRE_OT_setup_world(bpy.types.Operator):
    bl_description = ("Add a Sun light and a Sky Texture world matched to the Multigenre Clouds engine (sun "
                     "direction, sunlight through the air, zenith brightness), so Cycles and EEVEE renders "
                     "compare with the engine's")
    bl_idname = "multigenre.setup_world"
    bl_label = "Match World and Sun"
    bl_options = {"REGISTER", "UNDO"}

    calibrate: BoolProperty(name="Match Brightness", default=True,
                            description="Scale the sky's strength so its zenith matches the engine's "
                                        "(a tiny Cycles render of the world, about a second)")

    def execute(self, context):
        sun, world, strength = setup(context.scene, self.calibrate)
        self.report({"INFO"}, f"Sun {sun.data.energy:.3g} W/m² above the air, sky strength {strength:.4g}")
        return {"FINISHED"}


classes = (MULTIGENRE_OT_setup_world,)
