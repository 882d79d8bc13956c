"""Levels of detail (core/levels.py): the plan, the cross-fade, the filtered octaves and a sky with no edge."""
import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from addon.core import bake, coverage, genres, levels, noise, vdb
from addon.core import sky as sky_mod
from addon.core.render import from_sky
from addon.core.render import integrator as it
from addon.core.render import light_solve as LS
from addon.core.render import renderer as R
from addon.core.render import volumes as V

SHEET = {"seed": 4, "domain": {"x": [-5000.0, 5000.0], "y": [-5000.0, 5000.0], "z": [0.0, 6000.0],
                               "voxel_size": 100.0, "horizon_km": 60.0},
         "genres": {"altostratus": {"coverage": 1.0}}}


def test_the_levels_double_their_voxels_and_extent_out_to_the_horizon():
    painted = sky_mod.from_dict(SHEET)
    painted.genres[0].coverage = sky_mod.Coverage(source="array", array=np.ones((4, 4)))
    plan = levels.plan(painted)
    assert [lv.number for lv in plan] == [0, 1, 2, 3, 4]        # 5 km x 2^4 = 80 km >= 60 km, 2^3 short of it
    for lv in plan:
        d = lv.sky.domain
        assert d.voxel_size == 100.0 * 2 ** lv.number and d.x == (-5000.0 * 2 ** lv.number, 5000.0 * 2 ** lv.number)
        assert d.z == (0.0, 6000.0) and d.horizon_km == 0.0 and lv.fade_out
        assert d.detail_m == (0.0 if lv.number == 0 else levels.DETAIL * d.voxel_size)
        assert lv.sky.genres[0].coverage.extent_x == (-5000.0, 5000.0)     # the map stays where it was painted
    assert plan[1].inner == (-5000.0, 5000.0, -5000.0, 5000.0) and plan[0].inner is None
    assert len(levels.plan(sky_mod.from_dict({**SHEET, "domain": {**SHEET["domain"], "horizon_km": 0.0}}))) == 1
    with pytest.raises(ValueError, match="more than 12 levels"):
        levels.plan(sky_mod.from_dict({**SHEET, "domain": {**SHEET["domain"], "voxel_size": 1.0, "x": [0.0, 10.0],
                                                           "horizon_km": 5000.0}}))


def test_the_levels_weights_sum_to_one_and_fade_out_beyond_the_last():
    plan = levels.plan(sky_mod.from_dict(SHEET))
    r = np.linspace(0.0, 90000.0, 9001)
    w = np.array([[levels.weight(levels.record(lv), x, 0.3 * x) for x in r] for lv in plan])
    total = w.sum(axis=0)
    inside = r < 80000.0 * (1.0 - levels.LAST_FADE)            # short of the last level's fade
    assert np.allclose(total[inside], 1.0, atol=1e-12)
    assert total[r >= 80000.0].max() == 0.0 and np.all(np.diff(total[~inside]) <= 1e-12)
    # Smooth: the steepest step between 10 m samples is the smoothstep's (slope 1.5 over its length) across the
    # narrowest band, level 0's (625 m, less the 200 m of level 0's reach).
    assert np.abs(np.diff(w, axis=1)).max() <= 1.01 * 1.5 * 10.0 / (levels.BLEND * 5000.0 - 200.0)


def test_the_levels_light_hands_over_across_a_wider_band_and_sums_to_one():
    places = levels.light_places([levels.record(lv) for lv in levels.plan(sky_mod.from_dict(SHEET))])
    r = np.linspace(0.0, 80000.0, 8001)
    w = np.array([[levels.light_weight(p, x, 0.3 * x) for x in r] for p in places])
    assert np.allclose(w.sum(axis=0), 1.0, atol=1e-12)      # the last level's light does not fade with its clouds
    # Level 0's light fades from BLEND inside its 5 km edge to LIGHT_OUT outside it, within its solve's box.
    assert w[0][r <= 5000.0 * (1.0 - levels.BLEND)].min() == 1.0
    assert w[0][r >= 5000.0 * (1.0 + levels.LIGHT_OUT)].max() == 0.0
    assert levels.LIGHT_OUT < levels.REACH
    assert np.abs(np.diff(w, axis=1)).max() <= 1.01 * 1.5 * 10.0 / ((levels.BLEND + levels.LIGHT_OUT) * 5000.0)


