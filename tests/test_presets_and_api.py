"""Inside Blender: the shipped presets, Save Sky File's round trip, the scripting API and the command line."""
import math
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO


def _module(name):
    return __import__(f"bl_ext.dev.multigenre_clouds{'.' + name if name else ''}", fromlist=["_"])


def test_the_add_sky_menu_loads_every_shipped_preset(blender, empty_scene):
    from addon.core import sky as sky_mod
    presets = _module("addon.blender.presets")
    paths = presets.skies()
    shipped = sorted((REPO / "examples").rglob("*.toml"))
    assert sorted(paths) == shipped and len(paths) == 15      # quickstart, mixed sky, cold front, 12 genre skies
    assert presets.label(paths[2]) == "Cold Front"
    for path in paths:
        assert blender.ops.multigenre.load_sky(filepath=str(path)) == {"FINISHED"}, path
        sky = sky_mod.load(path)
        assert [g.genre for g in empty_scene.multigenre_sky.genres] == [g.genre for g in sky.genres], path
    blender.ops.multigenre.load_sky(filepath=str(paths[2]))
    s = empty_scene.multigenre_sky
    keyed = [g for g in s.genres if g.coverage_source == "KEYS"]
    assert len(keyed) == 7 and all(k.image is not None and k.image.size[0] > 0 for g in keyed for k in g.coverage_keys)
    # The front's terrain image becomes a mesh, which the bake follows as it follows any terrain mesh.
    bridge = _module("addon.blender.sky_bridge")
    front = sky_mod.load(paths[2])
    assert s.terrain_object.name == "Multigenre Terrain" and s.terrain_filter_radius == front.terrain.filter_radius_m
    from addon.core import maps
    meshed = bridge.to_sky(s, scene=empty_scene).terrain.array        # rays cast down at cell centres
    (x0, x1), (y0, y1) = front.domain.x, front.domain.y
    rows, cols = meshed.shape
    xs = x0 + (np.arange(cols) + 0.5) / cols * (x1 - x0)
    ys = y1 - (np.arange(rows) + 0.5) / rows * (y1 - y0)
    image = maps.sample_map(front.terrain.height_map(), front.domain.x, front.domain.y, xs, ys).T
    relief = np.ptp(image)
    assert abs(meshed.mean() - image.mean()) < 0.01 * relief and np.abs(meshed - image).max() < 0.1 * relief


def _painted_scene(blender, scene):
    """Quickstart, plus a painted and a keyed genre, a terrain mesh and the sun from a place and date."""
    assert blender.ops.multigenre.load_sky(filepath=str(REPO / "examples" / "quickstart.toml")) == {"FINISHED"}
    s = scene.multigenre_sky
    rng = np.random.default_rng(3)
    images = []
    for n in range(3):
        img = blender.data.images.new(f"painted {n}", 24, 16, float_buffer=True, is_data=True)
        px = np.zeros((16, 24, 4), np.float32)
        px[..., 0] = rng.random((16, 24))
        img.pixels.foreach_set(px.ravel())
        images.append(img)
    blender.ops.multigenre.add_genre(genre="altocumulus")
    g = s.genres[-1]
    g.coverage_source, g.coverage_image, g.map_outside = "IMAGE", images[0], "WRAP"
    g.use_map_extent, g.map_extent_x, g.map_extent_y = True, (-9000.0, 9000.0), (-7000.0, 7000.0)
    blender.ops.multigenre.add_genre(genre="cirrus")
    g = s.genres[-1]
    g.coverage_source, g.interpolation = "KEYS", "SMOOTH"
    for frame, img in ((1, images[1]), (9, images[2])):
        key = g.coverage_keys.add()
        key.frame, key.image = frame, img
    blender.ops.mesh.primitive_grid_add(x_subdivisions=8, y_subdivisions=8, size=20000.0)
    terrain = blender.context.active_object
    for v in terrain.data.vertices:
        v.co.z = 300.0 * math.exp(-(v.co.x ** 2 + v.co.y ** 2) / 4.0e7)
    s.terrain_object = terrain
    s.latitude, s.longitude, s.date, s.utc_offset = math.radians(45.5), math.radians(6.0), (2026, 9, 1), 2.0
    s.use_sun_position = True
    return s


