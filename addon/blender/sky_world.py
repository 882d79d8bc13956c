"""Sky as World: the engine's sky, clouds included, rendered to an equirectangular EXR that becomes the scene's
world (an Environment Texture), with the sun kept apart as the Multigenre Sun light, so that Cycles and EEVEE
scenes with their own geometry are lit by the sky the engine renders.

The picture is taken from the scene camera's position (or 2 m above the origin): the clouds lie where the camera
sees them.  The Sun light is not shadowed by the clouds in the picture; for that, render the sky's Volume
object too."""
import os

import bpy
import numpy as np
from bpy.props import EnumProperty, IntProperty, StringProperty

from ..core import sky as sky_mod
from ..core.render import image
from ..core.render import renderer as R
from . import sun_position, volume, world_setup
from .engine import export
from .operators import report_error

WORLD_NAME = "Multigenre Sky HDR"
# World from camera for the engine's equirectangular camera, so that its picture has the layout of Blender's
# equirectangular Environment Texture: the image centre looks along +x, the quarter to its right along -y
# (u = 0.5 - atan2(y, x) / 2 pi), the top row straight up.
BLENDER_EQUIRECT = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def viewpoint(scene):
    """Metres: the scene camera's position, else 2 m above the origin."""
    if scene.camera is not None:
        return tuple(np.array(scene.camera.matrix_world.translation) * export.metres_per_unit(scene))
    return (0.0, 0.0, 2.0)


def render_sky(scene, depsgraph, width, height, progress=None, should_cancel=None):
    """The engine's sky in every direction from ``viewpoint``, without the sun's disc (the Sun light is the sun)."""
    settings = export.settings(scene)
    settings.sun_disk = False
    camera = sky_mod.Camera(type="equirectangular", position=viewpoint(scene), rotation=BLENDER_EQUIRECT)
    render_scene = R.RenderScene(camera, export.sun(scene, depsgraph), export.volumes(scene, depsgraph),
                                 export.terrain(scene, depsgraph))
    return R.render(render_scene, settings, width, height, progress=progress, should_cancel=should_cancel)


def world_from_image(path):
    """A world whose background is the EXR at ``path`` (reloaded if it was loaded before)."""
    picture = bpy.data.images.load(path, check_existing=True)
    picture.reload()
    world = bpy.data.worlds.get(WORLD_NAME) or bpy.data.worlds.new(WORLD_NAME)
    tree = world.node_tree
    tree.nodes.clear()
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = picture
    texture.projection = "EQUIRECTANGULAR"
    background = tree.nodes.new("ShaderNodeBackground")
    out = tree.nodes.new("ShaderNodeOutputWorld")
    tree.links.new(texture.outputs["Color"], background.inputs["Color"])
    tree.links.new(background.outputs["Background"], out.inputs["Surface"])
    texture.location, background.location, out.location = (-300, 0), (0, 0), (250, 0)
    return world


class MULTIGENRE_OT_sky_as_world(bpy.types.Operator):
    bl_description = ("Render the engine's sky, clouds included, from the camera to an equirectangular EXR and "
                      "make it the scene's world, with the sun as the Multigenre Sun light, so Cycles and EEVEE "
                      "light the scene's own geometry with it")
    bl_idname = "multigenre.sky_as_world"
    bl_label = "Sky as World"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="Image", subtype="FILE_PATH", default="//sky_world.exr",
                             description="The equirectangular EXR written (linear radiance)")
    width: IntProperty(name="Width", min=16, max=16384, default=2048,
                       description="Width of the picture in pixels (its height is half)")
    quality: EnumProperty(name="Quality", description="The engine's quality preset for the picture", items=[
        ("SCENE", "Scene's", "The quality of the scene's render settings"),
        ("DRAFT", "Draft", "Quick, noisier"), ("DEFAULT", "Default", "Balanced"), ("HIGH", "High", "Slower")])

    def execute(self, context):
        scene = context.scene
        path = volume.resolve(self.filepath)
        if not path.lower().endswith(".exr"):
            report_error(self, f"the sky picture is an .exr file, got {os.path.basename(path)}")
            return {"CANCELLED"}
        quality = scene.multigenre_render.quality
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            if self.quality != "SCENE":
                scene.multigenre_render.quality = self.quality
            depsgraph = context.evaluated_depsgraph_get()
            out = render_sky(scene, depsgraph, self.width, self.width // 2,
                             progress=lambda f: wm.progress_update(int(100 * f)))
            image.write(out, path)
        except (ValueError, OSError) as exc:
            report_error(self, str(exc))
            return {"CANCELLED"}
        finally:
            scene.multigenre_render.quality = quality
            wm.progress_end()
        world_setup.sun_object(scene, *sun_position.angles_deg(scene), sun_position.irradiance())
        scene.world = world_from_image(path)
        self.report({"INFO"}, f"World from {path} ({out.stats['seconds']:.1f} s); sun: {sun_position.SUN_NAME}")
        return {"FINISHED"}


classes = (MULTIGENRE_OT_sky_as_world,)
