"""The sky settings' sun: fixed angles, or a place and date whose sun moves with each frame's hour.

With Time and Place on, a frame change turns the Multigenre Sun light and writes the angles it computed into
Sun Elevation and Azimuth, so Cycles, the engine and the panel agree."""
import datetime
import math

import bpy
from mathutils import Vector

from ..core import solar_position
from ..core.sky import Sun

SUN_NAME = "Multigenre Sun"


def place(settings):
    """The settings' place as a core Place, or None when Time and Place is off."""
    if not settings.use_sun_position:
        return None
    year, month, day = settings.date
    try:
        date = datetime.date(year, month, day)
    except ValueError as exc:
        raise ValueError(f"Date {year}-{month:02d}-{day:02d}: {exc}") from None
    return solar_position.Place(math.degrees(settings.latitude), math.degrees(settings.longitude), date,
                                settings.utc_offset)


def clock_hour(scene, frame=None):
    s = scene.multigenre_sky
    frame = scene.frame_current if frame is None else frame
    return s.start_hour + (frame - scene.frame_start) * s.hours_per_frame


def angles_deg(scene, frame=None):
    """(elevation, azimuth) of the settings' sun in degrees at ``frame`` (default: the current frame)."""
    s = scene.multigenre_sky
    where = place(s)
    if where is None:
        return math.degrees(s.sun_elevation), math.degrees(s.sun_azimuth)
    return solar_position.sun_direction(where, clock_hour(scene, frame))


def follow(scene):
    """With Time and Place on: the angles of the current frame into the settings and the Multigenre Sun light."""
    s = scene.multigenre_sky
    if not s.use_sun_position:
        return
    try:
        elevation, azimuth = angles_deg(scene)
    except ValueError:
        return                  # an impossible date: the bake and the render report it
    s.sun_elevation, s.sun_azimuth = math.radians(elevation), math.radians(azimuth % 360.0)
    light = bpy.data.objects.get(SUN_NAME)
    if light is not None and light.type == "LIGHT" and light.name in scene.collection.all_objects:
        aim(light, Sun(elevation, azimuth).direction())


def irradiance():
    """The Multigenre Sun light's strength (the irradiance above the air, as the engine reads it), else 1."""
    light = bpy.data.objects.get(SUN_NAME)
    return light.data.energy if light is not None and light.type == "LIGHT" else 1.0


def aim(light, toward_sun):
    """Turn a Sun light so that it shines from ``toward_sun`` (a light shines down its -Z)."""
    light.rotation_mode = "QUATERNION"
    light.rotation_quaternion = (-Vector(tuple(toward_sun))).to_track_quat("-Z", "Y")


@bpy.app.handlers.persistent
def follow_on_frame_change(scene, depsgraph=None):
    follow(scene)


def register():
    bpy.app.handlers.frame_change_pre.append(follow_on_frame_change)


def unregister():
    if follow_on_frame_change in bpy.app.handlers.frame_change_pre:
        bpy.app.handlers.frame_change_pre.remove(follow_on_frame_change)
