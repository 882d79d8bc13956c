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


def cache_root():
    """Where the project caches what it computes once (compiled kernels, the Mie phase table)."""
    base = os.environ.get("MULTIGENRE_CACHE_DIR")
    if base:
        return Path(base)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "multigenre_clouds"


numba.config.CACHE_DIR = str(cache_root() / ("numba-" + __name__.replace(".", "_")))
