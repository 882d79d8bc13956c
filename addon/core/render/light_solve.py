"""The light solve of the ``multiple`` scattering model: the clouds' scattered light on a coarse grid, per frame.

Single scattering of the sun stays exact on the camera's rays (the first term of equation 5).  What it leaves
out, light scattered more than once and the sky's and the ground's light inside the clouds, comes from here.
Photons of the sun and of the sky are traced through a coarse copy of the clouds (each cell the mean sigma of its
voxels) down to a Lambertian ground, scattering by Henyey-Greenstein of the cloud phase function's mean cosine g.
Each straight piece of a photon's path, of power w, length l and direction w_in, adds to its cell

    J(cell) += w l P_cl(w_in . w_cam) / V_cell,   w_cam the direction from the cell's centre to the camera,

so J is the light the cell's scattered field sends towards the camera per unit sigma, with the phase function
itself (a few stored moments of the field cannot hold a cloud's forward peak: a two-moment reading was 65-230 %
too bright on slabs), averaged over a cone of VIEW_BLUR_DEG about w_cam (phase.blurred) so that the diffraction
peak of the droplets does not turn a few photons into blotches.  A camera sample with scattering coefficient
sigma adds sigma J (trilinear between cell centres) to the source of equation 5, in place of the paper's mu A.
The photons of the sun count once scattered (their unscattered light is the camera's exact single scattering);
those of the sky always.  Half the sun's colliding photons enter where the camera sees their first scattering
(sun_entries), each carrying its share of the power.  The ground's tally is
its scattered and sky irradiance.  The air is lit by what the clouds scattered: photons that have scattered in a
cloud add their path to a third tally, the fluence of cloud light on cubes of AIR_CELLS^3 cells, read by the
camera rays' air samples as an isotropic radiance (the light under a deck, the glow above one).  Transport is
exact but for the coarse cells, the Henyey-Greenstein scattering inside the solve and the photons' noise;
benchmarks/scattering.py measures the error.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit, prange

from .. import levels, memory
from . import integrator as it
from . import phase as ph
from . import records
from . import volumes as vol

if TYPE_CHECKING:
    from ..model import Model
    from .records import Clouds, Phase

BATCH = 4096                    # photons per batch; each batch has its own random stream
# A lane traces its photons SORTED_BATCHES batches at a time, in the order of the cells they enter, each batch drawing
# on its own stream: consecutive points of the sun's R3 sequence (and the sky's random entries) lie far apart, and
# each photon walked cells its predecessor had left cold in the caches.  Sorted by batch, a photon took 0.75-0.93 of
# the time; sorted 16 batches at a time, 0.81-0.97 of that again (docs/measurements.md).
SORTED_BATCHES = 16
# Batches are summed in LANES fixed lanes (lane l traces batches l, l + LANES, ...), run in parallel, then added
# in lane order, so that an image does not depend on the number of threads or on their scheduling: a farm's
# workers with one thread each render what a 16-thread workstation renders, bit for bit.
LANES = 16
MAX_EVENTS = 1_000_000          # a photon's scatterings and reflections are capped (a safeguard, never reached)
# Deep in a cloud, after this many scatterings there in a row, a photon's direction has forgotten where it came
# from (g^30 < 0.01 for g = 0.85), and it goes on in the similar medium of the diffusion regime: sigma (1 - g),
# isotropic, which has the same transport mean free path at a (1 - g)-th of the collisions (van de Hulst's
# similarity relation), until it scatters outside the deep part.
# Deep: the quality preset's light_deep_paths transport mean free paths (1 / (sigma (1 - g))) from the cloud's
# thin parts at least (LightGrid.deep).  Near a face the similar medium's isotropic steps misplace the light that
# leaves the cloud: switched on after 30 scatterings anywhere, slabs of optical depth 16 and 64 reflected 7 % too
# little (docs/measurements.md, Slabs).  Counting the scatterings in a row keeps a photon that enters the deep part
# from losing its direction there at once.
SIMILARITY_ORDER = 30
# The tally weighs a photon's path by the cloud's phase function averaged over a cone of this radius about the
# direction to the camera (degrees), which blurs the scattered light's directions by as much.  A droplet's
# diffraction peak sends 43 % of its light within 2 deg (34 000 times the isotropic value at 0 deg); weighed by
# it exactly, the rare paths heading within a degree of the camera made blotches over the mixed sky (README,
# "Multiple scattering", Noise).
VIEW_BLUR_DEG = 10.0
VIEW_TABLE = 4097       # its table's entries: within 0.1 % of it (weighted by its values), 2 % at most
# A tally cell's channels: the light towards the camera (RGB), then the fluence (red).
LIGHT, FLUENCE, CHANNELS = 0, 3, 4
# The fluence of cloud light (the air's light) is smooth over many cells: it is tallied in cubes of AIR_CELLS^3
# cells, so that a photon's flight through the clear air under a deck is a few deposits, not one per cell.
AIR_CELLS = records.AIR_CELLS
# The share of the sun's colliding photons that enter where the camera sees their first scattering (sun_entries):
# the cells near the camera fill most of an image, and a uniform beam gave them few photons (README, Multiple
# scattering, Noise); the rest enter uniformly, so that no cloud has fewer than about half its photons.
CAMERA_SHARE = 0.5


class LightGrid(NamedTuple):
    """The coarse grid of the light solve: cell (i, j, k) spans origin + (i, j, k) * cell .. + cell; its bottom
    face lies on the ground (z = origin[2]), which reflects with ``albedo``.  Flat (no nested records): the
    parallel kernels take it."""
    sigma: np.ndarray           # (nx, ny, nz) mean scattering coefficient, 1/m
    empty: np.ndarray           # (nx, ny, nz) int16: cells to the nearest cell with sigma > 0 (Chebyshev, capped)
    deep: np.ndarray            # (nx, ny, nz) bool: light_deep_paths from the cloud's thin parts (deep_cells)
    origin: np.ndarray          # (3,)
    cell: float
    albedo: np.ndarray          # (3,) the ground's
    g: float                    # mean cosine of the photons' Henyey-Greenstein scattering
    camera: np.ndarray          # (3,) where the field is seen from
    view_phase: np.ndarray      # (VIEW_TABLE,) the phase function the light towards the camera is weighed by
                                # (_view_phase), at cos theta spaced evenly over [-1, 1]
    air: bool                   # tally the fluence of cloud light (for the air samples of a render with air)


class Field(NamedTuple):
    """What the solve gives, RGB: per cell the scattered light towards the camera per unit sigma (W/m^2/sr) and the
    mean radiance of the light the clouds scattered (W/m^2/sr, the fluence of cloud light over 4 pi), the
    ground's scattered and sky irradiance (W/m^2); the red channel's power balance (W): what entered the box, left
    it, and was absorbed by the ground."""
    values: np.ndarray          # (nx, ny, nz, 3) float32
    ground: np.ndarray          # (nx, ny, 3) float32
    air: np.ndarray             # (ax, ay, az, 3) float32 on the air cells (air_dims)
    origin: np.ndarray
    cell: float
    power: dict


class Tallies:
    """The photons' lane tallies for a run of solves (the levels of one frame), carved from one buffer.  A fresh
    array's pages are faulted in and zeroed by the system as the photons first touch them, and each level's solve
    paid that again (docs/measurements.md); a used buffer is zeroed in place."""

    def __init__(self) -> None:
        self._buffer = np.zeros(0, np.float32)

    def zeros(self, shape: tuple[int, ...]) -> np.ndarray:
        n = int(np.prod(shape))
        if self._buffer.size < n:
            self._buffer = memory.zeros(n, np.float32)
            return self._buffer.reshape(shape)
        out = self._buffer[:n].reshape(shape)
        out.fill(0.0)
        return out


def air_dims(dims: tuple[int, int, int] | np.ndarray) -> tuple[int, int, int]:
    """The air cells over a grid of ``dims`` cells (the last ones reach past its box)."""
    return tuple(-(-int(n) // AIR_CELLS) for n in dims)


def empty_field() -> Field:
    return Field(np.zeros((1, 1, 1, 3), np.float32), np.zeros((1, 1, 3), np.float32),
                 np.zeros((1, 1, 1, 3), np.float32), np.zeros(3), 1.0, {})


def stacked(fields: list[Field], places: list[np.ndarray]) -> dict[str, np.ndarray]:
    """The fields of the levels (``places``: their levels.record) as the Lighting record's ``scattered*`` arrays,
    padded to the largest."""
    dims = np.array([f.values.shape[:3] for f in fields], np.int64)
    values = np.zeros((len(fields), *dims.max(axis=0), 3), np.float32)
    air = np.zeros((len(fields), *np.max([f.air.shape[:3] for f in fields], axis=0), 3), np.float32)
    ground = np.zeros((len(fields), *dims[:, :2].max(axis=0), 3), np.float32)
    for n, (f, (nx, ny, nz)) in enumerate(zip(fields, dims)):
        values[n, :nx, :ny, :nz] = f.values
        ax, ay, az = f.air.shape[:3]
        air[n, :ax, :ay, :az] = f.air
        ground[n, :nx, :ny] = f.ground
    return {"scattered": values, "scattered_ground": ground, "scattered_air": air,
            "scattered_origin": np.array([f.origin for f in fields], float),
            "scattered_cell": np.array([f.cell for f in fields], float), "scattered_dims": dims,
            "scattered_level": np.array(places, float).reshape(len(fields), -1)}


@njit(inline="always", cache=True)
def _uniform(state: np.uint64) -> tuple[np.uint64, float]:
    """splitmix64: the next state and a float in (0, 1)."""
    state = state + np.uint64(0x9E3779B97F4A7C15)
    z = state
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return state, ((z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@njit(inline="always", cache=True)
def _basis(dx: float, dy: float, dz: float) -> tuple[float, float, float, float, float, float]:
    """Two unit vectors perpendicular to d and to each other."""
    if abs(dz) < 0.9:
        ux, uy, uz = -dy, dx, 0.0
    else:
        ux, uy, uz = 0.0, -dz, dy
    n = 1.0 / math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux * n, uy * n, uz * n
    return ux, uy, uz, dy * uz - dz * uy, dz * ux - dx * uz, dx * uy - dy * ux


@njit(inline="always", cache=True)
def _turn(dx: float, dy: float, dz: float, cos_t: float, phi: float) -> tuple[float, float, float]:
    """The direction at angle acos(cos_t) from d, at azimuth phi about it."""
    ux, uy, uz, vx, vy, vz = _basis(dx, dy, dz)
    sin_t = math.sqrt(max(0.0, 1.0 - cos_t * cos_t))
    a, b = sin_t * math.cos(phi), sin_t * math.sin(phi)
    x, y, z = cos_t * dx + a * ux + b * vx, cos_t * dy + a * uy + b * vy, cos_t * dz + a * uz + b * vz
    n = 1.0 / math.sqrt(x * x + y * y + z * z)
    return x * n, y * n, z * n


@njit(inline="always", cache=True)
def hg_cos(g: float, xi: float) -> float:
    """cos(theta) drawn from Henyey-Greenstein of mean cosine g (xi uniform in (0, 1))."""
    if abs(g) < 1e-4:
        return 1.0 - 2.0 * xi
    s = (1.0 - g * g) / (1.0 - g + 2.0 * g * xi)
    return max(-1.0, min(1.0, (1.0 + g * g - s * s) / (2.0 * g)))


@njit(parallel=True, cache=True)
def coarse_sigma(out: np.ndarray, origin: np.ndarray, cell: float, sub: int, clouds: Clouds,
                 model: Model | None) -> None:
    """out[i, j, k]: the mean sigma over sub^3 points of each coarse cell (unoccupied points count as 0)."""
    nx, ny, nz = out.shape
    for n in prange(nx * ny):
        i, j = n // ny, n % ny
        for k in range(nz):
            total = 0.0
            for a in range(sub):
                x = origin[0] + (i + (a + 0.5) / sub) * cell
                for b in range(sub):
                    y = origin[1] + (j + (b + 0.5) / sub) * cell
                    for c in range(sub):
                        z = origin[2] + (k + (c + 0.5) / sub) * cell
                        if vol.occupied(clouds, x, y, z):
                            s, _ = it.cloud_values(clouds, model, x, y, z)
                            total += s
            out[i, j, k] = total / (sub * sub * sub)


# The additive recurrence of Roberts' R3 sequence (1 / phi, 1 / phi^2, 1 / phi^3, phi^4 = phi + 1): the sun's
# photons enter at well-spread points, which lowers the noise of the low orders of scattering.
R3 = (0.8191725133961645, 0.6710436067037893, 0.5497004779019703)


@njit(inline="always", cache=True)
def _entry(grid: LightGrid, dx: float, dy: float, dz: float, face: int, u: float,
           v: float) -> tuple[float, float, float]:
    """The point (u, v) in [0, 1)^2 of one face of the grid's box (0, 1, 2: the face crossed first by direction d
    along x, y or z), nudged inside."""
    nx, ny, nz = grid.sigma.shape
    lx, ly, lz = nx * grid.cell, ny * grid.cell, nz * grid.cell
    ox, oy, oz = grid.origin[0], grid.origin[1], grid.origin[2]
    eps = 1e-7 * grid.cell
    if face == 0:
        x = ox + eps if dx > 0.0 else ox + lx - eps
        return x, oy + u * ly, oz + v * lz
    if face == 1:
        y = oy + eps if dy > 0.0 else oy + ly - eps
        return ox + u * lx, y, oz + v * lz
    z = oz + eps if dz > 0.0 else oz + lz - eps
    return ox + u * lx, oy + v * ly, z


@njit(inline="always", cache=True)
def _box_exit(grid: LightGrid, x: float, y: float, z: float, dx: float, dy: float, dz: float, rx: float,
              ry: float, rz: float) -> tuple[float, bool]:
    """Distance from a point inside the box to its boundary along d (r = 1 / d), and whether that is the ground."""
    nx, ny, nz = grid.sigma.shape
    o, cell = grid.origin, grid.cell
    tx = ((o[0] + nx * cell - x) * rx if dx > 0.0 else (o[0] - x) * rx) if dx != 0.0 else math.inf
    ty = ((o[1] + ny * cell - y) * ry if dy > 0.0 else (o[1] - y) * ry) if dy != 0.0 else math.inf
    tz = ((o[2] + nz * cell - z) * rz if dz > 0.0 else (o[2] - z) * rz) if dz != 0.0 else math.inf
    t = max(0.0, min(tx, ty, tz))
    return t, tz <= tx and tz <= ty and dz < 0.0


@njit(inline="always", cache=True)
def _cell_of(grid: LightGrid, x: float, y: float, z: float) -> tuple[int, int, int]:
    nx, ny, nz = grid.sigma.shape
    o, per_cell = grid.origin, 1.0 / grid.cell
    return (min(nx - 1, max(0, int((x - o[0]) * per_cell))), min(ny - 1, max(0, int((y - o[1]) * per_cell))),
            min(nz - 1, max(0, int((z - o[2]) * per_cell))))


@njit(inline="always", cache=True)
def _tally(grid: LightGrid, tally: np.ndarray, i: int, j: int, k: int, dx: float, dy: float, dz: float,
           w0: float, w1: float, w2: float, length: float) -> None:
    """Add a straight piece of path to J of its cell, w l P_cl(w_in . w_cam) (RGB), and to its fluence, w l (red)."""
    o, cell = grid.origin, grid.cell
    cx = o[0] + (i + 0.5) * cell - grid.camera[0]
    cy = o[1] + (j + 0.5) * cell - grid.camera[1]
    cz = o[2] + (k + 0.5) * cell - grid.camera[2]
    n = math.sqrt(cx * cx + cy * cy + cz * cz)
    if n > 0.0:         # the scattering angle's cosine: w_in . w_cam, w_cam = -c / |c|
        p = _view(grid.view_phase, -(dx * cx + dy * cy + dz * cz) / n) * length
        cv = tally[i, j, k]
        cv[LIGHT] += w0 * p
        cv[LIGHT + 1] += w1 * p
        cv[LIGHT + 2] += w2 * p
        cv[FLUENCE] += w0 * length


@njit(inline="always", cache=True)
def _view(table: np.ndarray, cos_theta: float) -> float:
    """The view phase function at cos_theta, linear between its evenly spaced entries."""
    f = (cos_theta + 1.0) * 0.5 * (table.shape[0] - 1)
    i = min(max(int(f), 0), table.shape[0] - 2)
    t = min(max(f - i, 0.0), 1.0)
    return table[i] * (1.0 - t) + table[i + 1] * t


@njit(inline="always", cache=True)
def _tally_air(air: np.ndarray, i: int, j: int, k: int, w0: float, w1: float, w2: float, length: float) -> None:
    """Add a straight piece of a photon's path after a cloud scattered it, in cell (i, j, k), to the fluence of
    cloud light of the coarser air cell that holds it."""
    cv = air[i // AIR_CELLS, j // AIR_CELLS, k // AIR_CELLS]
    cv[0] += w0 * length
    cv[1] += w1 * length
    cv[2] += w2 * length


@njit(inline="always", cache=True)
def _tally_flight(grid: LightGrid, air: np.ndarray, x: float, y: float, z: float, dx: float, dy: float, dz: float,
                  w0: float, w1: float, w2: float, flight: float) -> None:
    """A flight through empty cells into the fluence of cloud light: an air cell's length of path at a time, each
    in the air cell that holds its middle (the cells the flight only grazes get their share from the filter)."""
    pieces = max(1, int(math.ceil(flight / (AIR_CELLS * grid.cell))))
    piece = flight / pieces
    for n in range(pieces):
        t = (n + 0.5) * piece
        i, j, k = _cell_of(grid, x + t * dx, y + t * dy, z + t * dz)
        _tally_air(air, i, j, k, w0, w1, w2, piece)


COLLIDED, GROUND, LEFT = 1, 2, 3


@njit(cache=True, _nrt=False)
def _trace(state: np.uint64, grid: LightGrid, x: float, y: float, z: float, dx: float, dy: float, dz: float,
           w: tuple[float, float, float], scattered: bool, tally: np.ndarray, air: np.ndarray, ground: np.ndarray,
           flux: np.ndarray) -> np.uint64:
    """Follow one photon of power w (RGB, W) from (x, y, z) along d until it leaves the box; add its path (once
    scattered) to tally and (once a cloud scattered it) to air, its ground hits to ground, and to flux (red
    channel) the power that leaves the box [0] and that the ground absorbs [1].  Far from the clouds
    (grid.empty >= 2) it flies through many cells at once."""
    nx, ny, nz = grid.sigma.shape
    cell = grid.cell
    ox, oy, oz = grid.origin[0], grid.origin[1], grid.origin[2]
    w0, w1, w2 = w
    start = max(w0, w1, w2)
    # run: the scatterings in a row in deep cells; similar: the flight under way is in the similar medium
    scale, run, similar = 1.0, 0, False
    cloud_light = False
    for _ in range(MAX_EVENTS):
        state, xi = _uniform(state)
        remaining = -math.log(xi) / scale       # optical distance (of the unscaled medium) to the next collision
        # Divisions cost several multiplications: the flight's cell steps multiply by 1 / d instead.
        rx = 1.0 / dx if dx != 0.0 else 0.0
        ry = 1.0 / dy if dy != 0.0 else 0.0
        rz = 1.0 / dz if dz != 0.0 else 0.0
        i, j, k = _cell_of(grid, x, y, z)
        event = 0
        while event == 0:
            empty = grid.empty[i, j, k]
            if empty >= 2:                      # no cloud within empty - 1 cells
                jump = (empty - 1) * cell
                t_exit, to_ground = _box_exit(grid, x, y, z, dx, dy, dz, rx, ry, rz)
                flight = min(jump, t_exit)
                if cloud_light:
                    _tally_flight(grid, air, x, y, z, dx, dy, dz, w0, w1, w2, flight)
                x, y, z = x + flight * dx, y + flight * dy, z + flight * dz
                if t_exit <= jump:
                    event = GROUND if to_ground else LEFT
                else:
                    i, j, k = _cell_of(grid, x, y, z)
                continue
            tx = ((i + (1 if dx > 0.0 else 0)) * cell + ox - x) * rx if dx != 0.0 else math.inf
            ty = ((j + (1 if dy > 0.0 else 0)) * cell + oy - y) * ry if dy != 0.0 else math.inf
            tz = ((k + (1 if dz > 0.0 else 0)) * cell + oz - z) * rz if dz != 0.0 else math.inf
            length = max(0.0, min(tx, ty, tz))
            s = grid.sigma[i, j, k]
            if s * length > remaining:
                length = remaining / s
                event = COLLIDED
            if scattered and length > 0.0:
                _tally(grid, tally, i, j, k, dx, dy, dz, w0, w1, w2, length)
            if cloud_light and length > 0.0:
                _tally_air(air, i, j, k, w0, w1, w2, length)
            x, y, z = x + length * dx, y + length * dy, z + length * dz
            if event == COLLIDED:
                break
            remaining -= s * length
            if tx <= ty and tx <= tz:
                i += 1 if dx > 0.0 else -1
                if i < 0 or i >= nx:
                    event = LEFT
            elif ty <= tz:
                j += 1 if dy > 0.0 else -1
                if j < 0 or j >= ny:
                    event = LEFT
            else:
                k += 1 if dz > 0.0 else -1
                if k >= nz:
                    event = LEFT
                elif k < 0:
                    event = GROUND
        if event == LEFT:
            flux[0] += w0
            return state
        if event == GROUND:     # tally (the unscattered sunlight is the camera's exact direct sun), reflect
            z = oz
            i, j, _ = _cell_of(grid, x, y, z)
            if scattered:
                ground[i, j, 0] += w0
                ground[i, j, 1] += w1
                ground[i, j, 2] += w2
            flux[1] += w0 * (1.0 - grid.albedo[0])
            w0, w1, w2 = w0 * grid.albedo[0], w1 * grid.albedo[1], w2 * grid.albedo[2]
            strongest = max(w0, w1, w2)
            if strongest < 0.1 * start:         # Russian roulette
                survive = strongest / (0.1 * start)
                state, xi = _uniform(state)
                if xi >= survive:
                    return state
                w0, w1, w2 = w0 / survive, w1 / survive, w2 / survive
            state, u = _uniform(state)
            state, v = _uniform(state)
            dx, dy, dz = _turn(0.0, 0.0, 1.0, math.sqrt(u), 2.0 * math.pi * v)
            scale, run, similar = 1.0, 0, False
        else:
            # Scattered by the phase function of the medium it came through, so that switching keeps how far a
            # photon goes on in its direction on average (g l_tr either way).
            state, u = _uniform(state)
            state, v = _uniform(state)
            dx, dy, dz = _turn(dx, dy, dz, hg_cos(0.0 if similar else grid.g, u), 2.0 * math.pi * v)
            run = run + 1 if grid.deep[i, j, k] else 0
            similar = run >= SIMILARITY_ORDER
            scale = 1.0 - grid.g if similar else 1.0
            cloud_light = grid.air
        scattered = True
    return state


@njit(cache=True)
def _box_areas(grid: LightGrid) -> tuple[float, float, float]:
    """The areas of the box's faces across x, y and z."""
    nx, ny, nz = grid.sigma.shape
    c2 = grid.cell * grid.cell
    return ny * nz * c2, nx * nz * c2, nx * ny * c2


