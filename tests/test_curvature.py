"""The clouds follow the planet's curvature: the clouds' frame, rays through a layer towards the horizon, the
terrain on the curved ground, and when the renderer turns the curvature on."""
import math

import numpy as np
import pytest
from conftest import REPO

from addon.core import sky as sky_mod
from addon.core.render import atmosphere as atm
from addon.core.render import from_sky
from addon.core.render import integrator as it
from addon.core.render import renderer as R
from addon.core.render import volumes as V

RADIUS = atm.R_GROUND
PRESET = R.RenderSettings().preset()


def _settings(curvature: str):
    return R.settings_record(R.RenderSettings(curvature=curvature), PRESET, V.pack([]), curvature == "on")


def _layer(bottom: float, top: float, half_width: float, cell: float, vertical: float, sigma: float) -> V.CloudVolume:
    """A uniform layer of sigma between two heights (trilinear sigma ramps over one voxel around each face, so
    its optical depth is that of a sharp layer between them)."""
    nx, nz = int(round(2 * half_width / cell)), int(round((top - bottom) / vertical))
    values = np.full((nx, nx, nz), sigma, np.float32)
    index_to_world = np.diag([cell, cell, vertical, 1.0])
    index_to_world[:3, 3] = (-half_width + cell / 2, -half_width + cell / 2, bottom + vertical / 2)
    return V.CloudVolume.from_dense(values, np.ones_like(values), index_to_world)


def _shell_length(origin: np.ndarray, direction: np.ndarray, bottom: float, top: float) -> float:
    """Length of a ray inside a spherical shell of the planet (altitudes bottom..top) until it first leaves it,
    from an origin below or above it (the clouds' box ends at the far side's crossing)."""
    t0_top, t1_top = atm.ray_sphere(*origin, *direction, RADIUS + top)
    t0_bottom, t1_bottom = atm.ray_sphere(*origin, *direction, RADIUS + bottom)
    if t0_bottom == math.inf:                               # passes above the bottom
        return t1_top - max(t0_top, 0.0)
    if t0_bottom > 0.0:                                     # from above, down into the bottom
        return t0_bottom - max(t0_top, 0.0)
    return t1_top - max(t1_bottom, 0.0)                     # from below


def test_the_clouds_frame_is_the_altitude_over_the_curved_ground_along_the_radius():
    on, off = _settings("on"), _settings("off")
    assert on.curvature and not off.curvature
    for angle_deg, azimuth_deg, altitude in ((0.0, 0.0, 1500.0), (1.0, 30.0, 1500.0), (2.0, 200.0, 9000.0)):
        a, b = math.radians(angle_deg), math.radians(azimuth_deg)
        radial = np.array([math.sin(a) * math.cos(b), math.sin(a) * math.sin(b), math.cos(a)])
        p = (RADIUS + altitude) * radial - [0.0, 0.0, RADIUS]
        x, y, z = it.cloud_frame(on, *p)
        assert z == pytest.approx(altitude, abs=1e-6)
        # the point's radius meets the tangent plane at (x, y): one tan(angle) from the origin
        assert math.hypot(x, y) == pytest.approx(RADIUS * math.tan(a), rel=1e-9, abs=1e-6)
        if angle_deg:
            assert (x, y) == pytest.approx((RADIUS * math.tan(a) * math.cos(b), RADIUS * math.tan(a) * math.sin(b)))
        assert it.cloud_frame(off, *p) == pytest.approx(tuple(p))
    # the direction is the frame's derivative along the ray
    p, d = np.array([150e3, -80e3, 2000.0]), np.array([0.6, 0.3, 0.2])
    d /= np.linalg.norm(d)
    h = 1.0
    ahead, behind = np.array(it.cloud_frame(on, *(p + h * d))), np.array(it.cloud_frame(on, *(p - h * d)))
    direction = it.cloud_frame_direction(on, *p, it.cloud_frame(on, *p)[2], *d)
    np.testing.assert_allclose(direction, (ahead - behind) / (2 * h), rtol=1e-6)
    # the world box holds every corner of the curved box
    lo, hi = np.array([-200e3, -150e3, 1000.0]), np.array([180e3, 200e3, 12000.0])
    wlo, whi = it.world_box(on, lo, hi)
    for corner in [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]:
        radial = np.array([corner[0], corner[1], RADIUS])
        world = (RADIUS + corner[2]) * radial / np.linalg.norm(radial) - [0.0, 0.0, RADIUS]
        assert (world >= np.array(wlo) - 1e-6).all() and (world <= np.array(whi) + 1e-6).all()
        np.testing.assert_allclose(it.cloud_frame(on, *world), corner, atol=1e-5)


