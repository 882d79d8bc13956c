"""Every genre: altitude band, coverage, bounds under fuzzed parameters, terrain following, the cumulonimbus."""
import copy
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from addon.core import bake, cumulonimbus, genres, sky

PRESETS = sorted((Path(__file__).resolve().parent.parent / "examples" / "genres").glob("*.toml"))
LAYER_KEYS = [f"{g}_{s}" if s else g for g, d in genres.modelled_genres().items() if g != "cumulonimbus"
              for s in d.species]


def small(key, coverage=1.0, voxel=None, extent=None, **overrides):
    """A small sky holding one genre, its domain fitted to the genre's altitude band."""
    genre = key.split("_")[0]
    params = genres.defaults(genre, key.split("_")[1] if "_" in key else None)
    if genre == "cumulonimbus":
        low, high = params["base_m"], params["top_m"]
        extent = extent or 2.6 * params["anvil_radius_m"]
        voxel = voxel or extent / 48.0
    else:
        low, high = genres.band(params)
        voxel = voxel or max(20.0, (high - low) / 24.0)
        extent = extent or min(6.0 * params["shape_scale_xy_m"], 64.0 * voxel)
    entry = dict(coverage=coverage, **overrides)
    return sky.from_dict({"seed": 4, "domain": {"x": [-extent / 2, extent / 2], "y": [-extent / 2, extent / 2],
                                                "z": [max(0.0, low - 600.0), high + 600.0], "voxel_size": voxel},
                          "wind": {"upper_velocity": [20.0, 0.0]}, "genres": {key: entry}})


def altitudes(s, sigma):
    return s.domain.z[0] + (np.arange(sigma.shape[2]) + 0.5) * s.domain.voxel_size


def test_there_is_a_preset_for_every_genre_and_species():
    names = {p.stem for p in PRESETS}
    assert set(LAYER_KEYS) - {"cumulus"} <= names | {"cumulus"}
    assert {"cumulus_humilis", "cumulus_mediocris", "cumulus_congestus", "cumulonimbus"} <= names
    for p in PRESETS:
        s = sky.load(p)
        assert len(s.genres) == 1 and s.genres[0].key == p.stem


@pytest.mark.parametrize("preset", PRESETS, ids=lambda p: p.stem)
def test_every_preset_bakes_clouds_in_its_band(preset):
    s = sky.load(preset)
    s.domain.horizon_km = 0.0           # level 0 (test_levels renders every preset with its levels)
    sigma, mu = bake.bake(s).dense()
    assert (sigma > 0).sum() > 50
    g = s.genres[0]
    low, high = (g.params["base_m"], g.params["top_m"]) if g.kind == "cumulonimbus" else genres.band(g.params)
    z = altitudes(s, sigma)[sigma.max(axis=(0, 1)) > 0]
    assert z.min() >= low - s.domain.voxel_size and z.max() <= high + s.domain.voxel_size
    assert mu[sigma > 0].min() >= 0 and mu.max() <= 1


@pytest.mark.parametrize("key", LAYER_KEYS + ["cumulonimbus"])
def test_zero_density_outside_the_band_and_where_coverage_is_zero(key):
    s = small(key)
    half = np.zeros((16, 16))
    half[:, :8] = 1.0                                    # west half covered
    s.genres[0].coverage.source, s.genres[0].coverage.array = "array", half
    if key == "cumulonimbus":
        s.genres[0].cells = [(-0.25 * (s.domain.x[1] - s.domain.x[0]), 0.0)]
    sigma, _ = bake.bake(s).dense()
    u = (np.arange(sigma.shape[0]) + 0.5) / sigma.shape[0]
    assert sigma[u < 7.5 / 16].max() > 0                 # positive where covered ...
    assert sigma[u >= 8.5 / 16].max() == 0               # ... zero past the last covered pixel's bilinear reach
    g = s.genres[0]
    low, high = (g.params["base_m"], g.params["top_m"]) if g.kind == "cumulonimbus" else genres.band(g.params)
    z = altitudes(s, sigma)
    outside = (z < low) | (z > high)
    assert outside.any() and sigma[:, :, outside].max() == 0
    assert sigma[:, :, ~outside].max() > 0


