"""The "Multigenre Volume" group (density fields to grids) and the sky group built for a core Sky.

"Multigenre Volume" turns the Sigma and Sigma Mu fields into a Volume with the grids ``density`` (sigma,
1/m) and ``mu`` (sigma-weighted mean mu), sampled at voxel centres from Min to Max (metres, object space),
at the final voxel size in renders and the preview voxel size in the viewport.

``build_sky_group(sky)`` wires one genre group per genre of a ``core.sky.Sky`` into it, with the sky's
parameters as node values, so the modifier shows what the Python bake writes; ``sky_from_group`` reads
such a group back into a Sky (the bake of that Sky is the bake of the node tree).
"""
import dataclasses

import bpy
import numpy as np

from ..addon.core import coverage as coverage_mod
from ..addon.core import genres
from . import LIBRARY, cumulonimbus_group, layer_genre
from .graph import Graph, new_tree

VOLUME_GROUP = "Multigenre Volume"
SKY_PREFIX = "Multigenre Sky"
SKY_PROPERTY = "multigenre_sky_file"     # the tree remembers the sky it was built from (for reading back)


def build_volume_group():
    tree = new_tree(VOLUME_GROUP)
    tree.is_modifier = False
    g = Graph(tree)
    sigma = g.input("Sigma", "FLOAT", 0.0, description="Scattering coefficient field (1/m)")
    smu = g.input("Sigma Mu", "FLOAT", 0.0, description="Sigma times mu (field)")
    lo = g.input("Min", "VECTOR", (-5000.0, -5000.0, 25.0), description="Centre of the first voxel (m)")
    hi = g.input("Max", "VECTOR", (5000.0, 5000.0, 3975.0), description="Centre of the last voxel (m)")
    size = g.input("Voxel Size", "FLOAT", 50.0, 0.5, description="Voxel size in renders (m)")
    preview = g.input("Preview Voxel Size", "FLOAT", 400.0, 0.5, description="Voxel size in the viewport (m)")
    viewport = g.node("GeometryNodeIsViewport").outputs[0]
    h = g.switch(viewport, size, preview)
    span = g.vmath("SUBTRACT", hi, lo)
    cube = g.node("GeometryNodeVolumeCube")
    g.set(cube.inputs["Density"], sigma)
    g.set(cube.inputs["Min"], lo)
    g.set(cube.inputs["Max"], hi)
    for axis, length in zip("XYZ", g.xyz(span)):
        g.set(cube.inputs[f"Resolution {axis}"], g.add(g.math("ROUND", g.div(length, h)), 1.0))
    get = g.node("GeometryNodeGetNamedGrid", data_type="FLOAT")
    g.set(get.inputs["Volume"], cube.outputs[0])
    get.inputs["Name"].default_value = "density"
    get.inputs["Remove"].default_value = False
    to_grid = g.node("GeometryNodeFieldToGrid", data_type="FLOAT")
    to_grid.grid_items.new("FLOAT", "mu")
    g.set(to_grid.inputs["Topology"], get.outputs["Grid"])
    g.set(to_grid.inputs["mu"], g.math("MINIMUM", g.math("DIVIDE", smu, g.math("MAXIMUM", sigma, 1e-30)), 1.0))
    store = g.node("GeometryNodeStoreNamedGrid", data_type="FLOAT")
    g.set(store.inputs["Volume"], get.outputs["Volume"])
    store.inputs["Name"].default_value = "mu"
    g.set(store.inputs["Grid"], to_grid.outputs[0])
    g.output("Volume", "GEOMETRY", store.outputs[0])
    return tree


def block_names():
    """The groups a sky group is made of: the layer group, one per layer genre, the cumulonimbus, the volume."""
    names = [layer_genre.LAYER_GROUP, cumulonimbus_group.GROUP, VOLUME_GROUP]
    for genre, info in genres.modelled_genres().items():
        if genres.kind_of(genre) == "layer":
            names += [layer_genre.genre_group_name(genre, species) for species in info.species]
    return names


