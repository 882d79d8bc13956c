"""The sky description: domain, seed, genres with their coverage, sun, wind, terrain.

``load(path)`` reads a TOML sky file and validates it: unknown keys, wrong
types, out-of-range values and missing files raise :class:`SkyFileError` with
a message that names the field and says what is allowed.  The dataclasses are
the object model that the bake, the command line and the Blender properties
share.
"""
from __future__ import annotations

import dataclasses
import datetime
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import genres as genre_table
from . import solar_position, streams

# The phase functions a sky file may name (render.phase implements them).
PHASE_FUNCTIONS = ("isotropic", "henyey_greenstein", "two_lobe_hg", "cornette_shanks", "jendersie_deon", "mie",
                   "rayleigh")
SUN_ANGULAR_RADIUS = 0.004675       # rad, the sun disc's angular radius (Bruneton 2017)


class SkyFileError(ValueError):
    """A sky description that cannot be used; the message names the field."""


@dataclass
class Domain:
    x: tuple = (-5000.0, 5000.0)   # metres
    y: tuple = (-5000.0, 5000.0)
    z: tuple = (0.0, 4000.0)
    voxel_size: float = 50.0
    horizon_km: float = 0.0         # levels of coarser voxels continue the sky this far from the centre (levels.py)
    detail_m: float = 0.0           # noise features finer than this count as their mean (coarse levels); 0: none

    def shape(self) -> tuple[int, int, int]:
        """Voxel counts along x, y, z (the domain is rounded up to whole voxels)."""
        return tuple(max(1, math.ceil((hi - lo) / self.voxel_size - 1e-9)) for lo, hi in (self.x, self.y, self.z))

    @property
    def origin(self) -> tuple[float, float, float]:
        return (self.x[0], self.y[0], self.z[0])


INTERPOLATIONS = ("linear", "constant", "smooth")
OUTSIDE = ("zero", "wrap")


@dataclass
class CoverageKey:
    """One key of a keyed coverage: a map at a frame (an image file, or an in-memory array)."""
    frame: float
    image: Path = None
    array: object = None


@dataclass
class Coverage:
    """Where a genre is, C_t(x, y) in [0, 1]: a constant, an image, images keyed over time, or procedural noise.

    Maps (image, array, keys) cover ``extent_x`` x ``extent_y`` in metres (default: the domain); beyond it the
    coverage is 0 (``outside = "zero"``) or the map repeats (``"wrap"``).  The wind moves maps and noise."""
    source: str = "constant"        # constant | image | array | keys | procedural
    value: float = 1.0              # constant
    image: Path = None              # image: PNG, EXR, TIFF or .npy; row 0 is the map's +y edge
    channel: int = 0
    scale_m: float = 10000.0        # procedural: wavelength
    amount: float = 0.5             # procedural: fraction of the domain covered
    softness: float = 0.1           # procedural: width of the transition
    array: object = None            # array: an in-memory 2-D map, rows top (+y) to bottom (Blender images)
    keys: list = field(default_factory=list)    # keys: CoverageKey in increasing frame order
    interpolation: str = "linear"   # keys: linear | constant (hold the earlier key) | smooth (smoothstep)
    extent_x: tuple = None          # metres covered by the map; None: the domain's
    extent_y: tuple = None
    outside: str = "zero"


@dataclass
class GenreLayer:
    genre: str
    species: str
    coverage: Coverage
    params: dict                    # every parameter of the genre's kind, defaults merged with overrides
    density: float = 1.0            # multiplier on sigma
    key: str = ""                   # its name in the sky file: the genre, or genre_species
    cells: list = field(default_factory=list)   # cumulonimbus: (x, y) of each cell; empty: from coverage
    wind: tuple = None              # m/s; None: the sky's wind (set it per genre for winds by altitude band)
    shift: tuple = None             # m carried by the wind at the current frame, when the wind was not
                                    # constant (Blender integrates keyed winds); None: wind * elapsed time

    @property
    def kind(self) -> str:
        return genre_table.kind_of(self.genre)

    @property
    def number(self) -> int:
        return genre_table.noise_number(self.genre, self.species)

    @property
    def coverage_stream(self) -> int:
        """The noise stream of this genre's procedural coverage."""
        return streams.coverage_stream(self.number)