def test_a_saved_sky_file_loads_back_as_the_same_sky(blender, empty_scene, tmp_path):
    from addon.core import maps
    from addon.core import sky as sky_mod
    bridge = _module("addon.blender.sky_bridge")
    s = _painted_scene(blender, empty_scene)
    before = bridge.to_sky(s, scene=empty_scene)
    first = tmp_path / "one" / "painted.toml"
    assert blender.ops.multigenre.save_sky(filepath=str(first)) == {"FINISHED"}
    saved = sky_mod.load(first)
    assert saved.seed == before.seed and vars(saved.domain) == vars(before.domain)
    assert vars(saved.sun.place) == vars(before.sun.place)         # (two module copies: compare fields)
    for a, b in zip(before.genres, saved.genres, strict=True):
        assert (a.key, a.density) == (b.key, b.density) and a.params == pytest.approx(b.params, rel=1e-6)
        assert a.coverage.source in ("array", "keys", "constant", "procedural")
    painted = saved.layer("altocumulus").coverage
    assert (painted.source, painted.outside, painted.extent_x) == ("image", "wrap", (-9000.0, 9000.0))
    np.testing.assert_allclose(maps.read_image(painted.image), before.layer("altocumulus").coverage.array,
                               atol=1 / 65535)
    keys = saved.layer("cirrus").coverage
    assert [k.frame for k in keys.keys] == [1, 9] and keys.interpolation == "smooth"
    heights = maps.read_image(saved.terrain.image) * np.ptp(saved.terrain.height_range) + saved.terrain.height_range[0]
    np.testing.assert_allclose(heights, before.terrain.array, atol=np.ptp(saved.terrain.height_range) / 65535 + 1e-6)
    assert saved.camera.position == pytest.approx(tuple(empty_scene.camera.matrix_world.translation), abs=1e-3)
    assert saved.render.exposure_ev == pytest.approx(0.0, abs=1e-6)
    # Loading the saved file and saving again writes the same sky file and the same coverage maps; the terrain
    # comes back through a mesh made from its image (Blender reads terrain from meshes), so within 1 % of relief.
    import tomllib
    assert blender.ops.multigenre.load_sky(filepath=str(first)) == {"FINISHED"}
    assert s.terrain_object.name == "Multigenre Terrain"
    second = tmp_path / "two" / "painted.toml"
    assert blender.ops.multigenre.save_sky(filepath=str(second)) == {"FINISHED"}
    one, two = (tomllib.loads(p.read_text()) for p in (first, second))
    terrain_one, terrain_two = one.pop("terrain"), two.pop("terrain")
    assert one == two and terrain_one["image"] == terrain_two["image"]
    relief = np.ptp(heights)
    assert terrain_two["height_range"] == pytest.approx(terrain_one["height_range"], abs=0.01 * relief)
    for png in (first.parent / "painted_maps").iterdir():
        if png.name != "terrain.png":
            assert png.read_bytes() == (second.parent / "painted_maps" / png.name).read_bytes(), png.name
    again = maps.read_image(second.parent / "painted_maps" / "terrain.png") * np.ptp(terrain_two["height_range"]) \
        + terrain_two["height_range"][0]
    assert np.abs(again - heights).max() < 0.01 * relief
    s.use_sun_position = False


def test_save_sky_file_refuses_what_would_not_load(blender, empty_scene, tmp_path):
    clouds = _module("")
    s = _painted_scene(blender, empty_scene)
    s.genres[-1].coverage_keys[1].image = None
    with pytest.raises(clouds.Error, match="the key at frame 9 has no image"):
        clouds.save_sky(tmp_path / "bad.toml")
    with pytest.raises(clouds.Error, match="ends in .toml"):
        clouds.save_sky(tmp_path / "bad.txt")
    assert not list(tmp_path.iterdir())
    s.use_sun_position = False


def test_the_api_raises_the_add_ons_message(blender, empty_scene, tmp_path):
    clouds = _module("")
    assert clouds.__version__ == _module("addon").version()
    with pytest.raises(clouds.Error, match="sky file not found"):
        clouds.load_sky(tmp_path / "missing.toml")
    empty_scene.multigenre_sky.genres.clear()
    with pytest.raises(clouds.Error, match="Nothing to bake"):
        clouds.bake(tmp_path / "sky.vdb")
    settings = clouds.load_sky(REPO / "examples" / "genres" / "stratus.toml", setup_scene=False)
    assert [g.genre for g in settings.genres] == ["stratus"]
    settings.voxel_size = 400.0
    written = clouds.bake(tmp_path / "sky.vdb")
    assert written == [str(tmp_path / "sky.vdb")] and (tmp_path / "sky.vdb").stat().st_size > 0


