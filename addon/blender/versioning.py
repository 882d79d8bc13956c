"""Files saved by older versions of the add-on open as they were saved (like Blender's own versioning code).

Each scene's sky settings record ``file_version`` when the file is saved; on load, older settings are upgraded
once.  Version 2 stores the sun angles in radians (Blender's angle unit; they were degrees), gives new scenes
10 s a frame (older files keep the 1 h they were made with) and names the node sky's modifier "Multigenre Sky
Nodes" (it had the same name as the volume object and the engine)."""
import math

import bpy

from . import node_sky
from .properties import FILE_VERSION

OLD_MODIFIER_NAME = "Multigenre Sky"
OLD_HOURS_PER_FRAME = 1.0


def upgrade(scene):
    """Bring one scene's settings to FILE_VERSION; returns whether anything was old."""
    if not scene.is_property_set("multigenre_sky"):
        return False            # never used the add-on (reading the settings would create them)
    s = scene.multigenre_sky
    if s.file_version >= FILE_VERSION:
        return False
    for name in ("sun_elevation", "sun_azimuth"):
        if s.is_property_set(name):
            setattr(s, name, math.radians(getattr(s, name)))
    if not s.is_property_set("hours_per_frame"):
        s.hours_per_frame = OLD_HOURS_PER_FRAME
    s.file_version = FILE_VERSION
    return True


def rename_node_sky_modifiers():
    """Renaming through RNA also moves the drivers and keys that name the modifier."""
    for obj in bpy.data.objects:
        mod = obj.modifiers.get(OLD_MODIFIER_NAME)
        if mod is not None and mod.type == "NODES" and node_sky.MODIFIER_NAME not in obj.modifiers:
            mod.name = node_sky.MODIFIER_NAME


@bpy.app.handlers.persistent
def upgrade_on_load(_filepath=None):
    if any([upgrade(scene) for scene in bpy.data.scenes]):
        rename_node_sky_modifiers()


@bpy.app.handlers.persistent
def stamp_on_save(_filepath=None):
    for scene in bpy.data.scenes:
        if scene.is_property_set("multigenre_sky"):
            scene.multigenre_sky.file_version = FILE_VERSION


def register():
    bpy.app.handlers.load_post.append(upgrade_on_load)
    bpy.app.handlers.save_pre.append(stamp_on_save)


def unregister():
    for handlers, fn in ((bpy.app.handlers.load_post, upgrade_on_load), (bpy.app.handlers.save_pre, stamp_on_save)):
        if fn in handlers:
            handlers.remove(fn)
