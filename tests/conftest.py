import os
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
# Blender's preferences and extensions stay in a throw-away folder (must be set before bpy is imported).
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="multigenre-tests-"))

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


@pytest.fixture(scope="session")
def blender():
    """bpy with this checkout enabled as the extension ``bl_ext.dev.multigenre_clouds``."""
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
