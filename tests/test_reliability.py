"""Nothing lost: a full disk, a failing writer, a terminated run or numbers out of range never replace a good
output with a bad one, never leave a temporary file, and never report success."""
import errno
import hashlib
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from addon.core import atomic, bake, vdb
from addon.core import sky as sky_mod
from addon.core.render import image
from addon.core.render import renderer as R

SKY = ('seed = {seed}\n[domain]\nx = [-800.0, 800.0]\ny = [-800.0, 800.0]\nz = [0.0, 2000.0]\nvoxel_size = 25.0\n'
       '[genres.stratus]\ncoverage = 1.0\n[camera]\nposition = [0.0, -3000.0, 300.0]\ntarget = [0.0, 0.0, 1000.0]\n')


def run(*args, file_size_limit=None):
    def limit():
        # A full disk as a small file-size limit: writes past it fail with EFBIG instead of killing the process.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_limit, file_size_limit))
    return subprocess.run([sys.executable, "-m", "addon", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=600, preexec_fn=limit if file_size_limit else None)


def leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.fixture
def sky_files(tmp_path):
    for seed in (1, 2):
        (tmp_path / f"sky{seed}.toml").write_text(SKY.format(seed=seed))
    return tmp_path / "sky1.toml", tmp_path / "sky2.toml"


def test_a_full_disk_during_a_bake_keeps_the_old_vdb_and_fails(tmp_path, sky_files):
    out = tmp_path / "sky.vdb"
    assert run("bake", sky_files[0], "-o", out).returncode == 0
    old = out.read_bytes()
    assert len(old) > 40000
    proc = run("bake", sky_files[1], "-o", out, file_size_limit=20000)
    assert proc.returncode != 0
    assert f"cannot write {out}" in proc.stderr and ".tmp" not in proc.stderr
    assert len(proc.stderr) < 2000          # OpenVDB's own reader put a 1.4 GB name in its error
    assert out.read_bytes() == old
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("suffix", [".exr", ".png"])
def test_a_full_disk_during_a_render_keeps_the_old_image_and_fails(tmp_path, sky_files, suffix):
    out = tmp_path / f"sky{suffix}"
    args = ("render", sky_files[0], "-o", out, "--width", "96", "--height", "64", "--quality", "draft", "-q")
    assert run(*args).returncode == 0
    old = out.read_bytes()
    proc = run(*args, file_size_limit=len(old) // 3)
    assert proc.returncode != 0 and f"cannot write {out}" in proc.stderr
    assert out.read_bytes() == old
    assert leftovers(tmp_path) == []


def test_a_vdb_cut_short_is_refused_by_its_layout_before_openvdb_reads_it(tmp_path, small_sky):
    """OpenVDB's writer does not report a full disk: under a file-size limit it leaves its grids' offsets unwritten,
    and its reader then took 40 s and 1.4 GB to fail on such a file.  vdb.check_layout refuses it, and every file
    cut short, from its header alone."""
    good = vdb.write(bake.bake(small_sky), tmp_path / "good.vdb")
    data = good.read_bytes()
    limited = tmp_path / "limited.vdb"
    code = ("import resource, signal\nfrom addon.core import bundled\nov = bundled.openvdb()\n"
            f"grids, meta = ov.readAll({str(good)!r})\nsignal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))\n"
            f"ov.write({str(limited)!r}, grids=grids, metadata=meta)\n")
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=120)
    assert limited.stat().st_size == 20000 < len(data)
    vdb.check_layout(good)
    broken = [limited]
    for n in (4, 30, 200, 600, len(data) // 2, len(data) - 1):
        broken.append(tmp_path / f"cut{n}.vdb")
        broken[-1].write_bytes(data[:n])
    for path in broken:
        with pytest.raises(ValueError, match="ends at byte|runs past|do not lie between"):
            vdb.check_layout(path)
        with pytest.raises(ValueError) as info:
            vdb.read_all(path)
        assert len(str(info.value)) < 300


def test_the_layout_check_passes_the_vdbs_other_tools_write(tmp_path):
    from addon.core import bundled
    ov = bundled.openvdb()
    grids = []
    for kind, value in (("FloatGrid", 0.5), ("DoubleGrid", 0.25), ("BoolGrid", True), ("Int32Grid", 3),
                        ("Vec3SGrid", (0.1, 0.2, 0.3)), ("FloatGrid", None)):
        g = getattr(ov, kind)()
        g.name = f"{kind.lower()}{len(grids)}"
        if value is not None:
            for ijk in ((0, 0, 0), (40, -7, 3), (-300, 12, 900)):
                g.getAccessor().setValueOn(ijk, value)
        grids.append(g)
    grids[0].saveFloatAsHalf = True
    written = {"many.vdb": dict(grids=grids, metadata={"name": "x", "scale": 2.5, "count": 4, "flag": True}),
               "one.vdb": dict(grids=grids[:1]), "none.vdb": dict(grids=[])}
    for name, args in written.items():
        ov.write(str(tmp_path / name), **args)
        vdb.check_layout(tmp_path / name)
        read, _ = vdb.read_all(tmp_path / name)
        assert {g.name: g.activeVoxelCount() for g in read} == {g.name: g.activeVoxelCount() for g in args["grids"]}


def test_a_writer_that_fails_or_truncates_silently_is_caught(tmp_path, small_sky):
    result = bake.bake(small_sky)
    out = tmp_path / "sky.vdb"
    vdb.write(result, out)
    old = out.read_bytes()

    def no_space(path, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    def truncates(path, **kw):
        bundled_write(path, **kw)
        with open(path, "r+b") as f:
            f.truncate(os.path.getsize(path) // 2)

    from addon.core import bundled
    bundled_write = bundled.openvdb().write
    for writer, reason in ((no_space, "No space left on device"), (truncates, "does not read back")):
        with pytest.raises(atomic.OutputError, match=reason) as info:
            vdb.write(result, out, _write=writer)
        assert str(out) in str(info.value)
        assert out.read_bytes() == old
        assert leftovers(tmp_path) == []


def test_a_bake_with_levels_replaces_all_its_files_or_none(tmp_path):
    """A failure in any one level's file (a full disk) leaves every file of the previous bake as it was: new levels
    beside an old level 0 would render as one sky."""
    sheet = {"domain": {"x": [-3000.0, 3000.0], "y": [-3000.0, 3000.0], "z": [0.0, 6000.0], "voxel_size": 100.0,
                        "horizon_km": 12.0}, "genres": {"altostratus": {"coverage": 1.0}}}
    old, new = (bake.bake(sky_mod.from_dict({**sheet, "seed": seed})) for seed in (1, 2))
    out = tmp_path / "sky.vdb"
    vdb.write(old, out)
    files = sorted(tmp_path.glob("sky*.vdb"))
    assert len(files) == 1 + len(old.levels) >= 3
    def digests():
        return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in files}
    before = digests()
    from addon.core import bundled
    for failing in files:
        def writer(path, failing=failing, **kw):
            if Path(path).name.startswith(f".{failing.name}."):
                raise OSError(errno.ENOSPC, "No space left on device")
            bundled.openvdb().write(path, **kw)
        with pytest.raises(atomic.OutputError, match=f"cannot write {failing}: No space left"):
            vdb.write(new, out, _write=writer)
        assert digests() == before and leftovers(tmp_path) == []
    vdb.write(new, out)
    after = digests()
    assert all(after[name] != before[name] for name in before) and leftovers(tmp_path) == []


def test_a_terminated_render_keeps_the_old_image_and_leaves_nothing(tmp_path, sky_files):
    out = tmp_path / "sky.exr"
    args = ("render", sky_files[0], "-o", out, "--width", "96", "--height", "64", "--quality", "draft", "-q")
    assert run(*args).returncode == 0
    old = out.read_bytes()
    proc = subprocess.Popen([sys.executable, "-m", "addon", "render", sky_files[1], "-o", out, "--width", "1200",
                             "--height", "900", "--quality", "high", "-q"], cwd=REPO, stderr=subprocess.PIPE,
                            text=True)
    time.sleep(8.0)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM
    assert out.read_bytes() == old
    assert leftovers(tmp_path) == []


def test_the_temporaries_of_a_killed_run_are_removed_by_the_next(tmp_path, small_sky):
    out = tmp_path / "sky.vdb"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".sky.vdb.{atomic._host()}-{dead.pid}-0123abcd.tmp.vdb"
    stale.write_bytes(b"")
    alive = atomic.temporary_path(out)                        # this process's: another writer still at work
    alive.write_bytes(b"")
    vdb.write(bake.bake(small_sky), out)
    assert not stale.exists() and alive.exists()
    alive.unlink()


@pytest.mark.parametrize("table, key, value", [
    ("camera", "focal_mm", "5e-324"), ("camera", "sensor_mm", "1e-300"), ("sun", "irradiance", "1e308"),
])
def test_numbers_beyond_a_physical_range_are_refused_with_the_field(tmp_path, table, key, value):
    path = tmp_path / "sky.toml"
    path.write_text(f"[{table}]\n{key} = {value}\n")
    with pytest.raises(sky_mod.SkyFileError, match=f"{table}.{key}"):
        sky_mod.load(path)


def test_an_image_that_overflows_its_file_format_is_refused(tmp_path):
    rgb = np.full((2, 2, 3), 1e39)
    output = R.RenderOutput(rgb, np.ones((2, 2)), np.ones((2, 2)), {})
    with pytest.raises(ValueError, match="not finite"):
        image.write(output, tmp_path / "x.exr")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name, content", [("notes.txt", b"my notes"), ("notes.vdb", b"not a volume")])
def test_a_bake_never_replaces_a_file_it_did_not_write(tmp_path, sky_files, name, content):
    out = tmp_path / name
    out.write_bytes(content)
    proc = run("bake", sky_files[0], "-o", out)
    assert proc.returncode != 0 and str(out) in proc.stderr
    assert out.read_bytes() == content
    with pytest.raises(ValueError, match="is not a VDB written by|must be a .vdb"):
        vdb.check_output(out)


def test_the_bake_operator_refuses_a_non_vdb_output(blender, empty_scene, tmp_path):
    s = empty_scene.multigenre_sky
    s.x_range, s.y_range, s.z_range, s.voxel_size = (-800, 800), (-800, 800), (0, 2000), 50.0
    s.genres.clear()
    blender.ops.multigenre.add_genre(genre="stratus")
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes")
    s.output_path = str(notes)
    with pytest.raises(RuntimeError, match="must be a .vdb"):
        blender.ops.multigenre.bake()
    assert notes.read_text() == "my notes"
    s.output_path = str(tmp_path / "sky.vdb")
    assert blender.ops.multigenre.bake() == {"FINISHED"}
    assert blender.ops.multigenre.bake() == {"FINISHED"}          # its own file it replaces


def _vdb_with(path, grids):
    from addon.core import bundled
    ov = bundled.openvdb()
    made = []
    for name, kind, voxels in grids:
        g = getattr(ov, kind)()
        g.name = name
        acc = g.getAccessor()
        for ijk, value in voxels:
            acc.setValueOn(ijk, value)
        made.append(g)
    ov.write(str(path), grids=made)
    return path


def test_bad_vdb_files_are_refused_with_one_line_naming_the_file(tmp_path):
    from addon.core.render import volumes
    good = _vdb_with(tmp_path / "good.vdb", [("density", "FloatGrid", [((0, 0, 0), 0.1), ((1, 0, 0), 0.1)])])
    truncated = tmp_path / "truncated.vdb"
    truncated.write_bytes(good.read_bytes()[:len(good.read_bytes()) // 2])
    text = tmp_path / "text.vdb"
    text.write_bytes(b"\xa0 not a volume at all")
    vector = _vdb_with(tmp_path / "vector.vdb", [("density", "Vec3SGrid", [((0, 0, 0), (0.1, 0.1, 0.1))])])
    nan_mu = _vdb_with(tmp_path / "nan_mu.vdb", [("density", "FloatGrid", [((0, 0, 0), 0.1)]),
                                                 ("mu", "FloatGrid", [((0, 0, 0), float("nan"))])])
    far = _vdb_with(tmp_path / "far.vdb", [("density", "FloatGrid", [((0, 0, 0), 0.1), ((5000, 5000, 5000), 0.1)])])
    assert volumes.from_vdb(good).shape == (2, 1, 1)
    wide = volumes.from_vdb(far)            # two voxels 5000 apart: read sparse, not as a 5001^3 box
    assert wide.shape == (5001, 5001, 5001) and wide.active_voxels() == 2 and len(wide.origins) == 2
    for path, reason in ((truncated, "not a readable VDB"), (text, "not a readable VDB"),
                         (vector, "scalar float grid"), (nan_mu, "NaN"), (far, "need about"),
                         (tmp_path / "missing.vdb", "no such VDB file")):
        with pytest.raises(ValueError, match=reason) as info:
            volumes.from_vdb(path, budget_gb=1e-6 if path == far else 8.0)
        assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_vdb_too_large_once_read_is_refused_from_its_headers_and_only_density_and_mu_are_read(tmp_path,
                                                                                                monkeypatch):
    """OpenVDB holds a grid's tree whole once read: a 1.4 GB file of active tiles took 17-19 GB and 31-71 s before
    the budget on its blocks refused it.  The file's statistics (file_mem_bytes) now refuse it before any grid is
    read, and grids other than density and mu (a simulation's temperature) are never read."""
    from addon.core import bundled
    from addon.core.render import volumes
    ov = bundled.openvdb()
    density, temperature = ov.FloatGrid(), ov.FloatGrid()
    density.name, temperature.name = "density", "temperature"
    density.fill((0, 0, 0), (200, 200, 60), 0.1, True)
    temperature.fill((0, 0, 0), (400, 400, 100), 300.0, True)
    path = tmp_path / "tiles.vdb"
    ov.write(str(path), grids=[density, temperature])
    headers, _ = vdb.read_headers(path)
    size = headers["density"]["file_mem_bytes"]
    assert size > 0 and set(headers) == {"density", "temperature"}
    read, real = [], volumes.read_grid
    monkeypatch.setattr(volumes, "read_grid", lambda p, name: read.append(name) or real(p, name))
    with pytest.raises(ValueError, match="its grids density need about .* GiB once read") as info:
        volumes.from_vdb(path, budget_gb=0.5 * size / 2 ** 30)
    assert read == [] and str(path) in str(info.value)
    assert volumes.from_vdb(path).active_voxels() == 201 * 201 * 61
    assert read == ["density"]


def _png_header_only(path, width, height):
    """A PNG of a few dozen bytes whose header claims ``width`` x ``height`` pixels, with none."""
    import struct
    import zlib
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b""))
                     + chunk(b"IEND", b""))
    return path


def test_bad_maps_are_refused_with_one_line_naming_the_file(tmp_path):
    from addon.core import maps
    np.savez(tmp_path / "archive.npz", a=np.zeros((4, 4)))
    renamed = tmp_path / "renamed.npy"
    (tmp_path / "archive.npz").rename(renamed)
    flat = tmp_path / "flat.npy"
    np.save(flat, np.zeros((4, 4)))
    complex_map = tmp_path / "complex.npy"
    np.save(complex_map, np.zeros((4, 4), complex))
    huge = _png_header_only(tmp_path / "huge.png", 100000, 100000)
    for path, channel, reason in ((renamed, 0, "npz archive"), (flat, 3, "one channel"),
                                  (complex_map, 0, "real numbers"), (huge, 0, "100000 x 100000")):
        with pytest.raises(ValueError, match=reason) as info:
            maps.read_image(path, channel)
        assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_sizes_that_cannot_fit_in_memory_are_refused_up_front(tmp_path):
    path = tmp_path / "sky.toml"
    path.write_text("[terrain]\nfilter_radius_m = 1e9\n")
    with pytest.raises(sky_mod.SkyFileError, match="terrain.filter_radius_m"):
        sky_mod.load(path)
    scene = R.RenderScene(R.Camera(), R.Sun(), [])
    with pytest.raises(ValueError, match="200000 x 200000 needs about"):
        R.render(scene, R.RenderSettings(), 200000, 200000)


def test_sky_files_that_are_not_text_or_not_files_get_one_line_naming_them(tmp_path):
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes('name = "café"\n'.encode("latin-1"))
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    for path, reason in ((latin1, "not UTF-8 text .*save the sky file as UTF-8"), (folder, "is a folder")):
        with pytest.raises(sky_mod.SkyFileError, match=reason) as info:
            sky_mod.load(path)
        assert str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("command, suffix", [("bake", ".vdb"), ("render", ".exr")])
def test_an_output_under_a_file_is_refused_before_any_work(tmp_path, sky_files, command, suffix):
    blocker = tmp_path / "notes"
    blocker.write_text("my notes")
    out = blocker / f"sky{suffix}"
    proc = run(command, sky_files[0], "-o", out, "-q")
    assert proc.returncode == 1
    assert proc.stderr.strip() == f"error: cannot write {out}: {blocker} is a file, not a folder"
    assert blocker.read_text() == "my notes"


def test_one_genre_and_species_in_two_tables_is_refused(tmp_path):
    path = tmp_path / "sky.toml"
    path.write_text("[genres.cumulus]\ncoverage = 0.5\n[genres.cumulus_mediocris]\ncoverage = 0.5\n")
    with pytest.raises(sky_mod.SkyFileError, match="genres.cumulus_mediocris and genres.cumulus are both cumulus "
                                                   "mediocris"):
        sky_mod.load(path)
    path.write_text("[genres.cumulus]\ncoverage = 0.5\n[genres.cumulus_congestus]\ncoverage = 0.5\n")
    assert [(g.genre, g.species) for g in sky_mod.load(path).genres] == [("cumulus", "mediocris"),
                                                                       ("cumulus", "congestus")]


def test_grids_of_other_types_are_refused_and_values_out_of_range_are_clipped_with_a_warning(tmp_path):
    from addon.core.render import volumes
    for kind, value in (("BoolGrid", True), ("Int32Grid", 3)):
        path = _vdb_with(tmp_path / f"{kind}.vdb", [("density", kind, [((0, 0, 0), value)])])
        with pytest.raises(ValueError, match=f"'density' grid is a {kind}"):
            volumes.from_vdb(path)
    path = _vdb_with(tmp_path / "ranges.vdb", [("density", "FloatGrid", [((0, 0, 0), -0.5), ((1, 0, 0), 0.25)]),
                                               ("mu", "FloatGrid", [((0, 0, 0), 1.5), ((1, 0, 0), 0.5)])])
    v = volumes.from_vdb(path)
    sigma, mu = v.dense()
    assert sigma[:, 0, 0].tolist() == [0.0, 0.25] and mu[:, 0, 0].tolist() == [1.0, 0.5]
    assert len(v.warnings) == 2
    assert "1 voxels of the 'density' grid are outside 0 or above (from -0.5" in v.warnings[0]
    assert "1 voxels of the 'mu' grid are outside [0, 1]" in v.warnings[1]
    clean = volumes.from_vdb(_vdb_with(tmp_path / "clean.vdb", [("density", "FloatGrid", [((0, 0, 0), 0.1)])]))
    assert clean.warnings == []


def test_a_volume_of_fine_voxels_does_not_set_the_march_step_of_the_others(tmp_path, small_sky):
    """Each volume is marched in its own voxels: a 1 m cube of 5 cm voxels inside a 25 m stratus changes only
    the pixels that see it (before, its voxels set the step everywhere and a 64 x 48 draft took minutes)."""
    from addon.core import bundled
    from addon.core.render import volumes
    ov = bundled.openvdb()
    grid = ov.FloatGrid()
    grid.name = "density"
    grid.copyFromArray(np.full((20, 20, 20), 0.02, np.float32))
    grid.transform = ov.createLinearTransform(voxelSize=0.05)
    grid.transform.postTranslate((0.0, 0.0, 1000.0))
    ov.write(str(tmp_path / "fine.vdb"), grids=[grid])
    fine = volumes.from_vdb(tmp_path / "fine.vdb")
    stratus = volumes.from_bake(bake.bake(small_sky))
    exact = {"cloud_shadows": "exact", "air_shadows": "exact", "ground_shadows": "exact"}
    settings = R.RenderSettings(quality="draft", scattering="paper", preset_overrides=exact)
    camera = R.Camera(position=(0.0, -3000.0, 1000.0), target=(0.0, 0.0, 1000.0), focal_mm=50.0)
    alone = R.render(R.RenderScene(camera, small_sky.sun, [stratus]), settings, 32, 24).rgb
    both = R.render(R.RenderScene(camera, small_sky.sun, [stratus, fine]), settings, 32, 24).rgb
    difference = np.abs(both - alone) / np.maximum(alone, 1e-12)
    assert np.percentile(difference, 95) < 1e-6, np.percentile(difference, 95)     # rounding only
    assert np.isfinite(both).all()


def test_cumulonimbus_cells_piled_on_one_place_are_refused_before_the_bake():
    def sky_with(cells):
        return sky_mod.from_dict({"domain": {"x": [-20000.0, 20000.0], "y": [-20000.0, 20000.0],
                                             "z": [0.0, 12000.0], "voxel_size": 200.0},
                                  "genres": {"cumulonimbus": {"coverage": 1.0, "cells": cells}}})
    allowed = [[float(i), 0.0] for i in range(bake.MAX_CELL_OVERLAP)]
    assert len(bake.plan(sky_with(allowed)).cells.params) == bake.MAX_CELL_OVERLAP
    with pytest.raises(bake.BakeRefused, match=f"{bake.MAX_CELL_OVERLAP + 1} of them reach the point .* at most "
                                               f"{bake.MAX_CELL_OVERLAP} may overlap"):
        bake.plan(sky_with(allowed + [[0.0, 100.0]]))
    rng = np.random.default_rng(1)
    many = rng.uniform(-20000.0, 20000.0, (10000, 2)).tolist()
    with pytest.raises(bake.BakeRefused, match="10000 cumulonimbus cells"):
        bake.plan(sky_with(many))


def test_the_cells_reach_test_never_drops_a_point_of_the_cell():
    """cumulonimbus._beyond_reach skips the noise where no distortion can reach the cell: checked against the
    distortion evaluated independently (numpy, Blender's noise) at points all around a cell's box."""
    from addon.core import cumulonimbus as cb
    from addon.core import genres as genre_table
    from addon.core import noise
    params = genre_table.defaults("cumulonimbus", "capillatus")
    prm = genre_table.pack(params, "cumulonimbus")
    off = cb.offsets_for(3, 10, 0)
    ux, uy = 25.0, 4.0
    rng = np.random.default_rng(5)
    p = np.column_stack([rng.uniform(-20000, 24000, 200000), rng.uniform(-18000, 18000, 200000),
                         rng.uniform(params["base_m"], params["top_m"], 200000)])
    d, scale = params["distortion_m"], params["distortion_scale_m"]
    h = (p[:, 2] - params["base_m"]) / (params["top_m"] - params["base_m"])
    shift = [d * (2.0 * noise.noise_texture_points(p / scale + off[s, 0]) - 1.0) for s in range(3)]
    q = np.column_stack([p[:, 0] + shift[0], p[:, 1] + shift[1],
                         np.clip(p[:, 2] + h * shift[2], params["base_m"], params["top_m"])])
    radius = np.array([cb.profile_radius(z, prm) for z in q[:, 2]])
    t = np.clip((q[:, 2] - params["waist_m"]) / (params["top_m"] - params["waist_m"]), 0.0, None)
    drift = params["anvil_drift_s"] * t * t
    rho = np.hypot(q[:, 0] - ux * drift, q[:, 1] - uy * drift)
    outer = np.where(q[:, 2] > params["top_m"] - params["anvil_thickness_m"], params["corolla_factor"], 1.0)
    inside = rho < radius * outer
    skipped = np.array([cb._beyond_reach(x, y, z, 0.0, 0.0, ux, uy, prm) for x, y, z in p])
    assert inside.sum() > 10000 and skipped.sum() > 50000
    assert not (inside & skipped).any()


def test_work_beyond_the_memory_budget_is_refused_before_it_is_allocated(tmp_path):
    """5 km at 0.5 m once ran 72 s and then failed allocating 20 GiB.  (The renderer holds clouds sparse, as the
    bake does, so the bake's plan is the check; tests/test_sparse.py measures the renderer's memory.)"""
    import tracemalloc

    fine = sky_mod.from_dict({"domain": {"x": [-1000.0, 1000.0], "y": [-1000.0, 1000.0], "z": [0.0, 3000.0],
                                         "voxel_size": 0.5}, "genres": {"cumulus": {"coverage": 1.0}}})
    tracemalloc.start()
    with pytest.raises(bake.BakeRefused, match=r"the bake needs about 1\d\d\d\.\d\d GiB"):
        bake.plan(fine)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 0.5 * 2 ** 30, peak / 2 ** 30              # the brick masks alone would be 1 GiB
    fine.memory_budget_gb = 1e6                                 # no budget reaches past the machine
    with pytest.raises(bake.BakeRefused, match=r"more than this machine's memory \(\d+\.\d GiB\)"):
        bake.plan(fine)


def test_a_map_the_wind_carries_out_of_the_domain_is_reported():
    from addon.core import coverage
    domain = sky_mod.Domain(x=(-5000.0, 5000.0), y=(-5000.0, 5000.0), z=(0.0, 3000.0), voxel_size=250.0)
    painted = sky_mod.Coverage(source="array", array=np.ones((8, 8)))
    for shift, expect in (((0.0, 0.0), None), ((3000.0, 0.0), None),
                          ((36000.0, 0.0), "the wind has carried it 36.0 km by frame 2")):
        warnings = []
        field = coverage.sample(painted, domain, warnings=warnings, frame=2, shift=shift)
        assert (field.max() > 0) == (expect is None)
        assert (warnings == []) if expect is None else (expect in warnings[0] and "no cloud" in warnings[0])
    away = sky_mod.Coverage(source="array", array=np.ones((8, 8)), extent_x=(20000.0, 30000.0),
                            extent_y=(-5000.0, 5000.0))
    warnings = []
    coverage.sample(away, domain, warnings=warnings)
    assert "its extent does not overlap the domain" in warnings[0]
