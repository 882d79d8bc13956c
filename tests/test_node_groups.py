"""The Geometry Nodes groups: the grids they evaluate against the core's bake, voxel for voxel."""
import os

import numpy as np
import pytest
from conftest import REPO

from addon.core import bake, bundled, genres, noise
from addon.core import sky as sky_mod

PRESETS = sorted(p.stem for p in (REPO / "examples" / "genres").glob("*.toml"))


def _module(name):
    return __import__(f"bl_ext.dev.multigenre_clouds.node_groups.{name}", fromlist=[name])


def cropped(preset, columns=24, coverage=None):
    """A preset sky cut down to ``columns`` x ``columns`` voxel columns at its centre, over its genre's band."""
    s = sky_mod.load(REPO / "examples" / "genres" / f"{preset}.toml")
    d = s.domain
    h = d.voxel_size
    g = s.genres[0]
    if g.kind == "cumulonimbus":
        cx, cy = g.cells[0] if g.cells else ((d.x[0] + d.x[1]) / 2, (d.y[0] + d.y[1]) / 2)
        half = columns * h / 2
        d.x, d.y = (cx - half, cx + half), (cy - half, cy + half)
        g.cells = [(cx, cy)]
    else:
        cx, cy = (d.x[0] + d.x[1]) / 2, (d.y[0] + d.y[1]) / 2
        d.x, d.y = (cx - columns * h / 2, cx + columns * h / 2), (cy - columns * h / 2, cy + columns * h / 2)
        lo, hi = genres.band(g.params)
        d.z = (max(d.z[0], h * np.floor(lo / h) - 2 * h), min(d.z[1], h * np.ceil(hi / h) + 2 * h))
    d.horizon_km = 0.0                  # the node groups make the domain itself (level 0)
    if coverage is not None:
        g.coverage = coverage
    elif g.coverage.source != "constant":
        g.coverage = sky_mod.Coverage(source="constant", value=0.9)
    return s


def sky_object(blender, tree):
    """A Volume object with the sky group as its modifier, evaluated at full resolution in the viewport too."""
    obj = blender.data.objects.new("gn", blender.data.volumes.new("gn"))
    blender.context.scene.collection.objects.link(obj)
    mod = obj.modifiers.new("sky", "NODES")
    mod.node_group = tree
    items = tree.interface.items_tree
    if "Preview Voxel Size" in items:
        mod[items["Preview Voxel Size"].identifier] = items["Voxel Size"].default_value
    return obj


def read_grids(blender, obj, shape):
    """The evaluated object's grids as (nx, ny, nz) arrays, with their transforms."""
    import tempfile
    depsgraph = blender.context.evaluated_depsgraph_get()
    depsgraph.update()
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "grids.vdb")
        obj.evaluated_get(depsgraph).data.grids.save(path)
        grids = bundled.openvdb().readAll(path)[0]
    out = {}
    for grid in grids:
        arr = np.zeros(shape, np.float32)
        grid.copyToArray(arr, ijk=(0, 0, 0))
        out[grid.name] = (arr, grid.transform)
    return out


def node_grids(blender, tree, shape):
    obj = sky_object(blender, tree)
    try:
        return read_grids(blender, obj, shape)
    finally:
        blender.data.objects.remove(obj)


@pytest.fixture(scope="module")
def groups(blender):
    """The add-on's node groups from the builders, once for the module (building them takes seconds)."""
    return _module("sky_group").ensure_groups(from_library=False)


def test_random_value_nodes_give_the_cores_octave_offsets(blender, empty_scene):
    graph = _module("graph")
    tree = graph.new_tree("offsets probe")
    g = graph.Graph(tree)
    g.input("Geometry", "GEOMETRY")
    store = g.node("GeometryNodeStoreNamedAttribute", data_type="FLOAT_VECTOR")
    store.inputs["Name"].default_value = "offset"
    g.set(store.inputs["Geometry"], g.group_in.outputs["Geometry"])
    g.set(store.inputs["Value"], g.random_offset(1234, 37.0, 5))
    g.output("Geometry", "GEOMETRY", store.outputs[0])
    mesh = blender.data.meshes.new("p")
    mesh.from_pydata([(0, 0, 0)], [], [])
    obj = blender.data.objects.new("p", mesh)
    empty_scene.collection.objects.link(obj)
    obj.modifiers.new("m", "NODES").node_group = tree
    ev = obj.evaluated_get(blender.context.evaluated_depsgraph_get())
    got = np.array(ev.data.attributes["offset"].data[0].vector)
    np.testing.assert_allclose(got, noise.octave_offsets(1234, 37, 6)[5], rtol=0, atol=1e-4)


