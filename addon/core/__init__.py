"""The bpy-free core: the cloud model, its compiled kernels, the bake and the VDB writer.

Compiled kernels are cached on disk.  The cache folder is keyed by this
package's import name, because numba's cached code refers to the module by
name and the same files are imported as ``addon.core`` (command line, tests)
and as ``bl_ext.<repo>.multigenre_clouds.addon.core`` (inside Blender), and by
a digest of the core's sources and data files: numba's index pickles the kernels' record
types, and an index written by another version of a record cannot be read.
Copies of the same files in other places share it.
Set MULTIGENRE_CACHE_DIR to move it.  Only this package's kernels go there (a cache locator of its own):
``numba.config.CACHE_DIR``, which other add-ons in Blender's Python share, is left alone.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path

from numba.core import caching


def cache_root() -> Path:
    """Where the project caches what it computes once (compiled kernels, the Mie phase table)."""
    base = os.environ.get("MULTIGENRE_CACHE_DIR")
    if base:
        return Path(base)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "multigenre_clouds"


def sources_digest() -> str:
    """A digest of the core's sources and of the data files read with them (genre parameters, presets): the same
    for every copy of these files, wherever it lies."""
    package = Path(__file__).parent
    files = sorted(package.rglob("*.py")) + sorted(p for p in (package.parent / "data").glob("*") if p.is_file())
    h = hashlib.sha256()
    for path in files:
        h.update(path.relative_to(package.parent).as_posix().encode() + b"\0" + path.read_bytes())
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


KERNEL_CACHE = _kernel_cache()


def kernels_compiled() -> bool:
    """Whether this version's kernels are in the cache (else the first bake and render compile them)."""
    return KERNEL_CACHE.is_dir() and any(KERNEL_CACHE.rglob("*.nbi"))


class _KernelCacheLocator(caching.UserProvidedCacheLocator):
    """Where numba caches this package's kernels, and only these."""

    def __init__(self, py_func: Callable, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = os.path.join(str(KERNEL_CACHE), self.get_suitable_cache_subpath(py_file))

    @classmethod
    def get_suitable_cache_subpath(cls, py_file: str) -> str:
        """The source's folder relative to this package (``core``, ``core_render``): numba's own names it by a hash
        of its absolute path, so a copy of the same sources elsewhere (a fresh clone, the checkout the tests link
        into Blender under a new folder each run) compiled every kernel again (84 s on one core here).  The folder
        above is this version's, and numba checks each source's own hash."""
        here = os.path.dirname(os.path.abspath(__file__))
        relative = os.path.relpath(os.path.dirname(os.path.abspath(py_file)), here)
        if relative.startswith(os.pardir):
            return super().get_suitable_cache_subpath(py_file)
        return "_".join(["core", *Path(relative).parts])

    @classmethod
    def from_function(cls, py_func: Callable, py_file: str) -> _KernelCacheLocator | None:
        if not (getattr(py_func, "__module__", None) or "").startswith(__name__ + "."):
            return None
        return super(caching.UserProvidedCacheLocator, cls).from_function(py_func, py_file)


def _use_kernel_cache() -> None:
    """First among numba's locators; one of an earlier import of this package (a reload) is replaced."""
    locators = caching.CacheImpl._locator_classes
    locators[:] = [c for c in locators if not (c.__name__ == _KernelCacheLocator.__name__
                                                and c.__module__ == __name__)]
    locators.insert(0, _KernelCacheLocator)


_use_kernel_cache()
