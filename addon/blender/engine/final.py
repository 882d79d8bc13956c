"""Final renders (F12, animation, headless): bands of rows, written into the render result as they finish."""
import contextlib
import traceback

import numba
import numpy as np

from ...core.render import renderer as R
from .. import first_run
from . import export

PASSES = (("Cloud Transmittance", 1, "X", "VALUE"), ("Depth", 1, "Z", "VALUE"))


def _size(scene):
    r = scene.render
    return int(r.resolution_x * r.resolution_percentage / 100), int(r.resolution_y * r.resolution_percentage / 100)


def _fail(engine, exc):
    """Any failure is the render's error (Blender's report; a headless render fails), never a black frame."""
    if not isinstance(exc, ValueError):         # a bad setting says what to change; anything else, where
        traceback.print_exc()
    message = str(exc) if isinstance(exc, ValueError) else f"the render failed: {type(exc).__name__}: {exc}"
    engine.report({"ERROR"}, message)
    engine.error_set(message)


@contextlib.contextmanager
def render_threads(scene):
    """Blender's render thread setting (Render Properties > Performance > Threads): Fixed N runs the kernels on
    N threads (at most the cores numba started with); Auto-detect on all of them."""
    before = numba.get_num_threads()
    r = scene.render
    if r.threads_mode == "FIXED":
        numba.set_num_threads(max(1, min(r.threads, numba.config.NUMBA_NUM_THREADS)))
    try:
        yield numba.get_num_threads()
    finally:
        numba.set_num_threads(before)


def render(engine, depsgraph):
    scene = depsgraph.scene
    width, height = _size(scene)
    try:
        render_scene = export.render_scene(scene, depsgraph, width, height)
        settings = export.settings(scene)
        settings.check()
    except Exception as exc:
        _fail(engine, exc)
        return
    for warning in (w for v in render_scene.volumes for w in v.warnings):
        engine.report({"WARNING"}, warning)
    others = export.unrendered_lights(depsgraph)
    if others:
        engine.report({"WARNING"}, f"Not rendered (the engine renders one sun): {', '.join(others)}")
    layer = depsgraph.view_layer.name

    def on_tile(row0, row1, rgb, trans, depth):
        result = engine.begin_result(0, row0, width, row1 - row0, layer=layer)
        passes = result.layers[0].passes
        rgba = np.ones((row1 - row0, width, 4), np.float32)
        rgba[..., :3] = rgb[row0:row1]
        passes["Combined"].rect.foreach_set(rgba.ravel())
        if "Cloud Transmittance" in passes:
            passes["Cloud Transmittance"].rect.foreach_set(trans[row0:row1].astype(np.float32).ravel())
        if "Depth" in passes:
            d = np.where(np.isfinite(depth[row0:row1]), depth[row0:row1] / export.metres_per_unit(scene), 1.0e10)
            passes["Depth"].rect.foreach_set(d.astype(np.float32).ravel())
        engine.end_result(result)

    def progress(fraction):
        engine.update_progress(fraction)
        engine.update_stats("", f"Multigenre Clouds | {fraction * 100:.0f}%")

    notice = first_run.announce(engine.report)
    if notice:
        engine.update_stats("", f"Multigenre Clouds | {notice}")
    try:
        with render_threads(scene):
            out = R.render(render_scene, settings, width, height, progress=progress,
                           should_cancel=engine.test_break, tile_rows=32, on_tile=on_tile)
    except Exception as exc:
        _fail(engine, exc)
        return
    engine.update_stats("", f"Multigenre Clouds | {out.stats['seconds']:.1f} s")
