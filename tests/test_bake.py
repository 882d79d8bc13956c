"""The sparse bake: culling equals dense evaluation, determinism, budget, progress and cancellation."""
import numba
import numpy as np
import pytest

from addon.core import bake, layer, sky


def test_culled_bake_equals_dense_evaluation(small_sky):
    culled = bake.bake(small_sky)
    dense = bake.bake(small_sky, dense=True)
    assert culled.stats["bricks_evaluated"] < dense.stats["bricks_evaluated"]
    cs, cm = culled.dense()
    ds, dm = dense.dense()
    assert cs.tobytes() == ds.tobytes() and cm.tobytes() == dm.tobytes()
    assert (cs > 0).sum() > 1000                    # the test sky has clouds of both genres
    for genre in ("cumulus", "stratus"):
        assert genre in culled.genres


def test_only_nonempty_bricks_are_kept(small_sky):
    result = bake.bake(small_sky)
    assert len(result.origins) == result.stats["bricks_nonempty"]
    assert all(brick.max() > 0 for brick in result.sigma)
    assert (result.origins % layer.BRICK == 0).all()


def test_values_are_bounded_and_finite(small_sky):
    result = bake.bake(small_sky)
    sigma, mu = result.dense()
    assert np.isfinite(sigma).all() and np.isfinite(mu).all()
    assert sigma.min() >= 0 and sigma.max() <= max(g.params["sigma"] for g in small_sky.genres)
    assert mu.min() >= 0 and mu.max() <= 1
    assert (mu[sigma > 0] > 0).all()


def test_zero_coverage_and_zero_density_are_skipped(small_sky):
    small_sky.layer("cumulus").coverage.value = 0.0
    small_sky.layer("stratus").density = 0.0
    result = bake.bake(small_sky)
    assert result.stats["bricks_evaluated"] == 0 and len(result.origins) == 0 and result.genres == []


def test_density_stays_inside_the_altitude_band(small_sky):
    small_sky.genres = [small_sky.layer("cumulus")]
    sigma, _ = bake.bake(small_sky).dense()
    low, high = sky.genre_table.band(small_sky.layer("cumulus").params)
    z = small_sky.domain.z[0] + (np.arange(sigma.shape[2]) + 0.5) * small_sky.domain.voxel_size
    occupied = sigma.max(axis=(0, 1)) > 0
    assert occupied.any()
    assert z[occupied].min() >= low and z[occupied].max() <= high


def test_image_coverage_reaches_the_bake(small_sky, tmp_path):
    # Left half of the map covered, right half clear: clouds only over x < 0.
    cov = np.zeros((32, 32))
    cov[:, :16] = 1.0
    np.save(tmp_path / "cov.npy", cov)
    data = {"domain": {"x": [-1200.0, 1200.0], "y": [-1000.0, 1000.0], "z": [0.0, 2600.0], "voxel_size": 40.0},
            "genres": {"cumulus": {"coverage": {"source": "image", "image": "cov.npy"}}}}
    s = sky.from_dict(data, base_dir=tmp_path)
    sigma, _ = bake.bake(s).dense()
    columns = sigma.max(axis=2)
    half = columns.shape[0] // 2
    assert columns[:half - 1].max() > 0
    assert columns[half + 1:].max() == 0


def test_identical_input_gives_identical_bits_whatever_the_threads(small_sky):
    numba.set_num_threads(1)
    one = bake.bake(small_sky)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    many = bake.bake(small_sky)
    assert one.sigma.tobytes() == many.sigma.tobytes() and one.mu.tobytes() == many.mu.tobytes()
    assert one.origins.tobytes() == many.origins.tobytes()
    assert one.params_hash == many.params_hash


def test_seed_changes_the_sky(small_sky):
    a = bake.bake(small_sky).dense()[0]
    small_sky.seed += 1
    b = bake.bake(small_sky).dense()[0]
    assert not np.array_equal(a, b)


def test_progress_is_reported_and_cancel_stops(small_sky):
    seen = []
    bake.bake(small_sky, progress=lambda f, m: seen.append(f), chunk_bricks=64)
    assert len(seen) > 2 and seen == sorted(seen) and seen[-1] == 1.0
    calls = []

    def cancel_after_two():
        calls.append(1)
        return len(calls) > 2

    with pytest.raises(bake.BakeCancelled):
        bake.bake(small_sky, should_cancel=cancel_after_two, chunk_bricks=64)


def test_memory_budget_refuses_with_advice(small_sky):
    small_sky.memory_budget_gb = 1e-5
    with pytest.raises(bake.BakeRefused, match="coarser voxels"):
        bake.bake(small_sky)


def test_huge_domain_is_refused_before_allocating():
    s = sky.from_dict({"domain": {"x": [-5e6, 5e6], "y": [-5e6, 5e6], "z": [0, 12000], "voxel_size": 1.0},
                       "genres": {"stratus": {}}})
    with pytest.raises(bake.BakeRefused, match="GiB"):
        bake.plan(s)


def test_memory_estimate_covers_the_result(small_sky):
    result = bake.bake(small_sky)
    assert result.stats["memory_estimate_bytes"] >= result.sigma.nbytes + result.mu.nbytes


def test_a_terrain_with_its_own_extent_is_laid_where_the_renderer_lays_it():
    import dataclasses

    from addon.core import sky as sky_mod
    from addon.core import terrain as terrain_mod
    domain = sky_mod.Domain(x=(-1000.0, 1000.0), y=(-1000.0, 1000.0), z=(0.0, 1000.0), voxel_size=100.0)
    rng = np.random.default_rng(3)
    t = sky_mod.Terrain(source="array", array=rng.uniform(0, 500, (10, 10)), filter_radius_m=0.0)
    over_domain = terrain_mod.filtered_elevation(t, domain)
    # Pixel centres of a 10 x 10 map over the domain lie 100 m inside its edges.
    placed = dataclasses.replace(t, extent_x=(-900.0, 900.0), extent_y=(-900.0, 900.0))
    np.testing.assert_allclose(terrain_mod.filtered_elevation(placed, domain), over_domain, atol=1e-9)
    shifted = dataclasses.replace(t, extent_x=(100.0, 1900.0), extent_y=(-900.0, 900.0))
    assert terrain_mod.filtered_elevation(shifted, domain)[:10].max() == 0.0      # west of the map: no terrain
