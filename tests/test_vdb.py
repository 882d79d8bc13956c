"""The VDB file: grids, world transform in metres, metadata, sparse leaves, atomic writes."""
import numpy as np
import pytest
from conftest import SMALL_SKY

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


def test_an_export_for_other_tools_scales_density_and_lengths_and_adds_velocity(small_sky, tmp_path):
    from addon.core import sky as sky_mod
    from addon.core.render import volumes
    small_sky.wind.velocity = (6.0, -2.0)
    small_sky.layer("stratus").wind = (0.0, 10.0)          # its own wind, as an altitude band may have
    plain = vdb.write(bake.bake(small_sky), tmp_path / "plain.vdb")
    result = bake.bake(small_sky, velocity=True)
    options = sky_mod.Export(density_max=1.0, units="cm", velocity=True)
    path = vdb.write(result, tmp_path / "export.vdb", export=options)
    ov = bundled.openvdb()
    grids, meta = ov.readAll(str(path))
    by_name = {g.name: g for g in grids}
    assert set(by_name) == {"density", "mu", "velocity"}
    assert by_name["density"].evalMinMax()[1] == pytest.approx(1.0, rel=1e-6)
    assert meta["units"] == "cm" and meta["density_units"] == "normalised"
    assert meta["density_scale"] == pytest.approx(1.0 / float(result.sigma.max()))
    d = small_sky.domain
    assert by_name["density"].transform.voxelSize()[0] == pytest.approx(100.0 * d.voxel_size)
    assert by_name["density"].transform.indexToWorld((0, 0, 0)) == \
        pytest.approx(tuple(100.0 * (o + d.voxel_size / 2) for o in d.origin))
    # Velocity in cm/s: the cumulus' wind where only cumulus is, the stratus' where only stratus is.
    velocity = np.zeros(result.shape + (3,), np.float32)
    by_name["velocity"].copyToArray(velocity, ijk=(0, 0, 0))
    cu, st = (bake.bake(sky_mod.from_dict({**SMALL_SKY, "genres": {k: SMALL_SKY["genres"][k]}})).dense()[0] > 0
              for k in ("cumulus", "stratus"))
    assert (cu & ~st).any() and (st & ~cu).any()
    np.testing.assert_allclose(velocity[cu & ~st], np.broadcast_to([600.0, -200.0, 0.0], velocity[cu & ~st].shape),
                               rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(velocity[st & ~cu], np.broadcast_to([0.0, 1000.0, 0.0], velocity[st & ~cu].shape),
                               rtol=1e-5, atol=1e-3)
    both = velocity[cu & st]
    assert ((both[:, 0] > 0) & (both[:, 0] < 600.0)).all()                 # sigma-weighted between the two
    # The add-on reads its export back in metres and 1/m, as the plain file.
    a, b = volumes.from_vdb(plain), volumes.from_vdb(path)
    np.testing.assert_allclose(b.dense()[0], a.dense()[0], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(b.index_to_world, a.index_to_world, rtol=1e-9, atol=1e-6)
    with pytest.raises(ValueError, match="bake with velocity=True"):
        vdb.write(bake.bake(small_sky), tmp_path / "nowind.vdb", export=options)
