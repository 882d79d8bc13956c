#!/usr/bin/env python3.11
"""Project set-up and tasks.  Every command creates or reuses the virtual environment in .venv/.

    python3.11 dev.py run      bake and render the bundled example sky headless (out/quickstart.vdb, .png)
    python3.11 dev.py test     run the linter (ruff) and the test suite
    python3.11 dev.py build    build the installable extension zips into dist/, one per platform (downloads
                               the bundled wheels)
    python3.11 dev.py bench    run the bake benchmark (benchmarks/bake.py)
    python3.11 dev.py assets   write the node-group asset library node_groups/multigenre_clouds.blend
"""
import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
PYTHON = VENV / "bin" / "python"
REQUIREMENTS = ROOT / "requirements.txt"
STAMP = VENV / ".requirements.sha256"
WHEELS = ROOT / "wheels"


def ensure_venv():
    if sys.version_info[:2] != (3, 11):
        sys.exit(f"dev.py needs Python 3.11 (bpy 5.0.1 is built for it), this is {sys.version.split()[0]}")
    if not PYTHON.exists():
        print("creating .venv", flush=True)
        venv.create(VENV, with_pip=True)
    want = hashlib.sha256(REQUIREMENTS.read_bytes()).hexdigest()
    if not STAMP.exists() or STAMP.read_text().strip() != want:
        print("installing requirements into .venv (bpy is about 370 MB the first time)", flush=True)
        subprocess.run([PYTHON, "-m", "pip", "install", "--disable-pip-version-check", "-q", "-r", REQUIREMENTS],
                       check=True)
        STAMP.write_text(want)


def run_python(*args):
    return subprocess.run([PYTHON, *map(str, args)], cwd=ROOT).returncode


def manifest():
    import tomllib
    with open(ROOT / "blender_manifest.toml", "rb") as f:
        return tomllib.load(f)


def manifest_wheels():
    return [ROOT / w for w in manifest()["wheels"]]


def fetch_wheels():
    """Download the wheels the manifest lists (CPython 3.11, each for its platform) unless they are there."""
    for wheel in manifest_wheels():
        if wheel.exists():
            continue
        name, version, *_, platform_tag = wheel.stem.split("-")
        platform = [] if platform_tag == "any" else ["--platform", platform_tag.split(".")[-1]]
        subprocess.run([PYTHON, "-m", "pip", "download", "--disable-pip-version-check", "-q", "--no-deps",
                        "--only-binary=:all:", *platform, "--python-version", "3.11", "-d", WHEELS,
                        f"{name}=={version}"], check=True)


def blender_ext():
    """Blender's extension validator and builder, shipped inside the bpy wheel (runs under plain Python)."""
    found = sorted(VENV.glob("lib/python3.11/site-packages/bpy/*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        sys.exit("blender_ext.py not found in .venv's bpy")
    return found[-1]


def build(out_dir=ROOT / "dist"):
    """Validate the extension and write one zip per platform of the manifest into ``out_dir``, each with that
    platform's wheels (Blender's ``extension build --split-platforms``); each zip is validated again."""
    fetch_wheels()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tool = blender_ext()
    subprocess.run([PYTHON, tool, "validate", ROOT], check=True)
    subprocess.run([PYTHON, tool, "build", "--split-platforms", "--source-dir", ROOT, "--output-dir", out_dir],
                   check=True)
    for archive in sorted(out_dir.glob("multigenre_clouds-*.zip")):
        subprocess.run([PYTHON, tool, "validate", archive], check=True, stdout=subprocess.DEVNULL)
    return out_dir


def link_checkout_as_extension(bpy, user_resources):
    """Inside a bpy session: link this checkout into a local extensions repository ("dev") and enable it as
    ``bl_ext.dev.multigenre_clouds`` (used by the headless examples and the tests).  Its kernels go to the kernel
    cache of the command line rather than to ``user_resources``, which these sessions throw away, so that the
    next session loads them instead of compiling them again."""
    try:
        from addon.core import cache_root
        os.environ.setdefault("MULTIGENRE_CACHE_DIR", str(cache_root()))
    except ImportError:         # a Blender binary before the extension has installed its wheels: its own folder
        pass
    repo_dir = Path(user_resources) / "dev_extensions"
    repo_dir.mkdir(parents=True, exist_ok=True)
    link = repo_dir / "multigenre_clouds"
    if not link.exists():
        link.symlink_to(ROOT, target_is_directory=True)
    if "dev" not in {r.module for r in bpy.context.preferences.extensions.repos}:
        bpy.context.preferences.extensions.repos.new(name="dev", module="dev", custom_directory=str(repo_dir),
                                                     source="USER")
    bpy.ops.preferences.addon_enable(module="bl_ext.dev.multigenre_clouds")


def write_assets():
    """Inside the venv: build the node groups and write node_groups/multigenre_clouds.blend."""
    import tempfile
    if "BLENDER_USER_RESOURCES" not in os.environ:
        os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="multigenre-assets-")
        import atexit
        import shutil
        atexit.register(shutil.rmtree, os.environ["BLENDER_USER_RESOURCES"], True)
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    link_checkout_as_extension(bpy, os.environ["BLENDER_USER_RESOURCES"])
    library = __import__("bl_ext.dev.multigenre_clouds.node_groups.library", fromlist=["library"])
    print(f"wrote {library.write()}")
    return 0


def main(argv):
    command = argv[0] if argv else ""
    if command == "_assets":
        return write_assets()
    if command not in ("run", "test", "build", "bench", "assets"):
        sys.exit(__doc__)
    ensure_venv()
    os.chdir(ROOT)
    if command == "run":
        return run_python("examples/bake_and_render.py", "examples/quickstart.toml", "out")
    if command == "test":
        lint = run_python("-m", "ruff", "check", "--output-format", "concise", ".")
        if lint != 0:
            print("the linter found the problems above (python3.11 dev.py test runs it before the tests)")
            return lint
        return run_python("-m", "pytest", "-q", "tests", *argv[1:])
    if command == "build":
        build()
        return 0
    if command == "assets":
        return run_python(str(ROOT / "dev.py"), "_assets")
    return run_python("benchmarks/bake.py", *argv[1:])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
