"""Render-properties panels of the Multigenre Clouds engine, and the built-in panels it shares."""
import bpy

ENGINE = "MULTIGENRE_SKY"
# Built-in panels that make sense for this engine (output size, colour management, volume data).
SHARED_PANELS = ("RENDER_PT_format", "RENDER_PT_frame_range", "RENDER_PT_output", "RENDER_PT_color_management",
                 "DATA_PT_volume_file", "DATA_PT_volume_grids", "DATA_PT_context_volume", "DATA_PT_camera",
                 "DATA_PT_lens", "DATA_PT_light", "DATA_PT_context_light", "DATA_PT_context_camera")


class _EnginePanel:
    COMPAT_ENGINES = {ENGINE}
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES


class MULTIGENRE_PT_render(_EnginePanel, bpy.types.Panel):
    bl_label = "Multigenre Clouds"
    bl_context = "render"

    def draw(self, context):
        p = context.scene.multigenre_render
        layout = self.layout
        layout.use_property_split = True
        layout.prop(p, "mode")
        layout.prop(p, "scattering")
        layout.prop(p, "curvature")
        layout.prop(p, "quality")
        layout.prop(p, "phase")
        if p.phase == "JENDERSIE_DEON":
            layout.prop(p, "droplet_diameter")
        elif p.phase in ("HENYEY_GREENSTEIN", "TWO_LOBE_HG", "CORNETTE_SHANKS"):
            layout.prop(p, "g")
        col = layout.column(heading="Include")
        for name in ("atmosphere", "ambient", "ground", "sun_disk"):
            col.prop(p, name)
        layout.prop(p, "ground_albedo")


class MULTIGENRE_PT_volume(_EnginePanel, bpy.types.Panel):
    bl_label = "Multigenre Clouds"
    bl_context = "data"

    @classmethod
    def poll(cls, context):
        return super().poll(context) and context.volume is not None

    def draw(self, context):
        self.layout.prop(context.object.multigenre_volume, "density_scale")


classes = (MULTIGENRE_PT_render, MULTIGENRE_PT_volume)


def _shared():
    return [getattr(bpy.types, name) for name in SHARED_PANELS if hasattr(bpy.types, name)]


def register():
    for panel in _shared():
        if hasattr(panel, "COMPAT_ENGINES"):
            panel.COMPAT_ENGINES.add(ENGINE)


def unregister():
    for panel in _shared():
        if hasattr(panel, "COMPAT_ENGINES"):
            panel.COMPAT_ENGINES.discard(ENGINE)
