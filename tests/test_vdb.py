"""The VDB file: grids, world transform in metres, metadata, sparse leaves, atomic writes."""
import numpy as np
import pytest

from addon.core import bake, bundled, vdb


@pytest.fixture
def result(small_sky):
    return bake.bake(small_sky)


def test_round_trip_of_grids_and_metadata(result, tmp_path):
    path = vdb.write(result, tmp_path / "sky.vdb")
    grids, meta = vdb.read_dense(path, result.shape)
    sigma, mu = result.dense()
    assert set(grids) == {"density", "mu"}
    np.testing.assert_array_equal(grids["density"], sigma)
    np.testing.assert_array_equal(grids["mu"], mu)
    assert meta["units"] == "m" and meta["seed"] == 11 and meta["genres"] == "cumulus,stratus"
    assert meta["model_version"] == bake.MODEL_VERSION and len(meta["params_hash"]) == 64
    assert "time_s" in meta


def test_world_transform_is_in_metres(result, tmp_path):
    path = vdb.write(result, tmp_path / "sky.vdb")
    ov = bundled.openvdb()
    grid = ov.read(str(path), "density")
    d = result.sky.domain
    assert grid.transform.voxelSize()[0] == pytest.approx(d.voxel_size)
    centre = grid.transform.indexToWorld((0, 0, 0))
    assert centre == pytest.approx(tuple(o + d.voxel_size / 2 for o in d.origin))
    assert grid.gridClass == ov.GridClass.FOG_VOLUME


def test_only_active_leaves_are_written(result, tmp_path):
    path = vdb.write(result, tmp_path / "sky.vdb")
    grid = bundled.openvdb().read(str(path), "density")
    assert grid.leafCount() == len(result.origins)
    assert grid.activeVoxelCount() == int((result.sigma > 0).sum())


def test_failed_write_leaves_the_old_file_and_no_partial_one(result, tmp_path):
    target = tmp_path / "sky.vdb"
    vdb.write(result, target)
    previous = target.read_bytes()

    def failing_write(path, grids, metadata):
        with open(path, "wb") as f:
            f.write(b"half a file")
        raise OSError("disk full (injected)")

    with pytest.raises(OSError, match="injected"):
        vdb.write(result, target, _write=failing_write)
    assert target.read_bytes() == previous
    assert [p.name for p in tmp_path.iterdir()] == ["sky.vdb"]
    fresh = tmp_path / "new.vdb"
    with pytest.raises(OSError):
        vdb.write(result, fresh, _write=failing_write)
    assert not fresh.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["sky.vdb"]


def test_empty_sky_writes_a_valid_empty_file(small_sky, tmp_path):
    for g in small_sky.genres:
        g.density = 0.0
    path = vdb.write(bake.bake(small_sky), tmp_path / "empty.vdb")
    grid = bundled.openvdb().read(str(path), "density")
    assert grid.activeVoxelCount() == 0


def test_written_files_follow_the_umask_not_the_temporary_file(result, tmp_path):
    import os
    import stat
    old = os.umask(0o022)
    os.umask(old)
    path = vdb.write(result, tmp_path / "shared.vdb")
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~old