@dataclass
class Sun:
    """The sun: parallel rays from a direction given by elevation and azimuth."""
    elevation_deg: float = 35.0
    azimuth_deg: float = 135.0      # clockwise from +y (north) towards +x (east)
    irradiance: float = 1.0         # W/m^2 at the top of the atmosphere, relative; Blender Sun strength
    color: tuple = (1.0, 1.0, 1.0)
    angular_radius: float = SUN_ANGULAR_RADIUS
    place: solar_position.Place = None  # a place and date: the direction follows each frame's hour instead

    def at_hour(self, clock_hour: float) -> Sun:
        """This sun at a clock hour of the place's date: itself when it has no place."""
        if self.place is None:
            return self
        elevation, azimuth = solar_position.sun_direction(self.place, clock_hour)
        return dataclasses.replace(self, elevation_deg=elevation, azimuth_deg=azimuth)

    def direction(self) -> np.ndarray:
        """Unit vector towards the sun (x east, y north, z up)."""
        el, az = math.radians(self.elevation_deg), math.radians(self.azimuth_deg)
        return np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])

    @classmethod
    def from_direction(cls, direction: np.ndarray | tuple, **kw) -> Sun:
        """The sun in a direction (any length); the inverse of ``direction``."""
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        return cls(math.degrees(math.asin(max(-1.0, min(1.0, d[2])))), math.degrees(math.atan2(d[0], d[1])), **kw)


UNITS = {"m": 1.0, "cm": 100.0}         # a VDB's length unit: its value per metre


@dataclass(frozen=True)
class Export:
    """How a bake is written for other tools (the defaults write sigma in 1/m, in metres, without velocity)."""
    density_max: float = 0.0    # > 0: density scaled so its largest value is this (tools that expect [0, 1])
    units: str = "m"            # "m" or "cm": the grids' transform, and density per that length
    velocity: bool = False      # a vector grid "velocity" (units per second): the winds carrying the clouds

    def density_scale(self, sigma_max: float) -> float:
        """File density per sigma in 1/m."""
        if self.density_max > 0.0 and sigma_max > 0.0:
            return self.density_max / sigma_max
        return 1.0 / UNITS[self.units]


@dataclass
class Wind:
    velocity: tuple = (0.0, 0.0)          # m/s at cloud level
    upper_velocity: tuple = (0.0, 0.0)    # m/s near the tropopause (pushes anvils)


@dataclass
class Animation:
    """The timeline: frames, and the hour of the day at each (a time-lapse: many minutes per frame)."""
    frame_start: int = 1
    frame_end: int = 1
    start_hour: float = 12.0        # hour of the day at frame_start
    hours_per_frame: float = 1.0

    def elapsed_s(self, frame: float) -> float:
        """Seconds from frame_start to ``frame`` (negative before it)."""
        return (frame - self.frame_start) * self.hours_per_frame * 3600.0

    def hour(self, frame: float) -> float:
        return self.start_hour + (frame - self.frame_start) * self.hours_per_frame

    def frame_at_hour(self, hour: float) -> float:
        return self.frame_start + (hour - self.start_hour) / self.hours_per_frame


@dataclass
class Terrain:
    source: str = "none"            # none | image | array (an in-memory height map, e.g. from a Blender mesh)
    image: Path = None
    array: object = None            # array: 2-D heights in metres, rows top (+y) to bottom
    height_range: tuple = (0.0, 1000.0)   # metres for image values 0 and 1
    filter_radius_m: float = 5000.0
    extent_x: tuple = None          # metres from the first to the last column's centre (the bake and the renderer);
    extent_y: tuple = None          # ... from the last to the first row's.  None: the map covers the domain

    def height_map(self) -> np.ndarray:
        """The heights in metres, rows top (+y) to bottom; None without a terrain."""
        if self.source == "none":
            return None
        if self.source == "array":
            heights = np.asarray(self.array, np.float64)
            label = "terrain height map"
        else:
            from . import maps
            lo, hi = self.height_range
            heights = lo + (hi - lo) * maps.read_image(self.image)
            label = f"terrain image {self.image}"
        if heights.ndim != 2 or heights.size == 0 or not np.isfinite(heights).all():
            raise ValueError(f"{label} must be a finite, non-empty 2-D map")
        return heights