@pytest.mark.parametrize("preset", PRESETS)
def test_node_group_matches_the_core_for_every_genre(blender, groups, preset):
    s = cropped(preset)
    tree = _module("sky_group").build_sky_group(s)
    core = bake.bake(s, dense=True)
    sigma, mu = core.dense()
    assert sigma.max() > 0, "the cropped sky must hold some cloud"
    grids = node_grids(blender, tree, sigma.shape)
    d = s.domain
    origin = np.array(grids["density"][1].indexToWorld((0, 0, 0)))
    np.testing.assert_allclose(origin, np.array(d.origin) + 0.5 * d.voxel_size, atol=1e-2)
    err = np.abs(grids["density"][0] - sigma).max()
    assert err <= 1e-3 * sigma.max(), f"{preset}: max |sigma error| {err:.3g} of peak {sigma.max():.3g}"
    cloudy = sigma > 1e-3 * sigma.max()
    assert np.abs(grids["mu"][0][cloudy] - mu[cloudy]).max() < 1e-2


def test_image_coverage_and_wind_offset_match_the_core(blender, groups, tmp_path):
    rng = np.random.default_rng(2)
    from addon.core import maps
    img = np.clip(maps.gaussian_filter(rng.uniform(size=(24, 24)), 2.0) * 3 - 1, 0, 1)
    np.save(tmp_path / "cov.npy", img)
    s = cropped("stratocumulus", coverage=sky_mod.Coverage(source="image", image=tmp_path / "cov.npy"))
    s.animation.hours_per_frame = 1.0 / 3600.0          # a second per frame: at frame 31 the wind moved 30 s
    s.frame = 31
    tree = _module("sky_group").build_sky_group(s)
    sigma, _ = bake.bake(s, dense=True).dense()
    assert sigma.max() > 0 and (sigma.max(axis=2) == 0).any()      # patchy: the map matters
    got = node_grids(blender, tree, sigma.shape)["density"][0]
    # Compare where the wind-shifted point stays inside the map by more than half a pixel (at the rim
    # Blender's Clip extension blends with black where the core holds the edge pixel).
    d = s.domain
    sx, sy = s.shift_of(s.genres[0])
    xs, ys = maps.column_centres(d)
    inner_x = (xs - sx >= d.x[0] + d.voxel_size / 2) & (xs - sx <= d.x[1] - d.voxel_size / 2)
    inner_y = (ys - sy >= d.y[0] + d.voxel_size / 2) & (ys - sy <= d.y[1] - d.voxel_size / 2)
    inner = inner_x[:, None] & inner_y[None, :]
    assert inner.sum() > 300 and (sigma[inner].max(axis=-1) > 0).any()
    assert np.abs(got - sigma)[inner].max() <= 1e-3 * sigma.max()


def test_keyed_elapsed_time_moves_the_clouds_as_the_core_does(blender, groups):
    s = cropped("cumulus_mediocris")
    s.animation.hours_per_frame = 1.0 / 60.0            # a minute per frame
    tree = _module("sky_group").build_sky_group(s)
    obj = sky_object(blender, tree)
    mod = obj.modifiers["sky"]
    ident = tree.interface.items_tree["Elapsed Time (s)"].identifier
    for frame in (1, 11):
        mod[ident] = s.animation.elapsed_s(frame)
        obj.keyframe_insert(f'modifiers["sky"]["{ident}"]', frame=frame)
    grids = []
    for frame in (1, 11):
        blender.context.scene.frame_set(frame)
        core, _ = bake.bake(s.at_frame(frame), dense=True).dense()
        got = read_grids(blender, obj, core.shape)["density"][0]
        assert np.abs(got - core).max() <= 1e-3 * core.max(), frame
        grids.append(got)
    assert not np.allclose(grids[0], grids[1])          # 600 s of wind moved the clouds
    blender.context.scene.frame_set(1)
    blender.data.objects.remove(obj)


def test_an_unedited_group_bakes_exactly_like_its_sky_and_edits_reach_the_bake(blender, groups, tmp_path):
    sg = _module("sky_group")
    s = sky_mod.load(REPO / "examples" / "mixed_sky.toml")
    tree = sg.build_sky_group(s)
    back = sg.sky_from_group(tree, s)
    a, b = bake.bake(s), bake.bake(back)
    assert a.params_hash == b.params_hash
    assert a.sigma.tobytes() == b.sigma.tobytes() and a.origins.tobytes() == b.origins.tobytes()
    node = next(n for n in tree.nodes if n.label == "stratocumulus")
    node.inputs["Base (m)"].default_value = 1500.0
    node.inputs["Density"].default_value = 0.5
    edited = sg.sky_from_group(tree, s)
    assert edited.layer("stratocumulus").params["base_m"] == 1500.0
    assert edited.layer("stratocumulus").density == 0.5
    assert edited.layer("cirrus").params == s.layer("cirrus").params
    assert bake.bake(edited).params_hash != a.params_hash


