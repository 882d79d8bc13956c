"""The bpy-free core: the cloud model, its compiled kernels, the bake and the VDB writer.

Compiled kernels are cached on disk.  The cache folder is keyed by this
package's import name, because numba's cached code refers to the module by
name and the same files are imported as ``addon.core`` (command line, tests)
and as ``bl_ext.<repo>.multigenre_clouds.addon.core`` (inside Blender), and by
a digest of the core's sources: numba's index pickles the kernels' record
types, and an index written by another version of a record cannot be read.
Set MULTIGENRE_CACHE_DIR to move it.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

import numba


def cache_root() -> Path:
    """Where the project caches what it computes once (compiled kernels, the Mie phase table)."""
    base = os.environ.get("MULTIGENRE_CACHE_DIR")
    if base:
        return Path(base)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "multigenre_clouds"


def sources_digest() -> str:
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


def _kernel_cache() -> Path:
    """This version's kernel cache; the folders of other versions of the same package are removed once unused
    for an hour (a process of another version may still be compiling into its own)."""
    prefix = "numba-" + __name__.replace(".", "_") + "-"
    folder = cache_root() / (prefix + sources_digest())
    if cache_root().is_dir():
        for old in cache_root().glob(prefix + "*"):
            if (old != folder and old.is_dir() and len(old.name) == len(folder.name)
                    and time.time() - old.stat().st_mtime > 3600):
                shutil.rmtree(old, ignore_errors=True)
    return folder


numba.config.CACHE_DIR = str(_kernel_cache())
