"""The command line: success with a progress line, and one-line reasons for bad input."""
import subprocess
import sys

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


def test_help_documents_every_subcommand():
    proc = run("--help")
    assert proc.returncode == 0 and "bake" in proc.stdout
    proc = run("bake", "--help")
    assert proc.returncode == 0
    for option in ("--output", "--memory-budget", "--quiet"):
        assert option in proc.stdout
