import atexit
import fnmatch
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
# What the temporary folder held before the tests: they must leave it as they found it.
TEMP_BEFORE = set(os.listdir(tempfile.gettempdir()))
# Blender's preferences and extensions stay in a throw-away folder (must be set before bpy is imported).
if "BLENDER_USER_RESOURCES" not in os.environ:
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="multigenre-tests-")
    atexit.register(shutil.rmtree, os.environ["BLENDER_USER_RESOURCES"], True)
SMALL_SKY = {
    "seed": 11,
    "domain": {"x": [-1200.0, 1200.0], "y": [-1000.0, 1000.0], "z": [0.0, 2600.0], "voxel_size": 40.0},
    "genres": {
        "cumulus": {"coverage": 1.0, "shape_scale_xy_m": 900.0},
        "stratus": {"coverage": {"source": "procedural", "amount": 0.5, "scale_m": 1500.0}},
    },
}


@pytest.fixture
def small_sky():
    import copy

    from addon.core import sky
    return sky.from_dict(copy.deepcopy(SMALL_SKY))


# The extension the Blender tests link has its own copy of every kernel (its records are other classes), which
# numba compiles again, single-threaded, in every session (the link's path is new each time): a process started
# with the session compiles it on the second core while the core's tests run, and the first Blender test waits.
_WARM_EXTENSION = ("import os, importlib, bpy, dev\n"
                   "dev.link_checkout_as_extension(bpy, os.environ['BLENDER_USER_RESOURCES'])\n"
                   "importlib.import_module('bl_ext.dev.multigenre_clouds.addon.core.warm_up').run()\n")
_warming = []


def pytest_collection_finish(session):
    if any("blender" in getattr(item, "fixturenames", ()) for item in session.items):
        _warming.append(subprocess.Popen([sys.executable, "-c", _WARM_EXTENSION], cwd=REPO,
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))


@pytest.fixture(scope="session")
def blender():
    """bpy with this checkout enabled as the extension ``bl_ext.dev.multigenre_clouds``."""
    for process in _warming:
        try:
            process.wait(timeout=900)           # a failed warm-up only leaves the compile to the tests
        except subprocess.TimeoutExpired:
            process.kill()
    import bpy

    import dev
    dev.link_checkout_as_extension(bpy, os.environ["BLENDER_USER_RESOURCES"])
    return bpy


@pytest.fixture
def empty_scene(blender):
    for collection in (blender.data.objects, blender.data.volumes, blender.data.materials, blender.data.images,
                       blender.data.node_groups, blender.data.meshes):
        for item in list(collection):
            collection.remove(item)
    return blender.context.scene


# Entries of the temporary folder that are not the tests' to clean: pytest keeps its last few runs' tmp_path
# folders on purpose; Blender's session folder and the resources folder above are removed when the process exits.
_NOT_OURS = ("pytest-of-*", "blender_*", "multigenre-tests-*")


@pytest.fixture(scope="session", autouse=True)
def temporary_folder_is_left_as_found():
    """Fails the run (as an error of its last test) if the tests left anything in the temporary folder."""
    yield
    gained = sorted(name for name in set(os.listdir(tempfile.gettempdir())) - TEMP_BEFORE
                    if not any(fnmatch.fnmatch(name, pattern) for pattern in _NOT_OURS))
    assert not gained, f"the tests left these in {tempfile.gettempdir()}: {gained}"
