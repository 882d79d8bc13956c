"""Coverage keyed over time, wind translation, frame-range bakes and the skip of unchanged genres."""
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from addon.core import bake, coverage, maps, sequence, sky, vdb

DOMAIN = {"x": [-1200.0, 1200.0], "y": [-1000.0, 1000.0], "z": [0.0, 2600.0], "voxel_size": 40.0}


def _keyed_sky(tmp_path, maps_by_frame, interpolation="linear", wind=(0.0, 0.0), extra_genres=None, **cov):
    keys = []
    for frame, image in maps_by_frame.items():
        name = f"key_{frame}.npy"
        np.save(tmp_path / name, image)
        keys.append({"frame": frame, "image": name})
    genres = {"cumulus": {"coverage": {"source": "keys", "interpolation": interpolation, "keys": keys, **cov},
                          "shape_scale_xy_m": 900.0}}
    genres.update(extra_genres or {})
    data = {"seed": 3, "domain": DOMAIN, "animation": {"frame_start": 1, "frame_end": 25, "hours_per_frame": 0.25},
            "wind": {"velocity": list(wind)}, "genres": genres}
    return sky.from_dict(data, base_dir=tmp_path)


def _cov(s, frame, layer="cumulus"):
    s = s.at_frame(frame)
    g = s.layer(layer)
    return coverage.sample(g.coverage, s.domain, frame=frame, shift=s.shift_of(g)).astype(np.float64)


@pytest.mark.parametrize("interpolation, weight", [("linear", 0.25), ("constant", 0.0), ("smooth", 0.15625)])
def test_keys_interpolate_between_maps(tmp_path, interpolation, weight):
    a, b = np.full((16, 16), 0.2), np.full((16, 16), 0.8)
    a[3, 4], b[3, 4] = 0.0, 1.0
    s = _keyed_sky(tmp_path, {1: a, 9: b}, interpolation)
    expected = (1 - weight) * a + weight * b           # frame 3 is a quarter of the way from 1 to 9
    got = coverage.keyed_map(s.layer("cumulus").coverage, 3)
    assert np.allclose(got, expected, atol=1e-12)
    assert np.allclose(coverage.keyed_map(s.layer("cumulus").coverage, -5), a)    # before the first key
    assert np.allclose(coverage.keyed_map(s.layer("cumulus").coverage, 40), b)    # after the last
    assert np.allclose(coverage.keyed_map(s.layer("cumulus").coverage, 9), b)


def test_sampled_coverage_is_linear_between_keys(tmp_path):
    rng = np.random.default_rng(0)
    a, b = rng.uniform(size=(20, 24)), rng.uniform(size=(20, 24))
    s = _keyed_sky(tmp_path, {1: a, 5: b})
    c1, c5, c2 = _cov(s, 1), _cov(s, 5), _cov(s, 2)
    assert np.allclose(c2, 0.75 * c1 + 0.25 * c5, atol=1e-6)
    assert not np.allclose(c1, c5)


def test_hour_keys_map_onto_frames(tmp_path):
    np.save(tmp_path / "a.npy", np.zeros((4, 4)))
    np.save(tmp_path / "b.npy", np.ones((4, 4)))
    data = {"domain": DOMAIN, "animation": {"frame_start": 1, "start_hour": 6.0, "hours_per_frame": 0.5},
            "genres": {"stratus": {"coverage": {"source": "keys", "keys": [
                {"hour": 6.0, "image": "a.npy"}, {"hour": 8.0, "image": "b.npy"}]}}}}
    s = sky.from_dict(data, base_dir=tmp_path)
    assert [k.frame for k in s.layer("stratus").coverage.keys] == [1.0, 5.0]
    assert s.at_frame(3).time_s == pytest.approx(7.0 * 3600)


