"""Render a scene: per-frame precomputation (L_sun^cl, the ambient A, the shadow volume), then tiles of rows.

Everything is in double precision and in the model's frame (metres, z up from sea level).
"""
import functools
import math
import time
import tomllib
from dataclasses import dataclass, field

import numpy as np

from . import atmosphere as atm
from . import integrator as it
from . import phase as ph
from . import volumes as vol
from ..genres import DATA_DIR

MODES = ("full", "simplified")
MAX_SHADOW_COARSENING = 2.0


@functools.cache
def quality_presets():
    with open(DATA_DIR / "quality.toml", "rb") as f:
        return tomllib.load(f)


@dataclass
class Camera:
    position: tuple = (0.0, 0.0, 2.0)
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))   # world from camera; camera looks down -z
    type: str = "perspective"                                         # perspective | equirectangular
    focal_mm: float = 35.0
    sensor_mm: float = 36.0
    sensor_fit: str = "AUTO"                                          # AUTO | HORIZONTAL | VERTICAL
    shift: tuple = (0.0, 0.0)
    clip_start: float = 0.0
    clip_end: float = 1.0e7

    @classmethod
    def look_at(cls, position, target, **kw):
        forward = np.asarray(target, float) - np.asarray(position, float)
        forward /= np.linalg.norm(forward)
        up = np.array([0.0, 0.0, 1.0])
        if abs(forward @ up) > 0.999:
            up = np.array([0.0, 1.0, 0.0])
        right = np.cross(forward, up)
        right /= np.linalg.norm(right)
        true_up = np.cross(right, forward)
        return cls(position=tuple(map(float, position)), rotation=np.stack([right, true_up, -forward], axis=1), **kw)

    def vector(self, width, height):
        if self.type not in ("perspective", "equirectangular"):
            raise ValueError(f"camera type must be 'perspective' or 'equirectangular', got {self.type!r}")
        if not self.focal_mm > 0 or not self.sensor_mm > 0:
            raise ValueError("camera focal length and sensor size must be above 0")
        fit = self.sensor_fit
        if fit == "AUTO":
            fit = "HORIZONTAL" if width >= height else "VERTICAL"
        v = np.zeros(it.N_CAMERA)
        v[it.C_POS:it.C_POS + 3] = self.position
        v[it.C_ROT:it.C_ROT + 9] = np.asarray(self.rotation, float).ravel()
        v[it.C_TYPE] = it.EQUIRECTANGULAR if self.type == "equirectangular" else it.PERSPECTIVE
        v[it.C_SCALE] = self.sensor_mm / self.focal_mm
        v[it.C_SHIFT_X], v[it.C_SHIFT_Y] = self.shift
        v[it.C_FIT] = 0 if fit == "HORIZONTAL" else 1
        v[it.C_CLIP_START], v[it.C_CLIP_END] = self.clip_start, self.clip_end
        return v


@dataclass
class Sun:
    elevation_deg: float = 35.0
    azimuth_deg: float = 135.0      # clockwise from +y towards +x
    irradiance: float = 1.0         # at the top of the atmosphere
    color: tuple = (1.0, 1.0, 1.0)
    angular_radius: float = atm.SUN_ANGULAR_RADIUS

    def direction(self):
        el, az = math.radians(self.elevation_deg), math.radians(self.azimuth_deg)
        return np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])

    def vector(self):
        solid_angle = 2.0 * math.pi * (1.0 - math.cos(self.angular_radius))
        return np.concatenate([self.direction(), [math.cos(self.angular_radius), solid_angle]])


@dataclass
class RenderSettings:
    mode: str = "full"
    quality: str = "default"
    phase: ph.Phase = field(default_factory=ph.Phase)
    atmosphere: bool = True
    ambient: bool = True
    clouds: bool = True
    ground: bool = True
    sun_disk: bool = True
    ground_albedo: tuple = (0.1, 0.1, 0.1)
    preset_overrides: dict = field(default_factory=dict)   # replace entries of the quality preset (tests, studies)
    procedural: bool = False        # evaluate sigma and mu from the model at every sample, not from the grids

    def preset(self):
        preset = dict(quality_presets()[self.quality])
        unknown = set(self.preset_overrides) - set(preset)
        if unknown:
            raise ValueError(f"unknown quality settings {sorted(unknown)} (known: {', '.join(preset)})")
        preset.update(self.preset_overrides)
        return preset

    def check(self):
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.quality not in quality_presets():
            raise ValueError(f"quality must be one of {', '.join(quality_presets())}, got {self.quality!r}")


