"""The Multigenre Sky panel in the 3D view's sidebar (N panel, tab "Clouds") and its sub-panels: domain, sun
and time, genres, bake, Geometry Nodes."""
import bpy


class MULTIGENRE_UL_genres(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname):
        row = layout.row(align=True)
        row.prop(item, "enabled", text="")
        species = "" if item.species == "NONE" else f" {item.species}"
        row.label(text=f"{item.genre.capitalize()}{species}")


class MULTIGENRE_UL_coverage_keys(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname):
        row = layout.row(align=True)
        row.prop(item, "frame", text="", emboss=False)
        row.label(text=item.image.name if item.image else "(no image)",
                  icon="IMAGE_DATA" if item.image else "ERROR")


class _SidebarPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Clouds"


class _SkySubPanel(_SidebarPanel):
    bl_parent_id = "MULTIGENRE_PT_sky"

    def draw(self, context):
        self.layout.use_property_split = True
        self.draw_settings(context.scene.multigenre_sky, self.layout)


class MULTIGENRE_PT_sky(_SidebarPanel, bpy.types.Panel):
    """The sky: load one from a file; its parts are the sub-panels below."""
    bl_idname = "MULTIGENRE_PT_sky"
    bl_label = "Multigenre Sky"

    def draw(self, context):
        row = self.layout.row(align=True)
        row.menu("MULTIGENRE_MT_add_sky", icon="ADD")
        row.operator("multigenre.load_sky", text="Load", icon="FILE_FOLDER")
        row.operator("multigenre.save_sky", text="Save", icon="FILE_TICK")


class MULTIGENRE_PT_sky_domain(_SkySubPanel, bpy.types.Panel):
    bl_label = "Domain"

    def draw_settings(self, s, layout):
        col = layout.column(align=True)
        for name in ("x_range", "y_range", "z_range", "voxel_size", "horizon_km", "seed"):
            col.prop(s, name)
        col = layout.column(align=True)
        col.prop(s, "terrain_object")
        col.prop(s, "terrain_filter_radius")


class MULTIGENRE_PT_sky_sun(_SkySubPanel, bpy.types.Panel):
    bl_label = "Sun and Time"

    def draw_settings(self, s, layout):
        col = layout.column(align=True)
        col.prop(s, "start_hour")
        col.prop(s, "hours_per_frame")
        layout.prop(s, "use_sun_position")
        col = layout.column(align=True)
        if s.use_sun_position:
            for name in ("latitude", "longitude", "date", "utc_offset"):
                col.prop(s, name)
        sub = layout.column(align=True)
        sub.enabled = not s.use_sun_position        # computed from the place and the hour
        sub.prop(s, "sun_elevation")
        sub.prop(s, "sun_azimuth")
        col = layout.column(align=True)
        col.prop(s, "wind")
        col.prop(s, "upper_wind")


class MULTIGENRE_PT_sky_genres(_SkySubPanel, bpy.types.Panel):
    bl_label = "Genres"

    def draw_settings(self, s, layout):
        row = layout.row()
        row.template_list("MULTIGENRE_UL_genres", "", s, "genres", s, "active_genre", rows=3)
        ops = row.column(align=True)
        ops.operator_menu_enum("multigenre.add_genre", "genre", text="", icon="ADD")
        ops.operator("multigenre.remove_genre", text="", icon="REMOVE")
        if 0 <= s.active_genre < len(s.genres):
            self._draw_genre(layout, s.genres[s.active_genre])

    @staticmethod
    def _draw_genre(layout, g):
        box = layout.box()
        row = box.row(align=True)
        row.prop(g, "species")
        row.operator("multigenre.reset_genre", text="", icon="LOOP_BACK")
        box.prop(g, "coverage_source")
        if g.coverage_source == "CONSTANT":
            box.prop(g, "coverage_value")
        elif g.coverage_source in ("IMAGE", "KEYS"):
            if g.coverage_source == "IMAGE":
                box.template_ID(g, "coverage_image", new="multigenre.new_coverage_image",
                                open="multigenre.load_coverage_image")
            else:
                row = box.row()
                row.template_list("MULTIGENRE_UL_coverage_keys", "", g, "coverage_keys", g, "active_key", rows=3)
                ops = row.column(align=True)
                ops.operator("multigenre.coverage_key_add", text="", icon="ADD")
                ops.operator("multigenre.coverage_key_remove", text="", icon="REMOVE")
                ops.operator("multigenre.coverage_key_move", text="", icon="TRIA_UP").direction = "UP"
                ops.operator("multigenre.coverage_key_move", text="", icon="TRIA_DOWN").direction = "DOWN"
                if 0 <= g.active_key < len(g.coverage_keys):
                    box.template_ID(g.coverage_keys[g.active_key], "image", new="multigenre.new_coverage_image",
                                    open="multigenre.load_coverage_image")
                box.prop(g, "interpolation")
            row = box.row(align=True)
            row.operator("multigenre.paint_coverage", icon="BRUSH_DATA")
            row.operator("multigenre.pack_coverage", text="", icon="PACKAGE")
            box.prop(g, "use_map_extent")
            if g.use_map_extent:
                box.prop(g, "map_extent_x")
                box.prop(g, "map_extent_y")
            box.prop(g, "map_outside")
        else:
            box.prop(g, "coverage_amount")
            box.prop(g, "coverage_scale")
        box.prop(g, "density")
        box.prop(g, "use_own_wind")
        if g.use_own_wind:
            box.prop(g, "wind")
        col = box.column(align=True)
        for name in g.parameter_names():
            col.prop(g, name)


class MULTIGENRE_PT_sky_bake(_SkySubPanel, bpy.types.Panel):
    bl_label = "Bake"

    def draw_settings(self, s, layout):
        layout.prop(s, "output_path")
        layout.prop(s, "memory_budget_gb")
        row = layout.row(align=True)
        row.operator("multigenre.bake", icon="RENDER_STILL").frames = "CURRENT"
        row.operator("multigenre.bake", text="Bake Frame Range", icon="RENDER_ANIMATION").frames = "RANGE"
        layout.operator("multigenre.export_vdb", text="Export VDB…", icon="EXPORT")


class MULTIGENRE_PT_sky_nodes(_SkySubPanel, bpy.types.Panel):
    bl_label = "Geometry Nodes and Cycles"
    bl_options = {"DEFAULT_CLOSED"}

    def draw_settings(self, s, layout):
        row = layout.row(align=True)
        row.operator("multigenre.add_node_sky", icon="ADD")
        if s.node_sky_object is not None:
            op = row.operator("multigenre.bake", text="Bake Node Sky", icon="RENDER_STILL")
            op.frames, op.source = "CURRENT", "NODES"
        row = layout.row(align=True)
        row.operator("multigenre.setup_world", icon="WORLD")
        row.operator("multigenre.sky_as_world", icon="IMAGE_RGB_ALPHA")
        col = layout.column(align=True)
        col.label(text="Node groups as assets: add the add-on's node_groups")
        col.label(text="folder in Preferences > File Paths > Asset Libraries")
        col.operator("multigenre.add_asset_library", icon="ASSET_MANAGER")


classes = (MULTIGENRE_UL_genres, MULTIGENRE_UL_coverage_keys, MULTIGENRE_PT_sky, MULTIGENRE_PT_sky_domain,
           MULTIGENRE_PT_sky_sun, MULTIGENRE_PT_sky_genres, MULTIGENRE_PT_sky_bake, MULTIGENRE_PT_sky_nodes)
