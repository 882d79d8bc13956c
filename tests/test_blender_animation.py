"""Coverage images and keys in Blender, frame-range bakes into VDB sequences, and animation renders."""
import math

import numpy as np
import pytest

from addon.core import coverage, vdb


def _setup(scene, tmp_path, genre="stratus"):
    s = scene.multigenre_sky
    s.x_range, s.y_range, s.z_range, s.voxel_size = (-800, 800), (-800, 800), (0, 2000), 50.0
    s.genres.clear()
    s.horizon_km = 0.0
    s.output_path = str(tmp_path / "sky.vdb")
    s.hours_per_frame = 0.05
    scene.frame_start, scene.frame_end, scene.frame_current = 1, 3, 1
    import bpy
    bpy.ops.multigenre.add_genre(genre=genre)
    return s


def _paint(image, fn):
    """Write coverage into an image's pixels as Texture Paint strokes do (row 0 is the bottom, -y)."""
    w, h = image.size
    px = np.zeros((h, w, 4), np.float32)
    px[..., 3] = 1.0
    px[..., :3] = fn(*np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h))[..., None]
    image.pixels.foreach_set(px.ravel())
    image.update()


def _bridge():
    return __import__("bl_ext.dev.multigenre_clouds.addon.blender.sky_bridge", fromlist=["sky_bridge"])


