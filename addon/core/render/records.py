"""The records the render kernels take: named tuples of arrays and numbers, one per part of the scene.

numba types a ``NamedTuple`` field by field, so a kernel reads ``settings.cloud_step`` or ``clouds.sigma`` at the
cost of a plain argument.  Each record is flat (its fields are arrays and numbers, no tuples): numba's parallel
loops cannot take nested tuples, so the parallel kernels take the flat records and put them together into a
``Scene`` inside the loop.  The Python-side descriptions (``core.sky.Camera``, ``core.sky.Sun``,
``RenderSettings``, ``CloudVolume``) build them; nothing here is computed.

A record's cost is not in reading it but in numba's reference counting: each function that takes records counts a
reference to every array in them on entry and releases it on exit (an atomic operation each), and its pruning
cannot remove the pairs around a call.  A step through the air took 345 ns this way against 70 ns for the same
arithmetic on plain arrays.  So the kernels that run per sample or per photon are compiled with ``_nrt=False``
(numba's runtime off: they allocate nothing, and the caller holds the arrays alive), and ``step`` is inlined into
the marches; tests/test_render.py lists them.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

TILE = 4                    # bricks per tile of the clouds' two-level tables, along each axis
AIR_CELLS = 2               # light-solve cells per air cell (Lighting.scattered_air), along each axis

class Camera(NamedTuple):
    """A pinhole or equirectangular camera; it looks down its own -z axis."""
    position: np.ndarray        # (3,) metres
    rotation: np.ndarray        # (3, 3) world from camera
    equirectangular: bool
    scale: float                # sensor / focal length
    shift: np.ndarray           # (2,) in units of the larger image side
    fit_vertical: bool          # the sensor spans the image height (else its width)
    clip_start: float
    clip_end: float


class Lighting(NamedTuple):
    """The sun, and what it and the sky give, precomputed once per frame (paper, section 4)."""
    sun_direction: np.ndarray   # (3,) unit vector towards the sun
    sun_irradiance: np.ndarray  # (3,) RGB irradiance above the atmosphere, E_sun
    sun_cos_radius: float       # cosine of the sun disc's angular radius
    sun_solid_angle: float      # of the sun disc, sr
    l_sun_cl: np.ndarray        # (3,) sunlight reaching the clouds, L_sun^cl
    ambient: np.ndarray         # (3,) ambient sky light at the clouds, A
    air_transmittance: np.ndarray   # (heights, angles, 3) sun transmittance of the air, T_atm(p, sun)
    air_multiple: np.ndarray    # (heights, angles, 3) the air's multiple scattering Psi_ms (atmosphere.py); zeros
    #                             in the paper's model
    # The light solve (multiple scattering, light_solve.py), one field per level of detail (levels.py; one for a
    # sky without levels): field f's cell (i, j, k) spans scattered_origin[f] + (i, j, k) * scattered_cell[f],
    # over scattered_dims[f] cells of the padded arrays, and the ground under it; the fields are weighted by
    # levels.light_weight of scattered_level[f] (levels.light_places).
    scattered: np.ndarray       # (F, nx, ny, nz, 3) float32: scattered light towards the camera per unit sigma
    scattered_ground: np.ndarray    # (F, nx, ny, 3) float32: the ground's scattered and sky irradiance
    scattered_air: np.ndarray   # (F, ax, ay, az, 3) float32: mean radiance of the light the clouds scattered, in
    #                             cubes of AIR_CELLS^3 cells (ax = ceil(nx / AIR_CELLS) ...)
    scattered_origin: np.ndarray    # (F, 3)
    scattered_cell: np.ndarray      # (F,)
    scattered_dims: np.ndarray      # (F, 3) int64
    scattered_level: np.ndarray     # (F, levels.RECORD_SIZE)


class ShadowVolume(NamedTuple):
    """Cloud optical depth towards the sun on light-space grids, one cascade per level of detail, finest first:
    node (i, j, k) of cascade c lies at (u0 + i cell) U + (v0 + j cell) V + (w0 + k step) W, with (u0, v0, w0) =
    origin[c], cell = cell[c], step = step[c] and W pointing at the sun."""
    optical_depth: np.ndarray   # (cascades, nu, nv, nw) float32: of the clouds from the node to the sun
    origin: np.ndarray          # (cascades, 3): u0, v0, w0
    cell: np.ndarray            # (cascades,)
    step: np.ndarray            # (cascades,)
    axes: np.ndarray            # (3, 3): rows U, V, W


class Ground(NamedTuple):
    """The Lambertian ground: the planet sphere, and a height field over [x0, x1] x [y0, y1] (heights[r, c],
    row 0 along y1, column 0 along x0) where ``terrain`` is on."""
    albedo: np.ndarray          # (3,)
    sky_irradiance: np.ndarray  # (3,) cosine-weighted irradiance of the clear sky
    terrain: bool
    heights: np.ndarray
    x0: float
    y0: float
    x1: float
    y1: float
    h_min: float
    h_max: float


class Phase(NamedTuple):
    """A phase function as ``phase.evaluate`` reads it."""
    kind: int
    params: np.ndarray          # (4,)
    cos_table: np.ndarray       # tabulated kinds: ascending cos(theta) ...
    values: np.ndarray          # ... and the values there


class Settings(NamedTuple):
    """The integrator's settings: one quality preset resolved for one scene (lengths in metres)."""
    cloud_step_voxels: float    # the march's step in voxels of the finest volume holding cloud where it is
    step_growth: float          # per metre of distance
    atmosphere_steps: int
    transmittance_min: float    # rays stop when every channel of T falls below this
    full: bool                  # clouds shadow the air's sun rays (full mode)
    multiple: bool              # the multiple-scattering model (the light solve); else the paper's mu A
    ambient: bool
    clouds: bool
    atmosphere: bool
    ground: bool
    sun_disk: bool
    shadow_step_voxels: float   # step of exact secondary rays, in voxels as cloud_step_voxels
    skip_step: float            # one brick: the nudge past a skipped brick's boundary
    exact_cloud_shadow: bool    # exact secondary rays for cloud samples (else the shadow volume) ...
    exact_air_shadow: bool      # ... for air samples
    exact_ground_shadow: bool   # ... for the ground
    curvature: bool             # the clouds follow the planet's curvature (integrator.cloud_frame)