def test_node_sky_object_is_live_and_bakes_its_node_values(blender, groups, tmp_path):
    from addon.core import vdb
    scene = blender.context.scene
    s = scene.multigenre_sky
    s.genres.clear()
    s.x_range, s.y_range, s.z_range, s.voxel_size = (-600, 600), (-600, 600), (0, 1600), 50.0
    s.output_path = str(tmp_path / "nodes.vdb")
    blender.ops.multigenre.add_genre(genre="stratus")
    assert blender.ops.multigenre.add_node_sky() == {"FINISHED"}
    obj = s.node_sky_object
    tree = obj.modifiers["Multigenre Sky Nodes"].node_group
    assert tree.is_modifier and obj.data.materials[0].name == "Multigenre Cloud"
    # Preview voxels in the viewport, final voxels in renders (Is Viewport).
    depsgraph = blender.context.evaluated_depsgraph_get()
    preview = obj.evaluated_get(depsgraph).data.grids["density"]
    assert preview is not None
    node = next(n for n in tree.nodes if n.label == "stratus")
    node.inputs["Density"].default_value = 0.25
    assert blender.ops.multigenre.bake(source="NODES") == {"FINISHED"}
    grids, meta = vdb.read_dense(tmp_path / "nodes.vdb", (24, 24, 32))
    s.genres[0].density = 0.25                         # the same edit made in the settings instead
    s.output_path = str(tmp_path / "settings.vdb")
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    again, meta2 = vdb.read_dense(tmp_path / "settings.vdb", (24, 24, 32))
    assert grids["density"].max() > 0
    assert grids["density"].tobytes() == again["density"].tobytes()
    assert meta["params_hash"] == meta2["params_hash"]


def test_world_setup_matches_the_engine_sun_and_zenith(blender, groups):
    from addon.core.render import daylight
    ws = __import__("bl_ext.dev.multigenre_clouds.addon.blender.world_setup", fromlist=["world_setup"])
    scene = blender.context.scene
    scene.multigenre_sky.sun_elevation, scene.multigenre_sky.sun_azimuth = np.radians(30.0), np.radians(120.0)
    assert blender.ops.multigenre.setup_world() == {"FINISHED"}
    sun = blender.data.objects[ws.SUN_NAME]
    z = np.array(sun.matrix_world.to_3x3().col[2])     # a Sun light shines along -Z: +Z points at the sun
    np.testing.assert_allclose(z, np.array(ws.toward_sun(30.0, 120.0)), atol=1e-6)
    strength, colour = daylight.sun_at_ground(30.0, 120.0)
    emission = next(n for n in sun.data.node_tree.nodes if n.bl_idname == "ShaderNodeEmission")
    assert emission.inputs["Strength"].default_value == pytest.approx(strength, rel=1e-6)
    assert 0.5 < strength < 1.0 and colour[2] < colour[0]            # air dims and reddens the sun
    # The calibrated sky has the engine's zenith luminance.
    target = ws.luminance(daylight.zenith_radiance(30.0, 120.0))
    got = ws.luminance(ws.render_world_radiance(scene.world, (0.0, 0.0, 1.0)))
    assert got == pytest.approx(target, rel=0.05)
    # And its brightest direction near the horizon is towards the sun's azimuth (the rotation convention).
    toward = np.array(ws.toward_sun(5.0, 120.0))
    away = np.array(ws.toward_sun(5.0, 300.0))
    assert ws.luminance(ws.render_world_radiance(scene.world, toward)) > \
        1.5 * ws.luminance(ws.render_world_radiance(scene.world, away))


