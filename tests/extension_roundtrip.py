"""Run in a fresh process by test_extension.py: install the built zip, enable, bake, disable, remove."""
import atexit
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="multigenre-zip-")
os.environ.pop("MULTIGENRE_CACHE_DIR", None)       # the extension must choose its own folder
atexit.register(shutil.rmtree, os.environ["BLENDER_USER_RESOURCES"], True)
import bpy  # noqa: E402

zip_path, sky_path, out_dir = map(Path, sys.argv[1:4])
report = {}
bpy.ops.wm.read_factory_settings(use_empty=True)
repo = next(r for r in bpy.context.preferences.extensions.repos if r.module == "user_default")
bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo=repo.module, enable_on_install=True)
module = f"bl_ext.{repo.module}.multigenre_clouds"
report["enabled_after_install"] = module in bpy.context.preferences.addons
report["has_operator"] = hasattr(bpy.ops.multigenre, "bake")
report["has_scene_settings"] = hasattr(bpy.types.Scene, "multigenre_sky")
report["load"] = sorted(bpy.ops.multigenre.load_sky(filepath=str(sky_path)))
bpy.context.scene.multigenre_sky.output_path = str(out_dir / "zip_bake.vdb")
report["bake"] = sorted(bpy.ops.multigenre.bake())
site = Path(os.environ["BLENDER_USER_RESOURCES"]) / "extensions" / ".local" / "lib" / "python3.11" / "site-packages"
report["wheels_installed"] = sorted(p.name for p in site.iterdir()) if site.exists() else []
import miepython  # noqa: E402  (exact Mie needs it: bundled, so that phase is not an error in a zip)
import numba  # noqa: E402  (the bundled wheel, imported by the extension)

report["miepython"] = miepython.__version__
clouds = __import__(module, fromlist=["load_sky"])          # the scripting API at the package's root
report["version"] = clouds.__version__
front = Path(repo.directory) / "multigenre_clouds" / "examples" / "cold_front" / "cold_front.toml"
report["preset_genres"] = len(clouds.load_sky(front).genres)      # a shipped preset, with its maps

report["kernel_cache"] = str(__import__(module + ".addon.core", fromlist=["_"]).KERNEL_CACHE)
report["numba_cache_dir"] = numba.config.CACHE_DIR           # numba's own setting, which other add-ons share
report["kernel_files"] = len(list(Path(report["kernel_cache"]).rglob("*.nbi")))
report["user_resources"] = os.environ["BLENDER_USER_RESOURCES"]
bpy.ops.preferences.addon_disable(module=module)
report["disabled"] = module not in bpy.context.preferences.addons
report["settings_left"] = hasattr(bpy.types.Scene, "multigenre_sky")
report["classes_left"] = [n for n in dir(bpy.types) if n.startswith("MULTIGENRE_")]
bpy.ops.extensions.package_uninstall(repo_index=list(bpy.context.preferences.extensions.repos).index(repo),
                                     pkg_id="multigenre_clouds")
report["files_left"] = (Path(repo.directory) / "multigenre_clouds").exists()
(out_dir / "report.json").write_text(json.dumps(report))