VOLUME_LAYOUT = np.dtype([(name, np.int64) for name in (
    "nx", "ny", "nz",                           # the volume's voxels
    "index_offset", "ix", "iy", "iz",           # its tiles in Clouds.index_tiles, ix x iy x iz of them
    "occupancy_offset", "ox", "oy", "oz",       # and in Clouds.occupancy_tiles
    "alone_offset")], align=True)               # its ox x oy tile columns in Clouds.alone


class Clouds(NamedTuple):
    """Every cloud volume, sparse (volumes.py): a pool of stored bricks of sigma and mu, and two tables per volume
    in two levels, tiles of TILE^3 bricks over its box and the bricks of the tiles that hold any: which stored
    brick a lookup reads, and which bricks the march must not skip."""
    sigma: np.ndarray           # float32, 1/m: APRON^3 values per stored brick
    mu: np.ndarray              # float32, in [0, 1], likewise
    index_tiles: np.ndarray     # int32: per tile, its row in index_bricks, -1 where the tile stores nothing
    index_bricks: np.ndarray    # (rows, TILE^3) int32: each brick's place in the pool, -1 where it holds no cloud
    occupancy_tiles: np.ndarray     # int32: per tile, its row in occupancy, -1 where no brick is occupied
    occupancy: np.ndarray       # (rows, TILE^3) uint8: bricks whose trilinear reach holds sigma > 0
    layout: np.ndarray          # (K,) VOLUME_LAYOUT
    world_to_index: np.ndarray  # (K, 3, 4)
    voxel_size: np.ndarray      # (K,) each volume's finest voxel extent, metres: the march's step is per volume
    box_min: np.ndarray         # (3,) the union of the volumes' boxes
    box_max: np.ndarray
    # uint8 per tile column (TILE bricks square, every height) of each volume: 1 where no volume after it in the
    # pack holds cloud over the column, so a lookup there ends with this volume (a level of detail's inside)
    alone: np.ndarray


class Media(NamedTuple):
    """The two media a ray goes through and what lights them: what one step of the march reads."""
    settings: Settings
    lighting: Lighting
    shadow: ShadowVolume
    clouds: Clouds
    model: object               # core.model.Model: sigma and mu from the model itself; None: from the grids


class Scene(NamedTuple):
    """Everything a ray needs, put together inside the kernels from the flat records."""
    media: Media
    ground: Ground
    phase: Phase


def empty_clouds() -> Clouds:
    box = np.zeros(3)
    return Clouds(np.zeros(1, np.float32), np.zeros(1, np.float32), np.zeros(1, np.int32),
                  np.zeros((1, TILE ** 3), np.int32), np.zeros(1, np.int32), np.zeros((1, TILE ** 3), np.uint8),
                  np.zeros(0, VOLUME_LAYOUT), np.zeros((0, 3, 4)), np.zeros(0), box, box, np.zeros(1, np.uint8))


def no_shadow() -> ShadowVolume:
    return ShadowVolume(np.zeros((1, 2, 2, 2), np.float32), np.zeros((1, 3)), np.ones(1), np.ones(1), np.eye(3))


def flat_ground(albedo: np.ndarray, sky_irradiance: np.ndarray) -> Ground:
    """The planet's sphere with no terrain."""
    return Ground(np.asarray(albedo, float), np.asarray(sky_irradiance, float), False, np.zeros((2, 2)), 0.0, 0.0,
                  1.0, 1.0, 0.0, 0.0)


def no_phase() -> Phase:
    return Phase(0, np.zeros(4), np.zeros(2), np.zeros(2))