@njit(inline="always", cache=True)
def _texel(grid: LightGrid, t: int) -> tuple[int, int, int, int, int]:
    """Entry texel t of the box's faces (one per cell of a face: face 0's ny * nz, then face 1's nx * nz, then face
    2's nx * ny): its face, its place (p, q) on the face and the face's texels (n1, n2), along _entry's u and v."""
    nx, ny, nz = grid.sigma.shape
    if t < ny * nz:
        return 0, t // nz, t % nz, ny, nz
    r = t - ny * nz
    if r < nx * nz:
        return 1, r // nz, r % nz, nx, nz
    r -= nx * nz
    return 2, r // ny, r % ny, nx, ny


@njit(parallel=True, cache=True)
def camera_importance(grid: LightGrid, direction: np.ndarray, hit: np.ndarray, seen: np.ndarray,
                      read: np.ndarray) -> None:
    """For the sun's light entering at entry texel t (_texel) along ``direction``: hit[t], the probability that it
    collides in the box, and seen[t], how much of the camera's view its first scattering lights (over the cells
    its line crosses, the probability that it first collides there times the share of the view the cell fills,
    (cell / d)^2 at a distance d from the camera, 1 within a cell, in the columns the camera reads: ``read``
    (nx, ny), 1 or 0).  Marched in half cells: an importance needs to be positive where it matters, not exact."""
    nx, ny, nz = grid.sigma.shape
    dx, dy, dz = direction[0], direction[1], direction[2]
    o, cell = grid.origin, grid.cell
    h = 0.5 * cell
    for t in prange(hit.shape[0]):
        face, p, q, n1, n2 = _texel(grid, t)
        x, y, z = _entry(grid, dx, dy, dz, face, (p + 0.5) / n1, (q + 0.5) / n2)
        through, view = 1.0, 0.0
        while (through > 1e-3 and o[0] <= x <= o[0] + nx * cell and o[1] <= y <= o[1] + ny * cell
               and o[2] <= z <= o[2] + nz * cell):
            i, j, k = _cell_of(grid, x, y, z)
            collided = through * (1.0 - math.exp(-grid.sigma[i, j, k] * h))
            if collided > 0.0 and read[i, j] > 0.0:
                cx = o[0] + (i + 0.5) * cell - grid.camera[0]
                cy = o[1] + (j + 0.5) * cell - grid.camera[1]
                cz = o[2] + (k + 0.5) * cell - grid.camera[2]
                view += collided * cell * cell / max(cx * cx + cy * cy + cz * cz, cell * cell)
            through -= collided
            x, y, z = x + h * dx, y + h * dy, z + h * dz
        hit[t], seen[t] = 1.0 - through, view


