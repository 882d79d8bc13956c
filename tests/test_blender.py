"""The add-on inside Blender: scene settings, the bake operator, the Volume object and its material."""
import math

import numpy as np
import pytest
from conftest import REPO


def _setup(scene, tmp_path):
    s = scene.multigenre_sky
    s.x_range, s.y_range, s.z_range, s.voxel_size = (-800, 800), (-800, 800), (0, 2000), 50.0
    s.genres.clear()
    s.horizon_km = 0.0
    s.output_path = str(tmp_path / "sky.vdb")
    return s


def test_load_sky_fills_the_scene(blender, empty_scene):
    assert blender.ops.multigenre.load_sky(filepath=str(REPO / "examples" / "quickstart.toml")) == {"FINISHED"}
    s = empty_scene.multigenre_sky
    assert s.seed == 7 and tuple(s.x_range) == (-6000.0, 6000.0)
    assert [g.genre for g in s.genres] == ["cumulus", "stratus"]
    assert s.genres[0].species == "mediocris" and s.genres[1].coverage_source == "PROCEDURAL"


def test_bake_operator_creates_a_volume_with_a_relative_path(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    blender.ops.multigenre.add_genre(genre="stratus")
    assert s.genres[0].base_m == pytest.approx(400.0)   # defaults from genres.toml
    blender.ops.wm.save_as_mainfile(filepath=str(tmp_path / "scene.blend"))
    s.output_path = "//clouds/sky.vdb"
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    obj = s.volume_object
    assert obj is not None and obj.type == "VOLUME"
    assert obj.data.filepath == "//clouds/sky.vdb"
    assert (tmp_path / "clouds" / "sky.vdb").exists()
    assert {g.name for g in obj.data.grids} == {"density", "mu"}
    assert obj.data.materials[0].name == "Multigenre Cloud"
    # A second bake updates the same object.
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    assert len([o for o in blender.data.objects if o.type == "VOLUME"]) == 1


def test_painted_image_coverage_reaches_the_bake(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    blender.ops.multigenre.add_genre(genre="stratus")
    img = blender.data.images.new("cov", 16, 16, float_buffer=True, is_data=True)
    px = np.zeros((16, 16, 4), np.float32)
    px[:, 8:, 0] = 1.0          # paint the east half (+x)
    img.pixels.foreach_set(px.ravel())
    s.genres[0].coverage_source, s.genres[0].coverage_image = "IMAGE", img
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    from addon.core import vdb
    grids, _ = vdb.read_dense(tmp_path / "sky.vdb", (32, 32, 40))
    columns = grids["density"].max(axis=2)
    assert columns[17:].max() > 0 and columns[:15].max() == 0


def test_bad_settings_are_reported_not_raised(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    blender.ops.multigenre.add_genre(genre="cumulus")
    s.genres[0].coverage_source = "IMAGE"          # but no image set
    with pytest.raises(RuntimeError, match="has no image"):
        blender.ops.multigenre.bake()
    assert not (tmp_path / "sky.vdb").exists()


def test_optical_depth_does_not_depend_on_the_unit_scale(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    blender.ops.multigenre.add_genre(genre="stratus")
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    obj = s.volume_object
    node = obj.data.materials[0].node_tree.nodes["Metres per unit"]
    for metres_per_unit in (1.0, 1000.0, 0.3048):
        empty_scene.unit_settings.scale_length = metres_per_unit
        depsgraph = blender.context.evaluated_depsgraph_get()
        depsgraph.update()
        scale = obj.evaluated_get(depsgraph).matrix_world.to_scale()
        density_per_unit = node.outputs[0].default_value
        # A path of L metres spans L * scale units, each with sigma * metres_per_unit extinction.
        assert scale.x == pytest.approx(1.0 / metres_per_unit)
        assert density_per_unit == pytest.approx(metres_per_unit)
        assert scale.x * density_per_unit == pytest.approx(1.0)
    empty_scene.unit_settings.scale_length = 1.0


def test_terrain_mesh_object_lifts_a_low_genre(blender, empty_scene, tmp_path):
    from addon.core import vdb
    s = _setup(empty_scene, tmp_path)
    s.z_range = (0.0, 1500.0)
    blender.ops.multigenre.add_genre(genre="stratus")
    g = s.genres[0]
    g.base_jitter_m, g.top_jitter, g.fill, g.erosion_strength, g.bottom_fade = 0.0, 0.0, 1.0, 0.0, 0.001

    def lowest_cloud():
        assert blender.ops.multigenre.bake() == {"FINISHED"}
        grids, _ = vdb.read_dense(tmp_path / "sky.vdb", (32, 32, 30))
        occupied = np.nonzero(grids["density"].max(axis=(0, 1)) > 0)[0]
        return (occupied[0] + 0.5) * 50.0

    flat = lowest_cloud()
    mesh = blender.data.meshes.new("ground")
    mesh.from_pydata([(-2000, -2000, 200), (2000, -2000, 200), (2000, 2000, 200), (-2000, 2000, 200)], [],
                     [(0, 1, 2, 3)])
    ground = blender.data.objects.new("ground", mesh)
    empty_scene.collection.objects.link(ground)
    s.terrain_object = ground
    s.terrain_filter_radius = 0.0
    raised = lowest_cloud()
    assert raised - flat == pytest.approx(g.terrain_follow * 200.0, abs=50.0)


def _engine_scene(blender, scene, tmp_path, horizon_km=0.0):
    import math
    s = _setup(scene, tmp_path)
    s.z_range = (0.0, 2500.0)
    s.horizon_km = horizon_km
    blender.ops.multigenre.add_genre(genre="cumulus")
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    cam = blender.data.objects.new("Camera", blender.data.cameras.new("Camera"))
    cam.location = (0.0, -1500.0, 600.0)
    cam.rotation_euler = (math.radians(80.0), 0.0, 0.0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    sun = blender.data.objects.new("Sun", blender.data.lights.new("Sun", "SUN"))
    sun.rotation_euler = (math.radians(40.0), 0.0, math.radians(30.0))
    sun.data.energy = 1.0
    scene.collection.objects.link(sun)
    scene.render.engine = "MULTIGENRE_SKY"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 48, 32, 100
    scene.multigenre_render.quality = "DRAFT"
    return s


def test_render_engine_renders_the_scene_like_the_core(blender, empty_scene, tmp_path):
    from addon.core.render import renderer
    _engine_scene(blender, empty_scene, tmp_path)
    empty_scene.render.image_settings.file_format = "OPEN_EXR"
    empty_scene.render.filepath = str(tmp_path / "engine.exr")
    blender.ops.render.render(write_still=True)
    from addon.core import bundled
    oiio = bundled.openimageio()
    img = oiio.ImageInput.open(str(tmp_path / "engine.exr"))
    pixels = np.asarray(img.read_image(0, 0, 0, 3, "float")).reshape(32, 48, 3)
    img.close()
    assert np.isfinite(pixels).all() and pixels.mean() > 0
    # The same scene through the core: the engine must agree (same camera, sun and volume).
    mod = __import__("bl_ext.dev.multigenre_clouds.addon.blender.engine.export", fromlist=["export"])
    depsgraph = blender.context.evaluated_depsgraph_get()
    scene = mod.render_scene(empty_scene, depsgraph, 48, 32)
    out = renderer.render(scene, mod.settings(empty_scene), 48, 32)
    np.testing.assert_allclose(pixels, out.rgb[::-1], rtol=1e-4, atol=1e-7)


def test_a_sky_with_levels_bakes_a_volume_per_level_and_the_engine_renders_them_as_the_core(blender, empty_scene,
                                                                                           tmp_path):
    """Horizon (km) continues the 1.6 km domain in levels out to 3 km: the bake makes a Volume object per level
    (children of the sky's, with the cloud material), the engine reads them as levels, and its image is the
    core's of the same sky (the clouds on the curved ground); a bake without levels removes them, and the sky file
    keeps the settings."""
    from addon.core import levels
    from addon.core import sky as sky_mod
    from addon.core.render import from_sky, renderer
    s = _engine_scene(blender, empty_scene, tmp_path, horizon_km=3.0)
    obj = s.volume_object
    children = sorted(obj.children, key=lambda o: o.name)
    assert [c.name for c in children] == ["Multigenre Sky LOD1", "Multigenre Sky LOD2"]
    for number, child in enumerate(children, 1):
        assert child.type == "VOLUME" and child.data.filepath.endswith(f"sky.lod{number}.vdb")
        assert {g.name for g in child.data.grids} == {"density", "mu"}
        assert child.data.materials[0].name == "Multigenre Cloud"
        assert np.allclose(np.array(child.matrix_world), np.array(obj.matrix_world))
    mod = __import__("bl_ext.dev.multigenre_clouds.addon.blender.engine.export", fromlist=["export"])
    depsgraph = blender.context.evaluated_depsgraph_get()
    scene = mod.render_scene(empty_scene, depsgraph, 48, 32)
    bridge = __import__("bl_ext.dev.multigenre_clouds.addon.blender.sky_bridge", fromlist=["sky_bridge"])
    sky = sky_mod.from_dict(bridge.settings_table(s, empty_scene))
    expected = [levels.record(level) for level in levels.plan(sky)]
    assert len(scene.levels) == len(scene.volumes) == 3
    for place, want in zip(scene.levels, expected):
        np.testing.assert_allclose(place, want)
    empty_scene.render.image_settings.file_format = "OPEN_EXR"
    empty_scene.render.filepath = str(tmp_path / "engine.exr")
    blender.ops.render.render(write_still=True)
    from addon.core import bundled
    img = bundled.openimageio().ImageInput.open(str(tmp_path / "engine.exr"))
    pixels = np.asarray(img.read_image(0, 0, 0, 3, "float")).reshape(32, 48, 3)
    img.close()
    core = from_sky.scene(sky)
    core.camera, core.sun = scene.camera, scene.sun
    out = renderer.render(core, mod.settings(empty_scene), 48, 32)
    assert out.rgb.mean() > 0
    np.testing.assert_allclose(pixels, out.rgb[::-1], rtol=1e-4, atol=1e-6 * out.rgb.max())
    assert out.stats["curvature"]                           # auto: on for a sky with levels
    empty_scene.multigenre_render.curvature = "OFF"
    assert mod.settings(empty_scene).curvature == "off"
    path = tmp_path / "levels.toml"
    assert blender.ops.multigenre.save_sky(filepath=str(path)) == {"FINISHED"}
    assert sky_mod.load(path).domain.horizon_km == 3.0
    assert sky_mod.load(path).render.curvature == "off"
    s.horizon_km = 0.0
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    assert not obj.children and not [o for o in blender.data.objects if "LOD" in o.name]


def test_engine_export_honours_the_unit_scale(blender, empty_scene, tmp_path):
    _engine_scene(blender, empty_scene, tmp_path)
    mod = __import__("bl_ext.dev.multigenre_clouds.addon.blender.engine.export", fromlist=["export"])
    depsgraph = blender.context.evaluated_depsgraph_get()
    a = mod.render_scene(empty_scene, depsgraph, 16, 16)
    empty_scene.unit_settings.scale_length = 1000.0
    depsgraph = blender.context.evaluated_depsgraph_get()
    depsgraph.update()
    b = mod.render_scene(empty_scene, depsgraph, 16, 16)
    empty_scene.unit_settings.scale_length = 1.0
    # The volume object follows the unit scale (its driver), so it stays in the same place in metres ...
    np.testing.assert_allclose(a.volumes[0].world_bounds()[0], b.volumes[0].world_bounds()[0], rtol=1e-5)
    # ... while the camera, left at the same Blender coordinates, is now 1000 times further in metres.
    assert np.allclose(np.array(b.camera.position), 1000.0 * np.array(a.camera.position))


def test_viewport_session_refines_without_a_gpu(blender, empty_scene, tmp_path):
    _engine_scene(blender, empty_scene, tmp_path)
    mod = __import__("bl_ext.dev.multigenre_clouds.addon.blender.engine.viewport", fromlist=["viewport"])
    exp = __import__("bl_ext.dev.multigenre_clouds.addon.blender.engine.export", fromlist=["export"])
    session = mod.Session()
    depsgraph = blender.context.evaluated_depsgraph_get()
    session.update(None, depsgraph)
    cam = exp.camera(empty_scene, empty_scene.camera, 64, 48)
    shapes = []
    while (img := session.step(cam, 64, 48)) is not None:
        shapes.append(img.shape)
        assert np.isfinite(img).all()
    assert shapes == [(48, 64, 4)] * len(mod.LEVELS)


def test_engine_reports_a_missing_camera(blender, empty_scene, tmp_path):
    _engine_scene(blender, empty_scene, tmp_path)
    empty_scene.camera = None
    with pytest.raises(RuntimeError):
        blender.ops.render.render()


def test_a_genre_and_its_species_load_their_defaults_and_reset_restores_them(blender, empty_scene, tmp_path):
    from addon.core import genres as genre_table
    s = _setup(empty_scene, tmp_path)
    blender.ops.multigenre.add_genre(genre="cumulus")
    g = s.genres[0]
    mediocris = genre_table.defaults("cumulus", "mediocris")
    congestus = genre_table.defaults("cumulus", "congestus")
    assert g.species == "mediocris"                                 # the data's default, not the first species
    assert g.thickness_m == pytest.approx(mediocris["thickness_m"])
    g.species = "congestus"
    assert congestus["thickness_m"] != mediocris["thickness_m"]
    assert all(getattr(g, k) == pytest.approx(v) for k, v in congestus.items())
    g.thickness_m = 123.0
    assert blender.ops.multigenre.reset_genre() == {"FINISHED"}
    assert g.thickness_m == pytest.approx(congestus["thickness_m"])
    blender.ops.multigenre.load_sky(filepath=str(REPO / "examples" / "genres" / "cumulus_congestus.toml"))
    loaded = s.genres[0]                                            # a sky file's own values survive the load
    from addon.core import sky as sky_mod
    expected = sky_mod.load(REPO / "examples" / "genres" / "cumulus_congestus.toml").genres[0].params
    assert all(getattr(loaded, k) == pytest.approx(v) for k, v in expected.items())


def test_a_bake_with_no_enabled_genre_is_refused(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    with pytest.raises(RuntimeError, match="Nothing to bake"):
        blender.ops.multigenre.bake()
    blender.ops.multigenre.add_genre(genre="stratus")
    s.genres[0].enabled = False
    with pytest.raises(RuntimeError, match="Nothing to bake"):
        blender.ops.multigenre.bake()
    assert not (tmp_path / "sky.vdb").exists() and "Multigenre Sky" not in blender.data.objects


def test_the_engine_takes_the_skys_sun_without_a_light_and_names_the_lights_it_does_not_render(blender,
                                                                                              empty_scene):
    export = __import__("bl_ext.dev.multigenre_clouds.addon.blender.engine.export", fromlist=["export"])
    s = empty_scene.multigenre_sky
    s.sun_elevation, s.sun_azimuth = math.radians(12.0), math.radians(250.0)
    for light in list(blender.data.lights):
        blender.data.lights.remove(light)
    depsgraph = blender.context.evaluated_depsgraph_get()
    sun = export.sun(empty_scene, depsgraph)
    assert (sun.elevation_deg, sun.azimuth_deg % 360) == pytest.approx((12.0, 250.0))  # no fixed 35 / 135 any more
    assert export.unrendered_lights(depsgraph) == []
    for name, kind in (("Lamp", "POINT"), ("Key", "SUN"), ("Rim", "SUN")):
        empty_scene.collection.objects.link(blender.data.objects.new(name, blender.data.lights.new(name, kind)))
    depsgraph = blender.context.evaluated_depsgraph_get()
    depsgraph.update()
    assert sorted(export.unrendered_lights(depsgraph)) in (["Lamp (point)", "Rim (sun)"],
                                                           ["Key (sun)", "Lamp (point)"])
    assert export.sun(empty_scene, depsgraph).elevation_deg == pytest.approx(90.0)   # a light's default points down


def test_an_engine_failure_is_an_error_of_the_render_not_a_black_frame(blender, empty_scene, tmp_path,
                                                                      monkeypatch):
    final = __import__("bl_ext.dev.multigenre_clouds.addon.blender.engine.final", fromlist=["final"])
    _engine_scene(blender, empty_scene, tmp_path)

    def fails(*args, **kwargs):
        raise RuntimeError("a kernel failed")
    monkeypatch.setattr(final.R, "render", fails)
    with pytest.raises(RuntimeError, match="the render failed: RuntimeError: a kernel failed"):
        blender.ops.render.render()


def test_exact_mie_without_miepython_says_what_to_choose(monkeypatch):
    import sys

    from addon.core.render import phase
    monkeypatch.setitem(sys.modules, "miepython", None)            # as in an installation without it
    with pytest.raises(ValueError, match="needs the miepython package.*Jendersie-d'Eon"):
        phase.mie_table(n_theta=7, n_radii=3)                       # parameters no cached table has


UNSAVED_BAKE = """
import os, sys
sys.path.insert(0, sys.argv[1])
import bpy, dev
dev.link_checkout_as_extension(bpy, os.environ["BLENDER_USER_RESOURCES"])
assert not bpy.data.filepath
s = bpy.context.scene.multigenre_sky
s.x_range, s.y_range, s.z_range, s.voxel_size = (-800, 800), (-800, 800), (0, 2000), 50.0
s.output_path = "//clouds/unsaved_test.vdb"
bpy.ops.multigenre.add_genre(genre="stratus")
assert bpy.ops.multigenre.bake() == {"FINISHED"}
print("WRITTEN", bpy.path.abspath(s.volume_object.data.filepath))
"""


def test_a_bake_in_an_unsaved_file_goes_to_the_extensions_folder_not_the_working_folder(tmp_path):
    # In a process of its own: a file that was never saved is what a fresh Blender has (replacing this
    # session's file with read_homefile disturbed the Cycles renders of later tests).
    import os
    import subprocess
    import sys
    user = os.environ["BLENDER_USER_RESOURCES"]       # the session's: the kernel cache knows its paths
    work = tmp_path / "work"
    work.mkdir()
    proc = subprocess.run([sys.executable, "-c", UNSAVED_BAKE, str(REPO)], cwd=work, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    written = proc.stdout.split("WRITTEN ")[1].strip()
    assert os.path.realpath(written).startswith(os.path.realpath(user)), written
    assert written.endswith("unsaved_test.vdb") and os.path.exists(written)
    assert not list(work.iterdir())                                 # nothing in the working folder
    os.remove(written)


def test_the_bake_operator_checks_its_output_before_baking(blender, empty_scene, tmp_path):
    s = _setup(empty_scene, tmp_path)
    blender.ops.multigenre.add_genre(genre="stratus")
    (tmp_path / "notes").write_text("my notes")
    s.output_path = str(tmp_path / "notes" / "sky.vdb")
    with pytest.raises(RuntimeError, match="notes is a file, not a folder"):
        blender.ops.multigenre.bake()
    assert (tmp_path / "notes").read_text() == "my notes"


def test_every_setting_and_operator_has_a_one_line_tooltip(blender):
    missing, seen = [], set()

    def walk(struct):
        if struct.identifier in seen:
            return
        seen.add(struct.identifier)
        for p in struct.properties:
            if p.identifier in ("rna_type", "name"):
                continue
            if not p.description:
                missing.append(f"{struct.identifier}.{p.identifier}")
            if p.type in ("POINTER", "COLLECTION") and p.fixed_type.identifier.startswith("MULTIGENRE"):
                walk(p.fixed_type)
    for owner in (blender.types.Scene, blender.types.Object):
        for p in owner.bl_rna.properties:
            if p.identifier.startswith("multigenre"):
                walk(p.fixed_type)
    for name in dir(blender.ops.multigenre):
        rna = getattr(blender.ops.multigenre, name).get_rna_type()
        if not rna.description or "\n" in rna.description:
            missing.append(f"operator {name}: {rna.description!r}")
        missing += [f"operator {name}.{p.identifier}" for p in rna.properties
                    if p.identifier != "rna_type" and not p.is_hidden and not p.description]
    assert len(seen) >= 5 and missing == []


def test_loading_a_sky_file_sets_up_what_its_first_render_needs(blender, empty_scene):
    from addon.core import sky as sky_mod
    export = __import__("bl_ext.dev.multigenre_clouds.addon.blender.engine.export", fromlist=["export"])
    for light in list(blender.data.lights):
        blender.data.lights.remove(light)
    empty_scene.camera = None
    empty_scene.render.engine = "BLENDER_EEVEE"
    empty_scene.cycles.volume_bounces = 0
    path = REPO / "examples" / "quickstart.toml"
    assert blender.ops.multigenre.load_sky(filepath=str(path)) == {"FINISHED"}
    sky = sky_mod.load(path)
    cam = empty_scene.camera
    assert tuple(cam.matrix_world.translation) == pytest.approx(sky.camera.position)
    assert cam.data.lens == pytest.approx(sky.camera.focal_mm)
    assert cam.data.clip_end > 20000.0                             # the startup camera's 100 m hid the clouds
    sun = export.sun(empty_scene, blender.context.evaluated_depsgraph_get())
    assert (sun.elevation_deg, sun.azimuth_deg) == pytest.approx((30.0, 120.0), abs=1e-4)
    assert empty_scene.render.engine == "MULTIGENRE_SKY" and empty_scene.view_settings.exposure == 3.0
    assert empty_scene.cycles.volume_bounces >= 16
    own = empty_scene.camera.matrix_world.copy()
    sky_file = REPO / "examples" / "genres" / "stratus.toml"             # no [camera] position: framing kept
    if sky_mod.load(sky_file).camera.position is None:
        blender.ops.multigenre.load_sky(filepath=str(sky_file))
        assert empty_scene.camera.matrix_world == own


def test_time_and_place_turn_the_sun_light_with_each_frames_hour(blender, empty_scene):
    import datetime

    from addon.core import solar_position
    export = __import__("bl_ext.dev.multigenre_clouds.addon.blender.engine.export", fromlist=["export"])
    sky_bridge = __import__("bl_ext.dev.multigenre_clouds.addon.blender.sky_bridge", fromlist=["sky_bridge"])
    assert blender.ops.multigenre.load_sky(filepath=str(REPO / "examples" / "quickstart.toml")) == {"FINISHED"}
    s = empty_scene.multigenre_sky
    empty_scene.frame_start = 1
    s.start_hour, s.hours_per_frame = 7.0, 2.0
    s.latitude, s.longitude, s.date, s.utc_offset = math.radians(48.85), math.radians(2.35), (2026, 6, 21), 2.0
    s.use_sun_position = True
    place = solar_position.Place(48.85, 2.35, datetime.date(2026, 6, 21), 2.0)
    light = blender.data.objects["Multigenre Sun"]
    seen = []
    for frame, hour in ((1, 7.0), (4, 13.0), (6, 17.0)):
        empty_scene.frame_set(frame)
        elevation, azimuth = solar_position.sun_direction(place, hour)
        toward = np.array(light.matrix_world.to_3x3().col[2])
        want = np.array(sky_mod_sun(elevation, azimuth))
        np.testing.assert_allclose(toward, want, atol=1e-5)                  # the light Cycles renders
        sun = export.sun(empty_scene, blender.context.evaluated_depsgraph_get())
        assert (sun.elevation_deg, sun.azimuth_deg % 360) == pytest.approx((elevation, azimuth), abs=1e-3)
        assert math.degrees(s.sun_elevation) == pytest.approx(elevation, abs=1e-3)   # shown in the panel
        seen.append(elevation)
    assert seen[0] < seen[2] < seen[1]
    # The sky file written from the scene keeps the place; switched off, the angles rule again.
    kept = sky_bridge.to_sky(s, scene=empty_scene).sun.place
    assert (kept.date, kept.utc_offset_h) == (place.date, place.utc_offset_h)
    assert (kept.latitude_deg, kept.longitude_deg) == pytest.approx((48.85, 2.35), abs=1e-5)
    s.use_sun_position = False
    s.sun_elevation = math.radians(10.0)
    assert export.sun(empty_scene, blender.context.evaluated_depsgraph_get()).elevation_deg != pytest.approx(10.0)
    empty_scene.frame_set(1)


def sky_mod_sun(elevation, azimuth):
    from addon.core import sky as sky_mod
    return sky_mod.Sun(elevation, azimuth).direction()


OLD_FILE = """
import sys
sys.path.insert(0, sys.argv[1])
import math, os, bpy, dev
dev.link_checkout_as_extension(bpy, os.environ["BLENDER_USER_RESOURCES"])
bpy.ops.wm.open_mainfile(filepath=sys.argv[2])
s = bpy.context.scene.multigenre_sky
obj = s.node_sky_object
drivers = sorted(d.data_path for d in obj.animation_data.drivers if "modifiers" in d.data_path)
print("OLD", math.degrees(s.sun_elevation), math.degrees(s.sun_azimuth), s.hours_per_frame, s.file_version,
      [m.name for m in obj.modifiers], drivers)
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[3])
bpy.ops.wm.open_mainfile(filepath=sys.argv[3])
s = bpy.context.scene.multigenre_sky
print("AGAIN", math.degrees(s.sun_elevation), math.degrees(s.sun_azimuth), s.hours_per_frame)
new = bpy.data.scenes.new("new").multigenre_sky
print("NEW", new.hours_per_frame * 3600, math.degrees(new.sun_elevation))
"""


def test_a_file_saved_before_angle_units_opens_with_its_sun_and_time_lapse(tmp_path):
    # tests/data/settings_v1.blend was saved by the add-on before file_version 2 (sun 20°, 200° stored as
    # degrees, the old default of 1 h a frame, a node sky whose modifier was "Multigenre Sky").  In a process
    # of its own: opening a file replaces this session's.
    import subprocess
    import sys
    old = REPO / "tests" / "data" / "settings_v1.blend"
    proc = subprocess.run([sys.executable, "-c", OLD_FILE, str(REPO), str(old), str(tmp_path / "resaved.blend")],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = {line.split(" ", 1)[0]: line.split(" ", 1)[1] for line in proc.stdout.splitlines()
             if line.startswith(("OLD ", "AGAIN ", "NEW "))}
    el, az, hours, version, rest = lines["OLD"].split(" ", 4)
    assert (float(el), float(az), float(hours), int(version)) == pytest.approx((20.0, 200.0, 1.0, 2))
    assert "['Multigenre Sky Nodes']" in rest and '["Multigenre Sky Nodes"]' in rest and \
        '["Multigenre Sky"]' not in rest                                 # the driver moved with the modifier
    assert [float(v) for v in lines["AGAIN"].split()] == pytest.approx([20.0, 200.0, 1.0])   # upgraded once
    assert [float(v) for v in lines["NEW"].split()] == pytest.approx([10.0, 35.0])


def test_cycles_renders_every_voxel_of_a_thin_sheet(blender, empty_scene, tmp_path, cycles_from_below):
    """A cirrostratus' sigma (1/m) lies mostly under Cycles' default volume Clipping (0.001), which drops such
    voxels from the volume's bounds: seen straight up through the sheet (orthographic), Cycles' alpha must be the
    columns' mean opacity 1 - exp(-tau) that the bake wrote, for the baked sky and for the node sky (measured at
    full density, 84 % of the voxels under 0.001: 0.3407 against 0.3409; 0.267 at the default clipping, both).
    The scene's seed and the genre's density are set: earlier tests leave theirs in the scene."""
    from addon.core import vdb
    s = _setup(empty_scene, tmp_path)
    s.z_range, s.seed = (6000.0, 8400.0), 0
    blender.ops.multigenre.add_genre(genre="cirrostratus")
    s.genres[0].coverage, s.genres[0].density = 1.0, 0.5
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    grids, _ = vdb.read_dense(tmp_path / "sky.vdb", (32, 32, 48))
    sigma = grids["density"]
    assert 0.0 < sigma.max() < 1e-3                    # the case: every voxel under Cycles' default clipping
    opacity = 1.0 - np.exp(-sigma.sum(axis=2) * 50.0)[4:28, 4:28]       # the columns the camera sees
    assert opacity.mean() > 0.1
    cycles_from_below()
    assert _render_alpha(blender, empty_scene).mean() == pytest.approx(opacity.mean(), rel=0.03)
    s.volume_object.hide_render = True
    assert blender.ops.multigenre.add_node_sky() == {"FINISHED"}
    assert _render_alpha(blender, empty_scene).mean() == pytest.approx(opacity.mean(), rel=0.03)


def test_cycles_renders_a_level_boundary_without_a_seam(blender, empty_scene, tmp_path, cycles_from_below):
    """A cirrostratus with a level around its domain, seen straight up across the domain's west edge: Cycles'
    opacity, strip by strip, is the two levels' summed optical depth as the files hold it (single columns measured
    within 3.6 % with an 8-voxel band, the 32 samples' noise; at the default clipping a 1.6 km sky of this kind
    came out 20-33 % under it, and a line showed where the levels cross-fade)."""
    from addon.core import vdb
    s = _setup(empty_scene, tmp_path)
    s.x_range = s.y_range = (-3200.0, 3200.0)
    s.z_range, s.horizon_km, s.seed = (6000.0, 8400.0), 6.4, 0
    blender.ops.multigenre.add_genre(genre="cirrostratus")
    s.genres[0].coverage = 1.0
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    x = -4000.0 + 50.0 * (np.arange(32) + 0.5)                      # the pixels' centres, 50 m apart
    y = x + 3200.0
    tau = 0.0
    for name, h in (("sky.vdb", 50.0), ("sky.lod1.vdb", 100.0)):
        column = vdb.read_dense(tmp_path / name, (128, 128, int(2400 / h)))[0]["density"].sum(axis=2) * h
        centres = s.x_range[0] * h / 50.0 + h * (np.arange(128) + 0.5)          # level 1: twice the box
        along_x = np.array([np.interp(x, centres, c, left=0.0, right=0.0) for c in column.T])    # (y, x)
        tau = tau + np.array([np.interp(y, centres, c, left=0.0, right=0.0) for c in along_x.T])  # (x, y)
    opacity = (1.0 - np.exp(-tau)).mean(axis=1)
    assert opacity.min() > 0.1
    cycles_from_below(centre=(-3200.0, 0.0), width=1600.0, pixels=32)
    alpha = _render_alpha(blender, empty_scene).mean(axis=0)
    pairs = alpha.reshape(16, 2).mean(axis=1) / opacity.reshape(16, 2).mean(axis=1)      # 100 m strips
    assert np.abs(pairs - 1.0).max() < 0.05


@pytest.fixture
def cycles_from_below(blender, empty_scene, tmp_path):
    """Cycles looking straight up from 100 m (orthographic, a transparent film, RGBA EXR): call it with the view's
    centre, width (m) and pixels; the scene's render settings and sky seed are put back afterwards (later tests
    render and bake in this scene: one of them saw no cloud with another seed)."""
    r, cy, sky = empty_scene.render, empty_scene.cycles, empty_scene.multigenre_sky
    saved = (sky.seed, r.engine, r.film_transparent, r.resolution_x, r.resolution_y, r.resolution_percentage,
             r.filepath, r.image_settings.file_format, r.image_settings.color_mode, cy.device, cy.samples,
             cy.use_denoising, cy.use_adaptive_sampling, empty_scene.camera)

    def set_up(centre=(0.0, 0.0), width=1200.0, pixels=24):
        cam = blender.data.objects.new("Camera", blender.data.cameras.new("Camera"))
        cam.data.type, cam.data.ortho_scale, cam.data.clip_end = "ORTHO", width, 1e4
        cam.location, cam.rotation_euler = (*centre, 100.0), (math.pi, 0.0, 0.0)
        empty_scene.collection.objects.link(cam)
        empty_scene.camera = cam
        r.engine, r.film_transparent = "CYCLES", True
        r.resolution_x = r.resolution_y = pixels
        r.resolution_percentage = 100
        cy.device, cy.samples, cy.use_denoising, cy.use_adaptive_sampling = "CPU", 32, False, False
        r.image_settings.file_format, r.image_settings.color_mode = "OPEN_EXR", "RGBA"
        r.filepath = str(tmp_path / "cycles.exr")
    yield set_up
    (sky.seed, r.engine, r.film_transparent, r.resolution_x, r.resolution_y, r.resolution_percentage,
     r.filepath, r.image_settings.file_format, r.image_settings.color_mode, cy.device, cy.samples,
     cy.use_denoising, cy.use_adaptive_sampling, empty_scene.camera) = saved


def _render_alpha(blender, scene):
    from addon.core import bundled
    blender.ops.render.render(write_still=True)
    img = bundled.openimageio().ImageInput.open(scene.render.filepath)
    alpha = np.asarray(img.read_image(0, 0, 0, 4, "float"))[..., 3]
    img.close()
    return alpha