def ensure_groups(from_library=True):
    """The genre, cumulonimbus and volume groups by name: those missing are appended from the shipped
    library (fast; a test keeps it identical to the builders) or, failing that, built."""
    missing = [n for n in block_names() if bpy.data.node_groups.get(n) is None]
    if missing and from_library and LIBRARY.exists():
        with bpy.data.libraries.load(str(LIBRARY), link=False) as (src, dst):
            dst.node_groups = [n for n in src.node_groups if n in missing]
        for tree in dst.node_groups:
            if tree is not None:
                tree.asset_clear()          # appended for use, not as assets of the user's file
        missing = [n for n in block_names() if bpy.data.node_groups.get(n) is None]
    if missing:
        layer_genre.build_all()
        cumulonimbus_group.build()
        build_volume_group()
    return {t.name: t for t in bpy.data.node_groups}


def _coverage_image(name, field):
    """A float image of a coverage sampled at the voxel columns (pixel centres on the column centres)."""
    nx, ny = field.shape
    img = bpy.data.images.get(name)
    if img is None or tuple(img.size) != (nx, ny):
        if img is not None:
            bpy.data.images.remove(img)
        img = bpy.data.images.new(name, nx, ny, alpha=False, float_buffer=True, is_data=True)
    px = np.ones((ny, nx, 4), np.float32)
    px[..., :3] = field.T[..., None]              # (x, y) -> rows of y from the bottom (-y)
    img.pixels.foreach_set(px.ravel())
    img.update()
    img.pack()
    return img


def set_coverage(node, sky, layer):
    """A genre node's coverage: a constant, or an image of the coverage at the build frame over the domain
    (one pixel per voxel column), which the node moves with its wind offset."""
    cov = layer.coverage
    if cov.source == "constant":
        node.inputs["Coverage"].default_value = cov.value
        node.inputs["Use Coverage Image"].default_value = False
        return
    d = sky.domain
    field = coverage_mod.sample(cov, d, sky.seed, layer.coverage_stream, frame=sky.current_frame)
    nx, ny, _ = d.shape()
    node.inputs["Coverage"].default_value = 1.0
    node.inputs["Use Coverage Image"].default_value = True
    node.inputs["Coverage Image"].default_value = _coverage_image(f"{sky.name} {layer.key} coverage", field)
    node.inputs["Map Min"].default_value = (d.x[0], d.y[0], 0.0)
    node.inputs["Map Max"].default_value = (d.x[0] + nx * d.voxel_size, d.y[0] + ny * d.voxel_size, 0.0)


def group_name(sky):
    return f"{SKY_PREFIX}: {sky.name}"


