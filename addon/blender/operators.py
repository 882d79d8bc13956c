"""Operators: the add-on's actions inside Blender (``api.py`` wraps them for scripts)."""
import sys
import threading
from dataclasses import dataclass, field

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ..cli import ProgressLine
from ..core import bake as bake_mod
from ..core import sequence
from ..core import sky as sky_mod
from . import coverage_ops, first_run, node_sky, scene_setup, sky_bridge, terrain_mesh, volume


@dataclass
class Outcome:
    """What the last operator run reported as its error and wrote (``bpy.ops`` returns only its status)."""
    error: str = None
    paths: list = field(default_factory=list)


last = Outcome()


def report_error(op, message):
    """Report an error as operators do, and keep it for the scripting API."""
    last.error = message
    op.report({"ERROR"}, message)


def _started():
    last.error, last.paths = None, []


class MULTIGENRE_OT_load_sky(bpy.types.Operator):
    """Load a sky description file (.toml) into the scene's sky settings"""
    bl_idname = "multigenre.load_sky"
    bl_label = "Load Sky File"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(subtype="FILE_PATH", description="The sky file (.toml) to load")
    filter_glob: StringProperty(default="*.toml", options={"HIDDEN"})
    setup_scene: BoolProperty(name="Set Up Scene", default=True,
                              description="Also set the sky file's camera, sun and render settings, a clip end "
                                          "past the sky, the engine's exposure and Cycles' volume bounces")

    def execute(self, context):
        _started()
        try:
            sky = sky_mod.load(bpy.path.abspath(self.filepath))
        except sky_mod.SkyFileError as exc:
            report_error(self, str(exc))
            return {"CANCELLED"}
        settings = context.scene.multigenre_sky
        sky_bridge.from_sky(sky, settings, coverage_ops.load_image)
        if sky.terrain.source == "image":
            try:
                heights = sky.terrain.height_map()
            except ValueError as exc:
                report_error(self, str(exc))
                return {"CANCELLED"}
            settings.terrain_object = terrain_mesh.from_height_map(context.scene, heights, sky.domain,
                                                                   context.scene.unit_settings.scale_length)
            settings.terrain_filter_radius = sky.terrain.filter_radius_m
        else:
            settings.terrain_object = None
        if sky.animation.frame_end > sky.animation.frame_start:
            context.scene.frame_start, context.scene.frame_end = sky.animation.frame_start, sky.animation.frame_end
        if self.setup_scene:
            self.report({"INFO"}, f"Set up {scene_setup.prepare(context.scene, sky)}")
        return {"FINISHED"}

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}


class MULTIGENRE_OT_add_genre(bpy.types.Operator):
    """Add a genre to the sky, with its default parameters"""
    bl_idname = "multigenre.add_genre"
    bl_label = "Add Genre"
    bl_options = {"REGISTER", "UNDO"}

    genre: bpy.props.EnumProperty(name="Genre", description="The genre to add", items=lambda self, ctx: [
        (g, g.capitalize(), "") for g in sky_mod.genre_table.modelled_genres()])

    def execute(self, context):
        settings = context.scene.multigenre_sky
        item = settings.genres.add()
        item.genre = self.genre                 # its default species and parameters (properties.py)
        settings.active_genre = len(settings.genres) - 1
        return {"FINISHED"}


class MULTIGENRE_OT_reset_genre(bpy.types.Operator):
    """Reset the active genre's parameters to its species' defaults"""
    bl_idname = "multigenre.reset_genre"
    bl_label = "Reset to Defaults"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return len(context.scene.multigenre_sky.genres) > 0

    def execute(self, context):
        settings = context.scene.multigenre_sky
        settings.genres[settings.active_genre].reset_parameters()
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


