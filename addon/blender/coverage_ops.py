"""Coverage maps as Blender images: create, load, paint, key over time, and keep them in the .blend.

Coverage images are float, non-colour data; the first channel is the coverage.
The image's bottom row is the map's -y edge, as the painting plane's UVs lay it.
"""
import bpy
import numpy as np
from bpy.props import EnumProperty, StringProperty

CANVAS_NAME = "Coverage Canvas"
MAX_SIDE = 1024


def active_genre(context):
    s = context.scene.multigenre_sky
    return s.genres[s.active_genre] if 0 <= s.active_genre < len(s.genres) else None


def map_extent(settings, item):
    if item.use_map_extent:
        return tuple(item.map_extent_x), tuple(item.map_extent_y)
    return tuple(settings.x_range), tuple(settings.y_range)


def image_size(settings, item, max_side=MAX_SIDE):
    """Pixels for a new coverage map: one per voxel column over the map extent, the longer side capped."""
    (x0, x1), (y0, y1) = map_extent(settings, item)
    w, h = (x1 - x0) / settings.voxel_size, (y1 - y0) / settings.voxel_size
    scale = min(1.0, max_side / max(w, h, 1.0))
    return max(16, int(round(w * scale))), max(16, int(round(h * scale)))


def new_image(name, size, fill=0.0, source=None):
    """A float non-colour image, filled with a value or with another image's pixels (resampled if needed)."""
    img = bpy.data.images.new(name, size[0], size[1], alpha=False, float_buffer=True, is_data=True)
    px = np.empty((size[1], size[0], 4), np.float32)
    px[...] = fill
    if source is not None and source.size[0] > 0:
        sw, sh = source.size
        buf = np.empty(sw * sh * source.channels, np.float32)
        source.pixels.foreach_get(buf)
        src = buf.reshape(sh, sw, source.channels)[..., 0]
        rows = np.minimum((np.arange(size[1]) + 0.5) * sh // size[1], sh - 1).astype(int)
        cols = np.minimum((np.arange(size[0]) + 0.5) * sw // size[0], sw - 1).astype(int)
        px[..., :3] = src[rows][:, cols][..., None]
    px[..., 3] = 1.0
    img.pixels.foreach_set(px.ravel())
    img.update()
    img.pack()          # a generated image is lost on save unless packed (float images pack as EXR)
    return img


def edited_image(item):
    """The image the user works on: the active key's, or the genre's single map."""
    if item.coverage_source == "KEYS":
        if 0 <= item.active_key < len(item.coverage_keys):
            return item.coverage_keys[item.active_key].image
        return None
    return item.coverage_image


def assign(item, img):
    """Make ``img`` the coverage the user works on: the active key's, or the genre's single map."""
    if item.coverage_source == "KEYS" and 0 <= item.active_key < len(item.coverage_keys):
        item.coverage_keys[item.active_key].image = img
    else:
        item.coverage_source, item.coverage_image = "IMAGE", img


def load_image(path):
    """An image file as coverage data (non-colour); raises RuntimeError if Blender cannot read it."""
    img = bpy.data.images.load(str(path), check_existing=True)
    img.colorspace_settings.is_data = True
    return img


def coverage_images(scene):
    """Every image used as coverage by the scene's genres."""
    out = []
    for item in scene.multigenre_sky.genres:
        for img in [item.coverage_image, *(k.image for k in item.coverage_keys)]:
            if img is not None and img not in out:
                out.append(img)
    return out


def pack_dirty(images):
    """Pack images with unsaved changes into the .blend (painting is kept with the file). Returns how many."""
    count = 0
    for img in images:
        if img.is_dirty or (img.source == "GENERATED" and img.packed_file is None):
            img.pack()
            count += 1
    return count


class _GenreOperator:
    @classmethod
    def poll(cls, context):
        return active_genre(context) is not None


class MULTIGENRE_OT_new_coverage_image(_GenreOperator, bpy.types.Operator):
    """Create a coverage map for the active genre (or its active key), sized from the domain's voxels"""
    bl_idname = "multigenre.new_coverage_image"
    bl_label = "New Coverage Image"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings, item = context.scene.multigenre_sky, active_genre(context)
        assign(item, new_image(f"{item.key} coverage", image_size(settings, item)))
        return {"FINISHED"}


class MULTIGENRE_OT_load_coverage_image(_GenreOperator, bpy.types.Operator):
    """Load a coverage map from a file (PNG, EXR, TIFF...) as non-colour data for the active genre or key"""
    bl_idname = "multigenre.load_coverage_image"
    bl_label = "Load Coverage Image"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(subtype="FILE_PATH", description="The coverage map image to load")
    filter_glob: StringProperty(default="*.png;*.exr;*.tif;*.tiff;*.jpg", options={"HIDDEN"})

    def execute(self, context):
        try:
            img = load_image(bpy.path.abspath(self.filepath))
        except RuntimeError as exc:
            self.report({"ERROR"}, f"cannot load {self.filepath}: {exc}")
            return {"CANCELLED"}
        assign(active_genre(context), img)
        return {"FINISHED"}

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}


def _canvas_material(img):
    name = f"Coverage Overlay: {img.name}"
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    tree = mat.node_tree
    tree.nodes.clear()
    tex = tree.nodes.new("ShaderNodeTexImage")
    tex.image = img
    tex.interpolation = "Closest"
    emit = tree.nodes.new("ShaderNodeEmission")
    clear = tree.nodes.new("ShaderNodeBsdfTransparent")
    mix = tree.nodes.new("ShaderNodeMixShader")
    mix.inputs["Fac"].default_value = 0.5
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(tex.outputs["Color"], emit.inputs["Color"])
    tree.links.new(clear.outputs[0], mix.inputs[1])
    tree.links.new(emit.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], out.inputs["Surface"])
    tree.nodes.active = tex                   # Texture Paint paints the active image node
    mat.surface_render_method = "BLENDED"
    mat.diffuse_color = (1.0, 1.0, 1.0, 0.5)
    return mat


