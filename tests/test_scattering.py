"""Multiple scattering: the light solve's energy balance, bounds and monotony, slabs against the cached
plane-parallel Monte Carlo reference, the reference itself against analytic answers, and the switch between
the models."""
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from addon.core.render import light_solve as LS
from addon.core.render import phase as ph
from addon.core.render import records
from addon.core.render import renderer as R
from addon.core.render import volumes as V
from benchmarks import scattering as bench
from benchmarks.plane_parallel import slab_radiance

HG = ph.Phase("henyey_greenstein", g=0.85)
PRESET = {"light_cell_voxels": 4.0, "light_max_mcells": 0.2, "light_photons_m": 0.2, "light_deep_paths": 1.0}


def small_slab(tau, voxel=50.0):
    return bench.slab(tau, voxel=voxel, horizontal=500.0)


def solve(volume, albedo, sun=(0.0, 0.5, 0.866), sky=(0.0, 0.0, 0.0), preset=PRESET, cell_scale=1.0, tallies=None):
    packed = V.pack([volume])
    phase = records.Phase(HG.kind, HG.params, HG.cos_table, HG.values)
    return LS.solve(packed.clouds, None, packed.min_voxel * cell_scale, np.array([0.0, 0.0, 3300.0]), np.array(sun),
                    np.ones(3), np.array(sky, float), np.full(3, albedo), phase, 0.85, preset, tallies=tallies)


@pytest.mark.parametrize("tau", [4.0, 64.0])
def test_the_light_solve_conserves_energy(tau):
    # Non-absorbing clouds over a black ground: what enters the box leaves it or is absorbed by the ground.
    field = solve(small_slab(tau), albedo=0.0)
    p = field.power
    assert p["left"] + p["absorbed"] == pytest.approx(p["entered"], rel=0.02)
    # A white ground absorbs nothing: everything leaves (Russian roulette keeps it right on average).
    white = solve(small_slab(tau), albedo=1.0).power
    assert white["absorbed"] == 0.0
    assert white["left"] == pytest.approx(white["entered"], rel=0.02)


def test_the_light_solve_is_finite_non_negative_and_grows_with_the_ground_albedo():
    volume = small_slab(16.0)
    fields = [solve(volume, albedo=a, sky=(0.05, 0.07, 0.1)) for a in (0.0, 0.3, 0.9)]
    for f in fields:
        assert np.isfinite(f.values).all() and f.values.min() >= 0.0
        assert np.isfinite(f.ground).all() and f.ground.min() >= 0.0
    means = [f.values[..., 0].mean() for f in fields]
    assert means[0] < means[1] < means[2]


def test_the_sun_photons_by_the_cameras_importance_keep_the_light_and_lower_its_noise_near_the_camera(monkeypatch):
    """A camera 300 m above a uniform slab: half the sun's colliding photons entering where their first scattering
    fills the camera's view (CAMERA_SHARE) leave the field's total as it was and lower the noise of the cells within
    1 km of the camera (the difference between two seeds, per layer: 5.7-8.1 % against 7.9-11 %)."""
    packed = V.pack([small_slab(16.0)])
    phase = records.Phase(HG.kind, HG.params, HG.cos_table, HG.values)
    camera = np.array([-2500.0, -2500.0, 3300.0])
    fields = {}
    for share in (0.0, 0.5):
        monkeypatch.setattr(LS, "CAMERA_SHARE", share)
        for seed in (1, 2):
            fields[share, seed] = LS.solve(packed.clouds, None, packed.min_voxel, camera, np.array((0.0, 0.5, 0.866)),
                                           np.ones(3), np.zeros(3), np.zeros(3), phase, 0.85, PRESET, seed=seed)
    f = fields[0.0, 1]
    centres = [f.origin[a] + (np.arange(f.values.shape[a]) + 0.5) * f.cell for a in range(3)]
    x, y = np.meshgrid(centres[0], centres[1], indexing="ij")
    near = np.hypot(x - camera[0], y - camera[1]) < 1000.0
    layers = np.flatnonzero((centres[2] > 2100.0) & (centres[2] < 2900.0))

    def noise(share):
        a, b = (fields[share, seed].values[..., 0] for seed in (1, 2))
        pairs = [(a[:, :, k][near], b[:, :, k][near]) for k in layers]
        return np.mean([np.sqrt(np.mean(((p - q) / (p + q)) ** 2)) * math.sqrt(2.0) for p, q in pairs])

    for seed in (1, 2):
        assert fields[0.5, seed].values.sum() == pytest.approx(fields[0.0, seed].values.sum(), rel=0.02)
    assert noise(0.5) < 0.85 * noise(0.0)
    # Every texel keeps its power: probability times factor sums to the uniform beam's; with nothing to collide
    # with, the photons enter uniformly.
    shape = f.values.shape[:3]
    for sigma in (0.016, 0.0):
        grid = LS.LightGrid(np.full(shape, sigma), np.zeros(shape, np.int16), np.zeros(shape, bool), f.origin,
                            f.cell, np.zeros(3), 0.85, camera, np.ones(LS.VIEW_TABLE), False)
        cdf, factor = LS.sun_entries(grid, np.array((0.0, -0.5, -0.866)))
        assert np.sum(np.diff(cdf, prepend=0.0) * factor) == pytest.approx(1.0, rel=1e-9)
        if sigma == 0.0:
            assert np.allclose(factor[factor > 0.0], 1.0)


