"""The scripting API, for a Python script in Blender (Text Editor, ``blender --python``) or headless ``bpy``:

    from bl_ext.user_default import multigenre_clouds as clouds     # the repository the extension is in
    clouds.load_sky("/path/to/quickstart.toml")
    clouds.bake("//clouds/sky.vdb")
    clouds.render("//sky.png")

Each function runs the add-on's operator on ``scene`` (default: the context's) and raises ``Error`` with the
operator's message where the operator reports an error (``bpy.ops`` itself would only return {'CANCELLED'})."""
import os

import bpy

from . import operators, sky_file


class Error(RuntimeError):
    """What the add-on reports as an error: a bad sky file or setting, a refused bake, a failed render."""


def _run(operator, scene, **props):
    try:
        with bpy.context.temp_override(scene=scene or bpy.context.scene):
            status = operator(**props)
    except RuntimeError as exc:                 # what bpy.ops raises when the operator reported an error
        raise Error(operators.last.error or str(exc)) from None
    if "FINISHED" not in status:
        raise Error(operators.last.error or f"{operator.idname_py()} did not finish: {sorted(status)}")


def load_sky(path, scene=None, setup_scene=True):
    """Load a sky file (.toml) as *Clouds → Load Sky File* does; with ``setup_scene`` also its camera, sun and
    render settings.  Returns the scene's sky settings (``scene.multigenre_sky``)."""
    _run(bpy.ops.multigenre.load_sky, scene, filepath=os.fspath(path), setup_scene=setup_scene)
    return (scene or bpy.context.scene).multigenre_sky


def bake(output=None, frames="current", scene=None, source="settings"):
    """Bake the sky to OpenVDB: ``frames`` "current" (one file) or "range" (the scene's frame range, numbered
    files); ``output`` sets the sky's Output path first (``//`` is the .blend's folder); ``source`` "settings"
    or "nodes" (the node sky).  Returns the paths written; the sky's Volume object shows them."""
    scene = scene or bpy.context.scene
    if output is not None:
        scene.multigenre_sky.output_path = os.fspath(output)
    _run(bpy.ops.multigenre.bake, scene, frames=frames.upper(), source=source.upper())
    return list(operators.last.paths)


def render(output, scene=None, animation=False, engine=None):
    """Render the scene's camera to ``output`` (``//`` is the .blend's folder; the file format is the scene's;
    for an animation put #### in the name) with ``engine`` ("MULTIGENRE_SKY", "CYCLES"; default: the scene's).
    Returns the image paths written; raises Error if the engine failed."""
    scene = scene or bpy.context.scene
    if engine is not None:
        scene.render.engine = engine
    scene.render.filepath = os.fspath(output)
    try:
        with bpy.context.temp_override(scene=scene):
            bpy.ops.render.render(write_still=not animation, animation=animation, scene=scene.name)
    except RuntimeError as exc:
        raise Error(str(exc).removeprefix("Error: ").strip()) from None
    if animation:
        return [os.path.abspath(bpy.path.abspath(scene.render.frame_path(frame=f)))
                for f in range(scene.frame_start, scene.frame_end + 1)]
    return [_still_path(scene)]


def _still_path(scene):
    """Where F12's Save (write_still) put the image: the path, its #### the frame, its extension added."""
    r = scene.render
    path = os.path.abspath(bpy.path.abspath(r.filepath))
    if "#" in os.path.basename(path):
        return os.path.abspath(bpy.path.abspath(r.frame_path(frame=scene.frame_current)))
    if r.use_file_extension and not path.lower().endswith(r.file_extension.lower()):
        path += r.file_extension
    return path


def save_sky(path, scene=None):
    """Write the scene's sky settings as a sky file (the inverse of load_sky); coverage images are saved as
    PNG maps beside it.  Returns the sky file's path."""
    try:
        return sky_file.save(scene or bpy.context.scene, os.fspath(path))
    except (ValueError, OSError) as exc:
        raise Error(str(exc)) from None
