"""The renderer: analytic single scattering, convergence, phase normalisation, and stress."""
import math

import numpy as np
import pytest

from addon.core.render import atmosphere as atm
from addon.core.render import phase as ph
from addon.core.render import renderer as R
from addon.core.render import volumes as V


def slab_volume(sigma, z0, depth, dz=2.0, horizontal=20000.0, n_xy=8):
    """A homogeneous slab between z0 and z0 + depth, wide enough to be infinite for the test."""
    nz = int(round(depth / dz)) + 4
    s = np.zeros((n_xy, n_xy, nz), np.float32)
    s[:, :, 2:nz - 2] = sigma
    m = np.diag([horizontal, horizontal, dz, 1.0])
    # Voxel centres at z0 + (k - 2 + 0.5) dz: the trilinear ramps at both faces are centred on z0 and z0 + depth.
    m[:3, 3] = (-horizontal * (n_xy - 1) / 2, -horizontal * (n_xy - 1) / 2, z0 + (0.5 - 2) * dz)
    return V.CloudVolume.from_dense(s, np.ones_like(s), m, "slab")


def clouds_only(scattering="paper", **kw):
    """Only the clouds lit by the sun: the paper's single scattering has the analytic answers these tests use."""
    return R.RenderSettings(atmosphere=False, ambient=False, ground=False, sun_disk=False, scattering=scattering,
                            **kw)