def sun_entries(grid: LightGrid, direction: np.ndarray, read: np.ndarray | None = None) -> tuple[np.ndarray,
                                                                                                 np.ndarray]:
    """Where the sun's photons enter: per entry texel (_texel), the cumulative probability and the factor on a
    photon's power.  Uniform over the beam (by the texels' projected areas), but among the light that collides a
    CAMERA_SHARE goes by how much of the camera's view its collisions fill (camera_importance) instead: about as
    many photons collide as before (a photon's work is its collisions), more of them where the camera looks.  The
    factor (uniform over actual probability) keeps every texel's power.  ``read`` (nx, ny): the columns whose
    light the camera reads (read_columns; all without it)."""
    nx, ny, nz = grid.sigma.shape
    c2 = grid.cell * grid.cell
    area = np.concatenate([np.full(ny * nz, c2 * abs(direction[0])), np.full(nx * nz, c2 * abs(direction[1])),
                           np.full(nx * ny, c2 * abs(direction[2]))])
    uniform = area / area.sum()
    hit, seen = np.zeros(area.shape), np.zeros(area.shape)
    if read is None:
        read = np.ones((nx, ny))
    camera_importance(grid, np.asarray(direction, float), hit, seen, read)
    weight = np.ones(area.shape)
    collides = hit > 0.0
    if collides.any():
        # Per texel, its collisions' mean share of the view against the mean over all collisions.
        mean_view = float((uniform * seen).sum() / (uniform * hit).sum())
        relative = seen[collides] / hit[collides] / mean_view
        weight[collides] = (1.0 - CAMERA_SHARE) + CAMERA_SHARE * relative
    probability = uniform * weight / (uniform * weight).sum()
    factor = np.divide(uniform, probability, out=np.zeros(area.shape), where=probability > 0.0)
    cdf = np.cumsum(probability)
    return cdf / cdf[-1], factor


