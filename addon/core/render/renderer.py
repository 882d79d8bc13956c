"""Render a scene: per-frame precomputation (L_sun^cl, the ambient A, the shadow volume), then tiles of rows.

Everything is in double precision and in the model's frame (metres, z up from sea level).
"""
from __future__ import annotations

import functools
import math
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .. import levels
from .. import model as model_mod
from ..genres import DATA_DIR
from ..grid import BRICK
from ..interpolate import clamped_cells
from ..sky import Camera, Sun, Terrain
from . import atmosphere as atm
from . import integrator as it
from . import light_solve, records, refine
from . import phase as ph
from . import volumes as vol

if TYPE_CHECKING:
    from ..model import Model
    from .records import Ground, Lighting, Settings, ShadowVolume
    from .volumes import PackedVolumes


__all__ = ["Camera", "Sun", "Terrain", "RenderSettings", "RenderScene", "RenderOutput", "render"]

MODES = ("full", "simplified")
SCATTERING = ("multiple", "paper")
CURVATURE = ("auto", "on", "off")
MAX_SHADOW_COARSENING = 2.0
MAX_PIXELS = 2 ** 27            # the image buffers then take about 9 GiB


@functools.cache
def quality_presets() -> dict[str, dict[str, float | str]]:
    with open(DATA_DIR / "quality.toml", "rb") as f:
        return tomllib.load(f)