def render_centre(volume, camera, sun, settings, size=1):
    out = R.render(R.RenderScene(camera, sun, [volume]), settings, size, size)
    return out.rgb[size // 2, size // 2], out


SIGMA, DEPTH, Z0 = 0.004, 500.0, 2000.0
ELEVATION, G = 60.0, 0.5


def _analytic(from_below):
    mu_s = math.sin(math.radians(ELEVATION))
    # Scattering angle between the sunlight and the ray towards the camera.
    cos_theta = mu_s if from_below else -mu_s
    p = ph.henyey_greenstein(cos_theta, G)
    if from_below:
        k = SIGMA * (1.0 - 1.0 / mu_s)
        return SIGMA * p * math.exp(-SIGMA * DEPTH / mu_s) * (1.0 - math.exp(-k * DEPTH)) / k
    k = SIGMA * (1.0 + 1.0 / mu_s)
    return SIGMA * p * (1.0 - math.exp(-k * DEPTH)) / k


@pytest.mark.parametrize("from_below", [True, False], ids=["below", "above"])
@pytest.mark.parametrize("quality", ["reference", "high", "default"])
def test_homogeneous_slab_matches_the_analytic_solution(from_below, quality):
    vol = slab_volume(SIGMA, Z0, DEPTH)
    z = Z0 - 300.0 if from_below else Z0 + DEPTH + 300.0
    target = (0.0, 0.0, z + (1.0 if from_below else -1.0))
    camera = R.Camera.look_at((0.0, 0.0, z), target, focal_mm=500.0)
    sun = R.Sun(ELEVATION, 30.0, irradiance=1.0)
    settings = clouds_only(quality=quality, phase=ph.Phase("henyey_greenstein", g=G))
    rgb, out = render_centre(vol, camera, sun, settings)
    expected = _analytic(from_below)
    assert rgb == pytest.approx(np.full(3, expected), rel=5e-3)
    assert out.transmittance[0, 0] == pytest.approx(math.exp(-SIGMA * DEPTH), rel=5e-3)


@pytest.mark.parametrize("impact", [0.0, 500.0, 800.0])
def test_optical_depth_through_a_homogeneous_sphere(impact):
    radius, h, sigma = 1000.0, 10.0, 1.0e-3
    n = int(2 * radius / h) + 5
    c = (np.arange(n) - (n - 1) / 2) * h
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    # Anti-aliased voxelisation: each voxel holds the share of its width inside the sphere.
    r = np.sqrt(x * x + y * y + z * z)
    s = (sigma * np.clip((radius - r) / h + 0.5, 0.0, 1.0)).astype(np.float32)
    m = np.diag([h, h, h, 1.0])
    m[:3, 3] = (c[0], c[0], 5000.0 + c[0])
    vol = V.CloudVolume.from_dense(s, np.ones_like(s), m, "sphere")
    camera = R.Camera.look_at((-5000.0, impact, 5000.0), (0.0, impact, 5000.0), focal_mm=5000.0)
    _, out = render_centre(vol, camera, R.Sun(45, 0), clouds_only(quality="reference"))
    chord = 2.0 * math.sqrt(radius ** 2 - impact ** 2)
    assert -math.log(out.transmittance[0, 0]) == pytest.approx(sigma * chord, rel=5e-3)


def test_error_decreases_as_the_step_shrinks():
    vol = slab_volume(SIGMA, Z0, DEPTH)
    camera = R.Camera.look_at((0.0, 0.0, Z0 - 300.0), (0.0, 0.0, Z0), focal_mm=500.0)
    sun = R.Sun(ELEVATION, 30.0)
    expected = _analytic(True)
    errors = []
    # In voxels of 2 m.  The midpoint rule is not monotone in the step where a step straddles the slab's 2 m face
    # ramp (at 4 voxels its midpoint falls on the ramp's foot), so the steps halve from 64 to 16, then drop to 1.
    for step in (64.0, 32.0, 16.0, 1.0):
        settings = clouds_only(quality="reference", phase=ph.Phase("henyey_greenstein", g=G),
                               preset_overrides={"cloud_step_voxels": step})
        rgb, _ = render_centre(vol, camera, sun, settings)
        errors.append(abs(rgb[1] - expected) / expected)
    assert errors[0] > errors[1] > errors[2] > errors[3]
    assert errors[3] < 5e-3


@pytest.mark.parametrize("name", ["isotropic", "henyey_greenstein", "two_lobe_hg", "cornette_shanks",
                                  "jendersie_deon", "rayleigh", "mie"])
def test_every_phase_function_integrates_to_one(name):
    assert ph.sphere_integral(ph.Phase(name)) == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize("diameter", [5.0, 10.0, 20.0, 50.0])
def test_jendersie_deon_fit_is_normalised_for_every_diameter(diameter):
    assert ph.sphere_integral(ph.Phase("jendersie_deon", diameter_um=diameter)) == pytest.approx(1.0, abs=1e-4)


def test_a_blurred_phase_function_is_its_mean_over_a_cone():
    droplets, radius = ph.Phase(), math.radians(10.0)
    cos, values = ph.blurred(droplets, radius)
    assert 2 * math.pi * np.trapz(values, cos) == pytest.approx(1.0, abs=1e-3)
    # A cone's directions have mean cosine (1 + cos r) / 2 about its axis: the mean cosine shrinks by as much.
    g = 2 * math.pi * np.trapz(values * cos, cos)
    assert g == pytest.approx(ph.mean_cosine(droplets) * (1 + math.cos(radius)) / 2, abs=1e-3)
    # Forward: the mean over the cap of the cone, integrated here on a grid dense at the peak.
    mu = np.r_[1.0 - np.geomspace(1.0 - math.cos(radius), 1e-12, 100001), 1.0]
    assert values[-1] == pytest.approx(np.trapz(droplets(mu), mu) / (1 - math.cos(radius)), rel=2e-3)
    assert values.max() < 0.01 * droplets(np.array(1.0))            # the diffraction peak is gone
    iso = ph.Phase("isotropic")
    assert np.allclose(ph.blurred(iso, radius)[1], 1 / (4 * math.pi))


def test_bad_phase_parameters_are_rejected():
    with pytest.raises(ValueError, match="diameter"):
        ph.Phase("jendersie_deon", diameter_um=200.0)
    with pytest.raises(ValueError, match="g must"):
        ph.Phase("henyey_greenstein", g=1.0)
    with pytest.raises(ValueError, match="one of"):
        ph.Phase("kokhanovsky")


def test_mie_reference_is_forward_peaked_like_a_cloud():
    cos, values = ph.mie_table()
    g = 2 * math.pi * np.trapz(values * cos, cos)
    assert 0.84 < g < 0.89                      # asymmetry of water clouds in the visible
    assert values[-1] > 100 * values[len(values) // 2]


def test_transmittance_table_agrees_with_ray_marching():
    lut = atm.transmittance_lut()
    rng = np.random.default_rng(3)
    a, b = np.empty(3), np.empty(3)
    worst = 0.0
    for _ in range(200):
        h = rng.uniform(0, 60000)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        atm.lut_transmittance(lut, 0.0, 0.0, h, d[0], d[1], d[2], a)
        atm.transmittance_to_space(0.0, 0.0, h, d[0], d[1], d[2], 2000, b)
        if d[2] > -0.05:                        # away from the horizon's sharp edge
            worst = max(worst, np.abs(a - b).max())
    assert worst < 2e-3


def test_the_air_mass_along_a_ray_is_its_profiles_integral():
    from addon.core.render import integrator as it

    def mass(origin, direction, t1):
        ray = it.Ray(origin, direction, 0.0, 0.0, 0.0)
        return it.air_mass(ray, 0.0, t1)

    share = it.RAYLEIGH_SHARE
    up = share * atm.RAYLEIGH_HEIGHT * (1.0 - math.exp(-100e3 / atm.RAYLEIGH_HEIGHT)) + (1.0 - share) * atm.MIE_HEIGHT
    assert mass((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 100e3) == pytest.approx(up, rel=0.02)
    assert mass((0.0, 0.0, 100e3), (0.0, 0.0, -1.0), 100e3) == pytest.approx(up, rel=0.02)   # dense end last
    assert mass((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 1000.0) == pytest.approx(1000.0, rel=1e-3)


def test_the_clear_sky_converges_in_few_air_steps():
    # Steps spread by the air's mass: 32 of them are within 0.25 % of 1024 from the ground and from above the haze
    # (measured 0.15 % and 0.09 %; equal steps were 0.92 % and 0.16 % off).
    for position, target in (((0, 0, 2), (0, 1000, 150)), ((0, 0, 6000), (0, 1000, 5900))):
        scene = R.RenderScene(R.Camera.look_at(position, target, focal_mm=14.0), R.Sun(20, 160), [])
        images = [R.render(scene, R.RenderSettings(quality="default", preset_overrides={"atmosphere_steps": n}),
                           24, 16).rgb for n in (32, 1024)]
        error = np.sqrt(((images[0] - images[1]) ** 2).mean() / (images[1] ** 2).mean())
        assert error < 2.5e-3


def test_camera_centre_ray_looks_down_minus_z_of_its_rotation():
    from addon.core.render import integrator as it
    cam = R.camera_record(R.Camera.look_at((0, 0, 0), (0, 10, 0)), 101, 51)
    d = it.camera_ray(cam, 101, 51, 50, 25)
    assert d == pytest.approx((0.0, 1.0, 0.0), abs=1e-9)
    # Top-right pixel is to the right (+x) and up (+z) when looking along +y.
    d = it.camera_ray(cam, 101, 51, 100, 50)
    assert d[0] > 0 and d[2] > 0


def test_equirectangular_covers_the_sphere():
    from addon.core.render import integrator as it
    cam = R.camera_record(R.Camera(type="equirectangular"), 64, 32)
    dirs = np.array([it.camera_ray(cam, 64, 32, i, j) for j in range(32) for i in range(64)])
    assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0)
    assert dirs[:, 1].min() < -0.99 and dirs[:, 1].max() > 0.99


def _random_clouds(sigma):
    rng = np.random.default_rng(0)
    s = (rng.random((24, 24, 12)) * sigma).astype(np.float32)
    m = np.diag([400.0, 400.0, 200.0, 1.0])
    m[:3, 3] = (-4800.0, -4800.0, 800.0)
    return V.CloudVolume.from_dense(s, rng.random(s.shape).astype(np.float32), m, "random")


@pytest.mark.parametrize("case", ["sun_below_horizon", "grazing", "camera_at_0m", "camera_at_50km",
                                  "ray_500km", "sigma_1e-9", "sigma_10", "empty"])
def test_stress_gives_finite_radiance_and_bounded_transmittance(case):
    sun = R.Sun(-10.0 if case == "sun_below_horizon" else 25.0, 100.0)
    position, target = (0.0, -9000.0, 300.0), (0.0, 0.0, 1500.0)
    if case == "grazing":
        target = (0.0, 10000.0, 300.0)
    elif case == "camera_at_0m":
        position = (0.0, -9000.0, 0.0)
    elif case == "camera_at_50km":
        position, target = (0.0, -9000.0, 50000.0), (0.0, 0.0, 0.0)
    elif case == "ray_500km":
        position, target = (0.0, -9000.0, 50000.0), (0.0, 100000.0, 50000.0)
    sigma = {"sigma_1e-9": 1e-9, "sigma_10": 10.0}.get(case, 0.08)
    volumes = [] if case == "empty" else [_random_clouds(sigma)]
    scene = R.RenderScene(R.Camera.look_at(position, target, focal_mm=18.0), sun, volumes)
    for mode in ("full", "simplified"):         # one scene: the second render reuses the light solve
        out = R.render(scene, R.RenderSettings(mode=mode, quality="draft"), 24, 16)
        assert np.isfinite(out.rgb).all() and out.rgb.min() >= 0.0
        assert out.transmittance.min() >= 0.0 and out.transmittance.max() <= 1.0
        assert not np.isnan(out.depth).any()


def test_switches_turn_media_off():
    scene = R.RenderScene(R.Camera.look_at((0, -9000, 300), (0, 0, 1500)), R.Sun(30, 120), [_random_clouds(0.05)])
    full = R.render(scene, R.RenderSettings(quality="draft"), 16, 12)
    no_air = R.render(scene, R.RenderSettings(quality="draft", atmosphere=False, ground=False, sun_disk=False),
                      16, 12)
    nothing = R.render(scene, R.RenderSettings(quality="draft", atmosphere=False, ground=False, sun_disk=False,
                                               clouds=False), 16, 12)
    assert full.rgb.mean() > no_air.rgb.mean() > 0.0
    assert nothing.rgb.max() == 0.0 and nothing.transmittance.min() == 1.0


def test_a_second_render_reuses_the_packing_until_the_volumes_change():
    """The viewport renders one scene again and again: its volumes are packed once, and packed anew (with the
    image of a fresh scene) once the scene holds other volume objects."""
    camera, sun, settings = R.Camera.look_at((0, -9000, 300), (0, 0, 1500)), R.Sun(30, 120), R.RenderSettings(
        quality="draft")
    scene = R.RenderScene(camera, sun, [_random_clouds(0.05)])
    first = R.render(scene, settings, 16, 12)
    packed = scene.pack_cache["packed"]
    again = R.render(scene, settings, 16, 12)
    assert scene.pack_cache["packed"] is packed and np.array_equal(first.rgb, again.rgb)
    scene.volumes = [_random_clouds(0.01)]
    thinner = R.render(scene, settings, 16, 12)
    assert scene.pack_cache["packed"] is not packed
    np.testing.assert_array_equal(thinner.rgb, R.render(R.RenderScene(camera, sun, scene.volumes), settings, 16,
                                                        12).rgb)
    assert thinner.transmittance.mean() > first.transmittance.mean()


def test_simplified_mode_drops_cloud_shadows_on_the_air():
    # Camera under a thick deck looking at the horizon: in full mode the air under the deck is in shadow.
    s = np.full((16, 16, 8), 0.05, np.float32)
    m = np.diag([40000.0, 40000.0, 100.0, 1.0])
    m[:3, 3] = (-300000.0, -300000.0, 2000.0)
    scene = R.RenderScene(R.Camera.look_at((0, 0, 100), (0, 1000, 100)), R.Sun(60, 0),
                          [V.CloudVolume.from_dense(s, np.ones_like(s), m)])
    paper = {"quality": "draft", "ground": False, "scattering": "paper"}
    full = R.render(scene, R.RenderSettings(mode="full", **paper), 8, 8)
    simple = R.render(scene, R.RenderSettings(mode="simplified", **paper), 8, 8)
    assert simple.rgb.mean() > 1.5 * full.rgb.mean()


def test_bad_settings_are_rejected():
    scene = R.RenderScene(R.Camera(), R.Sun(), [])
    with pytest.raises(ValueError, match="mode"):
        R.render(scene, R.RenderSettings(mode="fast"), 4, 4)
    with pytest.raises(ValueError, match="quality"):
        R.render(scene, R.RenderSettings(quality="ultra"), 4, 4)
    with pytest.raises(ValueError, match="scattering"):
        R.render(scene, R.RenderSettings(scattering="double"), 4, 4)
    with pytest.raises(ValueError, match="image size"):
        R.render(scene, R.RenderSettings(), 0, 4)
    with pytest.raises(ValueError, match="unknown quality settings"):
        R.render(scene, R.RenderSettings(preset_overrides={"steps": 3}), 4, 4)


def test_height_field_terrain_is_hit_and_lit_by_its_slope():
    from addon.core.render import integrator as it
    # A ridge along x: heights rise towards +y.
    yy = np.linspace(1.0, 0.0, 65)[:, None] * np.ones((65, 65))      # row 0 is the map's top (+y)
    terrain = R.Terrain(source="array", array=1000.0 * yy, extent_x=(-5000.0, 5000.0), extent_y=(-5000.0, 5000.0))
    ground = R.ground_record(terrain, np.zeros(3), np.zeros(3))
    # Straight down at the middle: hits at the interpolated height, 500 m.
    flat = R.settings_record(R.RenderSettings(), R.RenderSettings().preset(), R.vol.pack([]))
    t = it.terrain_hit(flat, ground, (0.0, 0.0, 3000.0), (0.0, 0.0, -1.0), 1e6)
    assert t == pytest.approx(2500.0, abs=0.01)
    nx, ny, nz = it.terrain_normal(ground, 0.0, 0.0)
    assert ny < 0 and nz > 0 and abs(nx) < 1e-9                      # the slope faces -y
    # A sun in the -y half of the sky lights the slope more than one in the +y half.
    camera = R.Camera.look_at((0.0, -6000.0, 2500.0), (0.0, 0.0, 500.0))
    settings = R.RenderSettings(quality="draft", atmosphere=False, ambient=False, sun_disk=False,
                                ground_albedo=(0.5, 0.5, 0.5))
    facing = R.render(R.RenderScene(camera, R.Sun(30.0, 180.0), [], terrain), settings, 9, 9)
    away = R.render(R.RenderScene(camera, R.Sun(30.0, 0.0), [], terrain), settings, 9, 9)
    slope = math.atan(1000.0 / 10000.0)
    for out, angle in ((facing, math.radians(30.0) + slope), (away, math.radians(30.0) - slope)):
        # Lambertian: albedo / pi * irradiance * cos(incidence), no air, no ambient.
        assert out.rgb[4, 4, 0] == pytest.approx(0.5 / math.pi * math.sin(angle), rel=1e-3)
    assert facing.depth[4, 4] < 10000.0


def test_pixel_step_resamples_a_smooth_image():
    scene = R.RenderScene(R.Camera.look_at((0, 0, 100), (0, 1000, 300), focal_mm=20.0), R.Sun(30, 90), [])
    every = R.render(scene, R.RenderSettings(quality="draft", preset_overrides={"pixel_step": 1}), 64, 48)
    coarse = R.render(scene, R.RenderSettings(quality="draft", preset_overrides={"pixel_step": 4}), 64, 48)
    assert coarse.rgb.shape == every.rgb.shape and coarse.depth.shape == every.depth.shape
    assert coarse.stats["pixel_step"] == 4
    sky = every.rgb[30:]                                   # above the horizon: a smooth gradient
    assert np.abs(coarse.rgb[30:] - sky).max() < 0.05 * sky.max()


@pytest.mark.parametrize("n", [1, 4, 64])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_homogeneous_box_has_its_exact_optical_depth_along_each_axis(n, axis):
    # Trilinear sigma reaches one voxel beyond the outer voxel centres: through the middle of n voxels of
    # sigma, tau = n sigma h exactly, including the outer half voxels (which the march once left out).
    h = 50.0
    sigma = 2.0 / (n * h)
    s = np.full((n, n, n), sigma, np.float32)
    m = np.diag([h, h, h, 1.0])
    m[:3, 3] = 1000.0 + 0.5 * h                       # voxel centres at 1000 + (i + 0.5) h
    centre = np.full(3, 1000.0 + 0.5 * n * h)
    eye = centre.copy()
    eye[axis] -= 5000.0
    camera = R.Camera.look_at(tuple(eye), tuple(centre), focal_mm=5000.0)
    settings = clouds_only(quality="reference")
    volume = V.CloudVolume.from_dense(s, np.ones_like(s), m)
    out = R.render(R.RenderScene(camera, R.Sun(45.0, 30.0), [volume]), settings, 1, 1)
    assert -math.log(out.transmittance[0, 0]) == pytest.approx(2.0, abs=1e-3)


def test_the_shadow_volume_lights_a_dense_face_as_exact_sun_rays_do():
    # sigma 0.1 /m (mean free path 10 m) in 50 m voxels: the transmittance towards the sun falls from 1 to
    # exp(-5) within one node of the lit face, and the camera sees the face's first metres.  Interpolating the
    # transmittance between nodes made a side-lit cumulus congestus 4 times too bright in single scattering; the
    # volume interpolates the optical depth.  Measured on this box: -22 % against exact sun rays (+79 % when the
    # volume held the transmittance).
    h, n = 50.0, 24
    s = np.full((n, n, n), 0.1, np.float32)
    m = np.diag([h, h, h, 1.0])
    m[:3, 3] = 0.5 * h
    volume = V.CloudVolume.from_dense(s, np.ones_like(s), m)
    centre = np.full(3, 0.5 * n * h)
    camera = R.Camera.look_at(tuple(centre + (8000.0, -6000.0, 0.0)), tuple(centre), focal_mm=200.0)
    means = {}
    for shadows in ("exact", "volume"):
        settings = clouds_only(quality="default", preset_overrides={"cloud_shadows": shadows})
        out = R.render(R.RenderScene(camera, R.Sun(30.0, 90.0), [volume]), settings, 24, 24)     # sun from +x
        means[shadows] = out.rgb[out.transmittance < 0.5].mean()
    assert means["volume"] == pytest.approx(means["exact"], rel=0.3), means


def test_the_per_sample_kernels_count_no_references():
    """records.py: numba's reference counting around functions that take records made a step through the air 5
    times slower; the kernels that run per sample or per photon are compiled without it (a test cannot time them,
    so this keeps the option from being lost in an edit)."""
    from addon.core import levels
    from addon.core.render import integrator as it
    from addon.core.render import light_solve
    per_sample = [it.trace, it._march_air, it._march_clouds, it.cloud_optical_depth, it.shadow_lookup,
                  it.shadow_depth, it.ground_radiance, it.ground_scattered, it.terrain_hit,
                  it.render_pixels, it.build_shadow, V.sample, V.brick_skip, V.occupied, levels.weight,
                  light_solve._trace]
    counting = [k.py_func.__name__ for k in per_sample if k.targetoptions.get("_nrt") is not False]
    assert not counting, f"kernels compiled with reference counting: {counting}"
    assert it.step.targetoptions.get("inline") == "always"


def test_the_shadow_volume_keeps_the_mean_light_of_the_air_at_a_shadows_edge():
    # A dense box's shadow on the air beside and under it: each air sample's transmittance towards the sun from the
    # volume against an exact sun ray.  Across the sun's rays the volume averages transmittance, so over many
    # samples the air is as lit as exact rays make it; averaging optical depth (as for cloud samples) darkens it
    # (measured: mean error +0.008 against -0.049, mean |error| 0.031 against 0.050).
    from addon.core.render import integrator as it
    h, n = 50.0, 16
    s = np.full((n, n, n), 0.1, np.float32)
    m = np.diag([h, h, h, 1.0])
    m[:3, 3] = (0.5 * h, 0.5 * h, 2000.0 + 0.5 * h)
    packed = V.pack([V.CloudVolume.from_dense(s, np.ones_like(s), m)])
    sun = R.Sun(40.0, 30.0).direction()
    shadow = R.shadow_volume(packed, None, sun, R.RenderSettings().preset())
    rng = np.random.default_rng(5)
    errors = {True: [], False: []}
    while len(errors[False]) < 2000:
        p = rng.uniform((-1000.0, -1000.0, 1000.0), (1800.0, 1800.0, 2000.0))     # under and beside the box
        exact = math.exp(-it.cloud_optical_depth(tuple(p), tuple(sun), packed.clouds, None, 0.25, 8 * h))
        if 0.02 < exact < 0.98 or rng.uniform() < 0.1:          # mostly where the shadow's edge is near
            for in_cloud in errors:
                errors[in_cloud].append(it.shadow_lookup(shadow, *p, in_cloud) - exact)
    air_bias, depth_bias = np.mean(errors[False]), np.mean(errors[True])
    assert abs(air_bias) < 0.02 and depth_bias < -0.02, (air_bias, depth_bias)
