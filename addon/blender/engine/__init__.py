"""The Multigenre Clouds render engine: a thin RenderEngine that dispatches to the final-render and viewport paths."""
import bpy

from . import final, viewport


class MULTIGENRE_RE_sky(bpy.types.RenderEngine):
    bl_idname = "MULTIGENRE_SKY"
    bl_label = "Multigenre Clouds"
    bl_use_preview = False
    bl_use_postprocess = True
    bl_use_shading_nodes_custom = False

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.viewport = None

    def render(self, depsgraph):
        final.render(self, depsgraph)

    def update_render_passes(self, scene=None, renderlayer=None):
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", "COLOR")
        for name, channels, chan_id, kind in final.PASSES:
            self.register_pass(scene, renderlayer, name, channels, chan_id, kind)

    def view_update(self, context, depsgraph):
        if self.viewport is None:
            self.viewport = viewport.Session()
        self.viewport.update(context, depsgraph)
        self.tag_redraw()

    def view_draw(self, context, depsgraph):
        if self.viewport is None:
            return
        if self.viewport.draw(self, context, depsgraph):
            self.tag_redraw()


classes = (MULTIGENRE_RE_sky,)