def canvas_object(context, settings, item, img):
    """A plane over the map extent, at the domain's top, UV-mapped so that the image covers it."""
    scale = context.scene.unit_settings.scale_length
    (x0, x1), (y0, y1) = map_extent(settings, item)
    z = settings.z_range[1]
    verts = [(x0 / scale, y0 / scale, z / scale), (x1 / scale, y0 / scale, z / scale),
             (x1 / scale, y1 / scale, z / scale), (x0 / scale, y1 / scale, z / scale)]
    obj = bpy.data.objects.get(CANVAS_NAME)
    if obj is None or obj.type != "MESH":
        obj = bpy.data.objects.new(CANVAS_NAME, bpy.data.meshes.new(CANVAS_NAME))
    if obj.name not in context.scene.collection.all_objects:
        context.scene.collection.objects.link(obj)
    mesh = obj.data
    mesh.clear_geometry()
    mesh.from_pydata(verts, [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap") if not mesh.uv_layers else mesh.uv_layers[0]
    for loop, (u, v) in zip(uv.data, ((0, 0), (1, 0), (1, 1), (0, 1))):
        loop.uv = (u, v)
    mesh.update()
    obj.matrix_world.identity()
    mesh.materials.clear()
    mesh.materials.append(_canvas_material(img))
    obj.hide_render = True
    obj.display_type = "TEXTURED"
    return obj


class MULTIGENRE_OT_paint_coverage(_GenreOperator, bpy.types.Operator):
    """Paint the active genre's coverage map (or its active key's) on a plane over the map, in Texture Paint mode"""
    bl_idname = "multigenre.paint_coverage"
    bl_label = "Paint Coverage"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings, item = context.scene.multigenre_sky, active_genre(context)
        img = edited_image(item)
        if img is None:
            bpy.ops.multigenre.new_coverage_image()
            img = edited_image(item)
        if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        obj = canvas_object(context, settings, item, img)
        for other in context.view_layer.objects:
            other.select_set(False)
        context.view_layer.objects.active = obj
        obj.select_set(True)
        paint = context.scene.tool_settings.image_paint
        paint.mode, paint.canvas = "IMAGE", img
        bpy.ops.object.mode_set(mode="TEXTURE_PAINT")
        self.report({"INFO"}, f"Painting {img.name}: white is covered, black is clear")
        return {"FINISHED"}


class MULTIGENRE_OT_pack_coverage(bpy.types.Operator):
    """Pack every coverage image with unsaved paint into the .blend (also done on each save)"""
    bl_idname = "multigenre.pack_coverage"
    bl_label = "Pack Coverage Images"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        n = pack_dirty(coverage_images(context.scene))
        self.report({"INFO"}, f"Packed {n} coverage image(s)")
        return {"FINISHED"}


class MULTIGENRE_OT_coverage_key_add(_GenreOperator, bpy.types.Operator):
    """Key the active genre's coverage at the current frame, starting from a copy of the nearest key's map"""
    bl_idname = "multigenre.coverage_key_add"
    bl_label = "Add Coverage Key"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        scene, item = context.scene, active_genre(context)
        frame = scene.frame_current
        keys = item.coverage_keys
        if any(k.frame == frame for k in keys):
            self.report({"ERROR"}, f"{item.key} already has a coverage key at frame {frame}")
            return {"CANCELLED"}
        nearest = min(keys, key=lambda k: abs(k.frame - frame), default=None)
        source = nearest.image if nearest is not None else item.coverage_image
        size = tuple(source.size) if source is not None and source.size[0] else image_size(scene.multigenre_sky,
                                                                                             item)
        key = keys.add()
        key.frame = frame
        key.image = new_image(f"{item.key} coverage {frame:04d}", size, source=source)
        position = sum(1 for k in keys if k.frame < frame)
        keys.move(len(keys) - 1, position)
        item.active_key = position
        item.coverage_source = "KEYS"
        return {"FINISHED"}


class MULTIGENRE_OT_coverage_key_remove(_GenreOperator, bpy.types.Operator):
    """Remove the active coverage key"""
    bl_idname = "multigenre.coverage_key_remove"
    bl_label = "Remove Coverage Key"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        item = active_genre(context)
        if not 0 <= item.active_key < len(item.coverage_keys):
            return {"CANCELLED"}
        item.coverage_keys.remove(item.active_key)
        item.active_key = max(0, min(item.active_key, len(item.coverage_keys) - 1))
        return {"FINISHED"}


class MULTIGENRE_OT_coverage_key_move(_GenreOperator, bpy.types.Operator):
    """Move the active coverage key up or down the list (keys must stay in increasing frame order)"""
    bl_idname = "multigenre.coverage_key_move"
    bl_label = "Move Coverage Key"
    bl_options = {"REGISTER", "UNDO"}

    direction: EnumProperty(name="Direction", description="Move the key up or down the list",
                           items=[("UP", "Up", ""), ("DOWN", "Down", "")])

    def execute(self, context):
        item = active_genre(context)
        i = item.active_key
        j = i - 1 if self.direction == "UP" else i + 1
        if not (0 <= i < len(item.coverage_keys) and 0 <= j < len(item.coverage_keys)):
            return {"CANCELLED"}
        item.coverage_keys.move(i, j)
        item.active_key = j
        return {"FINISHED"}


@bpy.app.handlers.persistent
def pack_before_save(*_args):
    """Keep painted coverage in the file: pack dirty coverage images of every scene before a save."""
    for scene in bpy.data.scenes:
        pack_dirty(coverage_images(scene))


classes = (MULTIGENRE_OT_new_coverage_image, MULTIGENRE_OT_load_coverage_image, MULTIGENRE_OT_paint_coverage,
           MULTIGENRE_OT_pack_coverage, MULTIGENRE_OT_coverage_key_add, MULTIGENRE_OT_coverage_key_remove,
           MULTIGENRE_OT_coverage_key_move)


def register():
    bpy.app.handlers.save_pre.append(pack_before_save)


def unregister():
    if pack_before_save in bpy.app.handlers.save_pre:
        bpy.app.handlers.save_pre.remove(pack_before_save)
