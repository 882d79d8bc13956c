"""The progressive viewport preview: low resolution first, refined while the view stays still.

Everything but the last few lines of ``draw`` runs without a GPU and is tested headless."""
import numpy as np

from ...core import sky as sky_mod
from ...core.render import renderer as R
from . import export

LEVELS = (8, 4, 2)      # downscale factors, coarse to fine


def view_camera(context, width, height, metres_per_unit):
    """A render camera from the 3D view's own view matrix (perspective views)."""
    rv3d = context.region_data
    m = np.array(rv3d.view_matrix.inverted())
    lens = context.space_data.lens
    return sky_mod.Camera(position=tuple(m[:3, 3] * metres_per_unit),
                          rotation=m[:3, :3] / np.linalg.norm(m[:3, :3], axis=0), focal_mm=lens, sensor_mm=72.0,
                          clip=(0.0, context.space_data.clip_end * metres_per_unit))


class Session:
    def __init__(self):
        self.scene = None
        self.settings = None
        self.level = 0
        self.pixels = None
        self.key = None

    def update(self, context, depsgraph):
        scene = depsgraph.scene
        self.settings = export.settings(scene)
        self.settings.quality = "draft"
        self.scene = R.RenderScene(None, export.sun(scene, depsgraph), export.volumes(scene, depsgraph))
        self.level = 0
        self.key = None

    def step(self, camera, width, height):
        """Render the next refinement; returns the RGBA float image (height, width, 4) to show, or None when done."""
        if self.scene is None or self.level >= len(LEVELS):
            return None
        factor = LEVELS[self.level]
        w, h = max(1, width // factor), max(1, height // factor)
        self.scene.camera = camera
        out = R.render(self.scene, self.settings, w, h)
        img = np.ones((h, w, 4), np.float32)
        img[..., :3] = out.rgb
        self.pixels = np.repeat(np.repeat(img, factor, axis=0), factor, axis=1)[:height, :width]
        if self.pixels.shape[:2] != (height, width):
            pad = np.ones((height, width, 4), np.float32)
            pad[:self.pixels.shape[0], :self.pixels.shape[1]] = self.pixels
            self.pixels = pad
        self.level += 1
        return self.pixels

    def draw(self, engine, context, depsgraph):
        """Draw the latest preview; returns True while refinements remain."""
        region = context.region
        camera = view_camera(context, region.width, region.height, export.metres_per_unit(depsgraph.scene))
        key = (tuple(np.round(camera.position, 3)), tuple(np.round(camera.rotation, 4).ravel()))
        if key != self.key:
            self.key, self.level = key, 0
        pixels = self.step(camera, region.width, region.height)
        if pixels is None:
            pixels = self.pixels
        if pixels is not None:
            _draw_pixels(engine, depsgraph.scene, pixels)
        return self.level < len(LEVELS)


def _draw_pixels(engine, scene, pixels):
    import gpu
    from gpu_extras.presets import draw_texture_2d
    h, w = pixels.shape[:2]
    texture = gpu.types.GPUTexture((w, h), format="RGBA16F",
                                   data=gpu.types.Buffer("FLOAT", w * h * 4, pixels.ravel()))
    gpu.state.blend_set("ALPHA_PREMULT")
    engine.bind_display_space_shader(scene)
    draw_texture_2d(texture, (0, 0), w, h)
    engine.unbind_display_space_shader()
    gpu.state.blend_set("NONE")