def _altitude(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points + [0.0, 0.0, RADIUS], axis=-1) - RADIUS


@pytest.mark.parametrize("height", [2.0, 1200.0, 5000.0, 15000.0])
def test_a_rays_span_in_the_clouds_heights_holds_every_point_between_them_and_starts_and_ends_on_them(height):
    # The clouds of a wide curved sky lie 1-12 km up; their world box reaches 3 km below the ground near its
    # middle, so rays there are clipped to the shell of those altitudes as well.
    on, bottom, top = _settings("on"), 1000.0, 12000.0
    assert it.shell_span(_settings("off"), (0.0, 0.0, height), (0.0, 0.6, -0.8), bottom, top) == (-math.inf,
                                                                                                 math.inf)
    t = np.linspace(0.0, 2.5e6, 2_500_001)
    origin = np.array([30e3, -40e3, height])
    checked = 0
    for elevation in (-90.0, -10.0, -1.0, -0.1, 0.0, 0.3, 2.0, 30.0, 90.0):
        e = math.radians(elevation)
        d = np.array([0.6 * math.cos(e), 0.8 * math.cos(e), math.sin(e)])
        s0, s1 = it.shell_span(on, tuple(origin), tuple(d), bottom, top)
        ground = atm.ray_sphere(*origin, *d, RADIUS)[0]
        ground = ground if ground >= 0.0 else math.inf          # the render ends the ray there
        altitude = _altitude(origin + t[:, None] * d)
        within = t[(altitude >= bottom) & (altitude <= top) & (t <= ground)]
        if within.size == 0:
            assert s0 > min(s1, ground), elevation
            continue
        assert s0 <= within.min() + 1.0 and s1 >= within.max() - 1.0, elevation
        for end in (s0, s1):
            a = _altitude(origin + end * d)
            assert (end == 0.0 and bottom <= height <= top) or min(abs(a - bottom), abs(a - top)) < 0.01, end
        checked += 1
    assert checked >= 2


@pytest.mark.parametrize("height, look_deg, elevations", [(2.0, 8.0, (0.4, 20.0)), (3000.0, -6.0, (-16.0, -2.0))],
                         ids=["from_below", "from_above"])
def test_a_layer_seen_towards_the_horizon_follows_the_curved_ground(height, look_deg, elevations):
    # A uniform layer at 1.0-1.5 km over 400 km x 400 km, seen in a column of rays from below (the ground) and from
    # above: with the curvature its optical depth is that of the spherical shell along the ray (low rays rise
    # through it faster than over a flat ground, so they cross far less cloud); flat it is the plane-parallel one,
    # thickness / |sin(elevation)|.
    sigma, bottom, top = 2e-5, 1000.0, 1500.0
    volume = _layer(bottom, top, 200e3, 4000.0, 100.0, sigma)
    camera = R.Camera.look_at((0.0, 0.0, height), (0.0, 1000.0, height + 1000.0 * math.tan(math.radians(look_deg))),
                              focal_mm=50.0, sensor_mm=36.0, sensor_fit="VERTICAL")
    scene = R.RenderScene(camera, R.Sun(90.0, 0.0), [volume])
    width, rows = 1, 96
    record = R.camera_record(camera, width, rows)
    # Every ray traced (no refinement): each row's optical depth is checked against its own ray's.
    overrides = {"cloud_shadows": "exact", "air_shadows": "exact", "ground_shadows": "exact", "refine_tolerance": 0.0}
    depths = {}
    for curvature in ("on", "off"):
        settings = R.RenderSettings(scattering="paper", atmosphere=False, ambient=False, ground=False,
                                    sun_disk=False, curvature=curvature, preset_overrides=overrides)
        out = R.render(scene, settings, width, rows)
        assert out.stats["curvature"] == (curvature == "on")
        depths[curvature] = -np.log(out.transmittance[:, 0])
    origin = camera.world_position()
    checked = 0
    for j in range(rows):
        d = np.array(it.camera_ray(record, width, rows, 0, j))
        elevation = math.degrees(math.asin(d[2]))
        if not elevations[0] <= elevation <= elevations[1]:
            continue
        checked += 1
        flat = sigma * (top - bottom) / abs(d[2])
        assert depths["on"][j] == pytest.approx(sigma * _shell_length(origin, d, bottom, top), rel=0.003), elevation
        if abs(elevation) >= 1.5:               # flat, the layer's 200 km half-width holds the ray
            assert depths["off"][j] == pytest.approx(flat, rel=0.003), elevation
        if abs(elevation) <= 1.0:
            assert depths["on"][j] < 0.7 * flat
    assert checked > 30


