"""The extension zip: validates, builds with the bundled wheels, installs into Blender and removes cleanly."""
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import REPO

sys.path.insert(0, str(REPO))
import dev  # noqa: E402


@pytest.fixture(scope="module")
def extension_zip(tmp_path_factory):
    out = dev.build(tmp_path_factory.mktemp("dist"))
    (zip_path,) = out.glob("multigenre_clouds-*.zip")
    return zip_path


def test_zip_bundles_the_kernel_wheels_and_no_tests(extension_zip):
    names = zipfile.ZipFile(extension_zip).namelist()
    assert any(n.startswith("wheels/numba-") for n in names)
    assert any(n.startswith("wheels/llvmlite-") for n in names)
    assert "blender_manifest.toml" in names and "addon/core/noise.py" in names
    assert "node_groups/cloud_material.py" in names
    assert {"node_groups/multigenre_clouds.blend", "node_groups/blender_assets.cats.txt"} <= set(names)
    assert not any(n.startswith(("tests/", "examples/", ".venv/", "benchmarks/")) for n in names)


def test_zip_installs_runs_and_uninstalls(extension_zip, tmp_path):
    sky = tmp_path / "sky.toml"
    sky.write_text('[domain]\nx = [-600.0, 600.0]\ny = [-600.0, 600.0]\nz = [0.0, 1500.0]\nvoxel_size = 50.0\n'
                   '[genres.stratus]\ncoverage = 1.0\n')
    proc = subprocess.run([sys.executable, REPO / "tests" / "extension_roundtrip.py", extension_zip, sky, tmp_path],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["enabled_after_install"] and report["has_operator"] and report["has_scene_settings"]
    assert report["load"] == ["FINISHED"] and report["bake"] == ["FINISHED"]
    assert (tmp_path / "zip_bake.vdb").stat().st_size > 0
    assert {"numba", "llvmlite"} <= set(report["wheels_installed"])
    # The kernel cache lies in the extension's user folder, which the manifest's permissions cover.
    cache = Path(report["kernel_cache"]).resolve()
    assert cache.is_relative_to(Path(report["user_resources"]).resolve() / "extensions"), cache
    assert "multigenre_clouds" in cache.parts
    assert report["disabled"] and not report["settings_left"] and report["classes_left"] == []
    assert not report["files_left"]
