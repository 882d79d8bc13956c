"""register() and unregister(), symmetric: every class and property added is removed in reverse order."""
import bpy

from . import operators, panels, properties

_CLASSES = (*properties.classes, *operators.classes, *panels.classes)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    properties.register()


def unregister():
    properties.unregister()
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