def test_new_coverage_image_is_float_data_sized_from_the_domain(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    assert blender.ops.multigenre.new_coverage_image() == {"FINISHED"}
    img = s.genres[0].coverage_image
    assert s.genres[0].coverage_source == "IMAGE"
    assert tuple(img.size) == (32, 32)                  # one pixel per 50 m voxel column over 1600 m
    assert img.is_float and img.colorspace_settings.is_data
    s.voxel_size = 1.0
    blender.ops.multigenre.new_coverage_image()
    assert max(s.genres[0].coverage_image.size) == 1024


def test_paint_setup_makes_a_uv_mapped_canvas_in_texture_paint_mode(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    assert blender.ops.multigenre.paint_coverage() == {"FINISHED"}
    img = s.genres[0].coverage_image
    obj = blender.context.view_layer.objects.active
    assert obj.name == "Coverage Canvas" and obj.mode == "TEXTURE_PAINT" and obj.hide_render
    xs = [v.co.x for v in obj.data.vertices]
    assert (min(xs), max(xs)) == pytest.approx((-800.0, 800.0))
    assert len(obj.data.uv_layers) == 1
    tex = obj.active_material.node_tree.nodes.active
    assert tex.bl_idname == "ShaderNodeTexImage" and tex.image == img
    assert empty_scene.tool_settings.image_paint.canvas == img
    blender.ops.object.mode_set(mode="OBJECT")


def test_painted_pixels_survive_save_and_reopen_and_reach_the_bake(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    blender.ops.multigenre.new_coverage_image()
    img = s.genres[0].coverage_image
    _paint(img, lambda u, v: (u > 0.5).astype(float) * 0.75)      # east half at 0.75
    assert img.is_dirty
    path = tmp_path / "painted.blend"
    blender.ops.wm.save_as_mainfile(filepath=str(path))           # the save handler packs the paint
    blender.ops.wm.open_mainfile(filepath=str(path))
    scene = blender.context.scene
    img = scene.multigenre_sky.genres[0].coverage_image
    w, h = img.size
    buf = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(buf)
    red = buf.reshape(h, w, 4)[..., 0]
    assert red[:, w // 2 + 1:].min() == pytest.approx(0.75) and red[:, :w // 2 - 1].max() == 0.0
    scene.multigenre_sky.output_path = str(tmp_path / "sky.vdb")
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    grids, _ = vdb.read_dense(tmp_path / "sky.vdb", (32, 32, 40))
    columns = grids["density"].max(axis=2)
    assert columns[17:].max() > 0 and columns[:15].max() == 0


def test_keys_are_added_in_frame_order_and_interpolated(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    g = s.genres[0]
    empty_scene.frame_set(5)
    assert blender.ops.multigenre.coverage_key_add() == {"FINISHED"}
    empty_scene.frame_set(1)
    blender.ops.multigenre.coverage_key_add()
    assert [k.frame for k in g.coverage_keys] == [1, 5] and g.coverage_source == "KEYS"
    with pytest.raises(RuntimeError, match="already has a coverage key at frame 1"):
        blender.ops.multigenre.coverage_key_add()
    _paint(g.coverage_keys[0].image, lambda u, v: np.full_like(u, 0.2))
    _paint(g.coverage_keys[1].image, lambda u, v: np.full_like(u, 1.0))
    sky = _bridge().to_sky(s, scene=empty_scene, frame=2)
    layer = sky.layer("stratus")
    field = coverage.sample(layer.coverage, sky.domain, frame=2)
    assert np.allclose(field, 0.2 + 0.25 * 0.8, atol=1e-6)                      # a quarter of the way
    g.interpolation = "CONSTANT"
    sky = _bridge().to_sky(s, scene=empty_scene, frame=4)
    assert np.allclose(coverage.sample(sky.layer("stratus").coverage, sky.domain, frame=4), 0.2, atol=1e-6)


def test_bad_keys_are_reported(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    g = s.genres[0]
    blender.ops.multigenre.coverage_key_add()
    empty_scene.frame_set(3)
    blender.ops.multigenre.coverage_key_add()
    g.active_key = 1
    blender.ops.multigenre.coverage_key_move(direction="UP")                  # now frames 3, 1
    assert [k.frame for k in g.coverage_keys] == [3, 1]
    with pytest.raises(RuntimeError, match="frames must increase"):
        blender.ops.multigenre.bake()
    blender.ops.multigenre.coverage_key_move(direction="DOWN")
    g.coverage_keys[1].image = blender.data.images.new("odd", 20, 8, float_buffer=True, is_data=True)
    with pytest.raises(RuntimeError, match="one size"):
        blender.ops.multigenre.bake()
    g.coverage_keys[1].image = None
    with pytest.raises(RuntimeError, match="key at frame 1 has no image|key at frame 3 has no image"):
        blender.ops.multigenre.bake()
    g.active_key = 1
    blender.ops.multigenre.coverage_key_remove()
    assert len(g.coverage_keys) == 1 and blender.ops.multigenre.bake() == {"FINISHED"}


def test_keyed_wind_is_integrated_over_time(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    s.wind = (0.0, 0.0)
    s.keyframe_insert("wind", index=0, frame=1)
    s.wind = (10.0, 0.0)
    s.keyframe_insert("wind", index=0, frame=5)
    sky = _bridge().to_sky(s, scene=empty_scene, frame=5)
    # An eased ramp from 0 to 10 m/s over 4 frames averages 5 m/s (symmetric Bezier), 0.05 h per frame.
    expected = 5.0 * 4 * 0.05 * 3600.0
    assert sky.shift_of(sky.layer("stratus"))[0] == pytest.approx(expected, rel=1e-3)
    assert sky.shift_of(sky.layer("stratus"))[1] == 0.0
    empty_scene.animation_data_clear()


def _range_bake(blender, scene, s):
    s.genres[0].coverage_value = 1.0
    s.wind = (4.0, 0.0)
    blender.ops.multigenre.add_genre(genre="cumulus")
    g = s.genres[1]
    g.use_own_wind, g.wind = True, (0.0, 0.0)                # calm band: baked once, reused
    return blender.ops.multigenre.bake(frames="RANGE")


def test_frame_range_bake_writes_a_sequence_the_volume_plays(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    assert _range_bake(blender, empty_scene, s) == {"FINISHED"}
    files = sorted(p.name for p in tmp_path.glob("sky_*.vdb"))
    assert files == ["sky_0001.vdb", "sky_0002.vdb", "sky_0003.vdb"]
    vol = s.volume_object.data
    assert vol.is_sequence and vol.frame_duration == 3
    grids = [vdb.read_dense(tmp_path / f, (32, 32, 40))[0]["density"] for f in files]
    assert not np.array_equal(grids[0], grids[2])
    for frame in (1, 2, 3):
        empty_scene.frame_set(frame)
        depsgraph = blender.context.evaluated_depsgraph_get()
        path = s.volume_object.evaluated_get(depsgraph).data.grids.frame_filepath
        assert path.endswith(f"sky_{frame:04d}.vdb")


def test_a_frame_range_bake_with_levels_plays_each_level_as_a_sequence(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    s.horizon_km = 3.0                                      # levels 1 and 2 around the 1.6 km domain
    assert _range_bake(blender, empty_scene, s) == {"FINISHED"}
    assert sorted(p.name for p in tmp_path.glob("sky.lod*.vdb")) == [
        f"sky.lod{n}_{f:04d}.vdb" for n in (1, 2) for f in (1, 2, 3)]
    children = sorted(s.volume_object.children, key=lambda o: o.name)
    assert [c.name for c in children] == ["Multigenre Sky LOD1", "Multigenre Sky LOD2"]
    for frame in (1, 3):
        empty_scene.frame_set(frame)
        depsgraph = blender.context.evaluated_depsgraph_get()
        for number, child in enumerate(children, 1):
            assert child.data.is_sequence and child.data.frame_duration == 3
            grids = child.evaluated_get(depsgraph).data.grids
            assert grids.frame_filepath.endswith(f"sky.lod{number}_{frame:04d}.vdb") and grids.load()


def test_animation_renders_frame_by_frame_with_both_engines(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    s.z_range = (0.0, 2500.0)
    assert _range_bake(blender, empty_scene, s) == {"FINISHED"}
    cam = blender.data.objects.new("Camera", blender.data.cameras.new("Camera"))
    cam.location, cam.rotation_euler = (0.0, -1500.0, 600.0), (math.radians(80.0), 0.0, 0.0)
    empty_scene.collection.objects.link(cam)
    empty_scene.camera = cam
    sun = blender.data.objects.new("Sun", blender.data.lights.new("Sun", "SUN"))
    sun.rotation_euler = (math.radians(40.0), 0.0, math.radians(30.0))
    empty_scene.collection.objects.link(sun)
    r = empty_scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = 40, 24, 100
    r.image_settings.file_format = "OPEN_EXR"
    empty_scene.multigenre_render.quality = "DRAFT"
    empty_scene.cycles.samples = 2
    empty_scene.cycles.device = "CPU"
    from addon.core import bundled
    oiio = bundled.openimageio()
    for engine in ("MULTIGENRE_SKY", "CYCLES"):
        r.engine = engine
        r.filepath = str(tmp_path / engine / "frame_####")
        blender.ops.render.render(animation=True)
        frames = []
        for frame in (1, 2, 3):
            inp = oiio.ImageInput.open(str(tmp_path / engine / f"frame_{frame:04d}.exr"))
            frames.append(np.asarray(inp.read_image(0, 0, 0, 3, "float")))
            inp.close()
        assert all(np.isfinite(f).all() and f.mean() > 0 for f in frames)
        assert not np.allclose(frames[0], frames[2])               # the clouds moved


def test_the_cold_front_loads_with_its_keys_and_matches_the_core_coverage(blender, empty_scene, tmp_path):
    from conftest import REPO

    from addon.core import sky as sky_mod
    path = REPO / "examples" / "cold_front" / "cold_front.toml"
    assert blender.ops.multigenre.load_sky(filepath=str(path)) == {"FINISHED"}
    s = empty_scene.multigenre_sky
    assert len(s.genres) == 7 and (empty_scene.frame_start, empty_scene.frame_end) == (1, 25)
    cu = next(g for g in s.genres if g.genre == "cumulus")
    assert cu.coverage_source == "KEYS" and [k.frame for k in cu.coverage_keys] == [1, 13, 25]
    assert cu.use_map_extent and tuple(cu.map_extent_x) == (-600000.0, 60000.0)
    assert all(k.image.colorspace_settings.is_data for k in cu.coverage_keys)
    core = sky_mod.load(path).at_frame(10)
    ours = _bridge().to_sky(s, scene=empty_scene, frame=10)
    for a, b in zip(core.genres, ours.genres):
        assert (a.genre, a.species) == (b.genre, b.species)
        assert core.shift_of(a) == pytest.approx(ours.shift_of(b))
        ca = coverage.sample(a.coverage, core.domain, frame=10, shift=core.shift_of(a))
        cb = coverage.sample(b.coverage, ours.domain, frame=10, shift=ours.shift_of(b))
        assert np.abs(ca - cb).max() < 1e-3, a.key


def test_coverage_image_loads_from_a_file_as_data(blender, empty_scene, tmp_path):
    from addon.core import bundled
    s = _setup(empty_scene, tmp_path)
    oiio = bundled.openimageio()
    path = tmp_path / "painted.png"
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(16, 16, 1, "uint8"))
    pixels = np.zeros((16, 16, 1), np.uint8)
    pixels[:, 8:] = 255                                  # east half covered
    out.write_image(pixels)
    out.close()
    assert blender.ops.multigenre.load_coverage_image(filepath=str(path)) == {"FINISHED"}
    img = s.genres[0].coverage_image
    assert s.genres[0].coverage_source == "IMAGE" and img.colorspace_settings.is_data
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    grids, _ = vdb.read_dense(tmp_path / "sky.vdb", (32, 32, 40))
    columns = grids["density"].max(axis=2)
    assert columns[17:].max() > 0 and columns[:15].max() == 0
    with pytest.raises(RuntimeError, match="cannot load"):
        blender.ops.multigenre.load_coverage_image(filepath=str(tmp_path / "missing.png"))