@pytest.mark.parametrize("wind", [(5.0, 0.0), (-3.0, 4.0)])
def test_wind_translates_coverage(tmp_path, wind):
    # A map over a larger extent than the domain, so the shifted map still covers it.
    rng = np.random.default_rng(1)
    img = maps.gaussian_filter(rng.uniform(size=(60, 72)), 2.0)
    s = _keyed_sky(tmp_path, {1: img}, wind=wind, extent_x=[-3600.0, 3600.0], extent_y=[-3000.0, 3000.0])
    dt = 4 * 0.25 * 3600.0                              # frames 1 -> 5
    shift = np.array(wind) * dt
    assert np.allclose(s.at_frame(5).shift_of(s.layer("cumulus")), shift)
    later = _cov(s, 5)
    # Coverage at t + dt over the domain equals coverage at t over the domain moved back by wind * dt.
    back = _keyed_sky(tmp_path, {1: img}, wind=wind, extent_x=[-3600.0, 3600.0], extent_y=[-3000.0, 3000.0])
    back.domain.x = tuple(np.array(back.domain.x) - shift[0])
    back.domain.y = tuple(np.array(back.domain.y) - shift[1])
    assert np.allclose(later, _cov(back, 1), atol=1e-5)
    assert not np.allclose(later, _cov(s, 1), atol=1e-2)


def test_wind_carries_the_clouds_not_only_the_coverage(tmp_path):
    s = sky.from_dict({"seed": 4, "domain": DOMAIN, "animation": {"hours_per_frame": 1.0 / 3600.0},
                       "wind": {"velocity": [4.0, 0.0]},
                       "genres": {"cumulus": {"coverage": 1.0, "shape_scale_xy_m": 900.0}}})
    # After 40 s at 4 m/s the clouds moved 160 m = 4 voxels east.
    a, _ = bake.bake(s.at_frame(1)).dense()
    b, _ = bake.bake(s.at_frame(41)).dense()
    assert a.max() > 0
    assert np.allclose(b[4:], a[:-4], rtol=1e-5, atol=1e-6 * a.max())
    assert not np.allclose(b, a)


def test_per_genre_wind_overrides_the_sky_wind(tmp_path):
    s = sky.from_dict({"domain": DOMAIN, "wind": {"velocity": [4.0, 0.0]}, "animation": {"hours_per_frame": 1.0},
                       "genres": {"cumulus": {"coverage": 1.0}, "cirrus": {"coverage": 1.0, "wind": [20.0, -2.0]}}})
    s2 = s.at_frame(3)
    assert s2.shift_of(s2.layer("cumulus")) == pytest.approx((4.0 * 7200, 0.0))
    assert s2.shift_of(s2.layer("cirrus")) == pytest.approx((20.0 * 7200, -2.0 * 7200))


def test_unchanged_genres_are_reused_between_frames(tmp_path):
    a = np.zeros((16, 16))
    a[:, :8] = 1.0
    b = np.zeros((16, 16))
    b[:8, :] = 1.0
    extra = {"stratus": {"coverage": {"source": "procedural", "amount": 0.5, "scale_m": 1500.0}}}
    s = _keyed_sky(tmp_path, {1: a, 3: b}, extra_genres=extra)
    cache = bake.BakeCache()
    r1 = bake.bake(s.at_frame(1), cache=cache)
    assert sorted(r1.stats["parts_evaluated"]) == ["cumulus", "stratus"]
    r2 = bake.bake(s.at_frame(2), cache=cache)          # cumulus coverage changed, stratus did not
    assert r2.stats["parts_evaluated"] == ["cumulus"] and r2.stats["parts_reused"] == ["stratus"]
    r3 = bake.bake(s.at_frame(2), cache=cache)
    assert r3.stats["parts_evaluated"] == [] and r3.stats["bricks_evaluated"] == 0
    # Reused parts give exactly the grids of a bake from scratch.
    fresh = bake.bake(s.at_frame(2))
    for x, y in zip(r2.dense(), fresh.dense()):
        assert x.tobytes() == y.tobytes()
    for x, y in zip(r3.dense(), fresh.dense()):
        assert x.tobytes() == y.tobytes()


def test_wind_makes_every_frame_new(tmp_path):
    s = _keyed_sky(tmp_path, {1: np.ones((8, 8))}, wind=(2.0, 0.0))
    cache = bake.BakeCache()
    bake.bake(s.at_frame(1), cache=cache)
    assert bake.bake(s.at_frame(2), cache=cache).stats["parts_evaluated"] == ["cumulus"]