@dataclass
class Terrain:
    """A height field in metres: heights[r, c], row 0 along y = y1 (a map's top edge), column 0 along x = x0."""
    heights: np.ndarray
    x: tuple
    y: tuple

    def frame(self):
        h = np.asarray(self.heights, float)
        if h.ndim != 2 or min(h.shape) < 2 or not np.isfinite(h).all():
            raise ValueError("terrain heights must be a finite 2-D map of at least 2 x 2")
        return np.array([self.x[0], self.y[0], self.x[1], self.y[1], h.min(), h.max() + 1e-3, 1.0])


@dataclass
class RenderScene:
    camera: Camera
    sun: Sun
    volumes: list = field(default_factory=list)
    terrain: Terrain = None
    procedural: tuple = None        # the clouds' model (procedural.pack), for renders with settings.procedural


@dataclass
class RenderOutput:
    rgb: np.ndarray             # (H, W, 3) linear radiance, rows bottom to top
    transmittance: np.ndarray   # (H, W) cloud transmittance along the view ray
    depth: np.ndarray           # (H, W) metres to the surface or to where clouds become opaque; inf for none
    stats: dict


def _upsample(image, width, height):
    """Bilinear resampling of a (h, w, ...) image to (height, width, ...), pixel centres aligned."""
    h, w = image.shape[:2]
    y = np.clip((np.arange(height) + 0.5) * h / height - 0.5, 0, h - 1)
    x = np.clip((np.arange(width) + 0.5) * w / width - 0.5, 0, w - 1)
    y0, x0 = np.minimum(y.astype(int), h - 2 if h > 1 else 0), np.minimum(x.astype(int), w - 2 if w > 1 else 0)
    y1, x1 = np.minimum(y0 + 1, h - 1), np.minimum(x0 + 1, w - 1)
    fy, fx = (y - y0).reshape(-1, 1), (x - x0).reshape(1, -1)
    if image.ndim == 3:
        fy, fx = fy[..., None], fx[..., None]
    top = image[y0][:, x0] * (1 - fx) + image[y0][:, x1] * fx
    bottom = image[y1][:, x0] * (1 - fx) + image[y1][:, x1] * fx
    return top * (1 - fy) + bottom * fy