def euler_xyz(degrees: tuple[float, float, float]) -> np.ndarray:
    """Blender's XYZ Euler rotation (degrees) as a 3x3 matrix."""
    x, y, z = (math.radians(a) for a in degrees)
    rx = np.array([[1, 0, 0], [0, math.cos(x), -math.sin(x)], [0, math.sin(x), math.cos(x)]])
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rz = np.array([[math.cos(z), -math.sin(z), 0], [math.sin(z), math.cos(z), 0], [0, 0, 1]])
    return rz @ ry @ rx


def look_at_rotation(position: tuple[float, float, float], target: tuple[float, float, float]) -> np.ndarray:
    """The world-from-camera rotation of a camera at ``position`` looking at ``target``, z up."""
    forward = np.asarray(target, float) - np.asarray(position, float)
    forward /= np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0])
    if abs(forward @ up) > 0.999:
        up = np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(right, forward), -forward], axis=1)


@dataclass
class Camera:
    """A camera as the sky file gives it and the renderer takes it; it looks down its own -z axis.

    Its orientation is a ``rotation`` matrix (world from camera), or Blender's XYZ Euler ``rotation_deg``, or a
    ``target`` to look at.  ``position`` None is a sky's default, south of the domain (``for_domain``)."""
    type: str = "perspective"            # perspective | equirectangular
    position: tuple = None               # metres
    target: tuple = None
    rotation_deg: tuple = None
    rotation: object = None              # (3, 3) world from camera
    focal_mm: float = 24.0
    sensor_mm: float = 36.0
    sensor_fit: str = "AUTO"             # AUTO | HORIZONTAL | VERTICAL
    shift: tuple = (0.0, 0.0)
    clip: tuple = (0.0, 1.0e7)           # metres

    @classmethod
    def look_at(cls, position: tuple[float, float, float], target: tuple[float, float, float], **kw) -> Camera:
        return cls(position=tuple(map(float, position)), target=tuple(map(float, target)), **kw)

    def world_position(self) -> np.ndarray:
        """Where the camera is, metres (2 m above the origin when not given)."""
        return np.array(self.position or (0.0, 0.0, 2.0), float)

    def world_rotation(self) -> np.ndarray:
        if self.rotation is not None:
            return np.asarray(self.rotation, float)
        if self.rotation_deg is not None:
            return euler_xyz(self.rotation_deg)
        if self.target is not None:
            return look_at_rotation(self.position or (0.0, 0.0, 0.0), self.target)
        return np.eye(3)

    def for_domain(self, domain: Domain) -> Camera:
        """This camera with a sky's defaults filled in: south of the domain, looking at its middle."""
        d = domain
        position = self.position or ((d.x[0] + d.x[1]) / 2, d.y[0] - 0.45 * (d.y[1] - d.y[0]), 300.0)
        target = self.target
        if self.rotation is None and self.rotation_deg is None and target is None:
            target = ((d.x[0] + d.x[1]) / 2, (d.y[0] + d.y[1]) / 2, d.z[0] + 0.3 * (d.z[1] - d.z[0]))
        return dataclasses.replace(self, position=tuple(map(float, position)), target=target)


@dataclass
class RenderSpec:
    mode: str = "full"                   # full | simplified
    quality: str = "default"             # draft | default | high | reference
    scattering: str = "multiple"         # multiple | paper
    curvature: str = "auto"              # auto | on | off: the clouds follow the planet's curvature
    phase: str = "jendersie_deon"
    droplet_diameter_um: float = 20.0
    g: float = 0.85
    atmosphere: bool = True
    ambient: bool = True
    ground_albedo: tuple = (0.1, 0.1, 0.1)
    exposure_ev: float = 0.0