SMALL_SKY = ('[domain]\nx = [-600.0, 600.0]\ny = [-600.0, 600.0]\nz = [0.0, 1500.0]\nvoxel_size = 50.0\n'
             '[genres.stratus]\ncoverage = 1.0\n')


def test_a_headless_operator_bake_prints_its_progress_on_stderr(tmp_path):
    code = ("import os, sys\nsys.path.insert(0, sys.argv[1])\nimport bpy, dev\n"
            "dev.link_checkout_as_extension(bpy, os.environ['BLENDER_USER_RESOURCES'])\n"
            "bpy.ops.multigenre.load_sky(filepath=sys.argv[2], setup_scene=False)\n"
            "s = bpy.context.scene.multigenre_sky\ns.voxel_size, s.output_path = 400.0, sys.argv[3]\n"
            "assert bpy.ops.multigenre.bake() == {'FINISHED'}\n")
    proc = subprocess.run([sys.executable, "-c", code, str(REPO), str(REPO / "examples" / "genres" / "stratus.toml"),
                           str(tmp_path / "sky.vdb")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    # the command line's line: the preset's levels of detail, level 0 first
    assert "frame 1: level 0: stratus: 25/25 bricks" in proc.stderr
    assert re.search(r"baking 100\.0%  frame 1: \d+ bricks in \d+ levels", proc.stderr), proc.stderr[-500:]


def test_the_command_line_is_a_blender_command_with_a_version(blender, capsys, tmp_path):
    registration = _module("addon.blender.registration")
    assert registration._cli_handle                                  # registered as blender -c multigenre_clouds
    assert registration.run_command_line(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"Multigenre Clouds {_module('addon').version()}"
    sky = tmp_path / "sky.toml"
    sky.write_text(SMALL_SKY)
    assert registration.run_command_line(["bake", str(sky), "-o", str(tmp_path / "cli.vdb"), "-q"]) == 0
    assert (tmp_path / "cli.vdb").stat().st_size > 0
    assert registration.run_command_line(["bake", str(sky)]) == 2                         # no -o: usage error
    assert "blender -c multigenre_clouds bake" in capsys.readouterr().err
    proc = subprocess.run([sys.executable, "-m", "addon", "--version"], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip() == f"Multigenre Clouds {_module('addon').version()}"


def test_export_vdb_writes_for_other_tools_and_leaves_the_sky_object(blender, empty_scene, tmp_path):
    from addon.core import bundled
    s = empty_scene.multigenre_sky
    blender.ops.multigenre.load_sky(filepath=str(REPO / "examples" / "genres" / "stratus.toml"), setup_scene=False)
    s.voxel_size, s.volume_object, s.wind = 400.0, None, (3.0, 4.0)
    path = tmp_path / "for_houdini.vdb"
    assert blender.ops.multigenre.export_vdb(filepath=str(path), density_max=1.0, units="cm",
                                             velocity=True) == {"FINISHED"}
    grids, meta = bundled.openvdb().readAll(str(path))
    by_name = {g.name: g for g in grids}
    assert set(by_name) == {"density", "mu", "velocity"} and meta["units"] == "cm"
    assert by_name["density"].evalMinMax()[1] == pytest.approx(1.0, rel=1e-6)
    assert by_name["velocity"].evalMinMax()[1] == pytest.approx((300.0, 400.0, 0.0), rel=1e-5)     # cm/s
    assert s.volume_object is None                            # the sky's own Volume object is not touched


def test_the_command_line_bakes_for_other_tools(tmp_path):
    from addon import cli
    from addon.core import bundled
    sky = tmp_path / "sky.toml"
    sky.write_text(SMALL_SKY + '[wind]\nvelocity = [5.0, 0.0]\n[export]\nunits = "cm"\n')
    assert cli.main(["bake", str(sky), "-o", str(tmp_path / "a.vdb"), "-q", "--velocity", "--density-max", "2"]) == 0
    grids, meta = bundled.openvdb().readAll(str(tmp_path / "a.vdb"))
    assert {g.name for g in grids} == {"density", "mu", "velocity"}
    assert (meta["units"], meta["density_units"]) == ("cm", "normalised")          # units from the sky file
    assert max(g.evalMinMax()[1] for g in grids if g.name == "density") == pytest.approx(2.0, rel=1e-6)
    assert cli.main(["bake", str(sky), "-o", str(tmp_path / "b.vdb"), "--density-max", "-1"]) == 2


def test_sky_as_world_lights_cycles_with_the_engines_sky_in_every_direction(blender, empty_scene, tmp_path):
    from addon.core import bundled
    from addon.core import sky as sky_mod
    ws = _module("addon.blender.world_setup")
    assert blender.ops.multigenre.load_sky(filepath=str(REPO / "examples" / "quickstart.toml")) == {"FINISHED"}
    path = tmp_path / "world.exr"
    assert blender.ops.multigenre.sky_as_world(filepath=str(path), width=256, quality="DRAFT") == {"FINISHED"}
    world = empty_scene.world
    texture = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeTexEnvironment")
    assert texture.image.filepath == str(path) and blender.data.objects["Multigenre Sun"].type == "LIGHT"
    inp = bundled.openimageio().ImageInput.open(str(path))
    picture = np.asarray(inp.read_image(0, 0, 0, 3, "float"))
    inp.close()
    height, width = picture.shape[:2]

    def engine(direction):
        """The picture's radiance in a world direction, read with Blender's equirectangular layout."""
        x, y, z = direction
        u = 0.5 - math.atan2(y, x) / (2 * math.pi)
        v = 0.5 + math.atan2(z, math.hypot(x, y)) / math.pi
        return ws.luminance(picture[int((1 - v) * height), int(u * width) % width])

    seen = {}
    for azimuth in (120.0, 60.0, 210.0, 300.0):           # the sun is at azimuth 120 in the quickstart
        for elevation in (8.0, 50.0):
            d = sky_mod.Sun(elevation, azimuth).direction()
            cycles = ws.luminance(ws.render_world_radiance(world, d))
            seen[azimuth, elevation] = cycles
            assert cycles == pytest.approx(engine(d), rel=0.08), (azimuth, elevation)
    assert seen[120.0, 8.0] > 1.3 * seen[300.0, 8.0]          # brightest towards the sun: not mirrored


def test_the_first_compile_is_announced_and_can_be_done_ahead(monkeypatch, tmp_path, capsys):
    import addon.core
    from addon import cli
    from addon.core import warm_up
    assert cli.main(["compile", "-q"]) == 0 and warm_up.notice() is None       # every kernel is in the cache
    assert "kernels ready" in capsys.readouterr().err
    monkeypatch.setattr(addon.core, "KERNEL_CACHE", tmp_path / "empty")      # as after an install or update
    assert warm_up.notice() == warm_up.NOTICE
    sky = tmp_path / "sky.toml"
    sky.write_text(SMALL_SKY)
    assert cli.main(["bake", str(sky), "-o", str(tmp_path / "a.vdb"), "-q"]) == 0
    assert f"note: {warm_up.NOTICE}" in capsys.readouterr().err


_CACHE_PROBE = """import sys
sys.path.insert(0, sys.argv[1])
from addon.core import KERNEL_CACHE, levels
from addon.core.render import phase
levels._ramp(0.5, 0.0, 1.0)
phase.henyey_greenstein(0.3, 0.85)
stats = [levels._ramp.stats, phase.henyey_greenstein.stats]
print(KERNEL_CACHE.name, sum(sum(s.cache_hits.values()) for s in stats),
      sum(sum(s.cache_misses.values()) for s in stats))
"""


def test_a_copy_of_the_sources_elsewhere_loads_the_kernels_another_copy_compiled(tmp_path):
    """The kernel cache is keyed by the sources, not by where they lie: a fresh clone, or the checkout the tests
    link into Blender under a new folder each run, loads what a copy elsewhere compiled (numba's own locator
    hashes the folder's absolute path, and the linked extension compiled every kernel again each run)."""
    import shutil
    env = {"PATH": "/usr/bin:/bin", "MULTIGENRE_CACHE_DIR": str(tmp_path / "cache"), "HOME": str(tmp_path)}
    seen = []
    for copy in ("one", "two/deeper"):
        shutil.copytree(REPO / "addon", tmp_path / copy / "addon", ignore=shutil.ignore_patterns("__pycache__"))
        out = subprocess.run([sys.executable, "-c", _CACHE_PROBE, str(tmp_path / copy)], env=env,
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        seen.append(out.stdout.split())
    (folder_one, hits_one, misses_one), (folder_two, hits_two, misses_two) = seen
    assert folder_one == folder_two                                     # the same sources, the same version
    assert (int(hits_one), int(misses_one)) == (0, 2)                   # compiled in the first copy
    assert (int(hits_two), int(misses_two)) == (2, 0)                   # loaded in the second
    assert sorted(p.name for p in (tmp_path / "cache" / folder_one).iterdir()) == ["core", "core_render"]


def test_the_engine_respects_blenders_render_threads(blender, empty_scene):
    import numba
    final = _module("addon.blender.engine.final")
    before = numba.get_num_threads()
    empty_scene.render.threads_mode, empty_scene.render.threads = "FIXED", 1
    with final.render_threads(empty_scene) as threads:
        assert threads == 1 == numba.get_num_threads()
    assert numba.get_num_threads() == before
    empty_scene.render.threads_mode = "AUTO"
    with final.render_threads(empty_scene) as threads:
        assert threads == before


class _Layout:
    """Stands in for a panel's UILayout (no drawing headless): checks every property, operator, menu and list
    a panel names exists, and records the properties shown."""

    def __init__(self, shown):
        self.shown, self.use_property_split, self.enabled = shown, False, True

    def row(self, **kw):
        return _Layout(self.shown)

    column = box = row

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self.shown.append(name)

    def operator(self, idname, **kw):
        import bpy
        module, name = idname.split(".")
        getattr(getattr(bpy.ops, module), name).get_rna_type()           # KeyError for an unknown operator
        return type("OperatorProperties", (), {})()

    def operator_menu_enum(self, idname, prop, **kw):
        return self.operator(idname)

    def menu(self, idname, **kw):
        import bpy
        assert hasattr(bpy.types, idname), idname

    def template_list(self, list_type, list_id, data, prop, active_data, active_prop, **kw):
        import bpy
        assert hasattr(bpy.types, list_type) and prop in data.bl_rna.properties
        assert active_prop in active_data.bl_rna.properties

    def template_ID(self, data, prop, new="", open="", **kw):
        assert prop in data.bl_rna.properties
        self.shown.append(prop)
        for idname in (new, open):
            if idname:
                self.operator(idname)

    def label(self, **kw):
        pass


def test_every_sidebar_panel_and_menu_draws_with_what_exists(blender, empty_scene):
    import types
    panels = _module("addon.blender.panels")
    presets = _module("addon.blender.presets")
    render_panel = _module("addon.blender.render_panels").MULTIGENRE_PT_render
    s = _painted_scene(blender, empty_scene)
    shown = []
    for sun_position in (True, False):
        s.use_sun_position = sun_position
        for active in range(len(s.genres)):           # constant, procedural, image and keyed coverage
            s.active_genre = active
            for cls in [c for c in panels.classes if issubclass(c, blender.types.Panel)] + list(presets.classes) \
                    + [render_panel]:
                fake = types.SimpleNamespace(layout=_Layout(shown), _draw_genre=getattr(cls, "_draw_genre", None))
                fake.draw_settings = types.MethodType(cls.draw_settings, fake) if hasattr(cls, "draw_settings") \
                    else None
                cls.draw(fake, types.SimpleNamespace(scene=empty_scene))
    assert {"latitude", "date", "sun_elevation", "coverage_image", "interpolation", "output_path",
            "scattering"} <= set(shown)
    s.use_sun_position = False


def test_blender_says_the_kernels_compile_before_the_wait(blender, empty_scene, monkeypatch, tmp_path, capfd):
    core = _module("addon.core")
    blender.ops.multigenre.load_sky(filepath=str(REPO / "examples" / "genres" / "stratus.toml"), setup_scene=False)
    s = empty_scene.multigenre_sky
    s.voxel_size, s.output_path = 400.0, str(tmp_path / "sky.vdb")
    assert blender.ops.multigenre.bake() == {"FINISHED"}       # the kernels loaded (or compiled) into the cache
    capfd.readouterr()
    monkeypatch.setattr(core, "KERNEL_CACHE", tmp_path / "empty")         # as after an install or update
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    err = capfd.readouterr().err
    assert "note: Compiling the kernels for this version of Multigenre Clouds, once" in err
    assert err.index("note: Compiling") < err.index("baking 100.0%")                    # before the bake runs
