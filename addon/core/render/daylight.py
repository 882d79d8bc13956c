"""The sun and sky that the renderer's atmosphere gives at the ground, for matching other renderers to it.

``sun_at_ground`` is the sunlight after the air (irradiance and colour, what a Sun light should be in a
renderer with no atmosphere of its own); ``zenith_radiance`` is the clear sky straight up, the renderer's own
output for a camera looking at the zenith (to scale another sky model to the same brightness).
"""
from __future__ import annotations

import numpy as np

from ..sky import Camera, Sun
from . import atmosphere as atm
from . import renderer as R


def sun_at_ground(elevation_deg: float, azimuth_deg: float, irradiance: float = 1.0,
                  altitude_m: float = 1.0) -> tuple[float, tuple[float, float, float]]:
    """(strength, rgb colour with max 1) of the sun after the atmosphere, seen from ``altitude_m``."""
    d = Sun(elevation_deg, azimuth_deg).direction()
    t = np.empty(3)
    atm.transmittance_to_space(0.0, 0.0, altitude_m, d[0], d[1], d[2], 500, t)
    peak = t.max()
    if peak <= 0.0:
        return 0.0, (1.0, 1.0, 1.0)
    return irradiance * peak, tuple(float(c) for c in t / peak)


def zenith_radiance(elevation_deg: float, azimuth_deg: float, irradiance: float = 1.0,
                    quality: str = "default") -> np.ndarray:
    """Linear RGB radiance of the clear sky straight up, as the renderer draws it."""
    camera = Camera.look_at((0.0, 0.0, 1.0), (0.0, 1e-3, 1000.0), focal_mm=500.0)
    scene = R.RenderScene(camera, Sun(elevation_deg, azimuth_deg, irradiance), [], None)
    out = R.render(scene, R.RenderSettings(quality=quality), 4, 4)
    return out.rgb.reshape(-1, 3).mean(axis=0)