def test_a_wall_far_out_is_entered_by_its_side_where_the_curved_frame_puts_it():
    # A uniform block at x = 150-160 km, 2-12 km up, seen from (101.5 km, 0, 11 km) looking along +x, rays from
    # 2 deg to 10.5 deg down: in the clouds' frame its side x = 150 km is the plane through the planet's centre and
    # that line of the tangent plane (columns there lean 1.4 deg out: 120 m at 5 km up), so a ray enters it there
    # and leaves through the sphere 2 km up or the far side.  The march skips 25 km and then 24 km to the side.
    # Measured within 0.18 %.
    sigma, x0, x1, bottom, top = 1e-5, 150e3, 160e3, 2000.0, 12000.0
    nx, ny, nz = 20, 40, 50
    index_to_world = np.diag([(x1 - x0) / nx, 100e3 / ny, (top - bottom) / nz, 1.0])
    index_to_world[:3, 3] = (x0 + 0.5 * (x1 - x0) / nx, -50e3 + 0.5 * 100e3 / ny, bottom + 0.5 * (top - bottom) / nz)
    values = np.full((nx, ny, nz), sigma, np.float32)
    volume = V.CloudVolume.from_dense(values, np.ones_like(values), index_to_world)
    # and a small block behind the camera, so the rays start inside the clouds' box and skip their way to the side
    behind = np.diag([500.0, 500.0, 500.0, 1.0])
    behind[:3, 3] = (94e3, -1000.0, 10500.0)
    small = np.full((4, 4, 2), sigma, np.float32)
    volumes = [volume, V.CloudVolume.from_dense(small, np.ones_like(small), behind)]
    camera = R.Camera.look_at((101.5e3, 0.0, 11000.0), (102.5e3, 0.0, 11000.0 - 1000.0 * math.tan(math.radians(7.0))),
                              focal_mm=50.0, sensor_mm=36.0, sensor_fit="VERTICAL")
    width, rows = 1, 64
    settings = R.RenderSettings(scattering="paper", atmosphere=False, ambient=False, ground=False, sun_disk=False,
                                curvature="on", preset_overrides={"cloud_shadows": "exact", "air_shadows": "exact",
                                                                  "ground_shadows": "exact"})
    depth = -np.log(R.render(R.RenderScene(camera, R.Sun(90.0, 0.0), volumes), settings, width, rows)
                    .transmittance[:, 0])
    record = R.camera_record(camera, width, rows)
    origin = camera.world_position()
    zc = origin[2] + RADIUS
    checked = 0
    for j in range(rows):
        d = np.array(it.camera_ray(record, width, rows, 0, j))
        if not -10.5 <= math.degrees(math.asin(d[2])) <= -2.0:
            continue
        enter = (x0 * zc - RADIUS * origin[0]) / (RADIUS * d[0] - x0 * d[2])     # R (x + t dx) = x0 (zc + t dz)
        leave = (x1 * zc - RADIUS * origin[0]) / (RADIUS * d[0] - x1 * d[2])
        ground, _ = atm.ray_sphere(*origin, *d, RADIUS + bottom)
        if ground < enter:
            continue                                # below the block before it reaches it
        assert depth[j] == pytest.approx(sigma * (min(leave, ground) - enter), rel=0.005), math.degrees(d[2])
        checked += 1
    assert checked > 10