def test_deep_cells_lie_three_transport_mean_free_paths_inside_a_cloud():
    # A slab of 40 cells of 50 m, sigma 0.02 1/m, g = 0.85: a transport mean free path of 333 m, 6.7 cells.  A
    # cell is deep when a cube of r cells each way about it, r cells (r * 50 m) and more from any point of the
    # cell to its faces, fits in the slab with r * 50 m >= 3 of them (1000 m): 20 cells from each face, so none
    # in a slab of 40.
    sigma = np.zeros((60, 60, 100))
    sigma[:, :, 10:50] = 0.02
    assert not LS.deep_cells(sigma, 50.0, 0.85, 3.0, reach=32).any()
    # 80 cells thick: cells 20 to 59 of it are deep, the same across the slab but for 20 cells at the grid's
    # sides (outside the grid counts as clear air).
    sigma[:, :, 10:90] = 0.02
    deep = LS.deep_cells(sigma, 50.0, 0.85, 3.0, reach=32)
    assert np.flatnonzero(deep[30, 30]).tolist() == list(range(10 + 20, 90 - 20))
    assert deep[20:40, 20:40].all(axis=(0, 1)).tolist() == deep[30, 30].tolist()
    assert not deep[:20].any() and not deep[40:].any()
    # Within its reach only: a cube of 16 cells each way cannot show 1000 m of a thin cloud.
    assert not LS.deep_cells(sigma, 50.0, 0.85, 3.0, reach=16).any()
    assert LS.deep_cells(sigma, 50.0, 0.85, 0.0).all()         # draft's 0: the similar medium anywhere


def test_the_filter_keeps_a_lit_face_and_smooths_the_phase_functions_noise():
    rng = np.random.default_rng(3)
    tally = np.zeros((12, 12, 12, 4), np.float32)
    # A lit face: the fluence falls tenfold per cell into the cloud (x), the light is a constant multiple of it.
    fluence = 10.0 ** -np.arange(8, dtype=np.float32)
    tally[2:10, :, :, 3] = fluence[:, None, None]
    tally[2:10, :, :, :3] = 0.3 * tally[2:10, :, :, 3:]
    steady = LS.filtered(tally)
    np.testing.assert_allclose(steady[2:10], tally[2:10, :, :, :3], rtol=1e-5)
    assert (steady[:2] == 0.0).all() and (steady[10:] == 0.0).all()     # never tallied: nothing spreads there
    # The same face with a noisy phase-weighted light (a forward peak hit now and then): the cells' spread
    # around the true 0.3 shrinks, their mean stays.
    noisy = tally.copy()
    noisy[2:10, :, :, :3] *= rng.exponential(1.0, (8, 12, 12, 1)).astype(np.float32)
    ratio = LS.filtered(noisy)[2:10, 1:-1, 1:-1, 0] / tally[2:10, 1:-1, 1:-1, 3]
    raw = noisy[2:10, 1:-1, 1:-1, 0] / tally[2:10, 1:-1, 1:-1, 3]
    assert ratio.std() < 0.5 * raw.std()
    assert ratio.mean() == pytest.approx(raw.mean(), rel=0.1)
    # Smoothed twice (the outer levels of detail, levels.ratio_passes): the face still kept, the noise lower.
    np.testing.assert_allclose(LS.filtered(tally, 2)[2:10], tally[2:10, :, :, :3], rtol=1e-5)
    twice = LS.filtered(noisy, 2)[2:10, 1:-1, 1:-1, 0] / tally[2:10, 1:-1, 1:-1, 3]
    assert twice.std() < 0.8 * ratio.std()          # 0.71 times
    assert twice.mean() == pytest.approx(raw.mean(), rel=0.1)


