"""The bpy-free core: the cloud model, its compiled kernels, the bake and the VDB writer.

Compiled kernels are cached on disk.  The cache folder is keyed by this
package's import name, because numba's cached code refers to the module by
name and the same files are imported as ``addon.core`` (command line, tests)
and as ``bl_ext.<repo>.multigenre_clouds.addon.core`` (inside Blender).
Set MULTIGENRE_CACHE_DIR to move it.
"""
import os
from pathlib import Path

import numba


def _cache_dir():
    base = os.environ.get("MULTIGENRE_CACHE_DIR")
    if not base:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "multigenre_clouds"
    return Path(base) / ("numba-" + __name__.replace(".", "_"))


numba.config.CACHE_DIR = str(_cache_dir())
