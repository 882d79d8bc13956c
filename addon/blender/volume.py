"""The Volume object that shows a baked sky."""
import os

import bpy

from ...node_groups import cloud_material
from ..core import levels as sky_levels

OBJECT_NAME = "Multigenre Sky"
LEVEL_KEY = "multigenre_level"      # a level-of-detail child's level number (an ID property)


def blend_path(path):
    """A path as the .blend should store it: relative ('//...') when the file is saved."""
    if bpy.data.filepath:
        try:
            return bpy.path.relpath(path)
        except ValueError:  # another drive
            return path
    return path


def unsaved_folder():
    """Where a bake of an unsaved file goes: the extension's user folder (kept across sessions and upgrades),
    not the process's working folder."""
    package = __package__.rpartition(".addon.")[0]
    try:
        return bpy.utils.extension_path_user(package, path="unsaved_bakes", create=True)
    except ValueError:                          # not installed as an extension
        return os.path.join(bpy.app.tempdir or os.path.abspath("."), "multigenre_unsaved_bakes")


def output_path(settings):
    """Absolute path of the bake output (see ``resolve``)."""
    return resolve(settings.output_path)


def resolve(path):
    """An output path made absolute; in an unsaved file a relative ('//') path resolves against
    ``unsaved_folder()``."""
    if path.startswith("//") and not bpy.data.filepath:
        return os.path.join(unsaved_folder(), path[2:])
    return bpy.path.abspath(path)


def sequence_pattern(path):
    """The numbered file pattern of a frame-range bake: ``sky.vdb`` -> ``sky_####.vdb``."""
    if "#" in os.path.basename(path):
        return path
    stem, ext = os.path.splitext(path)
    return f"{stem}_####{ext or '.vdb'}"


def update(scene, settings, vdb_path, sequence=None, levels=0):
    """Create or update the sky's Volume object to show ``vdb_path``; ``sequence`` = (first frame, count)
    plays the numbered files from that frame (the file numbered N shows at frame N).  A bake with ``levels``
    levels of detail beyond level 0 shows each in a Volume object of its own, a child of the sky's (so they move
    with it); children left from a bake with more levels are removed."""
    obj = settings.volume_object
    if obj is None or obj.type != "VOLUME" or obj.name not in bpy.data.objects:
        volume = bpy.data.volumes.new(OBJECT_NAME)
        obj = bpy.data.objects.new(OBJECT_NAME, volume)
        scene.collection.objects.link(obj)
        cloud_material.drive_object_scale(obj, scene)
        settings.volume_object = obj
    _show(scene, obj, vdb_path, sequence)
    children = {child.get(LEVEL_KEY): child for child in obj.children if child.get(LEVEL_KEY)}
    for number in range(1, levels + 1):
        child = children.pop(number, None)
        if child is None or child.type != "VOLUME":
            name = f"{OBJECT_NAME} LOD{number}"
            child = bpy.data.objects.new(name, bpy.data.volumes.new(name))
            for collection in obj.users_collection:
                collection.objects.link(child)
            child.parent = obj
            child[LEVEL_KEY] = number
        _show(scene, child, str(sky_levels.level_path(vdb_path, number)), sequence)
    for child in children.values():
        data = child.data
        bpy.data.objects.remove(child)
        if data is not None and data.users == 0:
            bpy.data.volumes.remove(data)
    return obj


def _show(scene, obj, vdb_path, sequence):
    """Point a Volume object at a file or a sequence, load it, give it the cloud material."""
    volume = obj.data
    volume.filepath = blend_path(vdb_path)
    cloud_material.render_every_voxel(volume)
    volume.is_sequence = sequence is not None
    if sequence is not None:
        first, count = sequence
        volume.frame_start, volume.frame_duration = first, count
        volume.frame_offset = first - 1         # file number = frame - frame_start + 1 + offset = frame
        volume.sequence_mode = "CLIP"
    volume.grids.unload()
    if sequence is None and not volume.grids.load():
        raise RuntimeError(f"Blender could not load {vdb_path}: {volume.grids.error_message}")
    if sequence is not None:
        # The original datablock has no frame of its own; the evaluated one loads the current frame's file.
        depsgraph = bpy.context.evaluated_depsgraph_get()
        depsgraph.update()
        grids = obj.evaluated_get(depsgraph).data.grids
        if first <= scene.frame_current < first + count and not grids.load():
            raise RuntimeError(f"Blender could not load {grids.frame_filepath}: {grids.error_message}")
    material = cloud_material.build(scene)
    if material.name not in volume.materials:
        volume.materials.clear()
        volume.materials.append(material)