@dataclass
class VolumeRef:
    path: Path
    density_scale: float = 1.0           # multiplies the file's density into sigma in 1/m


@dataclass
class Sky:
    name: str = "sky"
    seed: int = 0
    animation: Animation = field(default_factory=Animation)
    frame: float = None             # the frame being baked or rendered; None: animation.frame_start
    domain: Domain = field(default_factory=Domain)
    genres: list = field(default_factory=list)
    sun: Sun = field(default_factory=Sun)
    wind: Wind = field(default_factory=Wind)
    terrain: Terrain = field(default_factory=Terrain)
    memory_budget_gb: float = 8.0
    camera: Camera = field(default_factory=Camera)
    render: RenderSpec = field(default_factory=RenderSpec)
    volumes: list = field(default_factory=list)     # VolumeRef: existing .vdb files rendered with the sky
    export: Export = field(default_factory=Export)  # how bakes are written for other tools
    source: Path = None             # the file it came from, if any

    @property
    def current_frame(self) -> int:
        return self.animation.frame_start if self.frame is None else self.frame

    @property
    def time_s(self) -> float:
        """Time of day at the current frame, in seconds after midnight."""
        return self.animation.hour(self.current_frame) * 3600.0

    @property
    def current_sun(self) -> Sun:
        """The sun at the current frame (it moves with the hours when the sky file gives a place and date)."""
        return self.sun.at_hour(self.animation.hour(self.current_frame))

    def at_frame(self, frame: float) -> Sky:
        """The same sky at another frame (a shallow copy: genres and maps are shared)."""
        return dataclasses.replace(self, frame=frame)

    def wind_of(self, layer: GenreLayer) -> tuple[float, float]:
        """The horizontal wind (m/s) that carries a genre's coverage and clouds."""
        return self.wind.velocity if layer.wind is None else layer.wind

    def shift_of(self, layer: GenreLayer) -> tuple[float, float]:
        """How far (m) the wind has carried a genre since frame_start: wind * elapsed time."""
        if layer.shift is not None:
            return tuple(layer.shift)
        elapsed = self.animation.elapsed_s(self.current_frame)
        u, v = self.wind_of(layer)
        return (u * elapsed, v * elapsed)

    def layer(self, key: str) -> GenreLayer:
        """The genre entry named ``key`` (a genre, or genre_species as in the sky file)."""
        for g in self.genres:
            if g.key == key:
                return g
        for g in self.genres:
            if g.genre == key:
                return g
        raise KeyError(key)


# ------------------------------------------------------------------ reading