def test_the_smoothing_is_the_binomial_kernel_along_its_axes_only_and_keeps_the_total():
    # A unit value inside a grid of RGB cells: twice along each of the three cell axes, the kernel (1, 2, 1) / 4
    # convolved with itself, (1, 4, 6, 4, 1) / 16, in every direction, on each channel alone.
    field = np.zeros((9, 9, 9, 3), np.float32)
    field[4, 4, 4, 1] = 1.0
    kept = field.copy()
    out = LS.smooth(field, 3)
    k = np.array([1.0, 4.0, 6.0, 4.0, 1.0]) / 16.0
    np.testing.assert_allclose(out[2:7, 2:7, 2:7, 1], k[:, None, None] * k[None, :, None] * k[None, None, :],
                               rtol=1e-6)
    assert out[..., 1].sum() == pytest.approx(1.0, rel=1e-6)
    assert (out[..., 0] == 0.0).all() and (out[..., 2] == 0.0).all()
    assert np.array_equal(field, kept)                  # the input is left as it was
    # At a corner the repeated edges keep the total; a ground (two axes) is smoothed across x and y only.
    corner = np.zeros((6, 5, 3), np.float32)
    corner[0, 0] = (1.0, 2.0, 3.0)
    flat = LS.smooth(corner, 2, passes=3)
    np.testing.assert_allclose(flat.sum(axis=(0, 1)), (1.0, 2.0, 3.0), rtol=1e-6)
    np.testing.assert_allclose(flat[..., 1], 2.0 * flat[..., 0], rtol=1e-6)
    assert flat[0, 0, 0] < 1.0 and flat[1, 0, 0] > 0.0 and flat[0, 1, 0] > 0.0


def test_solves_sharing_one_tally_buffer_give_what_each_gives_alone():
    # The levels of a frame tally in one buffer (light_solve.Tallies): a smaller grid after a larger one reads
    # none of the larger one's photons, and a larger one after it grows the buffer.
    slabs = [small_slab(tau) for tau in (4.0, 16.0)]

    def field(n, tallies, cell_scale=1.0):
        return solve(slabs[n], 0.3, sky=(0.05, 0.07, 0.1), cell_scale=cell_scale, tallies=tallies)
    shared = LS.Tallies()
    first, smaller, larger = field(1, shared), field(0, shared, cell_scale=2.0), field(1, shared)
    alone = [field(1, None), field(0, None, cell_scale=2.0)]
    assert smaller.values.size < first.values.size
    for got, want in ((first, alone[0]), (smaller, alone[1]), (larger, alone[0])):
        assert np.array_equal(got.values, want.values) and np.array_equal(got.ground, want.ground)
        assert np.array_equal(got.air, want.air) and got.power == want.power


