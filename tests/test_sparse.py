"""The renderer's sparse clouds (render/volumes.py): lookups, occupancy, VDB reading and memory against the dense
grids they stand for."""
import tracemalloc

import numpy as np
import pytest

from addon.core import bake, bundled, vdb
from addon.core.grid import BRICK
from addon.core.render import renderer as R
from addon.core.render import volumes as V


def _scattered_blocks(shape, count, seed):
    """Blocks that do not overlap, at origins off the bricks' lattice, some reaching past the box, and the dense
    grids (numpy) they make."""
    rng = np.random.default_rng(seed)
    cells = np.stack(np.meshgrid(*[np.arange(n // BRICK + 1) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    origins = cells[rng.choice(len(cells), count, replace=False)] * BRICK + np.array([-3, 2, 5])
    sigma = (rng.random((count, BRICK, BRICK, BRICK)) * (rng.random((count, BRICK, BRICK, BRICK)) < 0.4)
             ).astype(np.float32)
    mu = rng.random(sigma.shape).astype(np.float32)
    dense_sigma, dense_mu = np.zeros(shape, np.float32), np.zeros(shape, np.float32)
    for o, s, m in zip(origins, sigma, mu):
        box = tuple(slice(max(a, 0), min(a + BRICK, n)) for a, n in zip(o, shape))
        local = tuple(slice(b.start - a, b.stop - a) for a, b in zip(o, box))
        if all(b.stop > b.start for b in box):          # (a block wholly past the box adds nothing)
            dense_sigma[box], dense_mu[box] = s[local], m[local]
    return origins, sigma, mu, dense_sigma, dense_mu


def _dense_trilinear(sigma, mu, f):
    """sigma and sigma-weighted mu at fractional indices f (N, 3), 0 beyond the grid: the dense lookup."""
    i0 = np.floor(f).astype(int)
    t = f - i0
    total, weighted = np.zeros(len(f)), np.zeros(len(f))
    for corner in range(8):
        d = np.array([corner & 1, (corner >> 1) & 1, (corner >> 2) & 1])
        idx = i0 + d
        inside = np.all((idx >= 0) & (idx < sigma.shape), axis=1)
        w = np.prod(np.where(d, t, 1.0 - t), axis=1)
        s = np.zeros(len(f))
        m = np.zeros(len(f))
        s[inside] = sigma[tuple(idx[inside].T)]
        m[inside] = mu[tuple(idx[inside].T)]
        total += w * s
        weighted += w * s * m
    return total, np.divide(weighted, total, out=np.zeros_like(total), where=total > 0)


def test_a_sparse_lookup_equals_the_dense_trilinear_one_everywhere():
    shape = (37, 29, 21)
    origins, sigma, mu, dense_sigma, dense_mu = _scattered_blocks(shape, 20, seed=3)
    m = np.diag([25.0, 25.0, 40.0, 1.0])
    m[:3, 3] = (-400.0, 150.0, 1000.0)
    volume = V.CloudVolume(shape, origins, sigma, mu, m)
    clouds = V.pack([volume]).clouds
    rng = np.random.default_rng(4)
    f = rng.uniform(-1.5, np.array(shape) + 0.5, (20000, 3))
    f[:2000] = np.round(f[:2000])           # on voxel centres and brick faces, where lookups change brick
    world = f @ m[:3, :3].T + m[:3, 3]
    got = np.array([V.sample(clouds, *p) for p in world])
    total, weighted = _dense_trilinear(dense_sigma, dense_mu, f)
    assert (total > 0).mean() > 0.2
    np.testing.assert_allclose(got[:, 0], total, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(got[:, 1], weighted, rtol=1e-5, atol=1e-6)


def test_the_occupancy_is_the_dense_rule_brick_for_brick():
    """A brick is occupied when sigma > 0 within one voxel of it: the dense rule, dilation then any, checked at
    every brick (the march skips the others, so a brick missed here would cut a cloud)."""
    shape = (45, 38, 27)
    origins, sigma, mu, dense_sigma, _ = _scattered_blocks(shape, 9, seed=5)
    clouds = V.pack([V.CloudVolume(shape, origins, sigma, mu, np.eye(4))]).clouds
    b = [-(-n // BRICK) for n in shape]
    near = np.pad(dense_sigma > 0, 1)
    for axis in range(3):
        near = near | np.roll(near, 1, axis) | np.roll(near, -1, axis)
    padded = np.zeros([n * BRICK for n in b], bool)
    padded[:shape[0], :shape[1], :shape[2]] = near[1:-1, 1:-1, 1:-1]
    expected = padded.reshape(b[0], BRICK, b[1], BRICK, b[2], BRICK).any(axis=(1, 3, 5))
    got = np.array([[[V.occupied(clouds, i * BRICK + 3.0, j * BRICK + 3.0, k * BRICK + 3.0) for k in range(b[2])]
                     for j in range(b[1])] for i in range(b[0])])
    assert 0 < expected.sum() < expected.size
    assert np.array_equal(got, expected)


def _overlapping_volumes():
    """A fine volume and a coarse one of twice its voxels around it, whose clouds lie over the fine volume's
    high-x half only, and beyond it."""
    shape = (64, 64, 16)
    origins, sigma, mu, _, _ = _scattered_blocks(shape, 40, seed=7)
    fine = V.CloudVolume(shape, origins, sigma, mu, np.diag([25.0, 25.0, 25.0, 1.0]))
    origins, sigma, mu, _, _ = _scattered_blocks(shape, 60, seed=8)
    keep = origins[:, 0] >= 45      # from x = 1.15 km: over the fine volume's second tile column (0.8-1.6 km) on
    m = np.diag([50.0, 50.0, 50.0, 1.0])
    m[:3, 3] = (-1100.0, -1600.0, 0.0)
    return fine, V.CloudVolume(shape, origins[keep], sigma[keep], mu[keep], m)


def test_overlapping_volumes_add_up_and_a_lookup_ends_where_a_volume_holds_its_column_alone():
    """Packed together, two volumes give the sum of their lookups everywhere, although a lookup over the fine
    volume's low-x half (tile columns where the coarse one has no brick) ends with the fine one; the march's
    empty-space skips never pass a cloud of either."""
    fine, coarse = _overlapping_volumes()
    both = V.pack([fine, coarse]).clouds
    alone = [V.pack([v]).clouds for v in (fine, coarse)]
    fine_columns = both.alone[:both.layout[0]["ox"] * both.layout[0]["oy"]]
    assert 0 < fine_columns.sum() < fine_columns.size       # some columns alone, the coarse clouds' not
    rng = np.random.default_rng(9)
    points = np.concatenate([rng.uniform((-300.0, -300.0, -100.0), (2500.0, 1900.0, 500.0), (10000, 3)),
                             rng.uniform((0.0, 0.0, 0.0), (1600.0, 1600.0, 400.0), (10000, 3))])
    got = np.array([V.sample(both, *p) for p in points])
    parts = np.array([[V.sample(c, *p) for p in points] for c in alone])
    total = parts[..., 0].sum(axis=0)
    assert (parts[0, :, 0] > 0).mean() > 0.02 and ((parts[0, :, 0] > 0) & (parts[1, :, 0] > 0)).sum() > 50
    np.testing.assert_allclose(got[:, 0], total, rtol=1e-6, atol=1e-12)
    directions = rng.normal(size=(len(points), 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    skipped = 0
    for p, d in zip(points[::5], directions):
        inside, length = V.brick_skip(both, *p, *d)
        if not inside and np.isfinite(length):
            skipped += 1
            along = p + np.linspace(0.0, length, 40, endpoint=False)[:, None] * d     # the next brick from length on
            assert max(V.sample(both, *q)[0] for q in along) == 0.0, (p, d, length)
    assert skipped > 1000


def _write_leaves(path, voxels, mu_voxels=()):
    ov = bundled.openvdb()
    grids = []
    for name, values in (("density", voxels), ("mu", mu_voxels)):
        if not values:
            continue
        g = ov.FloatGrid()
        g.name = name
        for corner, block in values:
            g.copyFromArray(block, ijk=corner)
        grids.append(g)
    ov.write(str(path), grids=grids)
    return path


def test_a_vdb_file_is_read_as_the_blocks_of_its_dense_copy(tmp_path):
    """Leaves in three read chunks along x, an active box that starts inside a leaf, mu only in part: the sparse
    read holds what copying the whole active box would."""
    rng = np.random.default_rng(6)
    voxels = [((-3, 5, 2), rng.random((10, 6, 4)).astype(np.float32)),
              ((130, 40, 9), rng.random((12, 12, 12)).astype(np.float32)),
              ((250, -20, 30), rng.random((5, 30, 7)).astype(np.float32))]
    path = _write_leaves(tmp_path / "leaves.vdb", voxels, [((0, 5, 2), np.full((20, 6, 4), 0.5, np.float32))])
    grids, _ = bundled.openvdb().readAll(str(path))
    by_name = {g.name: g for g in grids}
    lo, hi = by_name["density"].evalActiveVoxelBoundingBox()
    dims = tuple(int(b - a) + 1 for a, b in zip(lo, hi))
    sigma = np.zeros(dims, np.float32)
    by_name["density"].copyToArray(sigma, ijk=tuple(lo))
    mu = np.zeros(dims, np.float32)
    by_name["mu"].copyToArray(mu, ijk=tuple(lo))
    volume = V.from_vdb(path)
    got_sigma, got_mu = volume.dense()
    assert volume.shape == dims and volume.active_voxels() == np.count_nonzero(sigma)
    assert np.array_equal(got_sigma, sigma)
    assert np.array_equal(got_mu[sigma > 0], mu[sigma > 0])


def test_a_bake_and_its_vdb_render_as_their_dense_grids(tmp_path, small_sky):
    """The sparse volume of a bake, and of its file, against the dense grids of each; the file reads back in the
    bake's domain box (its metadata says it), so it renders as the bake itself.  Another tool's file spans its
    active box."""
    result = bake.bake(small_sky)
    baked = V.from_bake(result)
    assert len(baked.origins) == len(result.origins)          # the bake's own bricks, not a copy of its box
    read = V.from_vdb(vdb.write(result, tmp_path / "sky.vdb"))
    assert read.shape == baked.shape and np.allclose(read.index_to_world, baked.index_to_world)
    pairs = [(baked, V.CloudVolume.from_dense(*result.dense(), baked.index_to_world)),
             (read, V.CloudVolume.from_dense(*read.dense(), read.index_to_world)), (read, baked)]
    camera = R.Camera(position=(0.0, -4000.0, 900.0), target=(0.0, 0.0, 1200.0), focal_mm=30.0)
    for scattering in ("paper", "multiple"):
        settings = R.RenderSettings(quality="draft", scattering=scattering)
        for sparse, dense in pairs:
            a, b = (R.render(R.RenderScene(camera, small_sky.sun, [v]), settings, 48, 32).rgb for v in (sparse, dense))
            assert a.max() > 0 and np.abs(a - b).max() <= 1e-6 * a.max()


def test_the_memory_of_a_wide_and_mostly_clear_volume_follows_its_clouds(tmp_path):
    """Eight small clouds over 16000 x 16000 x 300 voxels (dense: 300 GiB a grid): reading and packing them
    takes the read chunks, the clouds' bricks and 8 bytes per 32^3 voxels of the box for the tables."""
    rng = np.random.default_rng(7)
    clouds = [((int(x), int(y), 100), rng.random((24, 24, 24)).astype(np.float32) + 0.1)
              for x, y in rng.integers(0, 16000 - 24, (8, 2))]
    clouds += [((0, 0, 0), np.ones((1, 1, 1), np.float32)), ((15999, 15999, 299), np.ones((1, 1, 1), np.float32))]
    path = _write_leaves(tmp_path / "wide.vdb", clouds)
    tracemalloc.start()
    volume = V.from_vdb(path)
    packed = V.pack([volume])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert volume.shape == (16000, 16000, 300) and volume.active_voxels() == 8 * 24 ** 3 + 2
    tables = 2 * 4 * np.prod([-(-n // (4 * BRICK)) for n in volume.shape])
    pool = packed.clouds.sigma.nbytes + packed.clouds.mu.nbytes
    assert pool <= (8 * 5 ** 3 + 2 * 8) * V.APRON ** 3 * 8     # a cloud reaches 5^3 stored bricks, a dot 8
    assert peak < tables + 4 * pool + 64 * 2 ** 20, (peak / 2 ** 20, tables / 2 ** 20, pool / 2 ** 20)
    camera = R.Camera(position=(8000.0, -3000.0, 150.0), target=(8000.0, 8000.0, 112.0), focal_mm=20.0)
    out = R.render(R.RenderScene(camera, R.Sun(40.0, 120.0), [volume]),
                   R.RenderSettings(quality="draft", scattering="paper"), 32, 24)
    assert np.isfinite(out.rgb).all()


def test_more_cloud_than_the_budget_is_refused_naming_the_file(tmp_path):
    path = _write_leaves(tmp_path / "big.vdb", [((0, 0, 0), np.ones((64, 64, 64), np.float32))])
    with pytest.raises(ValueError, match=r"big\.vdb: its 512 blocks of cloud need about 0\.00586 GiB to render, above "
                                         r"the memory budget of 0\.001 GiB"):
        V.from_vdb(path, budget_gb=0.001)