@dataclass
class RenderSettings:
    mode: str = "full"
    quality: str = "default"
    scattering: str = "multiple"    # the light solve's multiple scattering, or the paper's mu A (light_solve.py)
    phase: ph.Phase = field(default_factory=ph.Phase)
    atmosphere: bool = True
    ambient: bool = True
    clouds: bool = True
    ground: bool = True
    sun_disk: bool = True
    ground_albedo: tuple = (0.1, 0.1, 0.1)
    preset_overrides: dict = field(default_factory=dict)   # replace entries of the quality preset (tests, studies)
    procedural: bool = False        # evaluate sigma and mu from the model at every sample, not from the grids
    curvature: str = "auto"         # clouds follow the planet's curvature: on, off, or auto (curvature_on)
    light_seed: int = 1             # the light solve's random sequence: another seed draws other photons (its noise)

    def preset(self) -> dict[str, float | str]:
        preset = dict(quality_presets()[self.quality])
        unknown = set(self.preset_overrides) - set(preset)
        if unknown:
            raise ValueError(f"unknown quality settings {sorted(unknown)} (known: {', '.join(preset)})")
        preset.update(self.preset_overrides)
        return preset

    def check(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.scattering not in SCATTERING:
            raise ValueError(f"scattering must be one of {', '.join(SCATTERING)}, got {self.scattering!r}")
        if self.curvature not in CURVATURE:
            raise ValueError(f"curvature must be one of {', '.join(CURVATURE)}, got {self.curvature!r}")
        if self.quality not in quality_presets():
            raise ValueError(f"quality must be one of {', '.join(quality_presets())}, got {self.quality!r}")
        if isinstance(self.light_seed, bool) or not isinstance(self.light_seed, int) or self.light_seed < 0:
            raise ValueError(f"light_seed must be a whole number 0 or more, got {self.light_seed!r}")


def ground_record(terrain: Terrain | None, albedo: np.ndarray, sky_irradiance: np.ndarray) -> records.Ground:
    """The ground as the kernels take it; a sky's Terrain has its heights laid from the first to the last column
    over ``extent_x``, and likewise rows over y."""
    heights = None if terrain is None else terrain.height_map()
    if heights is None:
        return records.flat_ground(albedo, sky_irradiance)
    heights = np.ascontiguousarray(heights, float)
    if min(heights.shape) < 2:
        raise ValueError("terrain heights must be a finite 2-D map of at least 2 x 2")
    x, y = terrain.extent_x, terrain.extent_y
    if x is None or y is None:
        raise ValueError("a terrain for the renderer needs its extent (extent_x, extent_y)")
    return records.Ground(np.asarray(albedo, float), np.asarray(sky_irradiance, float), True, heights,
                          float(x[0]), float(y[0]), float(x[1]), float(y[1]), float(heights.min()),
                          float(heights.max()) + 1e-3)


def camera_record(camera: Camera, width: int, height: int) -> records.Camera:
    c = camera
    if c.type not in ("perspective", "equirectangular"):
        raise ValueError(f"camera type must be 'perspective' or 'equirectangular', got {c.type!r}")
    if not c.focal_mm > 0 or not c.sensor_mm > 0:
        raise ValueError("camera focal length and sensor size must be above 0")
    if not 1e-4 <= c.sensor_mm / c.focal_mm <= 1e4:
        raise ValueError(f"camera sensor / focal length must lie between 1e-4 and 1e4 (a field of view the renderer "
                         f"can trace), got {c.sensor_mm:g} mm / {c.focal_mm:g} mm")
    fit = c.sensor_fit
    if fit == "AUTO":
        fit = "HORIZONTAL" if width >= height else "VERTICAL"
    position = c.world_position()
    return records.Camera(position, np.ascontiguousarray(c.world_rotation(), float), c.type == "equirectangular",
                          c.sensor_mm / c.focal_mm, np.array(c.shift, float), fit != "HORIZONTAL",
                          float(c.clip[0]), float(c.clip[1]))


@dataclass
class RenderScene:
    camera: Camera
    sun: Sun
    volumes: list = field(default_factory=list)
    terrain: Terrain = None         # a height field (extent_x and extent_y set), or None
    procedural: object = None       # the clouds' model (core.model.Model), for renders with settings.procedural
    # Levels of detail (core.levels): each level's levels.record; empty for a sky of one level.
    levels: list = field(default_factory=list)
    # The last light solve, reused by the next render of this scene while its inputs are the same (the viewport's
    # refinement passes, a second render of one frame).
    light_cache: dict = field(default_factory=dict, repr=False)
    # The volumes packed for the kernels, reused while the scene holds the same volume objects (a volume changed in
    # place wants pack_cache.clear()).
    pack_cache: dict = field(default_factory=dict, repr=False)


@dataclass
class RenderOutput:
    rgb: np.ndarray             # (H, W, 3) linear radiance, rows bottom to top
    transmittance: np.ndarray   # (H, W) cloud transmittance along the view ray
    depth: np.ndarray           # (H, W) metres to the surface or to where clouds become opaque; inf for none
    stats: dict


def _upsample(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Bilinear resampling of a (h, w, ...) image to (height, width, ...), pixel centres aligned."""
    h, w = image.shape[:2]
    y0, y1, fy = clamped_cells((np.arange(height) + 0.5) * h / height - 0.5, h)
    x0, x1, fx = clamped_cells((np.arange(width) + 0.5) * w / width - 0.5, w)
    fy, fx = fy.reshape(-1, 1), fx.reshape(1, -1)
    if image.ndim == 3:
        fy, fx = fy[..., None], fx[..., None]
    top = image[y0][:, x0] * (1 - fx) + image[y0][:, x1] * fx
    bottom = image[y1][:, x0] * (1 - fx) + image[y1][:, x1] * fx
    return top * (1 - fy) + bottom * fy


def _render_subsampled(scene: RenderScene, settings: RenderSettings, width: int, height: int, scale: int,
                       progress: Callable | None, should_cancel: Callable[[], bool] | None,
                       on_tile: Callable | None) -> RenderOutput:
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
def _lut() -> np.ndarray:
    return atm.transmittance_lut()


@functools.lru_cache(maxsize=8)       # a few albedos: an artist dragging the ground's albedo makes a table each
def _ms_lut(ground_albedo: tuple[float, float, float]) -> np.ndarray:
    return atm.multiple_scattering_lut(_lut(), np.array(ground_albedo))


@functools.cache
def _no_ms_lut() -> np.ndarray:
    return np.zeros((atm.MS_HEIGHTS, atm.MS_ANGLES, 3))


def fibonacci_directions(n: int, upper_only: bool = False) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = (1.0 - k / n) if upper_only else (1.0 - 2.0 * k / n)
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


SHADOW_KEYS = ("cloud_shadows", "air_shadows", "ground_shadows")


def shadow_volume(packed: PackedVolumes, model: Model | None, sun: np.ndarray, preset: dict[str, float | str],
                  places: list[np.ndarray] | None = None, ground_z: float = 0.0) -> ShadowVolume:
    """The light-space shadow volume of the clouds: cloud transmittance towards the sun on grids whose columns are
    sun rays (so each column is integrated exactly, with no smearing between columns).  With levels of detail
    (``places``, their levels.record) one cascade per level, over the level's rectangle down to the ground at
    ``ground_z`` with the level's voxel, the last over all the clouds; without, one over the clouds' box."""
    w = np.asarray(sun, float)
    a = np.array([0.0, 0.0, 1.0]) if abs(w[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(a, w)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    axes = np.stack([u, v, w])
    c = packed.clouds
    boxes = [(c.box_min, c.box_max)]
    if places:
        bottom = min(ground_z, float(c.box_min[2]))
        boxes = [(np.array([max(r[levels.X0], c.box_min[0]), max(r[levels.Y0], c.box_min[1]), bottom]),
                  np.array([min(r[levels.X1], c.box_max[0]), min(r[levels.Y1], c.box_max[1]), c.box_max[2]]))
                 for r in places[:-1]]
        boxes.append((np.array([*c.box_min[:2], bottom]), c.box_max))
    cells = preset["shadow_voxels"] * packed.min_voxel * 2.0 ** np.arange(len(boxes))
    steps = preset["shadow_step_voxels"] * packed.min_voxel * 2.0 ** np.arange(len(boxes))
    spans = []
    for (lo, hi), cell in zip(boxes, cells):
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        light = corners @ axes.T                            # the box's corners in light space
        spans.append((light.min(axis=0) - cell, light.max(axis=0) + cell))

    def dims_for(scale: float) -> list[int]:
        """Nodes along u, v, w that hold every cascade's box (cascades share their shape)."""
        sizes = [np.array([cell, cell, step]) * scale for cell, step in zip(cells, steps)]
        return [max(int(math.ceil(e)) + 1 for e in column)
                for column in zip(*[(hi - lo) / size for (lo, hi), size in zip(spans, sizes)])]

    dims = dims_for(1.0)
    scale = (len(boxes) * np.prod(dims, dtype=float) / (preset["shadow_max_mnodes"] * 1e6)) ** (1.0 / 3.0)
    if scale <= 1.0:
        scale = 1.0
    else:                                   # keep the cascades within memory (and their build time)
        dims = dims_for(scale)
    shadow = records.ShadowVolume(np.zeros([len(boxes)] + dims, np.float32), np.array([lo for lo, _ in spans]),
                                  cells * scale, steps * scale, axes)
    for cascade in range(len(boxes) - 1, -1, -1):
        it.build_shadow(shadow.optical_depth[cascade], cascade, shadow, c, model)
    return shadow


def curvature_on(settings: RenderSettings, volumes: list, has_levels: bool) -> bool:
    """Whether the clouds follow the planet's curvature: as set, or (auto) for a sky with levels of detail and
    where the planet's surface falls more than one of a volume's voxels below its tangent plane at that volume's
    farthest corner (a 40 km sky of 100 m voxels stays flat: 63 m)."""
    if settings.curvature != "auto":
        return settings.curvature == "on"
    if has_levels:
        return True
    for v in volumes:
        lo, hi = v.world_bounds()
        far = math.hypot(max(abs(lo[0]), abs(hi[0])), max(abs(lo[1]), abs(hi[1])))
        if far * far / (2.0 * atm.R_GROUND) > v.min_voxel_size():
            return True
    return False


def settings_record(settings: RenderSettings, preset: dict[str, float | str], packed: PackedVolumes,
                    curvature: bool = False) -> records.Settings:
    for key in SHADOW_KEYS:
        if preset[key] not in ("exact", "volume"):
            raise ValueError(f"quality setting {key} must be 'exact' or 'volume', got {preset[key]!r}")
    voxel = packed.min_voxel
    return records.Settings(
        cloud_step_voxels=float(preset["cloud_step_voxels"]),
        step_growth=preset["step_growth_per_km"] / 1000.0,
        atmosphere_steps=int(preset["atmosphere_steps"]),
        transmittance_min=float(preset["transmittance_min"]),
        full=settings.mode == "full",
        multiple=settings.scattering == "multiple",
        ambient=bool(settings.ambient),
        clouds=bool(settings.clouds and packed.count),
        atmosphere=bool(settings.atmosphere),
        ground=bool(settings.ground),
        sun_disk=bool(settings.sun_disk),
        shadow_step_voxels=float(preset["shadow_step_voxels"]),
        skip_step=float(BRICK * voxel),
        exact_cloud_shadow=preset["cloud_shadows"] == "exact",
        exact_air_shadow=preset["air_shadows"] == "exact",
        exact_ground_shadow=preset["ground_shadows"] == "exact",
        curvature=curvature)


def precompute(scene: RenderScene, settings: RenderSettings, packed: PackedVolumes, model: Model | None, st: Settings,
               preset: dict[str, float | str]) -> tuple[Lighting, ShadowVolume, Ground, Settings]:
    """L_sun^cl, A, the ground's sky irradiance and the shadow volume, for one frame: (Lighting, ShadowVolume,
    Ground, st), ``st`` the settings record, changed where the shadow volume came out too coarse."""
    lut = _lut()
    sun = scene.sun
    direction = sun.direction()
    e_sun = sun.irradiance * np.asarray(sun.color, float)
    if packed.count:
        ref = 0.5 * (packed.clouds.box_min + packed.clouds.box_max)
    else:
        ref = scene.camera.world_position()
    t_ref = np.ones(3)
    if settings.atmosphere:
        atm.lut_transmittance(lut, ref[0], ref[1], ref[2], *direction, t_ref)
    none = light_solve.stacked([light_solve.empty_field()], [levels.WHOLE])
    albedo = np.asarray(settings.ground_albedo, float)
    air_multiple = _ms_lut(tuple(albedo) if settings.ground else (0.0, 0.0, 0.0)) if st.multiple else _no_ms_lut()
    lighting = records.Lighting(direction, e_sun, math.cos(sun.angular_radius),
                                2.0 * math.pi * (1.0 - math.cos(sun.angular_radius)), e_sun * t_ref, np.zeros(3), lut,
                                air_multiple, **none)
    sky_irradiance = np.zeros(3)
    if settings.atmosphere and (settings.ambient or settings.ground):
        n = int(preset["ambient_directions"])
        clear = (st._replace(clouds=False, sun_disk=False), lighting, records.no_shadow())
        up = fibonacci_directions(n, upper_only=True)
        radiance = np.zeros((n, 3))
        it.sky_radiance(np.array([ref[0], ref[1], 1.0]), up, *clear, records.flat_ground(albedo, np.zeros(3)),
                        records.empty_clouds(), records.no_phase(), radiance)
        sky_irradiance = 2.0 * math.pi * (radiance * up[:, 2:3]).mean(axis=0)      # cosine-weighted irradiance
        if settings.ambient:
            dirs = fibonacci_directions(n)
            radiance = np.zeros((n, 3))
            it.sky_radiance(ref.copy(), dirs, *clear, records.flat_ground(albedo, sky_irradiance),
                            records.empty_clouds(), records.no_phase(), radiance)
            lighting = lighting._replace(ambient=radiance.mean(axis=0))              # average over the sphere
    terrain = scene.terrain if settings.ground else None
    ground = ground_record(terrain, albedo, sky_irradiance)
    shadow = records.no_shadow()
    users = [k for k in SHADOW_KEYS if preset[k] == "volume" and (k != "air_shadows" or settings.mode == "full")]
    if packed.count and st.clouds and users:
        shadow = shadow_volume(packed, model, direction, preset, scene.levels, ground.h_min if ground.terrain else 0.0)
        if shadow.cell[0] > MAX_SHADOW_COARSENING * preset["shadow_voxels"] * packed.min_voxel:
            # The memory cap made the volume too coarse for this scene (very wide or very fine volumes):
            # cloud samples march exact sun rays instead.
            st = st._replace(exact_cloud_shadow=True)
    if st.multiple and packed.count and st.clouds:
        lighting = _light_solve(scene, settings, lighting, packed, model, ground,
                                sky_irradiance if settings.ambient else np.zeros(3), preset)
    return lighting, shadow, ground, st


def _reach_share(number: int, place: np.ndarray, box: tuple[np.ndarray, np.ndarray]) -> float:
    """How many times the preset's cap on light cells a level's solve gets: level 0 keeps the cells of its sky
    without levels, so its cap grows with its box (levels.reach) over its rectangle.  At the preset's cap over
    the wider box its cells were coarser (378 m against 300 m on the 400 km mixed sky), and the clouds over the
    sky's camera came out 25 % darker than without levels, 7 % with these cells (docs/measurements.md).  The
    levels beyond meet the cap with their own voxels' cells."""
    if number > 0:
        return 1.0
    lo, hi = box
    rect = min(place[levels.X1], hi[0]) - max(place[levels.X0], lo[0])
    rect *= min(place[levels.Y1], hi[1]) - max(place[levels.Y0], lo[1])
    return max(1.0, float((hi[0] - lo[0]) * (hi[1] - lo[1]) / rect)) if rect > 0.0 else 1.0


def _light_solve(scene: RenderScene, settings: RenderSettings, lighting: Lighting, packed: PackedVolumes,
                 model: Model | None, ground: Ground, sky_irradiance: np.ndarray,
                 preset: dict[str, float | str]) -> Lighting:
    """The lighting with the light solve's field: the sun at the clouds, a uniform sky giving the clear sky's
    irradiance, the ground flat at the terrain's lowest height (or sea level), black when the ground is off."""
    p = settings.phase
    phase = records.Phase(p.kind, p.params, p.cos_table, p.values)
    albedo = ground.albedo if settings.ground else np.zeros(3)
    ground_z = ground.h_min if ground.terrain else 0.0
    camera = scene.camera.world_position()
    key = (tuple(map(id, scene.volumes)), model is None, tuple(camera), ground_z,
           *(tuple(np.asarray(a, float)) for a in (lighting.sun_direction, lighting.l_sun_cl, sky_irradiance, albedo)),
           p.kind, tuple(p.params), p.values.tobytes(),
           tuple(preset[k] for k in ("light_cell_voxels", "light_max_mcells", "light_photons_m",
                                     "light_deep_paths")), settings.atmosphere, settings.light_seed)
    # One solve per level of detail, at the level's cells over its rectangle and around it (levels.reach), through
    # all the clouds; one solve over the clouds' box for a sky without levels.
    places = scene.levels or [levels.WHOLE]
    weighed = levels.light_places(places)
    fields = scene.light_cache.get(key)
    if fields is None:
        scene.light_cache.clear()
        fields = []
        tallies = light_solve.Tallies()
        for number, place in enumerate(places):
            box, voxel, level_preset = None, packed.min_voxel, preset
            if scene.levels:
                box, voxel = levels.reach(place, packed.clouds.box_min, packed.clouds.box_max), place[levels.VOXEL]
                level_preset = {**preset, "light_photons_m": preset["light_photons_m"] * levels.photons(number),
                                "light_max_mcells": preset["light_max_mcells"] * _reach_share(number, place, box)}
            fields.append(light_solve.solve(packed.clouds, model, voxel, camera, lighting.sun_direction,
                                            lighting.l_sun_cl, sky_irradiance / math.pi, albedo, phase,
                                            ph.mean_cosine(p, 20001), level_preset, ground_z,
                                            seed=settings.light_seed, box=box, air=settings.atmosphere,
                                            place=weighed[number] if scene.levels else None,
                                            ratio_passes=levels.ratio_passes(number), tallies=tallies))
        scene.light_cache[key] = fields
    return lighting._replace(**light_solve.stacked(fields, weighed))


def _packed(scene: RenderScene, volumes: list) -> PackedVolumes:
    """vol.pack(volumes), or the scene's last packing of the same volume objects (the viewport's refinement
    passes pack a sky again for each: 0.07 s of its 0.11 s draft passes for the mixed sky)."""
    cached = scene.pack_cache.get("volumes")
    if cached is not None and len(cached) == len(volumes) and all(a is b for a, b in zip(cached, volumes)):
        return scene.pack_cache["packed"]
    packed = vol.pack(volumes)
    scene.pack_cache.clear()
    scene.pack_cache.update(volumes=tuple(volumes), packed=packed)     # held: their ids are not reused meanwhile
    return packed


def _procedural(scene: RenderScene, settings: RenderSettings) -> Model | None:
    """The model's pack when the settings ask for it (the grids still say where the clouds are), else None."""
    if not settings.procedural:
        return None
    if scene.procedural is None:
        raise ValueError("procedural rendering needs a scene made from a sky (from_sky.scene(..., procedural=True))")
    return model_mod.Model(*scene.procedural)


def render(scene: RenderScene, settings: RenderSettings, width: int, height: int, progress: Callable | None = None,
           should_cancel: Callable[[], bool] | None = None, tile_rows: int = 16,
           on_tile: Callable | None = None) -> RenderOutput:
    """Render the scene; ``progress(fraction)`` between tiles; ``should_cancel()`` True stops early (the rows not
    rendered stay 0 and stats['cancelled'] is True); ``on_tile(row0, row1, rgb, transmittance, depth)`` sees each
    finished band of rows (rows bottom to top)."""
    settings.check()
    if width < 1 or height < 1:
        raise ValueError(f"image size must be at least 1 x 1, got {width} x {height}")
    if width * height > MAX_PIXELS:
        raise ValueError(f"image size {width} x {height} needs about "
                         f"{width * height * (it.IMAGE_CHANNELS + 4) * 8 / 2 ** 30:.0f} GiB; at most {MAX_PIXELS} "
                         f"pixels (for example 16384 x 8192) are rendered at once")
    preset = settings.preset()
    scale = int(preset.get("pixel_step", 1))
    if scale > 1 and min(width, height) >= 2 * scale:
        return _render_subsampled(scene, settings, width, height, scale, progress, should_cancel, on_tile)
    t0 = time.perf_counter()
    volumes = scene.volumes if settings.clouds else []
    packed = _packed(scene, volumes)
    model = _procedural(scene, settings)
    st = settings_record(settings, preset, packed, curvature_on(settings, volumes, bool(scene.levels)))
    lighting, shadow, ground, st = precompute(scene, settings, packed, model, st, preset)
    t_pre = time.perf_counter() - t0
    camera = camera_record(scene.camera, width, height)
    image = np.zeros((height, width, it.IMAGE_CHANNELS))
    image[..., it.CLOUD_TRANSMITTANCE] = 1.0
    image[..., it.DEPTH] = np.inf
    rgb, trans, depth = image[..., :3], image[..., it.CLOUD_TRANSMITTANCE], image[..., it.DEPTH]
    # Records are made here, by this module's own classes, whoever made the settings and the scene: a kernel's
    # disk cache names the classes of its arguments, and must not name those of another copy of the package.
    p = settings.phase
    phase = records.Phase(p.kind, p.params, p.cos_table, p.values)

    def trace(pixels: np.ndarray) -> None:
        it.render_pixels(pixels, camera, st, lighting, shadow, ground, packed.clouds, model, phase, image)

    tolerance = float(preset["refine_tolerance"])
    refinement = refine.Refinement((height, width), tolerance, refine.LEVELS if tolerance > 0.0 else 0)
    count = 0
    cancelled = False
    for row0 in range(0, height, tile_rows):
        if should_cancel is not None and should_cancel():
            cancelled = True
            break
        row1 = min(height, row0 + tile_rows)
        count += refinement.band(image, row0, row1, trace)
        if on_tile is not None:
            on_tile(row0, row1, rgb, trans, depth)
        if progress is not None:
            progress(row1 / height)
    stats = {"seconds": time.perf_counter() - t0, "precompute_seconds": t_pre, "cancelled": cancelled,
             "l_sun_cl": lighting.l_sun_cl.tolist(), "ambient": lighting.ambient.tolist(), "width": width,
             "height": height, "mode": settings.mode, "quality": settings.quality,
             "scattering": settings.scattering, "curvature": st.curvature, "traced_share": count / (width * height)}
    return RenderOutput(np.ascontiguousarray(rgb), np.ascontiguousarray(trans), np.ascontiguousarray(depth), stats)
