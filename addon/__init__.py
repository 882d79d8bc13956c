"""Multigenre Clouds: procedural multigenre skies for Blender (Cortial et al., j.FIG 2017).

``core`` is the bpy-free model (numpy and compiled kernels); ``blender`` is the
glue (properties, operators, panels).  Importing this package does not import
bpy, so ``python -m addon`` runs without Blender's UI.
"""


def register():
    from .blender import registration
    registration.register()


def unregister():
    from .blender import registration
    registration.unregister()