def test_a_curved_ray_skips_empty_bricks_without_missing_one_or_stopping_short_of_a_boundary():
    # Scattered single voxels (250 m) in a 100 km x 100 km layer 1-7 km up, crossed by rays from the ground at
    # 1-12 deg.  Every point of a skip's path but its last metre (the skip ends just past the boundary) lies in empty
    # bricks; and a skip after a skip is not a few centimetres long, as when the path (bending from the tangent
    # that met a brick's side) fell short of the side and needed another step to cross it: twice the empty steps.
    rng = np.random.default_rng(4)
    nx, nz, cell = 400, 24, 250.0
    values = np.zeros((nx, nx, nz), np.float32)
    for i, j, k in zip(rng.integers(0, nx, 400), rng.integers(0, nx, 400), rng.integers(0, nz, 400)):
        values[i, j, k] = 1e-4
    index_to_world = np.diag([cell, cell, cell, 1.0])
    index_to_world[:3, 3] = (-50e3 + cell / 2, -50e3 + cell / 2, 1000.0 + cell / 2)
    packed = V.pack([V.CloudVolume.from_dense(values, np.ones_like(values), index_to_world)])
    clouds = packed.clouds
    st = R.settings_record(R.RenderSettings(curvature="on"), PRESET, packed, True)
    origin = (0.0, -49e3, 2.0)
    skips = short = 0
    for elevation in (1.0, 2.0, 4.0, 8.0, 12.0):
        for azimuth in (-20.0, 0.0, 25.0):
            e, a = math.radians(elevation), math.radians(azimuth)
            d = (math.cos(e) * math.sin(a), math.cos(e) * math.cos(a), math.sin(e))
            lo, hi = it.world_box(st, clouds.box_min, clouds.box_max)
            t, t1 = it.ray_box(origin, d, lo, hi)
            s0, s1 = it.shell_span(st, origin, d, clouds.box_min[2], clouds.box_max[2])
            t, t1 = max(t, s0, 0.0), min(t1, s1)
            skipped = False
            while t < t1:
                point = tuple(origin[c] + t * d[c] for c in range(3))
                inside, length = it.brick_step(st, clouds, *point, d)
                if inside:
                    t, skipped = t + length, False
                    continue
                if skipped and length < 1.0 and t + length < t1:
                    short += 1
                for u in np.arange(t, t + length - 1.0, 10.0):
                    p = it.cloud_frame(st, *(origin[c] + u * d[c] for c in range(3)))
                    assert not V.occupied(clouds, *p), (elevation, azimuth, t, u)
                skips += 1
                t, skipped = t + length, length < it.CURVED_SKIP_M
    assert skips > 200
    assert short == 0


def test_the_terrain_lies_on_the_curved_ground():
    # A plateau at 500 m over 300 km x 300 km, seen from 1 km up at 1 deg below the horizontal: the ray meets it
    # where it meets the sphere of the planet's radius + 500 m (33.8 km away), beyond the flat plane (28.6 km).
    terrain = R.Terrain(source="array", array=np.full((33, 33), 500.0), extent_x=(-150e3, 150e3),
                        extent_y=(-150e3, 150e3))
    ground = R.ground_record(terrain, np.zeros(3), np.zeros(3))
    o = (0.0, 0.0, 1000.0)
    d = (0.0, math.cos(math.radians(1.0)), -math.sin(math.radians(1.0)))
    t = it.terrain_hit(_settings("on"), ground, o, d, 1e7)
    t_sphere, _ = atm.ray_sphere(*o, *d, RADIUS + 500.0)
    assert t == pytest.approx(t_sphere, rel=1e-4)
    assert 33e3 < t < 35e3
    flat = it.terrain_hit(_settings("off"), ground, o, d, 1e7)
    assert flat == pytest.approx(500.0 / math.sin(math.radians(1.0)), rel=1e-4)
    # straight down they agree
    assert it.terrain_hit(_settings("on"), ground, o, (0.0, 0.0, -1.0), 1e7) == pytest.approx(500.0, abs=0.01)


