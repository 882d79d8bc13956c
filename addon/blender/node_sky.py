"""The sky as live Geometry Nodes: a Volume object whose modifier is the sky group of the scene's settings."""
import bpy

from ...node_groups import cloud_material, library, sky_group
from . import sky_bridge

OBJECT_NAME = "Multigenre Node Sky"
MODIFIER_NAME = "Multigenre Sky Nodes"


def sky_tree(obj):
    """The sky group driving a node-sky object, or None."""
    mod = obj.modifiers.get(MODIFIER_NAME) if obj is not None else None
    return mod.node_group if mod is not None and mod.type == "NODES" else None


def drive_elapsed_time(obj, tree, scene):
    """Elapsed Time (s) follows the frame: (frame - frame_start) x hours per frame x 3600."""
    ident = tree.interface.items_tree["Elapsed Time (s)"].identifier
    path = f'modifiers["{MODIFIER_NAME}"]["{ident}"]'
    obj.driver_remove(path)
    driver = obj.driver_add(path).driver
    driver.type = "SCRIPTED"
    for name, data_path in (("start", "frame_start"), ("hours", "multigenre_sky.hours_per_frame")):
        var = driver.variables.new()
        var.name, var.type = name, "SINGLE_PROP"
        var.targets[0].id_type, var.targets[0].id = "SCENE", scene
        var.targets[0].data_path = data_path
    driver.expression = "(frame - start) * hours * 3600"


def create(scene, settings):
    """Build the sky group for the settings and show it on the node-sky Volume object (created if needed)."""
    sky = sky_bridge.to_sky(settings, name=scene.name, scene=scene, frame=scene.frame_start)
    tree = sky_group.build_sky_group(sky)
    obj = settings.node_sky_object
    if obj is None or obj.type != "VOLUME" or obj.name not in bpy.data.objects:
        obj = bpy.data.objects.new(OBJECT_NAME, bpy.data.volumes.new(OBJECT_NAME))
        scene.collection.objects.link(obj)
        cloud_material.drive_object_scale(obj, scene)
        settings.node_sky_object = obj
    cloud_material.render_every_voxel(obj.data)         # the sky group stores its grids into this Volume
    mod = obj.modifiers.get(MODIFIER_NAME) or obj.modifiers.new(MODIFIER_NAME, "NODES")
    mod.node_group = tree
    drive_elapsed_time(obj, tree, scene)
    material = cloud_material.build(scene)
    if material.name not in obj.data.materials:
        obj.data.materials.clear()
        obj.data.materials.append(material)
    return obj


def sky_of(scene, settings, frame=None, **kw):
    """The core Sky that the node-sky object shows now (its node values over the scene's settings)."""
    tree = sky_tree(settings.node_sky_object)
    if tree is None:
        raise ValueError("there is no node sky: use 'Add Node Sky' first")
    return sky_group.sky_from_group(tree, sky_bridge.to_sky(settings, name=scene.name, scene=scene, frame=frame,
                                                             **kw))


class MULTIGENRE_OT_add_node_sky(bpy.types.Operator):
    bl_description = ("Show the sky live with Geometry Nodes: a Volume object whose modifier evaluates the "
                     "genres' node groups (preview voxels in the viewport, final voxels in renders)")
    bl_idname = "multigenre.add_node_sky"
    bl_label = "Add Node Sky"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        try:
            obj = create(context.scene, context.scene.multigenre_sky)
        except ValueError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"{obj.name}: edit the genres in the Geometry Nodes editor; Bake uses the node values")
        return {"FINISHED"}


class MULTIGENRE_OT_add_asset_library(bpy.types.Operator):
    """Add the add-on's node-group folder to Preferences > File Paths > Asset Libraries (only when you click)"""
    bl_idname = "multigenre.add_asset_library"
    bl_label = "Add Node Asset Library"

    def execute(self, context):
        folder = str(library.HERE)
        libraries = context.preferences.filepaths.asset_libraries
        if any(bpy.path.abspath(lib.path).rstrip("/") == folder for lib in libraries):
            self.report({"INFO"}, f"{folder} is already an asset library")
            return {"CANCELLED"}
        bpy.ops.preferences.asset_library_add(directory=folder)
        context.preferences.filepaths.asset_libraries[-1].name = "Multigenre Clouds"
        self.report({"INFO"}, f"Added {folder} as the asset library 'Multigenre Clouds'")
        return {"FINISHED"}


classes = (MULTIGENRE_OT_add_node_sky, MULTIGENRE_OT_add_asset_library)
