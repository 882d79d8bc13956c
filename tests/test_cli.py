"""The command line: success with a progress line, and one-line reasons for bad input."""
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO


def run(*args):
    return subprocess.run([sys.executable, "-m", "addon", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=600)


def test_bake_writes_a_vdb_with_progress(tmp_path):
    sky = tmp_path / "sky.toml"
    sky.write_text('seed = 2\n[domain]\nx = [-800.0, 800.0]\ny = [-800.0, 800.0]\nz = [0.0, 2000.0]\n'
                   'voxel_size = 50.0\n[genres.stratus]\ncoverage = 1.0\n')
    out = tmp_path / "sky.vdb"
    proc = run("bake", sky, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "baking" in proc.stderr and "100.0%" in proc.stderr and "wrote" in proc.stderr
    assert out.stat().st_size > 0


def _last_line(text):
    return [line for line in text.strip().splitlines() if line.strip()][-1]


@pytest.mark.parametrize("content, expect", [
    ("[domain]\nvoxel_size = 0.1\n", "domain.voxel_size"),
    ("[genres.cumulus]\ncoverage = 2\n", "genres.cumulus.coverage"),
    ("seed = \n", "not valid TOML"),
    ("", "nothing to bake"),                      # an empty sky file no longer writes an empty VDB
])
def test_bad_sky_files_exit_nonzero_with_one_line(tmp_path, content, expect):
    sky = tmp_path / "bad.toml"
    sky.write_text(content)
    proc = run("bake", sky, "-o", tmp_path / "x.vdb")
    assert proc.returncode != 0
    assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("error:")
    assert expect in proc.stderr
    assert not (tmp_path / "x.vdb").exists()


def test_bad_arguments(tmp_path):
    assert run("bake", tmp_path / "missing.toml", "-o", tmp_path / "x.vdb").returncode == 1
    proc = run("bake", REPO / "examples" / "quickstart.toml", "-o", tmp_path / "x.png")
    assert proc.returncode == 2 and "must end in .vdb" in proc.stderr
    proc = run("bake", REPO / "examples" / "quickstart.toml", "-o", tmp_path / "x.vdb", "--memory-budget", "0.00001")
    assert proc.returncode == 1 and "memory budget" in _last_line(proc.stderr)
    proc = run("frobnicate")
    assert proc.returncode == 2


def test_frames_outside_the_animation_are_refused(tmp_path):
    sky = tmp_path / "sky.toml"
    sky.write_text('[animation]\nframe_start = 1\nframe_end = 3\n[domain]\nx = [-800.0, 800.0]\n'
                   'y = [-800.0, 800.0]\nz = [0.0, 2000.0]\nvoxel_size = 100.0\n[genres.stratus]\ncoverage = 1.0\n')
    for command, out in (("bake", "sky_####.vdb"), ("render", "sky_####.png")):
        proc = run(command, sky, "--frames", "2-40", "-o", tmp_path / out)
        assert proc.returncode == 1
        assert "outside the sky's [animation] frames 1-3" in _last_line(proc.stderr)
    assert not list(tmp_path.glob("sky_*"))


def test_help_documents_every_subcommand():
    proc = run("--help")
    assert proc.returncode == 0 and "bake" in proc.stdout
    proc = run("bake", "--help")
    assert proc.returncode == 0
    for option in ("--output", "--memory-budget", "--quiet"):
        assert option in proc.stdout


def test_render_writes_png_and_exr(tmp_path):
    sky = tmp_path / "sky.toml"
    sky.write_text('seed = 2\n[domain]\nx = [-800.0, 800.0]\ny = [-800.0, 800.0]\nz = [0.0, 2000.0]\n'
                   'voxel_size = 50.0\n[genres.stratus]\ncoverage = 1.0\n'
                   '[camera]\nposition = [0.0, -1500.0, 100.0]\ntarget = [0.0, 0.0, 500.0]\n')
    for suffix in (".png", ".exr"):
        out = tmp_path / f"sky{suffix}"
        proc = run("render", sky, "-o", out, "--width", 32, "--height", 24, "--quality", "draft",
                   "--mode", "simplified")
        assert proc.returncode == 0, proc.stderr
        assert "rendering" in proc.stderr and out.stat().st_size > 0
    from addon.core import bundled
    img = bundled.openimageio().ImageInput.open(str(tmp_path / "sky.exr"))
    spec = img.spec()
    assert (spec.width, spec.height) == (32, 24)
    names = list(spec.channelnames)
    assert set(names) == {"R", "G", "B", "A", "cloud_transmittance", "depth"}
    pixels = np.asarray(img.read_image(0, 0, 0, len(names), "float")).reshape(24, 32, len(names))
    img.close()
    t = pixels[..., names.index("cloud_transmittance")]
    assert t.min() >= 0 and t.max() <= 1 and t.min() < 1        # the camera looks through the stratus
    assert np.isfinite(pixels[..., :3]).all() and pixels[..., :3].mean() > 0


def test_render_bad_arguments(tmp_path):
    sky = REPO / "examples" / "quickstart.toml"
    proc = run("render", sky, "-o", tmp_path / "x.jpg")
    assert proc.returncode == 2 and "must end in .exr or .png" in proc.stderr
    proc = run("render", sky, "-o", tmp_path / "x.png", "--width", "0")
    assert proc.returncode == 2 and "at least 1" in proc.stderr
    proc = run("render", sky, "-o", tmp_path / "x.png", "--quality", "ultra")
    assert proc.returncode == 2
    bad = tmp_path / "bad.toml"
    bad.write_text('[camera]\nposition = [0, 0, 0]\ntarget = [0, 0, 0]\n')
    proc = run("render", bad, "-o", tmp_path / "x.png")
    assert proc.returncode == 1 and "camera.target" in proc.stderr


def test_render_accepts_an_existing_vdb(tmp_path):
    sky = tmp_path / "sky.toml"
    sky.write_text('[domain]\nx = [-800.0, 800.0]\ny = [-800.0, 800.0]\nz = [0.0, 2000.0]\nvoxel_size = 50.0\n'
                   '[genres.stratus]\ncoverage = 1.0\n')
    assert run("bake", sky, "-o", tmp_path / "clouds.vdb").returncode == 0
    only_vdb = tmp_path / "from_vdb.toml"
    only_vdb.write_text('[domain]\nx = [-800.0, 800.0]\ny = [-800.0, 800.0]\nz = [0.0, 2000.0]\n'
                        '[[volumes]]\npath = "clouds.vdb"\n'
                        '[camera]\nposition = [0.0, -1500.0, 100.0]\ntarget = [0.0, 0.0, 500.0]\n')
    proc = run("render", only_vdb, "-o", tmp_path / "v.exr", "--width", 16, "--height", 12, "--quality", "draft")
    assert proc.returncode == 0, proc.stderr
    missing = tmp_path / "missing.toml"
    missing.write_text('[[volumes]]\npath = "nope.vdb"\n')
    proc = run("render", missing, "-o", tmp_path / "m.png")
    assert proc.returncode == 1 and "volumes[0].path" in proc.stderr