def test_the_curvature_is_on_for_wide_skies_and_skies_with_levels():
    def volume(half_width: float, voxel: float, height: float = 1000.0) -> V.CloudVolume:
        index_to_world = np.diag([2 * half_width / 8, 2 * half_width / 8, voxel, 1.0])
        index_to_world[:3, 3] = (-half_width, -half_width, height)
        return V.CloudVolume.from_dense(np.ones((9, 9, 4), np.float32), np.ones((9, 9, 4), np.float32),
                                        index_to_world)
    auto = R.RenderSettings()
    # the mixed sky: 40 km at 100 m voxels, its corner 63 m below the tangent plane
    assert not R.curvature_on(auto, [volume(20e3, 100.0)], False)
    assert R.curvature_on(auto, [volume(20e3, 100.0)], True)            # levels of detail: a horizon
    assert R.curvature_on(auto, [volume(50e3, 100.0)], False)            # 100 km: 393 m
    assert not R.curvature_on(auto, [], False)
    # a small volume of fine voxels near the middle does not turn it on for a sky of coarse ones
    assert not R.curvature_on(auto, [volume(20e3, 100.0), volume(10.0, 0.05)], False)
    assert R.curvature_on(R.RenderSettings(curvature="on"), [volume(2e3, 100.0)], False)
    assert not R.curvature_on(R.RenderSettings(curvature="off"), [volume(200e3, 100.0)], True)
    with pytest.raises(ValueError, match="curvature"):
        R.RenderSettings(curvature="round").check()


def test_a_sky_files_render_table_sets_the_curvature():
    assert from_sky.settings(sky_mod.from_dict({})).curvature == "auto"
    assert from_sky.settings(sky_mod.from_dict({"render": {"curvature": "off"}})).curvature == "off"
    with pytest.raises(sky_mod.SkyFileError, match="curvature"):
        sky_mod.from_dict({"render": {"curvature": "round"}})


def test_a_sheet_preset_reaches_down_to_the_horizon_on_the_curved_ground():
    # The cirrostratus preset (at 10 km, levels to 320 km) from the ground, rows 0.43 deg apart around the horizon:
    # flat, its sheet stops about a degree up (the rays below pass under its last level; measured opacity 0 at 0.07
    # and 0.5 deg, 0.09 at 0.9 deg); on the curved ground it goes on down to the horizon (0.22, 0.53, 0.76).
    sky = sky_mod.load(REPO / "examples" / "genres" / "cirrostratus.toml")
    sky.domain.voxel_size *= 2.0
    scene = from_sky.scene(sky)
    scene.camera = R.Camera.look_at((0.0, 0.0, 2.0), (0.0, 10000.0, 2.0 + 10000.0 * math.tan(math.radians(2.0))),
                                    focal_mm=100.0, sensor_mm=36.0)
    width, rows = 48, 48
    record = R.camera_record(scene.camera, width, rows)
    elevation = np.degrees(np.arcsin([it.camera_ray(record, width, rows, width // 2, j)[2] for j in range(rows)]))
    low = (elevation > 0.0) & (elevation < 0.6)
    assert low.sum() == 2
    opacity = {}
    for curvature in ("off", "on"):
        out = R.render(scene, R.RenderSettings(scattering="paper", curvature=curvature), width, rows)
        opacity[curvature] = 1.0 - out.transmittance.mean(axis=1)
    assert opacity["off"][low].max() < 0.05
    assert opacity["on"][low].min() > 0.15
    assert (opacity["on"][elevation < -0.1] == 0.0).all()           # the ground hides what is below