def _layer_params_strategy(key):
    genre, _, species = key.partition("_")
    base = genres.defaults(genre, species or None)
    fields = {}
    for spec in genres.parameter_specs("layer"):
        if spec.name in ("base_m", "thickness_m", "jitter_scale_m", "shape_scale_xy_m", "shape_scale_z_m",
                         "erosion_scale_m", "base_jitter_m"):
            continue                                     # keep the layer inside the small test domain
        fields[spec.name] = (st.integers(int(spec.min), int(spec.max)) if spec.integer
                             else st.floats(spec.min, spec.max, allow_nan=False))
    return base, st.fixed_dictionaries(fields)


@pytest.mark.parametrize("key", ["stratus", "cumulus_mediocris", "cirrus", "altocumulus"])
def test_fuzzed_layer_parameters_stay_bounded(key):
    base, strategy = _layer_params_strategy(key)

    @settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(strategy, st.floats(0.0, 1.0))
    def check(params, cov):
        s = small(key, coverage=cov, voxel=max(40.0, base["thickness_m"] / 6), extent=3000.0, **params)
        sigma, mu = bake.bake(s).dense()
        assert np.isfinite(sigma).all() and np.isfinite(mu).all()
        assert sigma.min() >= 0 and sigma.max() <= params["sigma"] * cov * (1 + 1e-6) + 1e-9   # float32 grid
        assert mu.min() >= 0 and mu.max() <= 1

    check()


def _cb_strategy():
    fields = {}
    for spec in genres.parameter_specs("cumulonimbus"):
        fields[spec.name] = (st.integers(int(spec.min), int(spec.max)) if spec.integer
                             else st.floats(spec.min, min(spec.max, 30000.0), allow_nan=False))
    return st.fixed_dictionaries(fields)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_cb_strategy())
def test_fuzzed_cumulonimbus_kernel_is_finite_even_when_degenerate(params):
    # Straight into the kernel, degenerate hyperboloids included (zero height, waist outside, tiny radii).
    vec = genres.pack(params, "cumulonimbus")
    off = cumulonimbus.offsets_for(1, 40, 0)
    rng = np.random.default_rng(0)
    for x, y, z in rng.uniform([-20000, -20000, -500], [20000, 20000, 26000], (60, 3)):
        s, m = cumulonimbus.cell_density(x, y, z, 0.0, 0.0, 20.0, 5.0, vec, off)
        assert np.isfinite(s) and np.isfinite(m)
        assert 0.0 <= s <= max(params["sigma"], params["corolla_sigma"]) + 1e-12
        if s > 0:
            assert 0.0 <= m <= 1.0


@pytest.mark.parametrize("params, hint", [
    (dict(waist_radius_m=4000.0), "larger than waist_radius_m"),       # waist as wide as the base
    (dict(top_m=800.0), "above base_m"),                                # zero height
    (dict(waist_m=11500.0), "strictly between"),                        # waist above the top
    (dict(waist_m=100.0), "strictly between"),                          # waist below the base
])
def test_degenerate_hyperboloids_are_rejected(params, hint):
    p = dict(genres.defaults("cumulonimbus"), **params)
    with pytest.raises(ValueError, match=hint):
        cumulonimbus.check(p)


def test_cumulonimbus_cross_section_follows_the_hyperboloid():
    s = small("cumulonimbus", voxel=100.0, distortion_m=0.0, billow_strength=0.0, anvil_drift_s=0.0,
              corolla_sigma=0.0, edge_m=1.0)
    s.genres[0].cells = [(0.0, 0.0)]
    sigma, _ = bake.bake(s).dense()
    d = s.domain
    xs = d.x[0] + (np.arange(sigma.shape[0]) + 0.5) * d.voxel_size
    ys = d.y[0] + (np.arange(sigma.shape[1]) + 0.5) * d.voxel_size
    rho = np.hypot(*np.meshgrid(xs, ys, indexing="ij"))
    vec = genres.pack(s.genres[0].params, "cumulonimbus")
    z = altitudes(s, sigma)
    checked = 0
    for k, zk in enumerate(z):
        if not s.genres[0].params["base_m"] + 50 < zk < s.genres[0].params["top_m"] - 50:
            continue
        inside = sigma[:, :, k] > 0
        measured = rho[inside].max()
        expected = cumulonimbus.profile_radius(zk, vec)
        # Stated tolerance: one voxel diagonal (the outermost voxel centre lies within it of the surface).
        assert abs(measured - expected) <= d.voxel_size * np.sqrt(2), (zk, measured, expected)
        checked += 1
    assert checked > 50
    waist = np.argmin([rho[sigma[:, :, k] > 0].max() if (sigma[:, :, k] > 0).any() else np.inf
                       for k in range(len(z))])
    assert abs(z[waist] - s.genres[0].params["waist_m"]) < 400.0


