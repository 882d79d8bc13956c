"""Multigenre Clouds: procedural multigenre skies for Blender (Cortial et al., j.FIG 2017).

``core`` is the bpy-free model (numpy and compiled kernels); ``blender`` is the
glue (properties, operators, panels).  Importing this package does not import
bpy, so ``python -m addon`` runs without Blender's UI.
"""
import tomllib
from pathlib import Path


def version():
    """The extension's version, from its manifest."""
    with open(Path(__file__).resolve().parent.parent / "blender_manifest.toml", "rb") as f:
        return tomllib.load(f)["version"]


def register():
    from .blender import registration
    registration.register()


def unregister():
    from .blender import registration
    registration.unregister()