class _Table:
    """Typed access to one TOML table that remembers which keys were read."""

    def __init__(self, table: dict[str, Any], where: str, base_dir: Path) -> None:
        if not isinstance(table, dict):
            raise SkyFileError(f"{where}: must be a table, got {table!r}")
        self.table, self.where, self.base_dir, self.used = table, where, base_dir, set()

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def _get(self, key: str, default: Any) -> Any:
        self.used.add(key)
        return self.table.get(key, default)

    def has(self, key: str) -> bool:
        return key in self.table

    def number(self, key: str, default: float, lo: float = -math.inf, hi: float = math.inf, integer: bool = False,
               open_lo: bool = False) -> float:
        v = self._get(key, default)
        what = "a whole number" if integer else "a number"
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            raise SkyFileError(f"{self._name(key)}: must be {what}, got {v!r}")
        if not math.isfinite(v) or v < lo or v > hi or (open_lo and v == lo):
            low = f"above {lo:g}" if open_lo else f"at least {lo:g}"
            bounds = f"{low}" + (f" and at most {hi:g}" if hi != math.inf else "")
            raise SkyFileError(f"{self._name(key)}: must be {bounds}, got {v!r}")
        return int(v) if integer else float(v)

    def pair(self, key: str, default: list[float] | None, lo: float = -math.inf, hi: float = math.inf,
             increasing: bool = False) -> tuple[float, float]:
        v = self._get(key, default)
        if not (isinstance(v, (list, tuple)) and len(v) == 2
                and all(isinstance(e, (int, float)) and not isinstance(e, bool) and math.isfinite(e) for e in v)):
            raise SkyFileError(f"{self._name(key)}: must be two numbers [a, b], got {v!r}")
        if any(e < lo or e > hi for e in v):
            raise SkyFileError(f"{self._name(key)}: values must be from {lo:g} to {hi:g}, got {v!r}")
        if increasing and not v[0] < v[1]:
            raise SkyFileError(f"{self._name(key)}: the first value must be below the second, got {v!r}")
        return (float(v[0]), float(v[1]))

    def boolean(self, key: str, default: bool) -> bool:
        v = self._get(key, default)
        if not isinstance(v, bool):
            raise SkyFileError(f"{self._name(key)}: must be true or false, got {v!r}")
        return v

    def triple(self, key: str, default: tuple[float, float, float] | None, lo: float = -math.inf,
               hi: float = math.inf) -> tuple[float, float, float] | None:
        v = self._get(key, default)
        if v is None:
            return None
        if not (isinstance(v, (list, tuple)) and len(v) == 3
                and all(isinstance(e, (int, float)) and not isinstance(e, bool) and math.isfinite(e) for e in v)):
            raise SkyFileError(f"{self._name(key)}: must be three numbers [x, y, z], got {v!r}")
        if any(e < lo or e > hi for e in v):
            raise SkyFileError(f"{self._name(key)}: values must be from {lo:g} to {hi:g}, got {v!r}")
        return tuple(float(e) for e in v)

    def string(self, key: str, default: str | None, choices: tuple[str, ...] | None = None) -> str:
        v = self._get(key, default)
        if not isinstance(v, str):
            raise SkyFileError(f"{self._name(key)}: must be a string, got {v!r}")
        if choices is not None and v not in choices:
            raise SkyFileError(f"{self._name(key)}: must be one of {', '.join(repr(c) for c in choices)}, got {v!r}")
        return v

    def date(self, key: str) -> datetime.date:
        """A TOML date (2026-06-21) or the same as a string."""
        v = self._get(key, None)
        if isinstance(v, str):
            try:
                v = datetime.date.fromisoformat(v)
            except ValueError:
                pass
        if type(v) is not datetime.date:
            raise SkyFileError(f"{self._name(key)}: must be a date such as 2026-06-21, got {v!r}")
        return v

    def file(self, key: str) -> Path:
        v = self.string(key, None) if self.has(key) else None
        if v is None:
            raise SkyFileError(f"{self._name(key)}: a file path is required")
        path = (self.base_dir / v).resolve()
        if not path.is_file():
            raise SkyFileError(f"{self._name(key)}: file not found: {path}")
        return path

    def sub(self, key: str) -> _Table:
        self.used.add(key)
        return _Table(self.table.get(key, {}), self._name(key), self.base_dir)

    def done(self, allowed_extra: tuple[()] = ()) -> None:
        unknown = sorted(set(self.table) - self.used - set(allowed_extra))
        if unknown:
            known = sorted(self.used | set(allowed_extra))
            raise SkyFileError(f"{self._name(unknown[0])}: unknown key (allowed here: {', '.join(known)})")