def test_the_droplets_diffraction_peak_does_not_make_the_light_solve_noisy(monkeypatch):
    """A uniform slab's light cells hold the same light (but for depth); with the droplets' phase function itself,
    the few photons heading within a degree of the camera made cells 4-27 times their layer's mean (a spread of
    44-295 %); blurred over VIEW_BLUR_DEG their spread is 17-29 % and no light is lost.  The sun's photons enter
    uniformly here (CAMERA_SHARE 0): by the camera's importance, most of them fall under this camera, which lowers
    both spreads (41-51 % unblurred) and hides what the blur does.  The unblurred spread and sum are those rare
    photons', so they are judged over three seeds: one seed's layer spread 52-199 %, and its blurred sum 0.83-1.03
    times the unblurred one (measured 2026-12-25)."""
    monkeypatch.setattr(LS, "CAMERA_SHARE", 0.0)
    droplets = ph.Phase()
    packed = V.pack([small_slab(16.0)])
    phase = records.Phase(droplets.kind, droplets.params, droplets.cos_table, droplets.values)
    layers = {0.0: [], LS.VIEW_BLUR_DEG: []}
    # Unblurred: the phase function itself, on a table fine enough for its peak (0.1 deg at 0 deg).
    for seed in (1, 2, 3):
        for blur, table in ((0.0, 1_000_001), (LS.VIEW_BLUR_DEG, LS.VIEW_TABLE)):
            monkeypatch.setattr(LS, "VIEW_BLUR_DEG", blur)
            monkeypatch.setattr(LS, "VIEW_TABLE", table)
            field = LS.solve(packed.clouds, None, packed.min_voxel, np.array([0.0, 0.0, 3300.0]),
                             np.array((0.0, 0.5, 0.866)), np.ones(3), np.zeros(3), np.zeros(3), phase,
                             ph.mean_cosine(droplets), PRESET, seed=seed)
            z = field.origin[2] + (np.arange(field.values.shape[2]) + 0.5) * field.cell
            n = field.values.shape[0]
            layers[blur].append(field.values[n // 4:3 * n // 4, n // 4:3 * n // 4, (z > 2050.0) & (z < 2950.0), 0])
    blurred, exact = np.array(layers[LS.VIEW_BLUR_DEG]), np.array(layers[0.0])     # (seed, x, y, layer)
    spread = blurred.std(axis=(1, 2)) / blurred.mean(axis=(1, 2))
    assert (spread < 0.35).all(), spread
    exact_spread = exact.std(axis=(1, 2)) / exact.mean(axis=(1, 2))
    assert (np.median(exact_spread, axis=0) > 2.0 * np.median(spread, axis=0)).all(), (exact_spread, spread)
    assert blurred.sum() == pytest.approx(exact.sum(), rel=0.15)


def test_the_ground_under_a_thick_deck_is_lit_by_the_light_through_it():
    deck = small_slab(16.0)
    field = solve(deck, albedo=0.2)
    centre = field.ground[field.ground.shape[0] // 2, field.ground.shape[1] // 2, 0]
    # The diffuse transmittance of a tau = 16, g = 0.85 slab is about 0.4 (plane-parallel Monte Carlo); the
    # sun at 60 deg gives 0.866 W/m^2 on the ground, so the ground gets a few tenths of a W/m^2.
    assert 0.1 < centre < 0.6


def test_plane_parallel_single_scattering_matches_its_analytic_form():
    tau, e = 1.0, 45.0
    r = slab_radiance(tau, 0.85, e, [[0.0, 0.0, 1.0]], photons=200_000, max_order=1)
    mu0 = math.sin(math.radians(e))
    cos_theta = -mu0                                   # the sunlight against the upward view
    expected = ph.henyey_greenstein(cos_theta, 0.85) * mu0 / (mu0 + 1.0) * (1.0 - math.exp(-tau * (1 / mu0 + 1)))
    assert r["reflected"][0] == pytest.approx(expected, rel=0.02)


def test_plane_parallel_thick_slab_reflects_like_two_stream():
    # Bohren 1987: R = (1 - g) tau / (2 + (1 - g) tau) for a non-absorbing slab, 0.79 at tau = 50, g = 0.85
    # (two-stream, diffuse incidence; the exact value at a 60 deg sun differs by a few per cent).
    r = slab_radiance(50.0, 0.85, 60.0, [[0.0, 0.0, 1.0]], photons=20_000)
    assert r["reflectance"] == pytest.approx(0.15 * 50 / (2 + 0.15 * 50), abs=0.05)
    assert r["reflectance"] + r["transmittance"] == pytest.approx(1.0, abs=1e-12)


def _cached_reference():
    data = json.loads(Path(bench.REFERENCE).read_text())
    assert data["settings"] == bench.REFERENCE_SETTINGS       # the cache matches the benchmark's settings
    return data["scenes"]


@pytest.mark.parametrize("tau,elevation", [(1.0, 45.0), (4.0, 45.0), (16.0, 45.0), (16.0, 80.0), (64.0, 80.0)])
@pytest.mark.parametrize("below", [False, True], ids=["reflected", "transmitted"])
def test_multiple_scattering_slabs_against_the_cached_reference(tau, elevation, below):
    reference = _cached_reference()[bench.key(tau, elevation, below)]["radiance"]
    # A quarter of the default preset's photons, 8 x 8 pixels, the mean of the light solve's seeds 1-3 (each render
    # the same on any machine: lanes independent of the threads).  Measured 2026-12-24 over seeds 1-6, one seed's
    # error: -6.6 to +4.8 % on these cases but two; tau 1 at 45 deg reflected -6.6 to +4.5 % (mostly this 8 km
    # slab's width, whose edges cut off light that a thin slab gathers from far away: the benchmark's 24 km slab
    # +0.9 %), so it gets 10 %; tau 64 at 80 deg transmitted +1.9 to +15.2 % (the benchmark's +8.6 % at all the
    # photons, its pixel noise 14 %), so it gets 15 %.  One seed alone had passed that case within 6 % by luck of
    # the seed (+1.9 %).  With the similar medium anywhere (light_deep_paths 0) the reflected light of tau 16 and
    # 64 at 80 deg was -5.7 % and -7.0 %.
    value = np.mean([bench.engine(tau, elevation, below, "multiple", "default", size=8, photons_m=0.5, seed=seed)[0]
                     for seed in (1, 2, 3)])
    paper, _, _ = bench.engine(tau, elevation, below, "paper", "default", size=8)
    # These bounds are what the model reaches, not the 3 % (benchmarks/scattering.py).
    bound = {(1.0, False): 0.10, (64.0, True): 0.15}.get((tau, below), 0.06)
    assert value == pytest.approx(reference, rel=bound)
    assert abs(value / reference - 1.0) < abs(paper / reference - 1.0)


def test_paper_and_multiple_are_both_selectable_from_a_sky_file():
    import tomllib

    from addon.core import sky as sky_mod
    from addon.core.render import from_sky
    examples = Path(__file__).resolve().parents[1] / "examples"
    text = (examples / "quickstart.toml").read_text()

    def loads(t):
        return sky_mod.from_dict(tomllib.loads(t), base_dir=examples)

    assert from_sky.settings(loads(text)).scattering == "multiple"
    assert from_sky.settings(loads(text.replace("[render]", '[render]\nscattering = "paper"'))).scattering == "paper"
    with pytest.raises(sky_mod.SkyFileError, match="scattering"):
        loads(text.replace("[render]", '[render]\nscattering = "double"'))


def test_a_scene_reuses_its_light_solve_until_an_input_changes():
    scene = R.RenderScene(R.Camera.look_at((0.0, -6000.0, 2500.0), (0.0, 0.0, 2500.0)), R.Sun(40.0, 30.0),
                          [small_slab(4.0)])
    settings = R.RenderSettings(quality="draft", preset_overrides={"pixel_step": 1})
    first = R.render(scene, settings, 12, 8)
    (key, field), = scene.light_cache.items()
    again = R.render(scene, settings, 12, 8)
    assert scene.light_cache[key] is field                  # the same solve, not a new one
    np.testing.assert_array_equal(first.rgb, again.rgb)
    scene.camera = R.Camera.look_at((0.0, -5000.0, 2500.0), (0.0, 0.0, 2500.0))
    R.render(scene, settings, 12, 8)
    assert key not in scene.light_cache and len(scene.light_cache) == 1


def test_the_light_seed_draws_other_photons_and_repeats_its_own():
    scene = R.RenderScene(R.Camera.look_at((0.0, -6000.0, 2500.0), (0.0, 0.0, 2500.0)), R.Sun(40.0, 30.0),
                          [small_slab(4.0)])
    images = {}
    for seed in (1, 2, 1):
        settings = R.RenderSettings(quality="draft", preset_overrides={"pixel_step": 1}, light_seed=seed)
        images.setdefault(seed, []).append(R.render(scene, settings, 12, 8).rgb)
    np.testing.assert_array_equal(images[1][0], images[1][1])      # a seed repeats its photons
    one, two = images[1][0], images[2][0]
    assert not np.array_equal(one, two)                              # another seed, other photons ...
    assert abs(two.mean() / one.mean() - 1.0) < 0.05                 # ... the same light within their noise
    paper = R.RenderSettings(quality="draft", scattering="paper", light_seed=2)
    np.testing.assert_array_equal(R.render(scene, paper, 12, 8).rgb,
                                  R.render(scene, dataclasses.replace(paper, light_seed=1), 12, 8).rgb)
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="light_seed"):
            R.render(scene, R.RenderSettings(light_seed=bad), 4, 4)


def test_the_light_under_a_deck_has_the_fluence_of_a_diffuse_field():
    # A deck of tau = 16 over 16 km, its base 1.5 km over a black ground, the sun overhead: under its middle the
    # light it lets through is diffuse, and the fluence of such a field is 1.5 to 1.9 times its flux on the
    # ground (2 for a Lambertian field over the whole hemisphere; 1.68 over the 79 deg the deck spans there, 1.57
    # with the (1 + 1.5 mu) limb darkening of a thick slab's diffuse light).  Ground flux and air fluence are
    # separate tallies: the photons' flights through the empty cells, the air cells' size and 4 pi all count
    # (measured: 1.68).
    n, voxel, thickness, base = 32, 500.0, 1000.0, 1500.0
    s = np.zeros((n, n, 24), np.float32)
    s[:, :, 2:22] = 16.0 / thickness
    m = np.diag([voxel, voxel, thickness / 20, 1.0])
    m[:3, 3] = (-voxel * (n - 1) / 2, -voxel * (n - 1) / 2, base - 1.5 * thickness / 20)
    deck = V.CloudVolume.from_dense(s, np.ones_like(s), m, "deck")
    field = solve(deck, albedo=0.0, sun=(0.0, 0.0, 1.0), preset={**PRESET, "light_photons_m": 0.4})
    gx, gy = field.ground.shape[0] // 2, field.ground.shape[1] // 2
    flux = field.ground[gx - 2:gx + 2, gy - 2:gy + 2, 0].mean()
    ax, ay = field.air.shape[0] // 2, field.air.shape[1] // 2
    fluence = 4.0 * math.pi * field.air[ax - 1:ax + 1, ay - 1:ay + 1, 0, 0].mean()
    assert 1.5 < fluence / flux < 1.9
    assert np.isfinite(field.air).all() and field.air.min() >= 0.0


def test_the_air_adds_the_light_the_clouds_scattered_where_the_light_solve_has_it():
    # A uniform field of cloud light (mean radiance E) over x in [2, 8] km, no sun: a horizontal ray at 1 km
    # height gains E times the integral of the air's scattering coefficient and transmittance over that span,
    # and nothing elsewhere (1024 air steps over the ray's 10.24 km, 10 m each, so the span's ends cost < 0.2 %).
    from addon.core import levels
    from addon.core.render import atmosphere as atm
    from addon.core.render import integrator as it
    e = np.array([0.3, 0.5, 0.7])
    lo, cell = np.array([2000.0, -1000.0, 0.0]), 250.0
    nx, ny, nz = 24, 8, 8
    air = np.broadcast_to(e.astype(np.float32), (nx // 2, ny // 2, nz // 2, 3)).copy()
    f = LS.Field(np.zeros((nx, ny, nz, 3), np.float32), np.zeros((nx, ny, 3), np.float32), air, lo, cell, {})
    lut = atm.transmittance_lut()
    lighting = records.Lighting(np.array([0.0, 0.0, 1.0]), np.zeros(3), 0.9999, 1e-4, np.zeros(3), np.zeros(3), lut,
                                np.zeros((atm.MS_HEIGHTS, atm.MS_ANGLES, 3)), **LS.stacked([f], [levels.WHOLE]))
    settings = R.RenderSettings(ground=False, sun_disk=False, preset_overrides={"atmosphere_steps": 1024})
    packed = V.pack([])
    st = R.settings_record(settings, settings.preset(), packed)._replace(clouds=True)
    scene = records.Scene(records.Media(st, lighting, records.no_shadow(), packed.clouds, None),
                          records.flat_ground(np.zeros(3), np.zeros(3)), records.no_phase())
    out = np.zeros(it.IMAGE_CHANNELS)
    it.trace((0.0, 0.0, 1000.0), (1.0, 0.0, 0.0), (0.0, 10240.0), scene, out)
    rayleigh, mie, extinction = atm.air_at(1000.0)
    scattering, ext = np.array(rayleigh) + mie, np.array(extinction)
    expected = e * scattering / ext * (np.exp(-ext * 2000.0) - np.exp(-ext * 8000.0))
    np.testing.assert_allclose(out[:3], expected, rtol=0.01)
    paper = st._replace(multiple=False)
    it.trace((0.0, 0.0, 1000.0), (1.0, 0.0, 0.0), (0.0, 10240.0), scene._replace(
        media=scene.media._replace(settings=paper)), out)
    assert (out[:3] == 0.0).all()
