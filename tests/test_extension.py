"""The extension zips: one per platform, each validated with its platform's wheels; the one for this machine
installs into Blender, works and removes cleanly."""
import json
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from conftest import REPO

sys.path.insert(0, str(REPO))
import dev  # noqa: E402

# Blender's platform names and the wheel platform tags that belong to them.
PLATFORM_TAGS = {"linux_x64": "x86_64", "linux_arm64": "aarch64", "windows_x64": "win_amd64",
                 "macos_arm64": "macosx_12_0_arm64", "macos_x64": "macosx_10_15_x86_64"}


@pytest.fixture(scope="module")
def extension_zips(tmp_path_factory):
    out = dev.build(tmp_path_factory.mktemp("dist"))      # also validates each zip with Blender's tool
    return {p.stem.split("-")[-1]: p for p in out.glob("multigenre_clouds-*.zip")}


@pytest.fixture(scope="module")
def extension_zip(extension_zips):
    return extension_zips["linux_x64"]


def test_one_zip_per_platform_each_with_its_own_wheels(extension_zips):
    assert set(extension_zips) == set(PLATFORM_TAGS)
    for platform, path in extension_zips.items():
        names = zipfile.ZipFile(path).namelist()
        wheels = sorted(n.split("/")[1].split("-")[0] + " " + n.split("-")[-1].removesuffix(".whl")
                        for n in names if n.startswith("wheels/"))
        tag = PLATFORM_TAGS[platform]
        assert [w.split()[0] for w in wheels] == ["llvmlite", "miepython", "numba", "tomli_w"], (platform, wheels)
        for w in wheels:
            name, tags = w.split()
            assert tags == "any" if name in ("miepython", "tomli_w") else tags.endswith(tag), (platform, w)
        manifest = tomllib.loads(zipfile.ZipFile(path).read("blender_manifest.toml").decode())
        assert manifest["build"]["generated"]["platforms"] == [platform.replace("_", "-")]  # offered only there


def test_zip_bundles_the_kernel_wheels_and_no_tests(extension_zip):
    names = zipfile.ZipFile(extension_zip).namelist()
    assert any(n.startswith("wheels/numba-") for n in names)
    assert any(n.startswith("wheels/llvmlite-") for n in names)
    assert "blender_manifest.toml" in names and "addon/core/noise.py" in names
    assert "node_groups/cloud_material.py" in names
    assert {"node_groups/multigenre_clouds.blend", "node_groups/blender_assets.cats.txt"} <= set(names)
    assert not any(n.startswith(("tests/", ".venv/", "benchmarks/")) for n in names)
    # The example skies are the presets (with the cold front's maps); the example scripts stay out.
    assert {"examples/mixed_sky.toml", "examples/cold_front/cold_front.toml", "examples/cold_front/maps/cirrus.png",
            "examples/genres/stratus.toml"} <= set(names)
    assert not any(n.startswith("examples/") and n.endswith((".py", ".js", ".sh")) for n in names)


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
    assert {"numba", "llvmlite", "miepython", "tomli_w"} <= set(report["wheels_installed"])
    assert report["miepython"] and report["version"] == dev.manifest()["version"]
    assert report["preset_genres"] == 7
    # The kernel cache lies in the extension's user folder, which the manifest's permissions cover.
    cache = Path(report["kernel_cache"]).resolve()
    assert cache.is_relative_to(Path(report["user_resources"]).resolve() / "extensions"), cache
    assert "multigenre_clouds" in cache.parts
    assert report["kernel_files"] > 0 and not report["numba_cache_dir"]     # numba's own setting left alone
    assert report["disabled"] and not report["settings_left"] and report["classes_left"] == []
    assert not report["files_left"]