def _render_subsampled(scene, settings, width, height, scale, progress, should_cancel, on_tile):
    """Render one ray per scale x scale pixels and resample bilinearly (depth: nearest), for fast previews."""
    low = RenderSettings(**{**vars(settings), "preset_overrides": {**settings.preset_overrides, "pixel_step": 1}})
    w, h = -(-width // scale), -(-height // scale)
    out = render(scene, low, w, h, progress=progress, should_cancel=should_cancel)
    rgb = _upsample(out.rgb, width, height)
    trans = _upsample(out.transmittance, width, height)
    rows = np.minimum((np.arange(height) * h) // height, h - 1)
    cols = np.minimum((np.arange(width) * w) // width, w - 1)
    depth = out.depth[rows][:, cols]
    if on_tile is not None:
        on_tile(0, height, rgb, trans, depth)
    stats = dict(out.stats, width=width, height=height, pixel_step=scale)
    return RenderOutput(rgb, trans, depth, stats)


@functools.cache
def _lut():
    return atm.transmittance_lut()


def fibonacci_directions(n, upper_only=False):
    k = np.arange(n) + 0.5
    z = (1.0 - k / n) if upper_only else (1.0 - 2.0 * k / n)
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


SHADOW_KEYS = ("cloud_shadows", "air_shadows", "ground_shadows")


def shadow_volume(packed, sun, preset, proc):
    """The light-space shadow volume of the clouds: cloud transmittance towards the sun on a grid whose columns
    are sun rays (so each column is integrated exactly, with no smearing between columns)."""
    w = np.asarray(sun, float)
    a = np.array([0.0, 0.0, 1.0]) if abs(w[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(a, w)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    corners = np.array([[x, y, z] for x in (packed.box_min[0], packed.box_max[0])
                        for y in (packed.box_min[1], packed.box_max[1]) for z in (packed.box_min[2], packed.box_max[2])])
    cell = preset["shadow_voxels"] * packed.min_voxel
    step = preset["shadow_step_voxels"] * packed.min_voxel
    light = corners @ np.stack([u, v, w], axis=1)           # the box's corners in light space
    lo, hi = light.min(axis=0) - cell, light.max(axis=0) + cell

    def dims_for(cell, step):
        return [int(math.ceil(extent / size)) + 1 for extent, size in zip(hi - lo, (cell, cell, step))]

    dims = dims_for(cell, step)
    scale = (np.prod(dims, dtype=float) / (preset["shadow_max_mnodes"] * 1e6)) ** (1.0 / 3.0)
    if scale > 1.0:                                   # keep the table within memory
        cell, step = cell * scale, step * scale
        dims = dims_for(cell, step)
    frame = np.concatenate([[lo[0], lo[1], lo[2], cell, step], u, v, w])
    shadow = np.ones(dims, np.float32)
    it.build_shadow(shadow, frame, packed.sigma, packed.mu, packed.occupancy, packed.meta, packed.world_to_index,
                    proc)
    return shadow, frame


def _settings_vector(settings, preset, packed):
    for key in SHADOW_KEYS:
        if preset[key] not in ("exact", "volume"):
            raise ValueError(f"quality setting {key} must be 'exact' or 'volume', got {preset[key]!r}")
    st = np.zeros(it.N_SETTINGS)
    voxel = packed.min_voxel
    st[it.S_CLOUD_STEP] = preset["cloud_step_voxels"] * voxel
    st[it.S_GROWTH] = preset["step_growth_per_km"] / 1000.0
    st[it.S_ATM_STEPS] = preset["atmosphere_steps"]
    st[it.S_T_MIN] = preset["transmittance_min"]
    st[it.S_FULL] = 1.0 if settings.mode == "full" else 0.0
    st[it.S_AMBIENT] = 1.0 if settings.ambient else 0.0
    st[it.S_CLOUDS] = 1.0 if settings.clouds and packed.count else 0.0
    st[it.S_ATMOSPHERE] = 1.0 if settings.atmosphere else 0.0
    st[it.S_EXACT_AIR_SHADOW] = 1.0 if preset["air_shadows"] == "exact" else 0.0
    st[it.S_EXACT_CLOUD_SHADOW] = 1.0 if preset["cloud_shadows"] == "exact" else 0.0
    st[it.S_EXACT_GROUND_SHADOW] = 1.0 if preset["ground_shadows"] == "exact" else 0.0
    st[it.S_SHADOW_STEP] = preset["shadow_step_voxels"] * voxel
    st[it.S_GROUND] = 1.0 if settings.ground else 0.0
    st[it.S_SKIP_STEP] = vol.BRICK * voxel
    st[it.S_SUN_DISK] = 1.0 if settings.sun_disk else 0.0
    return st


def precompute(scene, settings, packed, st, preset, proc):
    """L_sun^cl, A, the ground's ambient irradiance, and the shadow volume, for one frame."""
    lut = _lut()
    sun = scene.sun.vector()
    sun_e = scene.sun.irradiance * np.asarray(scene.sun.color, float)
    if packed.count:
        ref = 0.5 * (packed.box_min + packed.box_max)
    else:
        ref = np.array(scene.camera.position, float)
    t_ref = np.ones(3)
    if settings.atmosphere:
        atm.lut_transmittance(lut, ref[0], ref[1], ref[2], sun[0], sun[1], sun[2], t_ref)
    l_sun_cl = sun_e * t_ref
    ground = np.zeros(6)
    ground[:3] = settings.ground_albedo
    sky_st = st.copy()
    sky_st[it.S_CLOUDS] = 0.0
    sky_st[it.S_SUN_DISK] = 0.0
    ambient = np.zeros(3)
    if settings.atmosphere and (settings.ambient or settings.ground):
        n = int(preset["ambient_directions"])
        up = fibonacci_directions(n, upper_only=True)
        radiance = np.zeros((n, 3))
        flat, no_tf = np.zeros((2, 2)), np.zeros(it.N_TERRAIN)
        it.sky_radiance(ref[0], ref[1], 1.0, up, sun, sun_e, sky_st, lut, ground, flat, no_tf, radiance)
        ground[3:] = 2.0 * math.pi * (radiance * up[:, 2:3]).mean(axis=0)      # cosine-weighted irradiance
        if settings.ambient:
            dirs = fibonacci_directions(n)
            radiance = np.zeros((n, 3))
            it.sky_radiance(ref[0], ref[1], ref[2], dirs, sun, sun_e, sky_st, lut, ground, flat, no_tf, radiance)
            ambient = radiance.mean(axis=0)                                   # average over the sphere
    shadow, frame = np.ones((2, 2, 2), np.float32), np.zeros(it.N_FRAME)
    users = [k for k in SHADOW_KEYS if preset[k] == "volume" and (k != "air_shadows" or settings.mode == "full")]
    if packed.count and st[it.S_CLOUDS] and users:
        shadow, frame = shadow_volume(packed, sun[:3], preset, proc)
        if frame[3] > MAX_SHADOW_COARSENING * preset["shadow_voxels"] * packed.min_voxel:
            # The memory cap made the volume too coarse for this scene (very wide or very fine volumes):
            # cloud samples march exact sun rays instead.
            st[it.S_EXACT_CLOUD_SHADOW] = 1.0
    return lut, sun, sun_e, l_sun_cl, ambient, ground, shadow, frame


def _procedural(scene, settings):
    """The model's pack when the settings ask for it (the grids still say where the clouds are), else None."""
    if not settings.procedural:
        return None
    if scene.procedural is None:
        raise ValueError("procedural rendering needs a scene made from a sky (from_sky.scene(..., procedural=True))")
    return scene.procedural


def render(scene, settings, width, height, progress=None, should_cancel=None, tile_rows=16, on_tile=None):
    """Render the scene; ``progress(fraction)`` between tiles; ``should_cancel()`` True stops early (the rows not
    rendered stay 0 and stats['cancelled'] is True); ``on_tile(row0, row1, rgb, transmittance, depth)`` sees each
    finished band of rows (rows bottom to top)."""
    settings.check()
    if width < 1 or height < 1:
        raise ValueError(f"image size must be at least 1 x 1, got {width} x {height}")
    preset = settings.preset()
    scale = int(preset.get("pixel_step", 1))
    if scale > 1 and min(width, height) >= 2 * scale:
        return _render_subsampled(scene, settings, width, height, scale, progress, should_cancel, on_tile)
    t0 = time.perf_counter()
    packed = vol.pack(scene.volumes if settings.clouds else [])
    st = _settings_vector(settings, preset, packed)
    proc = _procedural(scene, settings)
    lut, sun, sun_e, l_sun_cl, ambient, ground, shadow, frame = precompute(scene, settings, packed, st, preset, proc)
    t_pre = time.perf_counter() - t0
    cam = scene.camera.vector(width, height)
    if scene.terrain is not None and settings.ground:
        heights, tf = np.ascontiguousarray(scene.terrain.heights, float), scene.terrain.frame()
    else:
        heights, tf = np.zeros((2, 2)), np.zeros(it.N_TERRAIN)
    rgb = np.zeros((height, width, 3))
    trans = np.ones((height, width))
    depth = np.full((height, width), np.inf)
    pr = settings.phase
    cancelled = False
    for row0 in range(0, height, tile_rows):
        if should_cancel is not None and should_cancel():
            cancelled = True
            break
        row1 = min(height, row0 + tile_rows)
        it.render_rows(row0, row1, width, height, cam, sun, sun_e, st, lut, pr.kind, pr.params, pr.cos_table,
                       pr.values, l_sun_cl, ambient, ground, heights, tf, shadow, frame, packed.sigma, packed.mu,
                       packed.occupancy, packed.meta, packed.world_to_index, proc, packed.box_min, packed.box_max,
                       rgb, trans, depth)
        if on_tile is not None:
            on_tile(row0, row1, rgb, trans, depth)
        if progress is not None:
            progress(row1 / height)
    stats = {"seconds": time.perf_counter() - t0, "precompute_seconds": t_pre, "cancelled": cancelled,
             "l_sun_cl": l_sun_cl.tolist(), "ambient": ambient.tolist(), "width": width, "height": height,
             "mode": settings.mode, "quality": settings.quality}
    return RenderOutput(rgb, trans, depth, stats)