def load(path: Path) -> Sky:
    """Read and validate a sky file."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise SkyFileError(f"sky file not found: {path}") from None
    except IsADirectoryError:
        raise SkyFileError(f"{path} is a folder: give the path of a sky file (.toml)") from None
    except PermissionError:
        raise SkyFileError(f"{path}: cannot read the sky file (permission denied)") from None
    except UnicodeDecodeError as exc:
        raise SkyFileError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
                           "save the sky file as UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise SkyFileError(f"{path}: not valid TOML: {exc}") from None
    try:
        sky = from_dict(data, base_dir=path.resolve().parent)
    except SkyFileError as exc:
        raise SkyFileError(f"{path}: {exc}") from None
    sky.source = path.resolve()
    return sky


def from_dict(data: dict[str, Any], base_dir: Path = Path(".")) -> Sky:
    root = _Table(data, "", Path(base_dir))
    sky = Sky(
        name=root.string("name", "sky"),
        seed=root.number("seed", 0, 0, 2**31 - 1, integer=True),
    )
    sky.animation = _animation(root.sub("animation"))
    sky.domain = _domain(root.sub("domain"))
    sky.sun = _sun(root.sub("sun"))
    sky.wind = _wind(root.sub("wind"))
    sky.terrain = _terrain(root.sub("terrain"))
    bake = root.sub("bake")
    sky.memory_budget_gb = bake.number("memory_budget_gb", 8.0, 0.0, open_lo=True)
    bake.done()
    sky.export = _export(root.sub("export"))
    sky.camera = _camera(root.sub("camera"))
    sky.render = _render(root.sub("render"))
    volumes = root._get("volumes", [])
    if not isinstance(volumes, list):
        raise SkyFileError(f"volumes: must be an array of tables ([[volumes]]), got {volumes!r}")
    for n, entry in enumerate(volumes):
        v = _Table(entry, f"volumes[{n}]", root.base_dir)
        sky.volumes.append(VolumeRef(path=v.file("path"), density_scale=v.number("density_scale", 1.0, 0.0)))
        v.done()
    genres_table = root.sub("genres")
    for key in genres_table.table:
        layer = _genre(genres_table.sub(key), key, sky.animation)
        twin = next((g.key for g in sky.genres if (g.genre, g.species) == (layer.genre, layer.species)), None)
        if twin is not None:
            # Two tables of one genre and species would bake twice over the same region (sigma adds up).
            raise SkyFileError(f"genres.{key} and genres.{twin} are both {layer.genre} {layer.species}: keep one "
                               f"table (give a second layer another species)")
        sky.genres.append(layer)
    genres_table.done()
    root.done()
    return sky


def _camera(t: _Table) -> Camera:
    c = Camera(
        type=t.string("type", "perspective", ("perspective", "equirectangular")),
        position=t.triple("position", None, -1e7, 1e7),
        target=t.triple("target", None, -1e7, 1e7),
        rotation_deg=t.triple("rotation_deg", None, -3600.0, 3600.0),
        focal_mm=t.number("focal_mm", 24.0, 0.1, 10000.0),
        sensor_mm=t.number("sensor_mm", 36.0, 0.1, 1000.0),
        sensor_fit=t.string("sensor_fit", "AUTO", ("AUTO", "HORIZONTAL", "VERTICAL")),
        shift=t.pair("shift", [0.0, 0.0], -10.0, 10.0),
        clip=t.pair("clip", [0.0, 1.0e7], 0.0, 1.0e9, increasing=True),
    )
    if c.target is not None and c.rotation_deg is not None:
        raise SkyFileError(f"{t.where}: give either target or rotation_deg, not both")
    if c.target is not None and c.position is not None and c.target == c.position:
        raise SkyFileError(f"{t.where}.target: must differ from the camera position")
    t.done()
    return c


def _render(t: _Table) -> RenderSpec:
    r = RenderSpec(
        mode=t.string("mode", "full", ("full", "simplified")),
        quality=t.string("quality", "default", ("draft", "default", "high", "reference")),
        scattering=t.string("scattering", "multiple", ("multiple", "paper")),
        curvature=t.string("curvature", "auto", ("auto", "on", "off")),
        phase=t.string("phase", "jendersie_deon", PHASE_FUNCTIONS),
        droplet_diameter_um=t.number("droplet_diameter_um", 20.0, 5.0, 50.0),
        g=t.number("g", 0.85, -0.999, 0.999),
        atmosphere=t.boolean("atmosphere", True),
        ambient=t.boolean("ambient", True),
        ground_albedo=t.triple("ground_albedo", (0.1, 0.1, 0.1), 0.0, 1.0),
        exposure_ev=t.number("exposure_ev", 0.0, -30.0, 30.0),
    )
    t.done()
    return r


def _domain(t: _Table) -> Domain:
    d = Domain(
        x=t.pair("x", [-5000.0, 5000.0], -1e7, 1e7, increasing=True),
        y=t.pair("y", [-5000.0, 5000.0], -1e7, 1e7, increasing=True),
        z=t.pair("z", [0.0, 4000.0], -1000.0, 30000.0, increasing=True),
        voxel_size=t.number("voxel_size", 50.0, 0.5, 10000.0),
        horizon_km=t.number("horizon_km", 0.0, 0.0, 5000.0),
    )
    t.done()
    return d


def _animation(t: _Table) -> Animation:
    a = Animation(frame_start=t.number("frame_start", 1, -1048574, 1048574, integer=True),
                  start_hour=t.number("start_hour", 12.0, -1e6, 1e6),
                  hours_per_frame=t.number("hours_per_frame", 1.0, 0.0, 1e4, open_lo=True))
    a.frame_end = t.number("frame_end", a.frame_start, a.frame_start, 1048574, integer=True)
    t.done()
    return a


def _sun(t: _Table) -> Sun:
    s = Sun(
        elevation_deg=t.number("elevation_deg", 35.0, -90.0, 90.0),
        azimuth_deg=t.number("azimuth_deg", 135.0, -360.0, 360.0),
        irradiance=t.number("irradiance", 1.0, 0.0, 1.0e6),
    )
    place_keys = ("latitude_deg", "longitude_deg", "date", "utc_offset_h")
    if any(t.has(k) for k in place_keys):
        if t.has("elevation_deg") or t.has("azimuth_deg"):
            raise SkyFileError(f"{t.where}: give either elevation_deg and azimuth_deg or a place "
                               "(latitude_deg, longitude_deg, date), not both")
        for k in ("latitude_deg", "longitude_deg", "date"):
            if not t.has(k):
                raise SkyFileError(f"{t._name(k)}: required with a place (latitude_deg, longitude_deg, date)")
        s.place = solar_position.Place(latitude_deg=t.number("latitude_deg", 0.0, -90.0, 90.0),
                                       longitude_deg=t.number("longitude_deg", 0.0, -180.0, 180.0),
                                       date=t.date("date"),
                                       utc_offset_h=t.number("utc_offset_h", 0.0, -14.0, 14.0))
    t.done()
    return s


def _export(t: _Table) -> Export:
    e = Export(density_max=t.number("density_max", 0.0, 0.0, 1.0e6),
               units=t.string("units", "m", tuple(UNITS)),
               velocity=t.boolean("velocity", False))
    t.done()
    return e


def _wind(t: _Table) -> Wind:
    w = Wind(velocity=t.pair("velocity", [0.0, 0.0], -200.0, 200.0),
             upper_velocity=t.pair("upper_velocity", [0.0, 0.0], -200.0, 200.0))
    t.done()
    return w


def _terrain(t: _Table) -> Terrain:
    source = t.string("source", "none", ("none", "image"))
    terrain = Terrain(source=source,
                      height_range=t.pair("height_range", [0.0, 1000.0], -11000.0, 9000.0),
                      filter_radius_m=t.number("filter_radius_m", 5000.0, 0.0, 1.0e6))
    if source == "image":
        terrain.image = t.file("image")
    t.done()
    return terrain


def _split_key(key: str, where: str) -> tuple[str, str] | tuple[str, None]:
    """A genres table key: 'cumulus' (default species) or 'cumulus_congestus'."""
    if key in genre_table.GENRE_SPECIES:
        return key, None
    genre, _, species = key.partition("_")
    if genre in genre_table.GENRE_SPECIES and species in genre_table.GENRE_SPECIES[genre]:
        return genre, species
    names = list(genre_table.GENRE_SPECIES) + [f"{g}_{s}" for g, ss in genre_table.GENRE_SPECIES.items()
                                                   for s in ss if s]
    raise SkyFileError(f"{where}: unknown genre (allowed: {', '.join(names)})")


def _genre(t: _Table, key: str, animation: Animation) -> GenreLayer:
    genre, species = _split_key(key, t.where)
    modelled = genre_table.modelled_genres()
    species_names = tuple(modelled[genre].species)
    if species is None:
        species = t.string("species", modelled[genre].default_species, species_names)
    params = genre_table.defaults(genre, species)
    for spec in genre_table.parameter_specs(genre_table.kind_of(genre)):
        if t.has(spec.name):
            t.used.add(spec.name)
            try:
                params[spec.name] = spec.check(t.table[spec.name], f"{t.where}.{spec.name}")
            except ValueError as exc:
                raise SkyFileError(str(exc)) from None
    layer = GenreLayer(genre=genre, species=species, coverage=_coverage(t, animation), params=params,
                       density=t.number("density", 1.0, 0.0, 1000.0), key=key)
    if t.has("wind"):
        layer.wind = t.pair("wind", None, -200.0, 200.0)
    if layer.kind == "cumulonimbus":
        from . import cumulonimbus
        try:
            cumulonimbus.check(params)
        except ValueError as exc:
            raise SkyFileError(f"{t.where}: {exc}") from None
        if t.has("cells"):
            cells = t._get("cells", [])
            if not (isinstance(cells, list) and all(
                    isinstance(c, list) and len(c) == 2 and all(isinstance(v, (int, float)) and
                                                                not isinstance(v, bool) and math.isfinite(v)
                                                                for v in c) for c in cells)):
                raise SkyFileError(f"{t.where}.cells: must be a list of [x, y] pairs in metres, got {cells!r}")
            layer.cells = [(float(x), float(y)) for x, y in cells]
    t.done()
    return layer


def _coverage(t: _Table, animation: Animation) -> Coverage:
    if isinstance(t.table.get("coverage"), (int, float)) and not isinstance(t.table.get("coverage"), bool):
        return Coverage(source="constant", value=t.number("coverage", 1.0, 0.0, 1.0))
    c = t.sub("coverage")
    source = c.string("source", "constant", ("constant", "image", "keys", "procedural"))
    cov = Coverage(source=source)
    if source == "constant":
        cov.value = c.number("value", 1.0, 0.0, 1.0)
    elif source == "procedural":
        cov.scale_m = c.number("scale_m", 10000.0, 1.0)
        cov.amount = c.number("amount", 0.5, 0.0, 1.0)
        cov.softness = c.number("softness", 0.1, 0.0, 1.0)
    else:
        cov.channel = c.number("channel", 0, 0, 3, integer=True)
        if c.has("extent_x") != c.has("extent_y"):
            raise SkyFileError(f"{c.where}: give both extent_x and extent_y, or neither (the domain's extent)")
        if c.has("extent_x"):
            cov.extent_x = c.pair("extent_x", [-5000.0, 5000.0], -1e8, 1e8, increasing=True)
            cov.extent_y = c.pair("extent_y", [-5000.0, 5000.0], -1e8, 1e8, increasing=True)
        cov.outside = c.string("outside", "zero", OUTSIDE)
        if source == "image":
            cov.image = c.file("image")
        else:
            cov.interpolation = c.string("interpolation", "linear", INTERPOLATIONS)
            cov.keys = _coverage_keys(c, animation)
    c.done()
    return cov


def _coverage_keys(c: _Table, animation: Animation) -> list[CoverageKey]:
    """keys = [{frame = 1, image = "a.png"}, {hour = 18.0, image = "b.png"}, ...], in increasing time."""
    entries = c._get("keys", None)
    if not isinstance(entries, list) or not entries:
        raise SkyFileError(f"{c._name('keys')}: must be a non-empty array of {{frame = N, image = \"...\"}}")
    keys = []
    for n, entry in enumerate(entries):
        k = _Table(entry, f"{c._name('keys')}[{n}]", c.base_dir)
        if k.has("frame") == k.has("hour"):
            raise SkyFileError(f"{k.where}: give either frame or hour")
        frame = (k.number("frame", 0.0) if k.has("frame")
                 else animation.frame_at_hour(k.number("hour", 0.0)))
        keys.append(CoverageKey(frame=frame, image=k.file("image")))
        k.done()
    check_key_order(keys, c._name("keys"))
    return keys


def check_key_order(keys: list[CoverageKey], where: str) -> None:
    for a, b in zip(keys, keys[1:]):
        if not b.frame > a.frame:
            raise SkyFileError(f"{where}: frames must increase from key to key, got {a.frame:g} then {b.frame:g}")
