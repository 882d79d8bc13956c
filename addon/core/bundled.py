"""Blender ships OpenVDB and OpenImageIO Python modules; this finds them.

Inside Blender they import directly.  With the ``bpy`` module from PyPI they
appear once ``bpy.utils.expose_bundled_modules()`` has run.  Nothing else of
``bpy`` is used, so the core stays usable wherever those modules exist.
"""
from __future__ import annotations

import importlib
from types import ModuleType


def _import_bundled(*names: str) -> ModuleType:
    for name in names:
        try:
            return importlib.import_module(name)
        except ImportError:
            pass
    try:
        import bpy
    except ImportError as exc:
        raise ImportError(f"{names[0]} is not importable and Blender's bpy module is not installed") from exc
    bpy.utils.expose_bundled_modules()
    return importlib.import_module(names[0])


def openvdb() -> ModuleType:
    return _import_bundled("openvdb", "pyopenvdb")


def openimageio() -> ModuleType:
    return _import_bundled("OpenImageIO")


def load_blender_libraries() -> None:
    """Load Blender's libraries before numba starts its threads (the first parallel kernel or set_num_threads):
    numba then finds Blender's TBB and runs its parallel loops on it, as inside Blender.  A process that starts
    them first gets numba's OpenMP layer, about 30 % slower on the bake and render here (the same results)."""
    openimageio()
