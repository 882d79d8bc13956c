"""Write the asset library ``node_groups/multigenre_clouds.blend`` from the builders.

    .venv/bin/python dev.py assets

Every group is marked as an asset in a catalog of ``blender_assets.cats.txt`` (written beside the .blend):
the genre groups under "Multigenre Clouds/Genres", the building blocks under ".../Building Blocks", and a
ready sky (the mixed sky of ``examples/``) under ".../Skies".  Add the ``node_groups`` folder as an asset
library in Preferences > File Paths > Asset Libraries to drag them into a node tree.
"""
import uuid
from pathlib import Path

import bpy

from ..addon.core import sky as sky_mod
from . import LIBRARY, cumulonimbus_group, layer_genre, sky_group

HERE = LIBRARY.parent
CATALOGS = {  # path -> fixed UUID, so rebuilding keeps users' catalog assignments
    "Multigenre Clouds/Genres": "5f2b7a52-37a4-4a0e-9a53-6f1c3b6d0a01",
    "Multigenre Clouds/Building Blocks": "5f2b7a52-37a4-4a0e-9a53-6f1c3b6d0a02",
    "Multigenre Clouds/Skies": "5f2b7a52-37a4-4a0e-9a53-6f1c3b6d0a03",
}


def write_catalogs(folder):
    lines = ["# Asset catalogs of Multigenre Clouds (written by node_groups/library.py)", "VERSION 1", ""]
    for path, ident in CATALOGS.items():
        uuid.UUID(ident)
        lines.append(f"{ident}:{path}:{path.replace('/', '-')}")
    (Path(folder) / "blender_assets.cats.txt").write_text("\n".join(lines) + "\n")


def _mark(tree, catalog, description):
    tree.asset_mark()
    tree.asset_data.catalog_id = CATALOGS[catalog]
    tree.asset_data.description = description
    tree.asset_data.tags.new("clouds", skip_if_exists=True)


def build_assets(example_sky=None):
    """Build every group and mark it as an asset; returns the trees to write."""
    trees = layer_genre.build_all()
    for name, tree in trees.items():
        if name == layer_genre.LAYER_GROUP:
            _mark(tree, "Multigenre Clouds/Building Blocks", "Density of any layer genre (fields in, Sigma out)")
        else:
            _mark(tree, "Multigenre Clouds/Genres", f"{name[len(layer_genre.PREFIX):]}: Sigma and Sigma Mu fields")
    cb = cumulonimbus_group.build()
    _mark(cb, "Multigenre Clouds/Genres", "One cumulonimbus cell: hyperboloid tower, anvil and corolla")
    vol = sky_group.build_volume_group()
    _mark(vol, "Multigenre Clouds/Building Blocks", "Sigma and Sigma Mu fields to density and mu grids")
    out = [*trees.values(), cb, vol]
    if example_sky is not None:
        sky = sky_group.build_sky_group(example_sky)
        _mark(sky, "Multigenre Clouds/Skies", f"The {example_sky.name} sky as a modifier for a Volume object")
        out.append(sky)
    return out


def write(path=LIBRARY, example=HERE.parent / "examples" / "mixed_sky.toml"):
    """Write the library .blend and its catalog file; returns the path."""
    trees = build_assets(sky_mod.load(example) if example else None)
    images = {img for img in bpy.data.images if img.users and img.packed_file is not None}
    path = Path(path)
    bpy.data.libraries.write(str(path), set(trees) | images, fake_user=True, compress=True)
    write_catalogs(path.parent)
    return path
