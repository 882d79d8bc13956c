# The extension format needs the package next to blender_manifest.toml; the add-on lives in addon/.
import os

if __package__ and __package__.startswith("bl_ext."):
    # Installed as an extension: compiled kernels and tables go to the extension's own user folder (which
    # Blender keeps across upgrades and removes with the extension), not to a cache outside Blender's folders.
    import bpy
    os.environ.setdefault("MULTIGENRE_CACHE_DIR",
                          bpy.utils.extension_path_user(__package__, path="cache", create=True))

from .addon import register, unregister  # noqa: E402, F401
from .addon import version as _version  # noqa: E402

__version__ = _version()
# The scripting API (addon/blender/api.py), imported when first used: load_sky, bake, render, save_sky, Error.
_API = ("load_sky", "bake", "render", "save_sky", "Error")


def __getattr__(name):
    if name in _API:
        from .addon.blender import api
        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_API])