def test_a_levels_sun_photons_aim_at_the_columns_its_light_is_read_in():
    """Level 1 of the sheet (20 km wide, around level 0's 10 km) reads its light in its ring, from BLEND inside
    level 0's edge to LIGHT_OUT outside its own: its sun photons' camera share goes there, not to the cells nearest
    a camera at the centre, and every entry texel keeps its power, so the solve is as unbiased as before."""
    places = levels.light_places([levels.record(lv) for lv in levels.plan(sky_mod.from_dict(SHEET))])
    lo, hi = levels.reach(places[1], np.array([-1e6, -1e6, 0.0]), np.array([1e6, 1e6, 6000.0]))
    cell = 500.0
    shape = tuple(int(n) for n in np.ceil((hi - lo) / cell))
    camera = np.array([0.0, 0.0, 2.0])
    grid = LS.LightGrid(np.full(shape, 2e-4), np.zeros(shape, np.int16), np.zeros(shape, bool), lo, cell,
                        np.zeros(3), 0.85, camera, np.ones(LS.VIEW_TABLE), False)
    read = LS.read_columns(places[1], grid)
    x = lo[0] + (np.arange(shape[0]) + 0.5) * cell             # column centres along x (y = the middle row's)
    middle = read[:, shape[1] // 2]
    assert not middle[np.abs(x) < 5000.0 * (1.0 - levels.BLEND) - cell].any()     # inside level 0: not read
    assert middle[(np.abs(x) > 5000.0) & (np.abs(x) < 10000.0)].all()             # its ring
    assert not middle[np.abs(x) > 10000.0 * (1.0 + levels.LIGHT_OUT) + cell].any()
    direction = np.array((0.0, -0.5, -0.866))
    aimed, everywhere = LS.sun_entries(grid, direction, read), LS.sun_entries(grid, direction)
    top = shape[1] * shape[2] + shape[0] * shape[2]             # the top face's texels, (i, j) row by row
    centre = top + (shape[0] // 2) * shape[1] + shape[1] // 2
    for cdf, factor in (aimed, everywhere):
        assert np.sum(np.diff(cdf, prepend=0.0) * factor) == pytest.approx(1.0, rel=1e-9)
    probability = [np.diff(cdf, prepend=0.0) for cdf, _ in (aimed, everywhere)]
    assert probability[0][centre] < 0.8 * probability[1][centre]


def test_the_completed_worley_mean_is_its_measured_value():
    p = np.random.default_rng(1).uniform(-300.0, 300.0, (1_000_000, 3))
    assert noise.completed_worley_points(p).mean() == pytest.approx(noise.COMPLETED_WORLEY_MEAN, abs=2e-3)


@pytest.mark.parametrize("genre", ["stratocumulus", "altocumulus", "cumulus_mediocris"])
def test_a_coarse_level_keeps_the_mean_density_of_the_fine_grid(genre):
    """Level 1 leaves out the octaves finer than half its voxel and averages 2 x 2 points across and 2 heights per
    voxel: its total optical volume (sigma summed over voxel volumes) is the fine grid's within 1 % (measured
    -0.1 %, -0.1 % and -0.0 %; with one point across -0.1 %, +0.2 % and +0.2 %).  Its voxel centres alone miss
    more."""
    s = sky_mod.from_dict({"seed": 3, "domain": {"x": [-12800.0, 12800.0], "y": [-12800.0, 12800.0],
                                                 "z": [0.0, 12000.0], "voxel_size": 100.0},
                           "genres": {genre: {"coverage": 1.0}}})
    fine = bake.bake(s)
    coarse = dataclasses.replace(s.domain, voxel_size=200.0, detail_m=levels.DETAIL * 200.0)
    parts = []
    filtered = levels._filtered(levels.Level(1, dataclasses.replace(s, domain=coarse), None, False),
                                lambda sky, **kw: parts.append(bake.bake(sky, **kw)) or parts[-1])
    point = bake.bake(dataclasses.replace(s, domain=coarse))
    assert np.allclose(filtered.dense()[0], np.mean([p.dense()[0] for p in parts], axis=0), rtol=1e-6, atol=0.0)
    total = float(fine.sigma.astype(float).sum()) * 100.0 ** 3
    assert total > 0 and filtered.stats["samples_per_voxel"] == levels.ACROSS ** 2 * 2
    assert float(filtered.sigma.astype(float).sum()) * 200.0 ** 3 == pytest.approx(total, rel=0.01)
    assert abs(float(point.sigma.astype(float).sum()) * 200.0 ** 3 / total - 1.0) > \
        abs(float(filtered.sigma.astype(float).sum()) * 200.0 ** 3 / total - 1.0)


def _ground_view(sky, width=12, height=64):
    """From the ground at the centre, looking north at the horizon: the clouds' transmittance averaged along each
    row, and each row's elevation (degrees); rows climb from 20 degrees below the horizon to 70 above."""
    scene = from_sky.scene(sky)
    scene.camera = R.Camera.look_at((0.0, 0.0, 2.0), (0.0, 10000.0, 2.0 + 10000.0 * np.tan(np.radians(25.0))),
                                    focal_mm=18.0, sensor_mm=36.0)
    # The default preset: draft's steps grow with distance (10 % per km), past a layer's thickness far away.
    out = R.render(scene, R.RenderSettings(quality="default", scattering="paper"), width, height)
    camera = R.camera_record(scene.camera, width, height)
    elevation = np.degrees(np.arcsin([it.camera_ray(camera, width, height, width // 2, j)[2] for j in range(height)]))
    assert np.isfinite(out.rgb).all()
    return out.transmittance.mean(axis=1), elevation


def test_a_sheet_sky_with_levels_reaches_the_horizon_without_an_edge():
    """Seen from the ground, a sheet baked over its 10 km domain alone stops at the domain's edge, 35 degrees up:
    its transmittance jumps from one row to the next.  With levels to 60 km it runs on down to a few degrees above
    the horizon, where its last level fades out (beyond it the rays pass under the sheet), and no row above
    steps."""
    alone, elevation = _ground_view(sky_mod.from_dict({**SHEET, "domain": {**SHEET["domain"], "horizon_km": 0.0}}))
    reached, _ = _ground_view(sky_mod.from_dict(SHEET))
    high = elevation[1:] > 6.0                          # row pairs above the last level's fade
    steps_alone, steps = np.abs(np.diff(alone))[high], np.abs(np.diff(reached))[high]
    edge = int(np.argmax(np.abs(np.diff(alone)) * (elevation[1:] > 6.0)))
    assert steps_alone.max() > 0.5 and 25.0 < elevation[edge] < 45.0        # the domain's edge
    assert steps.max() < 0.15, steps.max()
    assert (reached[(elevation > 6.0) & (elevation < elevation[edge])] < 0.3).all()    # cloud below the edge


@pytest.mark.parametrize("scattering", ["paper", "multiple"])
def test_a_level_boundary_shows_no_seam(scattering):
    """Looking down on the sheet across level 0's edge (x = 5 km, its band from 3.8 km): the radiance of the
    image's columns changes there no more than elsewhere.  The same view of the sheet baked without levels
    shows its edge (measured: a 7 % step in paper, 33 % in multiple, against under 1 % and 7 % elsewhere; with
    levels 0.3 % and 2.8 % there, against 1.3 % and 3.6 % elsewhere)."""
    steps = {}
    for horizon in (0.0, 60.0):
        scene = from_sky.scene(sky_mod.from_dict({**SHEET, "domain": {**SHEET["domain"], "horizon_km": horizon}}))
        scene.camera = R.Camera.look_at((5000.0, 0.0, 25000.0), (5000.0, 1.0, 0.0), focal_mm=50.0)
        # The default preset's photons: with a quarter of them the light solve's noise alone stepped 14-17 %
        # between columns (its filter smooths one cell, so that lit faces stay sharp).
        settings = R.RenderSettings(quality="default", scattering=scattering)
        columns = R.render(scene, settings, 96, 24).rgb[..., 1]
        columns = columns.mean(axis=0)
        x = 5000.0 + (np.arange(95) + 1.0 - 48.0) / 96.0 * 0.72 * 20000.0      # between neighbouring columns
        step = np.abs(np.diff(columns)) / columns.mean()
        band = (x > 3700.0) & (x < 5200.0)
        steps[horizon] = step[band].max(), step[~band].max()
    assert steps[0.0][0] > 2.0 * steps[0.0][1]                  # the edge, without levels
    assert steps[60.0][0] < steps[60.0][1], steps                # no seam with them


def test_level_0s_light_keeps_the_cells_of_its_sky_without_levels(monkeypatch):
    """Level 0's light solve reaches past its rectangle (levels.reach), and at the preset's cap on cells its cells
    came out coarser than its sky's without levels, which darkened the clouds near a camera at the domain's edge
    (the 400 km mixed sky: 378 m against 300 m).  Its cap now grows with its box: at a cap that the sky alone
    meets, level 0's cells are the sky's; the level beyond keeps the preset's cap."""
    solved = []
    solve = LS.solve
    monkeypatch.setattr(LS, "solve", lambda *a, **k: solved.append(solve(*a, **k)) or solved[-1])
    overrides = {"light_max_mcells": 0.01, "light_photons_m": 0.02}
    cells = {}
    for horizon in (0.0, 10.0):
        solved.clear()
        scene = from_sky.scene(sky_mod.from_dict({**SHEET, "domain": {**SHEET["domain"], "horizon_km": horizon}}))
        R.render(scene, R.RenderSettings(quality="default", preset_overrides=overrides), 8, 8)
        cells[horizon] = [f.cell for f in solved]
        # each axis rounds up to whole cells: a few per cent over the cap
        assert all(np.prod(f.values.shape[:3]) <= 0.01e6 * (2.25 if n == 0 and horizon else 1.0) * 1.2
                   for n, f in enumerate(solved))
    assert len(cells[10.0]) == 2 and cells[0.0][0] > 300.0            # the cap binds: cells over 3 voxels
    assert cells[10.0][0] == pytest.approx(cells[0.0][0], rel=0.03), cells     # at the cap alone: 1.31 times


def test_the_outer_levels_trace_fewer_photons_and_smooth_their_light_more(monkeypatch):
    """Level 0 traces the preset's photons and smooths its light once (its lit faces are seen from near); each level
    beyond traces levels.PHOTONS of the level inside it and smooths RATIO_PASSES times."""
    solved = []
    solve = LS.solve
    monkeypatch.setattr(LS, "solve", lambda *a, **k: solved.append((a[10]["light_photons_m"], k["ratio_passes"]))
                        or solve(*a, **k))
    scene = from_sky.scene(sky_mod.from_dict({**SHEET, "domain": {**SHEET["domain"], "horizon_km": 20.0}}))
    R.render(scene, R.RenderSettings(quality="draft", preset_overrides={"light_photons_m": 0.04,
                                                                        "light_max_mcells": 0.01}), 8, 8)
    assert [n for _, n in solved] == [1, levels.RATIO_PASSES, levels.RATIO_PASSES] and levels.RATIO_PASSES > 1
    assert [p for p, _ in solved] == pytest.approx([0.04, 0.04 * levels.PHOTONS, 0.04 * levels.PHOTONS ** 2])


def test_a_bake_with_levels_leaves_out_what_their_weights_remove_and_shows_its_progress(monkeypatch):
    """A level's bakes skip the bricks its weight removes (the inside of the level it surrounds, but for the
    band) and share their procedural coverage, with the same levels as bakes of every brick, each computing its
    own coverage; the progress runs once from 0 to 1 over all levels."""
    sky = sky_mod.from_dict({**SHEET, "domain": {**SHEET["domain"], "horizon_km": 20.0}, "genres": {"altostratus": {
        "coverage": {"source": "procedural", "amount": 0.6, "scale_m": 6000.0}}}})
    calls = []
    skipping = bake.bake(sky, progress=lambda fraction, message: calls.append((fraction, message)))
    assert coverage._procedural_columns.cache_info().currsize == 0          # released after the bake
    monkeypatch.setattr(levels, "_seen", lambda level: lambda origins: np.ones(len(origins), bool))
    monkeypatch.setattr(coverage, "_procedural_columns", coverage._procedural_columns.__wrapped__)
    monkeypatch.setattr(coverage, "release", lambda: None)
    everything = bake.bake(sky)
    assert len(skipping.levels) == len(everything.levels) == 2
    for a, b in zip([skipping] + [r for _, r in skipping.levels], [everything] + [r for _, r in everything.levels]):
        assert np.array_equal(a.origins, b.origins) and np.array_equal(a.sigma, b.sigma)
        assert np.array_equal(a.mu, b.mu)
    evaluated = [[r.stats["bricks_evaluated"] for _, r in result.levels] for result in (skipping, everything)]
    assert all(a < b for a, b in zip(*evaluated)), evaluated
    fractions = [f for f, _ in calls]
    assert np.all(np.diff(fractions) >= 0.0) and fractions[-1] == pytest.approx(1.0)
    assert [m.split(":")[0] for _, m in calls[:1] + calls[-2:-1]] == ["level 0", "level 2"]
    bricks = len(skipping.origins) + sum(len(r.origins) for _, r in skipping.levels)
    assert calls[-1] == (1.0, f"{bricks} bricks in 3 levels")
    # level 0 is one bake of 600 k voxels, levels 1 and 2 eight of 300 k and 16 of 150 k
    assert max(f for f, m in calls if m.startswith("level 0:")) == pytest.approx(0.6 / 5.4)


def test_a_bake_with_levels_writes_a_file_per_level(tmp_path):
    (tmp_path / "sheet.toml").write_text(
        '[domain]\nx = [-2000.0, 2000.0]\ny = [-2000.0, 2000.0]\nz = [0.0, 5000.0]\nvoxel_size = 100.0\n'
        'horizon_km = 7.0\n[genres.altostratus]\ncoverage = 1.0\n')
    proc = subprocess.run([sys.executable, "-m", "addon", "bake", tmp_path / "sheet.toml", "-o", tmp_path / "s.vdb"],
                          cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.glob("*.vdb")) == ["s.lod1.vdb", "s.lod2.vdb", "s.vdb"]
    assert f"wrote {tmp_path / 's.lod2.vdb'}: level 2, 400 m voxels over 16000 m" in proc.stderr
    core, lod2 = V.from_vdb(tmp_path / "s.vdb"), V.from_vdb(tmp_path / "s.lod2.vdb")
    assert core.min_voxel_size() == pytest.approx(100.0) and lod2.min_voxel_size() == pytest.approx(400.0)
    lo, hi = lod2.world_bounds()
    assert lo[0] < -7000.0 and hi[0] > 7000.0
    _, meta = vdb.read_dense(tmp_path / "s.lod1.vdb", shape=(1, 1, 1))
    assert meta["voxel_size_m"] == 200.0
    # Each file says which level it is, so a reader of the files (the Blender engine) renders them as levels:
    files = [V.from_vdb(tmp_path / name) for name in ("s.lod2.vdb", "s.vdb", "s.lod1.vdb")]
    sky = sky_mod.load(tmp_path / "sheet.toml")
    expected = [levels.record(level) for level in levels.plan(sky)]
    assert len(V.levels_of(files)) == 3
    for place, want in zip(V.levels_of(files), expected):
        np.testing.assert_allclose(place, want)
    # ... and rendered from the files they give the image of the bake itself.
    settings = R.RenderSettings(quality="draft", preset_overrides={"light_photons_m": 0.1})
    camera = R.Camera.look_at((0.0, -9000.0, 1500.0), (0.0, 0.0, 3000.0), focal_mm=20.0)
    baked = from_sky.scene(sky)
    read = R.RenderScene(camera, baked.sun, files, levels=V.levels_of(files))
    baked.camera = camera
    a, b = R.render(baked, settings, 32, 24), R.render(read, settings, 32, 24)
    assert a.rgb.mean() > 0
    np.testing.assert_allclose(b.rgb, a.rgb, rtol=1e-4, atol=1e-6 * a.rgb.max())


def test_a_frames_level_files_keep_the_frame_number_last():
    """Blender plays a sequence by the last number in a file's name: sky.lod1_0007.vdb, not sky_0007.lod1.vdb."""
    assert levels.level_path("out/sky.vdb", 2).as_posix() == "out/sky.lod2.vdb"
    assert levels.level_path("out/sky_0007.vdb", 1).as_posix() == "out/sky.lod1_0007.vdb"
    assert levels.level_path("out/sky.0012.vdb", 3).as_posix() == "out/sky.lod3.0012.vdb"
    assert levels.level_path("out/sky_0007.vdb", 0).as_posix() == "out/sky_0007.vdb"


def test_a_level_files_place_follows_the_objects_transform():
    level = levels.plan(sky_mod.from_dict(SHEET))[2]
    meta = levels.metadata(level)
    np.testing.assert_allclose(levels.from_metadata(meta), levels.record(level))
    moved = np.diag([2.0, 2.0, 2.0, 1.0])
    moved[:3, 3] = (1000.0, -500.0, 0.0)
    r = levels.from_metadata(meta, moved)
    assert r[levels.X0] == pytest.approx(-40000.0 + 1000.0) and r[levels.Y1] == pytest.approx(40000.0 - 500.0)
    assert r[levels.INNER_X1] == pytest.approx(20000.0 + 1000.0) and r[levels.VOXEL] == pytest.approx(800.0)
    assert levels.from_metadata({}) is None and levels.from_metadata({"lod_place_m": "1,2"}) is None


def test_the_shadow_cascades_follow_exact_sun_rays_at_every_level():
    """One shadow cascade per level, each at its level's voxel: at cloud points of every level the shadow
    volume's transmittance agrees with an exact sun ray as well as one volume over level 0 alone does (measured
    there: mean error 0.076, 90th percentile 0.19; with the cascades 0.067 / 0.16 at level 0, 0.032-0.051 /
    0.08-0.13 beyond), and level 0's cascade keeps its resolution.  Without cascades one volume over all levels
    came out too coarse, and the render fell back to exact sun rays (the 400 km mixed sky rendered 5 times
    slower)."""
    sky = sky_mod.from_dict({**SHEET, "domain": {**SHEET["domain"], "voxel_size": 200.0, "horizon_km": 40.0},
                             "sun": {"elevation_deg": 30.0, "azimuth_deg": 200.0},
                             "genres": {"altocumulus": {"coverage": 0.8}}})
    scene = from_sky.scene(sky)
    settings = R.RenderSettings(quality="default")
    preset = settings.preset()
    packed = V.pack(scene.volumes)
    sun = scene.sun.direction()
    shadow = R.shadow_volume(packed, None, sun, preset, scene.levels)
    assert shadow.optical_depth.shape[0] == len(scene.levels) == 4
    assert shadow.cell[0] <= R.MAX_SHADOW_COARSENING * preset["shadow_voxels"] * 200.0
    rng = np.random.default_rng(3)
    for number, volume in enumerate(scene.volumes):
        lo, hi = volume.world_bounds()
        errors = []
        while len(errors) < 200:
            p = rng.uniform(lo, hi)
            if V.sample(packed.clouds, *p)[0] <= 0.0:
                continue
            exact = np.exp(-it.cloud_optical_depth(tuple(p), tuple(sun), packed.clouds, None, 0.25, 8 * 200.0))
            errors.append(it.shadow_lookup(shadow, *p, True) - exact)
        errors = np.abs(errors)
        assert errors.mean() < 0.08 and np.percentile(errors, 90) < 0.2, (number, errors.mean())


def test_a_frame_range_bake_reuses_the_levels_parts_and_gives_them_winds():
    """A frame-range bake passes one BakeCache to every frame: each level keeps its own parts there, so a frame
    whose genres did not change re-evaluates no level; with winds asked for, every level carries them."""
    sky = sky_mod.from_dict({**SHEET, "domain": {**SHEET["domain"], "voxel_size": 250.0, "horizon_km": 12.0},
                             "wind": {"velocity": [4.0, 1.0], "upper_velocity": [4.0, 1.0]}})
    cache = bake.BakeCache()
    first = bake.bake(sky, cache=cache, velocity=True)
    again = bake.bake(sky, cache=cache, velocity=True)
    assert len(first.levels) == 2
    for (_, a), (_, b) in zip(first.levels, again.levels):
        assert a.stats["parts_evaluated"] and not b.stats["parts_evaluated"] and b.stats["parts_reused"]
        np.testing.assert_array_equal(a.sigma, b.sigma)
        assert a.velocity is not None and a.velocity.shape == a.sigma.shape + (3,)
        moving = a.sigma > 0
        np.testing.assert_allclose(a.velocity[moving][:, :2].mean(axis=0), (4.0, 1.0), rtol=1e-5)


PRESETS = sorted((REPO / "examples" / "genres").glob("*.toml"))


@pytest.mark.parametrize("preset", PRESETS, ids=lambda p: p.stem)
def test_every_genre_preset_reaches_the_horizon_without_an_edge(preset):
    """Each genre preset (at twice its voxel, for time) from the ground at its centre, looking north at the
    horizon: with its shipped horizon_km the clouds go on below the rows where the domain's north edge projects,
    and those rows step (transmittance, row to row) no more than a quarter of the edge's step without levels, or
    than rows elsewhere.  Measured (transmittance steps there, without levels -> with): altostratus 0.61 -> 0.015,
    cirrostratus 0.29 -> 0.027, cumulus mediocris 0.51 -> 0.069, congestus 0.38 -> 0.075 (0.072 with one point
    across a coarse voxel: its clouds' own texture, a fifth of the edge), stratocumulus 0.80 -> 0.17,
    nimbostratus 0.038 -> 0.003, stratus 0.045 -> 0.001; the broken genres (altocumulus, cirrocumulus,
    cirrus, humilis) step by their own texture either way, but without levels their cover stops there (opacity 0
    below the edge) and with levels goes on (0.20-0.71, against 0.09-0.30 above it).  The cumulonimbus preset
    (isolated cells) has no levels and no edge."""
    sky = sky_mod.load(preset)
    g = sky.genres[0]
    low, high = (g.params["base_m"], g.params["top_m"]) if g.kind == "cumulonimbus" else genres.band(g.params)
    sky.domain = dataclasses.replace(sky.domain, voxel_size=2.0 * sky.domain.voxel_size)
    half = 0.5 * (sky.domain.y[1] - sky.domain.y[0])
    edge = np.degrees(np.arctan([low / half, high / ((1.0 - levels.BLEND) * half)]))   # rows of the north edge
    views = {}
    for horizon in (0.0, sky.domain.horizon_km):
        transmittance, elevation = _ground_view(dataclasses.replace(
            sky, domain=dataclasses.replace(sky.domain, horizon_km=horizon)), width=48)
        middle = 0.5 * (elevation[1:] + elevation[:-1])
        step = np.abs(np.diff(transmittance))
        band, rows = (middle > edge[0]) & (middle < edge[1]), middle > 4.0
        opacity = 1.0 - transmittance
        below = opacity[(elevation > 4.0) & (elevation < edge[0] - 1.0)]
        above = opacity[(elevation > edge[1] + 1.0) & (elevation < 60.0)]
        views[horizon] = (step[band & rows].max(initial=0.0), step[~band & rows].max(), below, above)
    if g.kind == "cumulonimbus":
        assert sky.domain.horizon_km == 0.0
        return
    assert sky.domain.horizon_km > 0.0
    edge_step = views[0.0][0]
    band_step, elsewhere, below, above = views[sky.domain.horizon_km]
    assert band_step <= max(0.25 * edge_step, elsewhere), (band_step, edge_step, elsewhere)
    if below.size and above.size:
        assert below.mean() >= 0.5 * above.mean(), (below.mean(), above.mean())


def test_a_small_domain_cross_fades_over_several_voxels():
    """A 1.6 km domain of 50 m voxels has a band of 2 voxels by BLEND alone (1/8 of its half-width), which ends 2
    voxels inside the edge, so the cross-fade was a step: the two levels' summed column optical depth dipped 25 %
    and jumped 25 % between neighbouring 25 m samples there (measured).  With MIN_BAND_VOXELS (capped at half the
    half-width, 8 voxels here) it changes by 4.5 % at most (level 0's own columns: under 0.5 % a sample)."""
    sky = sky_mod.from_dict({"seed": 3, "genres": {"cirrostratus": {"coverage": 1.0}},
                             "domain": {"x": [-800.0, 800.0], "y": [-800.0, 800.0], "z": [6000.0, 8400.0],
                                        "voxel_size": 50.0, "horizon_km": 1.6}})
    core = bake.bake(sky)
    assert len(core.levels) == 1
    x = -1200.0 + 25.0 * np.arange(33)                  # across the west edge, 25 m apart
    tau = 0.0
    for result in (core, core.levels[0][1]):
        d = result.sky.domain
        sigma, _ = result.dense()
        column = sigma.sum(axis=2) * d.voxel_size
        centres = d.x[0] + d.voxel_size * (np.arange(column.shape[0]) + 0.5)
        ys = d.y[0] + d.voxel_size * (np.arange(column.shape[1]) + 0.5)
        tau = tau + np.interp(x, centres, column[:, np.abs(ys) < 700.0].mean(axis=1), left=0.0, right=0.0)
    assert tau[16:].min() > 0.2                         # the sheet, from the domain's edge inwards
    assert np.abs(np.diff(tau[16:]) / tau[17:]).max() < 0.06, np.round(tau, 3)
