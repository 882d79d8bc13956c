"""The voxel grid the model is baked on: bricks of BRICK^3 voxels (one VDB leaf node), voxel centres at
(x0 + (i + 0.5) voxel, y0 + (j + 0.5) voxel, z0 + (k + 0.5) voxel)."""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    from .sky import Domain


BRICK = 8   # voxels along each side of a brick: a VDB leaf node


class VoxelGrid(NamedTuple):
    x0: float
    y0: float
    z0: float
    voxel: float            # metres
    nx: int
    ny: int
    nz: int


def of_domain(domain: Domain) -> VoxelGrid:
    """The grid of a ``sky.Domain``."""
    nx, ny, nz = domain.shape()
    return VoxelGrid(float(domain.x[0]), float(domain.y[0]), float(domain.z[0]), float(domain.voxel_size),
                     int(nx), int(ny), int(nz))
