"""Operators: the scripting interface of the add-on inside Blender."""
import threading

import bpy
from bpy.props import StringProperty

from ..core import bake as bake_mod
from ..core import sky as sky_mod
from ..core import vdb
from . import sky_bridge, volume


class MULTIGENRE_OT_load_sky(bpy.types.Operator):
    """Load a sky description file (.toml) into the scene's sky settings"""
    bl_idname = "multigenre.load_sky"
    bl_label = "Load Sky File"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.toml", options={"HIDDEN"})

    def execute(self, context):
        try:
            sky = sky_mod.load(bpy.path.abspath(self.filepath))
        except sky_mod.SkyFileError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        sky_bridge.from_sky(sky, context.scene.multigenre_sky,
                            lambda path: bpy.data.images.load(str(path), check_existing=True))
        return {"FINISHED"}

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}


class MULTIGENRE_OT_add_genre(bpy.types.Operator):
    """Add a genre to the sky, with its default parameters"""
    bl_idname = "multigenre.add_genre"
    bl_label = "Add Genre"
    bl_options = {"REGISTER", "UNDO"}

    genre: bpy.props.EnumProperty(name="Genre", items=lambda self, ctx: [
        (g, g.capitalize(), "") for g in sky_mod.genre_table.modelled_genres()])

    def execute(self, context):
        settings = context.scene.multigenre_sky
        item = settings.genres.add()
        item.genre = self.genre
        item.reset_parameters()
        settings.active_genre = len(settings.genres) - 1
        return {"FINISHED"}


class MULTIGENRE_OT_remove_genre(bpy.types.Operator):
    """Remove the active genre from the sky"""
    bl_idname = "multigenre.remove_genre"
    bl_label = "Remove Genre"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return len(context.scene.multigenre_sky.genres) > 0

    def execute(self, context):
        settings = context.scene.multigenre_sky
        settings.genres.remove(settings.active_genre)
        settings.active_genre = max(0, min(settings.active_genre, len(settings.genres) - 1))
        return {"FINISHED"}


class MULTIGENRE_OT_bake(bpy.types.Operator):
    """Bake the scene's sky to an OpenVDB file and show it in a Volume object (Esc cancels)"""
    bl_idname = "multigenre.bake"
    bl_label = "Bake Sky"
    bl_options = {"REGISTER", "UNDO"}

    def _prepare(self, context):
        settings = context.scene.multigenre_sky
        try:
            sky = sky_bridge.to_sky(settings, name=context.scene.name, scene=context.scene)
        except (sky_mod.SkyFileError, ValueError) as exc:
            self.report({"ERROR"}, str(exc))
            return None
        return sky, volume.output_path(settings)

    def _finish(self, context, path, result):
        try:
            volume.update(context.scene, context.scene.multigenre_sky, path)
        except RuntimeError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        for w in result.warnings:
            self.report({"WARNING"}, w)
        s = result.stats
        self.report({"INFO"}, f"Baked {s['voxels_active']} voxels in {s['seconds']:.1f} s to {path}")
        return {"FINISHED"}

    def execute(self, context):
        prepared = self._prepare(context)
        if prepared is None:
            return {"CANCELLED"}
        sky, path = prepared
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            result = bake_mod.bake(sky, progress=lambda f, m: wm.progress_update(int(100 * f)))
            vdb.write(result, path)
        except (bake_mod.BakeRefused, ValueError, OSError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        return self._finish(context, path, result)

    # Interactive: bake on a worker thread (no bpy there), poll it from a timer, Esc cancels.
    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)
        prepared = self._prepare(context)
        if prepared is None:
            return {"CANCELLED"}
        sky, self._path = prepared
        self._cancel = threading.Event()
        self._state = {"fraction": 0.0, "result": None, "error": None}

        def work():
            try:
                result = bake_mod.bake(sky, progress=lambda f, m: self._state.update(fraction=f),
                                       should_cancel=self._cancel.is_set)
                vdb.write(result, self._path)
                self._state["result"] = result
            except BaseException as exc:  # reported on the main thread
                self._state["error"] = exc

        self._thread = threading.Thread(target=work, daemon=True)
        self._thread.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._cancel.set()
        if event.type != "TIMER":
            return {"RUNNING_MODAL"}
        wm = context.window_manager
        wm.progress_update(int(100 * self._state["fraction"]))
        context.workspace.status_text_set(f"Baking sky: {100 * self._state['fraction']:.0f}%  (Esc to cancel)")
        if self._thread.is_alive():
            return {"RUNNING_MODAL"}
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)
        error = self._state["error"]
        if isinstance(error, bake_mod.BakeCancelled):
            self.report({"WARNING"}, "Bake cancelled; nothing was written")
            return {"CANCELLED"}
        if error is not None:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        return self._finish(context, self._path, self._state["result"])


classes = (MULTIGENRE_OT_load_sky, MULTIGENRE_OT_add_genre, MULTIGENRE_OT_remove_genre, MULTIGENRE_OT_bake)