class _Bake:
    """The bake's steps, shared by Bake Sky and Export VDB (Blender registers each operator class once, so
    they share this base instead of one subclassing the other)."""
    frames: EnumProperty(name="Frames", description="The current frame, or the scene's frame range", items=[
        ("CURRENT", "Current Frame", "Bake the current frame to the output file"),
        ("RANGE", "Frame Range", "Bake the scene's frame range to a VDB sequence (output_####.vdb); genres "
                                 "whose coverage did not change between frames are not re-evaluated")])
    source: EnumProperty(name="Source", description="Which sky to bake", items=[
        ("SETTINGS", "Sky Settings", "The sky settings of the Clouds panel"),
        ("NODES", "Node Sky", "The node-sky object's Geometry Nodes values (as its modifier shows them)")])

    def _output(self, settings):
        return volume.output_path(settings)

    def _prepare(self, context):
        """The (frame, sky) pairs to bake and the output pattern, read on the main thread."""
        scene = context.scene
        settings = scene.multigenre_sky
        pattern = self._output(settings)
        reader = node_sky.sky_of if self.source == "NODES" else self._settings_sky
        try:
            if self.frames == "CURRENT":
                prepared = [(scene.frame_current, reader(scene, settings, frame=scene.frame_current))], pattern
            else:
                prepared = self._range_skies(scene, settings, reader), volume.sequence_pattern(pattern)
        except (sky_mod.SkyFileError, ValueError) as exc:
            report_error(self, str(exc))
            return None
        if not any(sky.genres for _, sky in prepared[0]):
            report_error(self, "Nothing to bake: the sky has no enabled genre (add one with Add Genre)")
            return None
        return prepared

    @staticmethod
    def _settings_sky(scene, settings, frame=None, **kw):
        return sky_bridge.to_sky(settings, name=scene.name, scene=scene, frame=frame, **kw)

    @staticmethod
    def _range_skies(scene, settings, reader):
        current = scene.frame_current
        images, terrain, skies = {}, None, []
        try:
            for frame in range(scene.frame_start, scene.frame_end + 1):
                scene.frame_set(frame)          # keyed properties (wind, densities, ...) take their values
                sky = reader(scene, settings, frame=frame, images=images, terrain=terrain)
                terrain = sky.terrain.array
                skies.append((frame, sky))
        finally:
            scene.frame_set(current)
        return skies

    def _finish(self, context, skies, pattern, records, results):
        paths = [r["path"] for r in records]
        levels = len(results[0].levels) if results else 0
        try:
            if self.frames == "CURRENT":
                volume.update(context.scene, context.scene.multigenre_sky, paths[0], levels=levels)
            else:
                volume.update(context.scene, context.scene.multigenre_sky, paths[0],
                              sequence=(skies[0][0], len(skies)), levels=levels)
        except RuntimeError as exc:
            report_error(self, str(exc))
            return {"CANCELLED"}
        last.paths = paths
        for w in sorted({w for r in results for w in r.warnings}):
            self.report({"WARNING"}, w)
        if not bpy.data.filepath and context.scene.multigenre_sky.output_path.startswith("//"):
            self.report({"WARNING"}, f"The .blend file is not saved: baked into {volume.unsaved_folder()}; save "
                                     f"the file and bake again to keep the VDB beside it")
        seconds = sum(r["seconds"] for r in records)
        reused = sum(len(r["reused"]) for r in records)
        what = paths[0] if len(paths) == 1 else f"{len(paths)} frames ({reused} genre bakes reused) at {pattern}"
        self.report({"INFO"}, f"Baked {what} in {seconds:.1f} s")
        return {"FINISHED"}

    def _bake(self, skies, pattern, progress, should_cancel=None):
        results = []
        records = sequence.bake_skies(skies, pattern, progress=progress, should_cancel=should_cancel,
                                      on_frame=lambda frame, path, result: results.append(result))
        return records, results

    def execute(self, context):
        _started()
        prepared = self._prepare(context)
        if prepared is None:
            return {"CANCELLED"}
        skies, pattern = prepared
        first_run.announce(self.report)
        wm = context.window_manager
        wm.progress_begin(0, 100)
        line = ProgressLine(sys.stderr) if bpy.app.background else None     # headless: as the command line

        def progress(fraction, message):
            wm.progress_update(int(100 * fraction))
            if line is not None:
                line(fraction, message)
        try:
            records, results = self._bake(skies, pattern, progress)
        except (bake_mod.BakeRefused, ValueError, OSError) as exc:
            report_error(self, str(exc))
            return {"CANCELLED"}
        finally:
            wm.progress_end()
            if line is not None:
                line.close()
        return self._finish(context, skies, pattern, records, results)

    # Interactive: bake on a worker thread (no bpy there), poll it from a timer, Esc cancels.
    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)
        _started()
        prepared = self._prepare(context)
        if prepared is None:
            return {"CANCELLED"}
        self._skies, self._pattern = prepared
        first_run.announce(self.report)
        self._cancel = threading.Event()
        self._state = {"fraction": 0.0, "result": None, "error": None}

        def work():
            try:
                self._state["result"] = self._bake(self._skies, self._pattern,
                                                   lambda f, m: self._state.update(fraction=f),
                                                   should_cancel=self._cancel.is_set)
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
            report_error(self, str(error))
            return {"CANCELLED"}
        return self._finish(context, self._skies, self._pattern, *self._state["result"])


