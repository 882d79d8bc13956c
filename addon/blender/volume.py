"""The Volume object that shows a baked sky."""
import os

import bpy

from ...node_groups import cloud_material

OBJECT_NAME = "Multigenre Sky"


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


def update(scene, settings, vdb_path, sequence=None):
    """Create or update the sky's Volume object to show ``vdb_path``; ``sequence`` = (first frame, count)
    plays the numbered files from that frame (the file numbered N shows at frame N)."""
    obj = settings.volume_object
    if obj is None or obj.type != "VOLUME" or obj.name not in bpy.data.objects:
        volume = bpy.data.volumes.new(OBJECT_NAME)
        obj = bpy.data.objects.new(OBJECT_NAME, volume)
        scene.collection.objects.link(obj)
        cloud_material.drive_object_scale(obj, scene)
        settings.volume_object = obj
    volume = obj.data
    volume.filepath = blend_path(vdb_path)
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
    return obj
