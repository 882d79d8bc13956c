"""register() and unregister(), symmetric: every class and property added is removed in reverse order."""
import bpy

from . import (
    coverage_ops,
    engine,
    first_run,
    node_sky,
    operators,
    panels,
    presets,
    properties,
    render_panels,
    render_properties,
    sky_file,
    sky_world,
    sun_position,
    versioning,
    world_setup,
)

_CLASSES = (*properties.classes, *render_properties.classes, *operators.classes, *coverage_ops.classes,
            *node_sky.classes, *world_setup.classes, *sky_file.classes, *sky_world.classes, *presets.classes,
            *panels.classes, *render_panels.classes, *engine.classes)
_MODULES = (properties, render_properties, render_panels, coverage_ops, sun_position, versioning, presets,
            first_run)
CLI_COMMAND = "multigenre_clouds"           # blender -c multigenre_clouds bake|render ...
_cli_handle = []


def run_command_line(argv):
    from .. import cli
    return cli.main(argv, prog=f"blender -c {CLI_COMMAND}")


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    for module in _MODULES:
        module.register()
    _cli_handle.append(bpy.utils.register_cli_command(CLI_COMMAND, run_command_line))


def unregister():
    while _cli_handle:
        bpy.utils.unregister_cli_command(_cli_handle.pop())
    for module in reversed(_MODULES):
        module.unregister()
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