@pytest.mark.parametrize("change, message", [
    (lambda keys: keys[1].update(frame=1), "frames must increase"),
    (lambda keys: keys[1].update(image="nowhere.png"), "file not found"),
    (lambda keys: keys.clear(), "non-empty array"),
    (lambda keys: keys[0].update(hour=3.0), "either frame or hour"),
])
def test_bad_keys_are_refused_with_the_reason(tmp_path, change, message):
    np.save(tmp_path / "a.npy", np.zeros((4, 4)))
    keys = [{"frame": 1, "image": "a.npy"}, {"frame": 5, "image": "a.npy"}]
    change(keys)
    data = {"domain": DOMAIN, "genres": {"stratus": {"coverage": {"source": "keys", "keys": keys}}}}
    with pytest.raises(sky.SkyFileError, match=message) as info:
        sky.from_dict(data, base_dir=tmp_path)
    assert "genres.stratus.coverage.keys" in str(info.value)


def test_keys_of_different_sizes_are_refused(tmp_path):
    s = _keyed_sky(tmp_path, {1: np.zeros((8, 8)), 5: np.zeros((8, 9))})
    with pytest.raises(coverage.CoverageError, match="same size") as info:
        bake.bake(s.at_frame(2))
    assert "key_5.npy" in str(info.value) and "9x8" in str(info.value)


def test_frame_paths_and_ranges():
    assert list(sequence.parse_frames("3-6")) == [3, 4, 5, 6]
    assert list(sequence.parse_frames("7")) == [7]
    for bad in ("6-3", "a-b", "1-", ""):
        with pytest.raises(ValueError):
            sequence.parse_frames(bad)
    assert sequence.frame_path("out/sky_####.vdb", 7).name == "sky_0007.vdb"
    assert sequence.frame_path("sky_#.exr", 12).name == "sky_12.exr"
    assert sequence.frame_path("sky.vdb", 3, frame_count=1).name == "sky.vdb"
    with pytest.raises(ValueError, match="####"):
        sequence.frame_path("sky.vdb", 3, frame_count=2)


def test_cli_bakes_and_renders_frame_ranges(tmp_path):
    img = np.zeros((16, 16))
    img[:, :6] = 1.0
    np.save(tmp_path / "a.npy", img)
    (tmp_path / "front.toml").write_text(
        'seed = 2\n[animation]\nframe_start = 1\nframe_end = 3\nhours_per_frame = 0.05\n'
        '[domain]\nx = [-800.0, 800.0]\ny = [-800.0, 800.0]\nz = [0.0, 2400.0]\nvoxel_size = 50.0\n'
        '[wind]\nvelocity = [3.0, 0.0]\n'
        '[genres.stratus]\ncoverage = 0.8\nwind = [0.0, 0.0]\n'
        '[genres.cumulus]\ncoverage = { source = "keys", keys = [{ frame = 1, image = "a.npy" }] }\n'
        '[camera]\nposition = [0.0, -2500.0, 300.0]\ntarget = [0.0, 0.0, 1200.0]\n')
    proc = subprocess.run([sys.executable, "-m", "addon", "bake", tmp_path / "front.toml", "--frames", "1-3",
                           "-o", tmp_path / "vdb" / "front_####.vdb"], cwd=REPO, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    files = sorted((tmp_path / "vdb").glob("front_*.vdb"))
    assert [f.name for f in files] == ["front_0001.vdb", "front_0002.vdb", "front_0003.vdb"]
    assert proc.stderr.count("reused stratus") == 2          # the calm genre is baked once
    grids = [vdb.read_dense(f, shape=(32, 32, 48)) for f in files]
    assert grids[0][1]["frame"] == 1.0 and grids[2][1]["frame"] == 3.0
    assert not np.array_equal(grids[0][0]["density"], grids[2][0]["density"])
    proc = subprocess.run([sys.executable, "-m", "addon", "render", tmp_path / "front.toml", "--frames", "2-3",
                           "--width", "32", "--height", "24", "--quality", "draft", "-q",
                           "-o", tmp_path / "img" / "front_##.png"], cwd=REPO, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert sorted(f.name for f in (tmp_path / "img").iterdir()) == ["front_02.png", "front_03.png"]
    proc = subprocess.run([sys.executable, "-m", "addon", "bake", tmp_path / "front.toml", "--frames", "1-3",
                           "-o", tmp_path / "no_number.vdb"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2 and "####" in proc.stderr
