"""A RenderScene from a sky description: bake its genres (if any), add its referenced VDB files, place the camera."""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING

from .. import bake as bake_mod
from .. import levels
from .. import model as model_mod
from . import phase as ph
from . import renderer as R
from . import volumes as vol

if TYPE_CHECKING:
    from ..sky import Camera, Sky
    from .renderer import RenderScene, RenderSettings



def camera(sky: Sky) -> Camera:
    """The sky's camera with its defaults filled in (south of the domain, looking at its middle)."""
    return sky.camera.for_domain(sky.domain)


def settings(sky: Sky, mode: str | None = None, quality: str | None = None,
             scattering: str | None = None) -> RenderSettings:
    r = sky.render
    return R.RenderSettings(mode=mode or r.mode, quality=quality or r.quality, scattering=scattering or r.scattering,
                            phase=ph.Phase(r.phase, g=r.g, diameter_um=r.droplet_diameter_um),
                            atmosphere=r.atmosphere, ambient=r.ambient, ground_albedo=r.ground_albedo,
                            curvature=r.curvature)


def scene(sky: Sky, progress: Callable | None = None, baked: None = None, procedural: bool = False) -> RenderScene:
    """The render scene of a sky; ``baked`` reuses a BakeResult of the same sky.  ``procedural`` also packs
    the model itself, for renders that evaluate it at every sample (``RenderSettings.procedural``)."""
    volumes = []
    model = None
    places = []                 # levels of detail: their levels.record
    if sky.genres:
        result = baked or bake_mod.bake(sky, progress=progress)
        if procedural and result.levels:
            raise ValueError("procedural rendering evaluates the model over level 0 only: render a sky with "
                             "[domain] horizon_km from its grids")
        for r in [result] + [r for _, r in result.levels]:
            if len(r.origins):
                volumes.append(vol.from_bake(r, sky.memory_budget_gb))
        if result.levels:
            places = [levels.record(level) for level in [result.level] + [level for level, _ in result.levels]]
        if procedural and len(result.origins):
            model = model_mod.of_plan(bake_mod.plan(sky))
    for ref in sky.volumes:
        volumes.append(vol.from_vdb(ref.path, density_scale=ref.density_scale,
                                   budget_gb=sky.memory_budget_gb))
    # VDB files of a bake with levels say so in their metadata
    return R.RenderScene(camera(sky), sky.current_sun, volumes, terrain(sky), model,
                         levels=places or vol.levels_of(volumes))


def terrain(sky: Sky) -> None:
    """The sky's terrain as a height field for the ground (unfiltered: the clouds follow the filtered one),
    laid over the domain unless the terrain gives its own extent; None without a terrain."""
    t = sky.terrain
    if t.source == "none":
        return None
    return dataclasses.replace(t, extent_x=t.extent_x or sky.domain.x, extent_y=t.extent_y or sky.domain.y)