@njit(inline="always", cache=True)
def _group(first: int, batches: int) -> int:
    """How many batches a lane sorts together from batch ``first`` on (first, first + LANES, ...; SORTED_BATCHES at
    most)."""
    return min(SORTED_BATCHES, (batches - first + LANES - 1) // LANES)


@njit(parallel=True, cache=True)
def trace_sun(grid: LightGrid, direction: np.ndarray, irradiance: np.ndarray, cdf: np.ndarray, factor: np.ndarray,
              batches: int, seed: int, tally: np.ndarray, air: np.ndarray, ground: np.ndarray,
              flux: np.ndarray) -> None:
    """Trace batches * BATCH photons of the sun (propagating along ``direction``, irradiance across the beam),
    entering through the box's faces by the texels' cumulative probability ``cdf``, each with its power times the
    texel's ``factor`` (sun_entries); tally[lane], air[lane], ground[lane] and flux[lane] as _trace's."""
    dx, dy, dz = direction[0], direction[1], direction[2]
    ax, ay, az = _box_areas(grid)
    total = ax * abs(dx) + ay * abs(dy) + az * abs(dz)
    scale = total / (batches * BATCH)
    state, r0 = _uniform(np.uint64(seed))
    state, r1 = _uniform(state)
    state, r2 = _uniform(state)
    for lane in prange(LANES):
        texels = np.empty(SORTED_BATCHES * BATCH, np.int64)
        states = np.empty(SORTED_BATCHES, np.uint64)
        for first in range(lane, batches, LANES * SORTED_BATCHES):
            group = _group(first, batches)
            # Photon n's entry: the texel by the first coordinate of R3 (the first cdf above it), the point in it
            # by the other two.
            for g in range(group):
                b = first + g * LANES
                states[g] = np.uint64(seed * 1_000_003 + b)
                for m in range(BATCH):
                    texels[g * BATCH + m] = np.searchsorted(cdf, (r0 + (b * BATCH + m) * R3[0]) % 1.0, side="right")
            for m in np.argsort(texels[:group * BATCH], kind="mergesort"):
                g = m // BATCH
                n, t = (first + g * LANES) * BATCH + m % BATCH, texels[m]
                face, p, q, n1, n2 = _texel(grid, t)
                x, y, z = _entry(grid, dx, dy, dz, face, (p + (r1 + n * R3[1]) % 1.0) / n1,
                                 (q + (r2 + n * R3[2]) % 1.0) / n2)
                f = scale * factor[t]
                w = (irradiance[0] * f, irradiance[1] * f, irradiance[2] * f)
                states[g] = _trace(states[g], grid, x, y, z, dx, dy, dz, w, False, tally[lane], air[lane],
                                   ground[lane], flux[lane])


@njit(inline="always", cache=True)
def _sky_photon(grid: LightGrid, state: np.uint64, total: float, top: float,
                sides_x: float) -> tuple[np.uint64, float, float, float, float, float, float]:
    """A sky photon's entry point and direction: its face by the faces' shares of the power (``top``, ``sides_x``
    of ``total``), its direction cosine-distributed about the face's inward normal."""
    state, u = _uniform(state)
    state, side = _uniform(state)
    sign = 1.0 if side < 0.5 else -1.0
    state, a = _uniform(state)
    state, c = _uniform(state)
    if u * total < top:
        face, nxv, nyv, nzv = 2, 0.0, 0.0, -1.0
    elif u * total < top + sides_x:
        face, nxv, nyv, nzv = 0, sign, 0.0, 0.0
    else:
        face, nxv, nyv, nzv = 1, 0.0, sign, 0.0
    dx, dy, dz = _turn(nxv, nyv, nzv, math.sqrt(a), 2.0 * math.pi * c)
    if dz > 0.0:        # a side's upward half: its mirror image, downward, has the same density
        dz = -dz
    state, u = _uniform(state)
    state, v = _uniform(state)
    x, y, z = _entry(grid, dx, dy, dz, face, u, v)
    return state, x, y, z, dx, dy, dz


@njit(parallel=True, cache=True)
def trace_sky(grid: LightGrid, radiance: np.ndarray, batches: int, seed: int, tally: np.ndarray, air: np.ndarray,
              ground: np.ndarray, flux: np.ndarray) -> None:
    """Trace batches * BATCH photons of a uniform sky of ``radiance`` (over the upper hemisphere), entering through
    the top and the four sides; each face's photons are cosine-distributed about its inward normal."""
    ax, ay, az = _box_areas(grid)
    # Power through the top: pi L A_z; through each side (downward directions only): pi / 2 L A.
    top, sides_x, sides_y = az, ax, ay
    total = top + sides_x + sides_y
    scale = math.pi * total / (batches * BATCH)
    w = (radiance[0] * scale, radiance[1] * scale, radiance[2] * scale)
    _, ny, nz = grid.sigma.shape
    for lane in prange(LANES):
        starts, cells = np.empty((SORTED_BATCHES * BATCH, 6)), np.empty(SORTED_BATCHES * BATCH, np.int64)
        states = np.empty(SORTED_BATCHES, np.uint64)
        for first in range(lane, batches, LANES * SORTED_BATCHES):
            group = _group(first, batches)
            for g in range(group):
                state = np.uint64(seed * 1_000_003 + first + g * LANES + 7_777_777)
                for m in range(g * BATCH, (g + 1) * BATCH):
                    state, x, y, z, dx, dy, dz = _sky_photon(grid, state, total, top, sides_x)
                    starts[m] = x, y, z, dx, dy, dz
                    i, j, k = _cell_of(grid, x, y, z)
                    cells[m] = (i * ny + j) * nz + k
                states[g] = state
            for m in np.argsort(cells[:group * BATCH], kind="mergesort"):
                g = m // BATCH
                x, y, z, dx, dy, dz = starts[m]
                states[g] = _trace(states[g], grid, x, y, z, dx, dy, dz, w, True, tally[lane], air[lane],
                                   ground[lane], flux[lane])


def solve(clouds: Clouds, model: Model | None, min_voxel: float, camera: np.ndarray, sun_direction: np.ndarray,
          l_sun_cl: np.ndarray, sky_radiance: np.ndarray, albedo: np.ndarray, phase: Phase, g: float,
          preset: dict[str, float | str], ground_z: float = 0.0, seed: int = 1,
          box: tuple[np.ndarray, np.ndarray] | None = None, air: bool = True, place: np.ndarray | None = None,
          ratio_passes: int = 1, tallies: Tallies | None = None) -> Field:
    """The scattered light of one frame over the clouds' box (or ``box``, (min xyz, max xyz): one level of
    detail's), down to the ground at ``ground_z``, seen from ``camera``: the sun (towards ``sun_direction``,
    irradiance ``l_sun_cl`` at the clouds) and a uniform sky of ``sky_radiance`` (RGB); the photons scatter by
    Henyey-Greenstein of mean cosine g, the camera sees them through ``phase``; ``air`` off leaves out the air's
    cloud light (a render without air does not read it); ``place``: the level's record as its light is weighed
    (levels.light_places), whose sun photons then aim at the columns the camera reads its light in;
    ``ratio_passes``: how many times the ratio of the tallies is smoothed (filtered); ``tallies``: the buffer the
    photons are tallied in, shared by the solves of one frame."""
    cell = float(preset["light_cell_voxels"]) * min_voxel
    lo, hi = (clouds.box_min, clouds.box_max) if box is None else box
    lo = np.array(lo, float) - cell
    hi = np.array(hi, float) + cell
    lo[2] = min(ground_z, float(clouds.box_min[2]))
    dims = np.ceil((hi - lo) / cell).astype(np.int64)
    scale = (np.prod(dims, dtype=float) / (float(preset["light_max_mcells"]) * 1e6)) ** (1.0 / 3.0)
    if scale > 1.0:                     # keep the grid within memory: coarser cells
        cell *= scale
        dims = np.ceil((hi - lo) / cell).astype(np.int64)
    nx, ny, nz = (int(n) for n in dims)
    sigma = np.zeros((nx, ny, nz))
    coarse_sigma(sigma, lo, cell, int(min(2, max(1, math.ceil(cell / min_voxel)))), clouds, model)
    deep = deep_cells(sigma, cell, g, float(preset["light_deep_paths"]))
    grid = LightGrid(sigma, empty_distance(sigma), deep, lo, cell, np.asarray(albedo, float), float(g),
                     np.asarray(camera, float), _view_phase(phase), air)
    tally = (tallies or Tallies()).zeros((LANES, nx, ny, nz, CHANNELS))
    air_tally = np.zeros((LANES, *(air_dims((nx, ny, nz)) if air else (1, 1, 1)), 3), np.float32)
    ground = np.zeros((LANES, nx, ny, 3), np.float32)
    flux = np.zeros((LANES, 2))
    # Photons between the sun and the sky in proportion to the power each sends into the box, a quarter at least
    # each (the sky lights the ground under the clouds): the sun's crosses the box's projected area, the sky's
    # pi L times its faces' area (trace_sun, trace_sky).
    areas = np.array(_box_areas(grid))
    propagation = -np.asarray(sun_direction, float)
    sun_area = float(areas @ np.abs(propagation)) if propagation[2] < 0.0 else 0.0
    sky_area = math.pi * float(areas.sum())
    sun_power, sky_power = float(np.mean(l_sun_cl)) * sun_area, float(np.mean(sky_radiance)) * sky_area
    if sun_power + sky_power <= 0.0:
        return Field(np.zeros((nx, ny, nz, 3), np.float32), ground[0], air_tally[0], lo, cell,
                     {"entered": 0.0, "left": 0.0, "absorbed": 0.0})
    batches = max(2, int(math.ceil(float(preset["light_photons_m"]) * 1e6 / BATCH)))
    sky_share = 0.0 if sky_power == 0.0 else (1.0 if sun_power == 0.0 else
                                              min(0.75, max(0.25, sky_power / (sun_power + sky_power))))
    sky_batches = int(round(batches * sky_share))
    if batches - sky_batches:
        cdf, factor = sun_entries(grid, propagation, None if place is None else read_columns(place, grid))
        trace_sun(grid, propagation, np.asarray(l_sun_cl, float), cdf, factor, batches - sky_batches, seed, tally,
                  air_tally, ground, flux)
    if sky_batches:
        trace_sky(grid, np.asarray(sky_radiance, float), sky_batches, seed, tally, air_tally, ground, flux)
    entered = ((l_sun_cl[0] * sun_area if batches - sky_batches else 0.0)
               + (sky_radiance[0] * sky_area if sky_batches else 0.0))
    power = {"entered": float(entered), "left": float(flux[:, 0].sum()), "absorbed": float(flux[:, 1].sum())}
    values = filtered(tally.sum(axis=0), ratio_passes) / np.float32(cell ** 3)
    air_light = smooth(air_tally.sum(axis=0), 3) / np.float32(4.0 * math.pi * (AIR_CELLS * cell) ** 3)
    return Field(values, smooth(ground.sum(axis=0), 2) / np.float32(cell ** 2), air_light, lo, cell, power)


def read_columns(place: np.ndarray, grid: LightGrid) -> np.ndarray:
    """(nx, ny): 1 on the columns of cells whose light a camera sample reads with a weight above 0 (a level's
    light beyond its band is another level's), and their neighbours (a sample reads between cell centres); 0
    elsewhere."""
    nx, ny, _ = grid.sigma.shape
    x, y = (grid.origin[a] + (np.arange(-1, n + 1) + 0.5) * grid.cell for a, n in ((0, nx), (1, ny)))
    weight = np.zeros((1, nx + 2, ny + 2))
    levels.column_weights(np.asarray(place, float), x[None, :], y[None, :], weight, True)
    weight = weight[0]
    read = np.zeros((nx, ny))
    for a in range(3):
        for b in range(3):
            read = np.maximum(read, weight[a:a + nx, b:b + ny] > 0.0)
    return read


_VIEW_PHASES: dict = {}        # the last phase function's view table, by its parameters and the blur


def _view_phase(phase: Phase) -> np.ndarray:
    """The phase function the tally weighs a path's light towards the camera by: the cloud's, blurred over
    VIEW_BLUR_DEG (phase.blurred), on VIEW_TABLE values of cos theta (the blur leaves nothing finer); cached for
    the frames of an animation."""
    key = (phase.kind, phase.params.tobytes(), phase.cos_table.tobytes(), phase.values.tobytes(), VIEW_BLUR_DEG)
    if key not in _VIEW_PHASES:
        _VIEW_PHASES.clear()
        cos_theta, values = ph.blurred(phase, math.radians(VIEW_BLUR_DEG))
        _VIEW_PHASES[key] = np.interp(np.linspace(-1.0, 1.0, VIEW_TABLE), cos_theta, values)
    return _VIEW_PHASES[key]


def filtered(tally: np.ndarray, passes: int = 1) -> np.ndarray:
    """J per cell from the summed tally (RGB light towards the camera, then fluence): each cell's own fluence
    times the smoothed ratio of the two.  The light's noise is the phase function's forward peak towards the camera;
    the fluence has none of it, and it holds the field's steep rise at a lit face.  Smoothing the light itself
    (two passes) blurred that rise into the cells behind it: clouds came out 11-16 % too dark against Cycles.
    Cells never tallied (flown through) have no fluence and add nothing to their neighbours.  The ratio's two
    tallies are smoothed ``passes`` times (more for the outer levels of detail: levels.ratio_passes)."""
    light, fluence = tally[..., LIGHT:FLUENCE], tally[..., FLUENCE:FLUENCE + 1]
    ratio = smooth(light, 3, passes=passes) / np.maximum(smooth(fluence, 3, passes=passes), np.float32(1e-30))
    return np.ascontiguousarray(fluence * ratio, np.float32)


def deep_cells(sigma: np.ndarray, cell: float, g: float, paths: float, reach: int = 16) -> np.ndarray:
    """Per cell, whether a cube of r cells each way about it (r up to ``reach``) lies in the cloud with its least
    sigma putting its faces ``paths`` transport mean free paths or more from every point of the cell (r cells away
    at least); every cell for ``paths`` 0."""
    if paths <= 0.0:
        return np.ones(sigma.shape, bool)
    deep = np.zeros(sigma.shape, bool)
    least, eroded = sigma.astype(np.float32), np.empty(sigma.shape, np.float32)
    path_per_cell = cell * (1.0 - g)
    for r in range(1, reach + 1):
        _eroded(least, eroded)
        least, eroded = eroded, least
        if float(least.max()) * reach * path_per_cell < paths:     # no cube this size or larger can be deep
            break
        deep |= least * np.float32(r * path_per_cell) >= paths
    return deep


@njit(parallel=True, cache=True)
def _eroded(field: np.ndarray, out: np.ndarray) -> None:
    """out: the least value of field over each cell's 3 x 3 x 3 cube, 0 in the grid's outermost cells (the clear
    air around a light grid)."""
    nx, ny, nz = field.shape
    for n in prange(nx * ny):
        i, j = n // ny, n % ny
        for k in range(nz):
            if i == 0 or j == 0 or k == 0 or i == nx - 1 or j == ny - 1 or k == nz - 1:
                out[i, j, k] = 0.0
                continue
            least = field[i, j, k]
            for a in range(i - 1, i + 2):
                for b in range(j - 1, j + 2):
                    for c in range(k - 1, k + 2):
                        least = min(least, field[a, b, c])
            out[i, j, k] = least


def empty_distance(sigma: np.ndarray, limit: int = 32) -> np.ndarray:
    """Per cell, the Chebyshev distance in cells to the nearest cell with sigma > 0 (0 in one; at most limit)."""
    reach = sigma > 0.0
    distance = np.full(sigma.shape, limit, np.int16)
    distance[reach] = 0
    for d in range(1, limit):
        grown = reach.copy()
        for axis in range(3):       # the 3 x 3 x 3 cube is three 1-D dilations
            g = np.moveaxis(grown, axis, 0)
            g[1:] |= g[:-1].copy()
            g[:-1] |= g[1:].copy()
        distance[grown & ~reach] = d
        if grown.all():
            break
        reach = grown
    return distance


def smooth(field: np.ndarray, axes: int, passes: int = 2) -> np.ndarray:
    """The binomial kernel (1, 2, 1) / 4, ``passes`` times along each of the first ``axes`` axes, edges repeated.
    Two passes take a cell's noise to about a seventh in 3-D, at the cost of a cell's blur."""
    field = np.ascontiguousarray(field, np.float32)
    order = [a for _ in range(passes) for a in range(axes)]
    buffers = [np.empty_like(field) for _ in range(min(2, len(order)))]
    for n, axis in enumerate(order):
        shape = (int(np.prod(field.shape[:axis])), field.shape[axis], int(np.prod(field.shape[axis + 1:])))
        _binomial(field.reshape(shape), buffers[n % 2].reshape(shape))
        field = buffers[n % 2]
    return field


@njit(parallel=True, cache=True)
def _binomial(field: np.ndarray, out: np.ndarray) -> None:
    """out[a, i, b] = (field[a, i - 1, b] + 2 field[a, i, b] + field[a, i + 1, b]) / 4, edges repeated: the
    kernel along the middle axis (numpy's shifted copies took 0.16 s for a 202 x 202 x 49 x 3 field, this 0.03 s,
    the same values)."""
    na, n, nb = field.shape
    for m in prange(na * n):
        a, i = m // n, m % n
        lo, hi = max(i - 1, 0), min(i + 1, n - 1)
        for b in range(nb):
            out[a, i, b] = np.float32(0.25) * field[a, lo, b] + np.float32(0.5) * field[a, i, b] + \
                np.float32(0.25) * field[a, hi, b]