def build_sky_group(sky):
    """A modifier group showing ``sky`` (every genre, its parameters and coverage, wind by elapsed time)."""
    groups = ensure_groups()
    tree = new_tree(group_name(sky))
    tree.is_modifier = True
    g = Graph(tree, rows=8)
    d = sky.domain
    # The object's own Volume, which the grids are stored into: a Volume the nodes make carries Blender's
    # default render settings, and Cycles reads those (its Clipping, cloud_material.render_every_voxel).
    own = g.input("Geometry", "GEOMETRY")
    voxel = g.input("Voxel Size", "FLOAT", d.voxel_size, 0.5, description="Voxel size in renders (m)")
    preview = g.input("Preview Voxel Size", "FLOAT", max(d.voxel_size, 4.0 * d.voxel_size), 0.5,
                      description="Voxel size in the viewport (m)")
    elapsed = g.input("Elapsed Time (s)", "FLOAT", sky.animation.elapsed_s(sky.current_frame),
                      description="Time since the first frame: the wind carries each genre by wind x time")
    seed = g.input("Seed", "INT", sky.seed, 0)
    sigma, smu = 0.0, 0.0
    for layer in sky.genres:
        wind = sky.wind_of(layer)
        offset = g.vmath("SCALE", g.vec(wind[0], wind[1], 0.0), scale=elapsed)
        if layer.kind == "layer":
            node = g.node("GeometryNodeGroup")
            node.node_tree = groups[layer_genre.genre_group_name(layer.genre, layer.species)]
            for spec in genres.parameter_specs("layer"):
                node.inputs[layer_genre.socket_label(spec.name)].default_value = layer.params[spec.name]
            outs = [(node, 1.0)]
        else:
            cells = cumulonimbus_group.cell_centres(sky, layer)
            outs = []
            for n, (cx, cy) in enumerate(cells):
                node = g.node("GeometryNodeGroup")
                node.node_tree = groups[cumulonimbus_group.GROUP]
                cumulonimbus_group.set_inputs(node, sky, layer, n, (cx, cy))
                outs.append((node, 1.0))
        for node, _ in outs:
            node.label = layer.key
            set_coverage(node, sky, layer)
            node.inputs["Density"].default_value = layer.density
            g.set(node.inputs["Wind Offset"], offset)
            g.set(node.inputs["Seed"], seed)
            sigma = node.outputs["Sigma"] if sigma == 0.0 else g.add(sigma, node.outputs["Sigma"])
            smu = node.outputs["Sigma Mu"] if smu == 0.0 else g.add(smu, node.outputs["Sigma Mu"])
    vol = g.node("GeometryNodeGroup")
    vol.node_tree = groups[VOLUME_GROUP]
    g.set(vol.inputs["Sigma"], sigma)
    g.set(vol.inputs["Sigma Mu"], smu)
    nx, ny, nz = d.shape()
    h = d.voxel_size
    vol.inputs["Min"].default_value = tuple(o + 0.5 * h for o in d.origin)
    vol.inputs["Max"].default_value = tuple(o + (n - 0.5) * h for o, n in zip(d.origin, (nx, ny, nz)))
    g.set(vol.inputs["Voxel Size"], voxel)
    g.set(vol.inputs["Preview Voxel Size"], preview)
    for name in ("density", "mu"):
        get = g.node("GeometryNodeGetNamedGrid", data_type="FLOAT")
        g.set(get.inputs["Volume"], vol.outputs[0])
        get.inputs["Name"].default_value = name
        get.inputs["Remove"].default_value = False
        store = g.node("GeometryNodeStoreNamedGrid", data_type="FLOAT")
        g.set(store.inputs["Volume"], own)
        store.inputs["Name"].default_value = name
        g.set(store.inputs["Grid"], get.outputs["Grid"])
        own = store.outputs[0]
    g.output("Geometry", "GEOMETRY", own)
    if sky.source is not None:
        tree[SKY_PROPERTY] = str(sky.source)
    return tree


def sky_from_group(tree, base_sky):
    """The Sky a sky group shows: ``base_sky`` (its domain, coverage and cells) with the genre parameters,
    densities and seed as the group's nodes now hold them.  Node values are float32: a value the user did
    not edit reads back as the sky's own value, so an unedited group bakes exactly as the sky does."""
    sky = dataclasses.replace(base_sky, genres=[])
    seed_socket = tree.interface.items_tree.get("Seed")
    if seed_socket is not None:
        sky.seed = int(seed_socket.default_value)
    by_key = {}
    for n in tree.nodes:
        if n.bl_idname == "GeometryNodeGroup" and n.label:
            by_key.setdefault(n.label, n)
    for layer in base_sky.genres:
        node = by_key.get(layer.key)
        if node is None:
            continue
        copy = dataclasses.replace(layer, params=dict(layer.params))
        for spec in genres.parameter_specs(layer.kind):
            label = layer_genre.socket_label(spec.name)
            if label in node.inputs:
                copy.params[spec.name] = _read(node.inputs[label].default_value, layer.params[spec.name],
                                               spec.integer)
        copy.density = _read(node.inputs["Density"].default_value, layer.density, False)
        sky.genres.append(copy)
    return sky


def _read(node_value, original, integer):
    if integer:
        return int(node_value)
    return original if np.float32(original) == np.float32(node_value) else float(node_value)