class MULTIGENRE_OT_bake(_Bake, bpy.types.Operator):
    bl_description = ("Bake the scene's sky to OpenVDB (one file, or a numbered sequence over the frame range) "
                     "and show it in a Volume object (Esc cancels)")
    bl_idname = "multigenre.bake"
    bl_label = "Bake Sky"
    bl_options = {"REGISTER", "UNDO"}


class MULTIGENRE_OT_export_vdb(_Bake, bpy.types.Operator, ExportHelper):
    bl_description = ("Bake the sky into a VDB file for other tools: density scaled to a maximum, lengths in "
                     "centimetres, a velocity grid from the winds (the metadata records each); the sky's Volume "
                     "object is left as it is")
    bl_idname = "multigenre.export_vdb"
    bl_label = "Export VDB"
    bl_options = {"REGISTER"}

    filename_ext = ".vdb"
    filter_glob: StringProperty(default="*.vdb", options={"HIDDEN"})
    density_max: FloatProperty(name="Density Maximum", min=0.0, default=1.0,
                               description="Scale the density so that its largest value is this (tools that "
                                           "expect normalised density); 0 keeps sigma per unit length")
    units: EnumProperty(name="Units", description="Length unit of the grids' transform and of the density", items=[
        ("m", "Metres", "World-space metres (the add-on's own files)"),
        ("cm", "Centimetres", "World-space centimetres (tools and pipelines in cm)")])
    velocity: BoolProperty(name="Velocity", default=True,
                           description="Add a 'velocity' vector grid (units per second): the winds carrying the "
                                       "clouds, for motion blur")

    def _output(self, settings):
        return bpy.path.abspath(self.filepath)

    def _prepare(self, context):
        prepared = super()._prepare(context)
        if prepared is not None:
            options = sky_mod.Export(density_max=self.density_max, units=self.units, velocity=self.velocity)
            for _, sky in prepared[0]:
                sky.export = options
        return prepared

    def _finish(self, context, skies, pattern, records, results):
        last.paths = [r["path"] for r in records]
        what = last.paths[0] if len(last.paths) == 1 else f"{len(last.paths)} frames at {pattern}"
        self.report({"INFO"}, f"Exported {what}")
        return {"FINISHED"}

    def invoke(self, context, event):
        return ExportHelper.invoke(self, context, event)


classes = (MULTIGENRE_OT_load_sky, MULTIGENRE_OT_add_genre, MULTIGENRE_OT_reset_genre, MULTIGENRE_OT_remove_genre,
           MULTIGENRE_OT_bake, MULTIGENRE_OT_export_vdb)
