"""Blender glue: properties, operators, panels.  Everything bpy lives here; the model is in ``core``."""
