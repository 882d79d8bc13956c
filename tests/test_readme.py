"""The README's scripting snippet, run as it stands in a fresh Blender process."""
import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

PREAMBLE = """
import os, sys
sys.path.insert(0, sys.argv[1])
import bpy, dev
dev.link_checkout_as_extension(bpy, os.environ["BLENDER_USER_RESOURCES"])   # the "dev" repository
"""
REPORT = """
from addon.core import bundled
inp = bundled.openimageio().ImageInput.open("out/sky.png")
pixels = inp.read_image("float")
x, y, z = scene.camera.matrix_world.translation
print("REPORT", x, y, z, scene.camera.data.lens, scene.render.engine, pixels.shape[1], pixels.shape[0],
      float(pixels.mean()))
print("PATHS", repr(vdbs), repr(images))
"""


def _snippet(section):
    text = (REPO / "README.md").read_text()
    body = text.split(f"## {section}\n", 1)[1]
    return re.search(r"```python\n(.*?)```", body, re.S).group(1)


def test_the_scripting_snippet_renders_the_sky_files_scene(tmp_path):
    code = _snippet("Scripting inside Blender").replace("bl_ext.user_default", "bl_ext.dev")
    (tmp_path / "examples").symlink_to(REPO / "examples")     # the snippet's paths are the repository's
    # The session's Blender user folder: the extension's files keep their paths, so numba's kernel cache (keyed
    # by source path) is used instead of a compile (70 s).
    proc = subprocess.run([sys.executable, "-c", PREAMBLE + code + REPORT, str(REPO)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    *camera, lens, engine, width, height, mean = proc.stdout.split("REPORT ")[1].splitlines()[0].split()
    assert [round(float(v)) for v in camera] == [0, -9000, 300] and float(lens) == 24.0   # quickstart's [camera]
    assert engine == "MULTIGENRE_SKY"                                        # not the startup file's EEVEE
    assert (int(width), int(height)) == (320, 180)
    assert 0.05 < float(mean) < 0.95                                         # a sky, neither black nor white
    vdbs, images = map(ast.literal_eval, proc.stdout.split("PATHS ")[1].strip().split(" ", 1))
    assert [Path(p).name for p in vdbs] == ["sky.vdb"] and Path(vdbs[0]).is_file()
    assert images == [str(tmp_path / "out" / "sky.png")]
    # The saved sky file loads as the same sky (its camera and genres) from the command line's core.
    from addon.core import sky as sky_mod
    saved = sky_mod.load(tmp_path / "out" / "my_sky.toml")
    original = sky_mod.load(REPO / "examples" / "quickstart.toml")
    assert [(g.genre, g.params, g.density) for g in saved.genres] == \
        [(g.genre, g.params, g.density) for g in original.genres]       # 0.45, not float32's 0.44999998
    assert saved.camera.position == pytest.approx(original.camera.position)
    for vdb in Path(os.environ["BLENDER_USER_RESOURCES"]).rglob("sky.vdb"):
        if "unsaved_bakes" in vdb.parts:
            vdb.unlink()                                 # the snippet's bake, in the unsaved file's folder