def test_the_asset_library_holds_every_group_in_its_catalogs_and_each_evaluates(blender, groups):
    graph = _module("graph")
    path = REPO / "node_groups" / "multigenre_clouds.blend"
    cats = (REPO / "node_groups" / "blender_assets.cats.txt").read_text()
    with blender.data.libraries.load(str(path), link=False, assets_only=True) as (src, dst):
        names = [str(n) for n in src.node_groups]
        dst.node_groups = list(names)
    loaded = dict(zip(names, dst.node_groups))
    genre_names = [n for n in names if n.startswith("Multigenre ") and n not in (
        "Multigenre Layer", "Multigenre Volume") and not n.startswith("Multigenre Sky")]
    assert len(genre_names) == 12        # 8 layer genres, cumulus as its 3 species, and the cumulonimbus
    assert any(n.startswith("Multigenre Sky") for n in names)
    for tree in loaded.values():
        assert tree.asset_data is not None and tree.asset_data.catalog_id in cats
    volume = loaded["Multigenre Volume"]
    for name in genre_names:
        tree = graph.new_tree(f"probe {name}")
        g = graph.Graph(tree)
        node = g.node("GeometryNodeGroup")
        node.node_tree = loaded[name]
        vol = g.node("GeometryNodeGroup")
        vol.node_tree = volume
        g.set(vol.inputs["Sigma"], node.outputs["Sigma"])
        g.set(vol.inputs["Sigma Mu"], node.outputs["Sigma Mu"])
        h = 100.0
        if name.endswith("Cumulonimbus"):
            lo, hi = (-4000.0, -4000.0, 1000.0), (4000.0, 4000.0, 11000.0)
        else:
            base = node.inputs["Base (m)"].default_value
            top = base + 2.0 * node.inputs["Thickness (m)"].default_value
            lo, hi = (-1600.0, -1600.0, base - 200.0), (1600.0, 1600.0, top)
        vol.inputs["Min"].default_value, vol.inputs["Max"].default_value = lo, hi
        vol.inputs["Voxel Size"].default_value = vol.inputs["Preview Voxel Size"].default_value = h
        g.output("Geometry", "GEOMETRY", vol.outputs[0])
        shape = tuple(int(round((b - a) / h)) + 1 for a, b in zip(lo, hi))
        grids = node_grids(blender, tree, shape)
        assert grids["density"][0].max() > 0, name
        assert set(grids) == {"density", "mu"}


def test_asset_library_is_added_only_when_asked(blender, groups):
    library = _module("library")
    libraries = blender.context.preferences.filepaths.asset_libraries
    before = len(libraries)
    assert blender.ops.multigenre.add_asset_library() == {"FINISHED"}
    assert len(libraries) == before + 1 and libraries[-1].name == "Multigenre Clouds"
    assert blender.path.abspath(libraries[-1].path).rstrip("/") == str(library.HERE)
    assert blender.ops.multigenre.add_asset_library() == {"CANCELLED"}          # not twice
    blender.ops.preferences.asset_library_remove(index=len(libraries) - 1)


def _structure(tree):
    """What a group is made of: its interface (names, types, defaults), its nodes by type, its link count."""
    sockets = []
    for item in tree.interface.items_tree:
        default = getattr(item, "default_value", None)
        if hasattr(default, "__len__"):
            default = tuple(round(v, 6) for v in default)
        elif isinstance(default, float):
            default = round(default, 6)
        sockets.append((item.in_out, item.name, item.socket_type, default))
    kinds = sorted(n.bl_idname for n in tree.nodes)
    return sockets, kinds, len(tree.links)


def test_the_shipped_library_is_what_the_builders_build(blender, groups):
    from addon.core import sky as sky_mod
    sg = _module("sky_group")
    ready = sg.build_sky_group(sky_mod.load(REPO / "examples" / "mixed_sky.toml"))       # the ready sky
    built = {**{n: groups[n] for n in sg.block_names()}, ready.name: ready}
    with blender.data.libraries.load(str(REPO / "node_groups" / "multigenre_clouds.blend"), link=False) as (src, dst):
        dst.node_groups = [n for n in src.node_groups if n in built]
    shipped = {t.name.rsplit(".", 1)[0]: t for t in dst.node_groups}
    assert set(shipped) == set(built)
    for name, tree in shipped.items():
        assert _structure(tree) == _structure(built[name]), f"{name} is stale: run python3.11 dev.py assets"
    blender.data.node_groups.remove(ready)
    for tree in dst.node_groups:
        blender.data.node_groups.remove(tree)


def test_missing_groups_are_appended_from_the_library_and_match_the_core(blender, monkeypatch):
    # Last in this module: it replaces the groups the other tests share.
    sg = _module("sky_group")
    for name in sg.block_names():
        tree = blender.data.node_groups.get(name)
        if tree is not None:
            blender.data.node_groups.remove(tree)

    def no_building():
        raise AssertionError("the groups should come from the library, not the builders")
    monkeypatch.setattr(sg.layer_genre, "build_all", no_building)
    got = sg.ensure_groups()
    assert all(name in got for name in sg.block_names())
    assert all(got[name].asset_data is None for name in sg.block_names())     # not assets of this file
    s = cropped("altocumulus")
    sigma, _ = bake.bake(s, dense=True).dense()
    grid = node_grids(blender, sg.build_sky_group(s), sigma.shape)["density"][0]
    assert np.abs(grid - sigma).max() <= 1e-3 * sigma.max()
