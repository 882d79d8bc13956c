"""The skies shipped with the extension (the sky files of ``examples/``: the quickstart, the mixed sky, the cold
front with its maps and one preset per genre), in an *Add Sky* menu of the Clouds panel and of Add > Volume."""
from pathlib import Path

import bpy

FOLDER = Path(__file__).resolve().parents[2] / "examples"
SKIES = ("quickstart.toml", "mixed_sky.toml", "cold_front/cold_front.toml")


def label(path):
    return Path(path).stem.replace("_", " ").title()


def skies():
    """The whole-sky presets, then the genre presets: paths of the sky files."""
    return [FOLDER / name for name in SKIES] + sorted((FOLDER / "genres").glob("*.toml"))


def _draw(layout, paths):
    for path in paths:
        op = layout.operator("multigenre.load_sky", text=label(path))
        op.filepath, op.setup_scene = str(path), True


class MULTIGENRE_MT_add_sky_genres(bpy.types.Menu):
    """One sky per genre, each with its own camera"""
    bl_idname = "MULTIGENRE_MT_add_sky_genres"
    bl_label = "Genres"

    def draw(self, context):
        _draw(self.layout, skies()[len(SKIES):])


class MULTIGENRE_MT_add_sky(bpy.types.Menu):
    """Load a sky shipped with the extension into the scene, with its camera, sun and render settings"""
    bl_idname = "MULTIGENRE_MT_add_sky"
    bl_label = "Add Sky"

    def draw(self, context):
        _draw(self.layout, skies()[:len(SKIES)])
        self.layout.menu(MULTIGENRE_MT_add_sky_genres.bl_idname)


def add_menu(self, context):
    self.layout.menu(MULTIGENRE_MT_add_sky.bl_idname, text="Multigenre Sky", icon="OUTLINER_OB_VOLUME")


classes = (MULTIGENRE_MT_add_sky_genres, MULTIGENRE_MT_add_sky)


def register():
    bpy.types.VIEW3D_MT_volume_add.append(add_menu)


def unregister():
    bpy.types.VIEW3D_MT_volume_add.remove(add_menu)
