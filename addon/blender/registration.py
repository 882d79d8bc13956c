"""register() and unregister(), symmetric: every class and property added is removed in reverse order."""
import bpy

from . import (
    coverage_ops,
    engine,
    node_sky,
    operators,
    panels,
    properties,
    render_panels,
    render_properties,
    world_setup,
)

_CLASSES = (*properties.classes, *render_properties.classes, *operators.classes, *coverage_ops.classes,
            *node_sky.classes, *world_setup.classes, *panels.classes, *render_panels.classes, *engine.classes)
_MODULES = (properties, render_properties, render_panels, coverage_ops)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    for module in _MODULES:
        module.register()


def unregister():
    for module in reversed(_MODULES):
        module.unregister()
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
