"""A RenderScene from a sky description: bake its genres (if any), add its referenced VDB files, place the camera."""
import math

import numpy as np

from .. import bake as bake_mod
from . import phase as ph
from . import procedural as proc_mod
from . import renderer as R
from . import volumes as vol


def euler_xyz(degrees):
    """Blender's XYZ Euler rotation (degrees) as a 3x3 matrix."""
    x, y, z = (math.radians(a) for a in degrees)
    rx = np.array([[1, 0, 0], [0, math.cos(x), -math.sin(x)], [0, math.sin(x), math.cos(x)]])
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rz = np.array([[math.cos(z), -math.sin(z), 0], [math.sin(z), math.cos(z), 0], [0, 0, 1]])
    return rz @ ry @ rx


def camera(sky):
    c = sky.camera
    d = sky.domain
    position = c.position or ((d.x[0] + d.x[1]) / 2, d.y[0] - 0.45 * (d.y[1] - d.y[0]), 300.0)
    kw = dict(type=c.type, focal_mm=c.focal_mm, sensor_mm=c.sensor_mm, sensor_fit=c.sensor_fit, shift=c.shift,
              clip_start=c.clip[0], clip_end=c.clip[1])
    if c.rotation_deg is not None:
        return R.Camera(position=position, rotation=euler_xyz(c.rotation_deg), **kw)
    target = c.target or ((d.x[0] + d.x[1]) / 2, (d.y[0] + d.y[1]) / 2, d.z[0] + 0.3 * (d.z[1] - d.z[0]))
    return R.Camera.look_at(position, target, **kw)


def settings(sky, mode=None, quality=None):
    r = sky.render
    return R.RenderSettings(mode=mode or r.mode, quality=quality or r.quality,
                            phase=ph.Phase(r.phase, g=r.g, diameter_um=r.droplet_diameter_um),
                            atmosphere=r.atmosphere, ambient=r.ambient, ground_albedo=r.ground_albedo)


def scene(sky, progress=None, baked=None, procedural=False):
    """The render scene of a sky; ``baked`` reuses a BakeResult of the same sky.  ``procedural`` also packs
    the model itself, for renders that evaluate it at every sample (``RenderSettings.procedural``)."""
    volumes = []
    model = None
    if sky.genres:
        result = baked or bake_mod.bake(sky, progress=progress)
        if len(result.origins):
            volumes.append(vol.from_bake(result))
            if procedural:
                model = proc_mod.pack(bake_mod.plan(sky))
    for ref in sky.volumes:
        volumes.append(vol.from_vdb(ref.path, density_scale=ref.density_scale))
    sun = R.Sun(sky.sun.elevation_deg, sky.sun.azimuth_deg, sky.sun.irradiance)
    return R.RenderScene(camera(sky), sun, volumes, terrain(sky), model)


def terrain(sky):
    """The sky's terrain as a height field for the ground (unfiltered: the clouds follow the filtered one)."""
    t = sky.terrain
    if t.source == "none":
        return None
    if t.source == "array":
        heights = np.asarray(t.array, float)
    else:
        from .. import maps
        lo, hi = t.height_range
        heights = lo + (hi - lo) * maps.read_image(t.image)
    return R.Terrain(heights, sky.domain.x, sky.domain.y)
