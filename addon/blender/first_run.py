"""The kernels' first compile inside Blender: said when it happens, and started in the background on enable.

Enabling the extension in Blender's interface with an empty kernel cache starts a background Blender that runs
``core.warm_up`` (about 90 s on 2 cores), so that the first bake and render load the kernels instead of
compiling them.  Background Blenders (farms, scripts) do not start one: ``python -m addon compile`` or
``blender -c multigenre_clouds compile`` does it there."""
import subprocess
import sys

import bpy

from ..core import warm_up

_started = []


def notice():
    """The first-compile notice as a sentence, or None once this version's kernels are cached."""
    text = warm_up.notice()
    return text[:1].upper() + text[1:] if text else None


def announce(report):
    """Say, before the wait, that the kernels are compiling: ``report`` (an operator's or the engine's), and on
    stderr in a background Blender, where reports are printed only when the operator ends."""
    text = notice()
    if text:
        report({"INFO"}, text)
        if bpy.app.background:
            print(f"note: {text}", file=sys.stderr, flush=True)
    return text


def start_background_compile():
    """A background Blender compiling the kernels, when this is Blender's interface and the cache is empty."""
    if bpy.app.background or not bpy.app.binary_path or _started or warm_up.notice() is None:
        return None
    package = __package__.rpartition(".addon.")[0]
    code = f"import importlib; importlib.import_module({package + '.addon.core.warm_up'!r}).run()"
    _started.append(subprocess.Popen([bpy.app.binary_path, "--background", "-noaudio", "--python-expr", code],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    return _started[-1]


def register():
    start_background_compile()


def unregister():
    pass
