"""The sun's direction from a place and a time: NOAA's solar position algorithm (after Meeus, *Astronomical
Algorithms*, 1991), about 0.01° for the years 1901–2099, without atmospheric refraction (the renderer bends
no rays)."""
import datetime
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Place:
    latitude_deg: float             # north positive
    longitude_deg: float            # east positive
    date: datetime.date             # the calendar day at frame_start's clock hour 0
    utc_offset_h: float = 0.0       # clock time minus UTC


def julian_day(moment: datetime.datetime) -> float:
    """Julian day of a UTC moment (2451545.0 is 2000-01-01 12:00 UTC)."""
    j2000 = datetime.datetime(2000, 1, 1, 12, tzinfo=datetime.timezone.utc)
    return 2451545.0 + (moment - j2000).total_seconds() / 86400.0


def sun_direction(place: Place, clock_hour: float) -> tuple[float, float]:
    """(elevation, azimuth) in degrees, azimuth clockwise from north, at ``clock_hour`` hours after midnight
    of ``place.date`` in local clock time (hours past 24 run into the next days)."""
    midnight = datetime.datetime.combine(place.date, datetime.time(), tzinfo=datetime.timezone.utc)
    moment = midnight + datetime.timedelta(hours=clock_hour - place.utc_offset_h)
    t = (julian_day(moment) - 2451545.0) / 36525.0          # Julian centuries since J2000
    mean_longitude = (280.46646 + t * (36000.76983 + t * 0.0003032)) % 360.0
    anomaly = math.radians(357.52911 + t * (35999.05029 - 0.0001537 * t))
    eccentricity = 0.016708634 - t * (0.000042037 + 0.0000001267 * t)
    centre = (math.sin(anomaly) * (1.914602 - t * (0.004817 + 0.000014 * t))
              + math.sin(2 * anomaly) * (0.019993 - 0.000101 * t) + math.sin(3 * anomaly) * 0.000289)
    omega = math.radians(125.04 - 1934.136 * t)
    apparent_longitude = math.radians(mean_longitude + centre - 0.00569 - 0.00478 * math.sin(omega))
    obliquity = math.radians(23.0 + (26.0 + (21.448 - t * (46.815 + t * (0.00059 - t * 0.001813))) / 60.0) / 60.0
                             + 0.00256 * math.cos(omega))
    declination = math.asin(math.sin(obliquity) * math.sin(apparent_longitude))
    y = math.tan(obliquity / 2) ** 2
    l0 = math.radians(mean_longitude)
    equation_of_time_min = 4.0 * math.degrees(
        y * math.sin(2 * l0) - 2 * eccentricity * math.sin(anomaly)
        + 4 * eccentricity * y * math.sin(anomaly) * math.cos(2 * l0)
        - 0.5 * y * y * math.sin(4 * l0) - 1.25 * eccentricity ** 2 * math.sin(2 * anomaly))
    utc_minutes = moment.hour * 60.0 + moment.minute + (moment.second + moment.microsecond * 1e-6) / 60.0
    true_solar_minutes = (utc_minutes + equation_of_time_min + 4.0 * place.longitude_deg) % 1440.0
    hour_angle = math.radians(true_solar_minutes / 4.0 - 180.0)
    latitude = math.radians(place.latitude_deg)
    cos_zenith = (math.sin(latitude) * math.sin(declination)
                  + math.cos(latitude) * math.cos(declination) * math.cos(hour_angle))
    elevation = math.asin(max(-1.0, min(1.0, cos_zenith)))
    # Azimuth from the local east, north and up components of the direction to the sun.
    east = -math.cos(declination) * math.sin(hour_angle)
    north = (math.cos(latitude) * math.sin(declination)
             - math.sin(latitude) * math.cos(declination) * math.cos(hour_angle))
    return math.degrees(elevation), math.degrees(math.atan2(east, north)) % 360.0