def test_anvil_is_displaced_downwind():
    s = small("cumulonimbus", voxel=150.0, distortion_m=0.0, billow_strength=0.0, anvil_drift_s=200.0)
    s.genres[0].cells = [(0.0, 0.0)]
    sigma, _ = bake.bake(s).dense()
    d = s.domain
    xs = d.x[0] + (np.arange(sigma.shape[0]) + 0.5) * d.voxel_size
    z = altitudes(s, sigma)
    top = (z > s.genres[0].params["top_m"] - 1000) & (z < s.genres[0].params["top_m"])
    low = (z > s.genres[0].params["base_m"]) & (z < s.genres[0].params["waist_m"])

    def centroid_x(mask):
        w = sigma[:, :, mask].sum(axis=(1, 2))
        return (w * xs).sum() / w.sum()

    # Upper wind 20 m/s along +x for 200 s: the anvil moves about 4 km east, the base stays.
    assert abs(centroid_x(low)) < 300.0
    assert 2500.0 < centroid_x(top) < 4500.0


def test_cells_come_from_coverage_peaks():
    s = small("cumulonimbus", voxel=200.0)
    cov = np.zeros((40, 40))
    cov[10, 30] = 1.0                                     # one peak, in the north-east quadrant
    s.genres[0].coverage.source, s.genres[0].coverage.array = "array", cov
    from addon.core import maps
    p = bake.plan(s)
    assert p.cells is not None and len(p.cells.centres) == 1
    cx, cy = p.cells.centres[0]
    assert cx > 0 and cy > 0
    assert maps.sample_over_domain(cov, s.domain).max() > 0


def _bump(n=64, height=1.0):
    yy, xx = np.mgrid[-1:1:n * 1j, -1:1:n * 1j]
    return height * np.exp(-(xx ** 2 + yy ** 2) / 0.15)


def test_terrain_raises_a_low_genre_by_its_follow_factor():
    # A bump of 800 m: its filtered 704 m at the centre raise the base by 0.9 of it, 633 m, and a follow factor of
    # 1.0 or 0.8 would miss that by 70 m, more than the two voxels allowed (300 m could not tell 0.9 from 1.0).
    delta = 800.0
    base = small("stratus", coverage=1.0, extent=8000.0, voxel=20.0, base_jitter_m=0.0, top_jitter=0.0,
                 bottom_fade=0.001, fill=1.0, erosion_strength=0.0)
    raised = copy.deepcopy(base)
    raised.terrain.source, raised.terrain.array = "array", _bump(height=delta)
    raised.terrain.filter_radius_m = 400.0
    follow = base.genres[0].params["terrain_follow"]

    def base_at_centre(s):
        sigma, _ = bake.bake(s).dense()
        c = sigma.shape[0] // 2
        column = sigma[c - 1:c + 1, c - 1:c + 1].max(axis=(0, 1))
        return altitudes(s, sigma)[np.nonzero(column > 0)[0][0]]

    from addon.core import terrain
    filtered = terrain.filtered_elevation(raised.terrain, raised.domain)
    c = filtered.shape[0] // 2
    expected = follow * filtered[c, c]
    assert filtered[c, c] > 0.8 * delta                  # the bump is wide compared with the filter
    assert base_at_centre(raised) - base_at_centre(base) == pytest.approx(expected, abs=2 * 20.0)


def test_terrain_filter_removes_detail():
    from addon.core import maps
    rng = np.random.default_rng(1)
    noise = rng.normal(0, 100.0, (128, 128))
    smooth = maps.gaussian_filter(noise, 8.0)
    assert smooth.std() < 0.1 * noise.std()
    np.testing.assert_allclose(maps.gaussian_filter(np.full((20, 20), 7.0), 3.0), 7.0)
