"""Sky settings stored on the scene (``scene.multigenre_sky``), mirroring ``core.sky``.

A genre's parameters are generated from ``addon/data/*_parameters.toml`` so
their bounds and tooltips are the sky file's."""
import math

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    IntVectorProperty,
    PointerProperty,
    StringProperty,
)

from ..core import genres as genre_table

HOURS_PER_FRAME = 10.0 / 3600.0     # a new scene's time-lapse: 10 s a frame keeps a painted sky in view
FILE_VERSION = 2                    # 2: sun angles in radians, 10 s a frame, "Multigenre Sky Nodes" modifier


def _sun_position_changed(self, context):
    from . import sun_position
    sun_position.follow(self.id_data)


def _genre_items(self, context):
    return [(g, g.capitalize(), "") for g in genre_table.modelled_genres()]


def _species_items(self, context):
    g = genre_table.modelled_genres().get(self.genre)
    names = tuple(g.species) if g else ("",)
    return [(s or "NONE", s.capitalize() or "-", "") for s in names]


def _genre_changed(self, context):
    """A genre chosen in the UI takes its default species, and with it that species' parameters."""
    g = genre_table.modelled_genres().get(self.genre)
    self.species = (g.default_species or "NONE") if g else "NONE"
    self.reset_parameters()


def _species_changed(self, context):
    self.reset_parameters()


def _genre_parameter_annotations():
    """One property per parameter of either kind (shared names have the same bounds in both files)."""
    out = {}
    specs = {}
    for kind in genre_table.KINDS:
        for spec in genre_table.parameter_specs(kind):
            specs.setdefault(spec.name, spec)
    for spec in specs.values():
        label = spec.name.replace("_m", " (m)").replace("_", " ").strip().capitalize()
        if spec.integer:
            out[spec.name] = IntProperty(name=label, description=spec.doc, min=int(spec.min), max=int(spec.max),
                                         default=int(spec.min))
        else:
            out[spec.name] = FloatProperty(name=label, description=spec.doc, min=spec.min, max=spec.max,
                                           default=spec.min)
    return out


class MULTIGENRE_PG_cell(bpy.types.PropertyGroup):
    location: FloatVectorProperty(name="Location (m)", size=2, description="x and y of a cumulonimbus cell's axis")


class MULTIGENRE_PG_coverage_key(bpy.types.PropertyGroup):
    frame: IntProperty(name="Frame", description="Frame at which this map is the genre's coverage")
    image: PointerProperty(name="Image", type=bpy.types.Image,
                           description="Coverage map (first channel, 0 to 1), laid over the map extent")


class MULTIGENRE_PG_genre(bpy.types.PropertyGroup):
    __annotations__ = {
        "genre": EnumProperty(name="Genre", items=_genre_items, update=_genre_changed,
                              description="Cloud genre; choosing one loads its default species' parameters"),
        "species": EnumProperty(name="Species", items=_species_items, update=_species_changed,
                                description="Species of the genre; choosing one loads its parameters"),
        "enabled": BoolProperty(name="Enabled", default=True,
            description="Bake this genre (off: kept in the list, left out of the sky)"),
        "coverage_source": EnumProperty(name="Coverage", description="Where the genre is", items=[
            ("CONSTANT", "Constant", "The same coverage everywhere"),
            ("IMAGE", "Image", "A coverage map laid over the domain (top edge = +y)"),
            ("KEYS", "Keyed Images", "Coverage maps keyed at frames, interpolated between keys"),
            ("PROCEDURAL", "Procedural", "Noise thresholded to cover a fraction of the domain")]),
        "coverage_value": FloatProperty(name="Value", min=0.0, max=1.0, default=1.0, subtype="FACTOR",
            description="Coverage everywhere in the domain: 0 no cloud, 1 the genre everywhere its model allows"),
        "coverage_image": PointerProperty(name="Image", type=bpy.types.Image,
            description="Coverage map (first channel, 0 to 1) laid over the domain or the map extent, top edge = +y"),
        "coverage_keys": CollectionProperty(type=MULTIGENRE_PG_coverage_key,
            description="Coverage maps keyed at frames, interpolated between keys"),
        "active_key": IntProperty(name="Active Key", default=0,
            description="The coverage key selected in the list"),
        "interpolation": EnumProperty(name="Interpolation", description="How keyed maps blend between keys", items=[
            ("LINEAR", "Linear", "Blend the two maps around the frame in proportion to time"),
            ("SMOOTH", "Smooth", "Blend with a smoothstep: eases out of one key and into the next"),
            ("CONSTANT", "Constant", "Hold each key's map until the next key")]),
        "use_map_extent": BoolProperty(name="Map Extent", default=False,
                                       description="The maps cover their own extent, not the domain's (a map "
                                                   "larger than the domain can carry a front across it)"),
        "map_extent_x": FloatVectorProperty(name="Map X (m)", size=2, default=(-5000.0, 5000.0),
            description="West and east edges of the area the maps cover, in metres"),
        "map_extent_y": FloatVectorProperty(name="Map Y (m)", size=2, default=(-5000.0, 5000.0),
            description="South and north edges of the area the maps cover, in metres"),
        "map_outside": EnumProperty(name="Outside", description="Coverage beyond the maps' extent", items=[
            ("ZERO", "Clear", "No coverage beyond the map"), ("WRAP", "Repeat", "The map repeats")]),
        "use_own_wind": BoolProperty(name="Own Wind", default=False,
                                     description="This genre's altitude band has its own wind"),
        "wind": FloatVectorProperty(name="Wind (m/s)", size=2, default=(0.0, 0.0),
                                    description="Wind carrying this genre's coverage and clouds"),
        "coverage_amount": FloatProperty(name="Amount", min=0.0, max=1.0, default=0.5, subtype="FACTOR",
            description="Fraction of the domain the procedural coverage covers"),
        "coverage_scale": FloatProperty(name="Scale (m)", min=1.0, default=10000.0,
            description="Size of the procedural coverage's patches (the noise's wavelength), in metres"),
        "density": FloatProperty(name="Density", description="Multiplier on sigma", min=0.0, max=1000.0,
                                 default=1.0),
        "cells": CollectionProperty(type=MULTIGENRE_PG_cell,
            description="Cumulonimbus cells (axis positions); none: placed at the coverage's peaks"),
        **_genre_parameter_annotations(),
    }

    @property
    def key(self):
        """The sky-file key: the genre, with its species when it has one."""
        return self.genre if self.species == "NONE" else f"{self.genre}_{self.species}"

    def parameter_names(self):
        return genre_table.parameter_names(genre_table.kind_of(self.genre))

    def reset_parameters(self):
        species = None if self.species == "NONE" else self.species
        for name, value in genre_table.defaults(self.genre, species).items():
            setattr(self, name, value)


class MULTIGENRE_PG_sky(bpy.types.PropertyGroup):
    __annotations__ = {
        "seed": IntProperty(name="Seed", min=0, default=0,
            description="Seed of every noise of the sky: another seed, another sky with the same settings"),
        "x_range": FloatVectorProperty(name="X (m)", size=2, default=(-5000.0, 5000.0),
            description="West and east edges of the baked domain, in metres"),
        "y_range": FloatVectorProperty(name="Y (m)", size=2, default=(-5000.0, 5000.0),
            description="South and north edges of the baked domain, in metres"),
        "z_range": FloatVectorProperty(name="Altitude (m)", size=2, default=(0.0, 4000.0),
            description="Bottom and top of the baked domain, in metres above sea level"),
        "voxel_size": FloatProperty(name="Voxel Size (m)", min=0.5, max=10000.0, default=50.0,
            description="Edge of one voxel of the bake: halving it makes the bake about 8 times larger"),
        "horizon_km": FloatProperty(name="Horizon (km)", min=0.0, max=5000.0, default=0.0,
            description="Continue the sky beyond the domain in levels of twice-coarser voxels until its nearest "
                        "edge is this far from the domain's centre (one Volume object per level); 0: the domain "
                        "only"),
        "sun_elevation": FloatProperty(name="Sun Elevation", subtype="ANGLE", unit="ROTATION",
            min=-math.pi / 2, max=math.pi / 2, default=math.radians(35.0),
            description="Sun height above the horizon; used when the scene has no Sun light and no Time and Place"),
        "sun_azimuth": FloatProperty(name="Sun Azimuth", subtype="ANGLE", unit="ROTATION",
            min=-2 * math.pi, max=2 * math.pi, default=math.radians(135.0),
            description="Sun direction clockwise from north (+y); used when the scene has no Sun light and no "
                        "Time and Place"),
        "use_sun_position": BoolProperty(name="Time and Place", default=False, update=_sun_position_changed,
            description="Place the sun from a latitude, longitude, date and the hour of each frame (Start Hour "
                        "and Hours per Frame), so a time-lapse moves it; the Sun light follows"),
        "latitude": FloatProperty(name="Latitude", subtype="ANGLE", unit="ROTATION", min=-math.pi / 2,
            max=math.pi / 2, default=math.radians(45.0), update=_sun_position_changed,
            description="Latitude of the scene's origin, north positive"),
        "longitude": FloatProperty(name="Longitude", subtype="ANGLE", unit="ROTATION", min=-math.pi,
            max=math.pi, default=0.0, update=_sun_position_changed,
            description="Longitude of the scene's origin, east positive"),
        "date": IntVectorProperty(name="Date", size=3, default=(2026, 6, 21), min=1, max=9999,
            update=_sun_position_changed, description="Year, month and day of the first frame"),
        "utc_offset": FloatProperty(name="UTC Offset (h)", min=-14.0, max=14.0, default=0.0,
            update=_sun_position_changed,
            description="Hours the clock time (Start Hour) is ahead of UTC: +1 for Paris in winter"),
        "wind": FloatVectorProperty(name="Wind (m/s)", size=2, default=(0.0, 0.0),
                                    description="Wind carrying the coverage maps and the clouds (keyable)"),
        "start_hour": FloatProperty(name="Start Hour", min=-1e6, max=1e6, default=12.0,
                                    update=_sun_position_changed,
                                    description="Hour of the day (clock time) at the scene's first frame"),
        "hours_per_frame": FloatProperty(name="Hours per Frame", min=1e-6, max=1e4, default=HOURS_PER_FRAME,
            precision=4, update=_sun_position_changed,
            description="Time-lapse rate: how much weather time a frame spans (default 10 s, so a 10 m/s "
                        "wind moves the clouds 100 m a frame)"),
        "upper_wind": FloatVectorProperty(name="Upper Wind (m/s)", size=2, default=(0.0, 0.0),
                                          description="Wind near the tropopause, which pushes anvils"),
        "terrain_object": PointerProperty(name="Terrain", type=bpy.types.Object,
                                          poll=lambda self, obj: obj.type == "MESH",
                                          description="Mesh whose low-pass filtered height the clouds follow"),
        "terrain_filter_radius": FloatProperty(name="Terrain Filter (m)", min=0.0, default=5000.0,
                                               description="Standard deviation of the terrain's low-pass filter"),
        "genres": CollectionProperty(type=MULTIGENRE_PG_genre,
            description="The cloud genres of the sky, each a layer with its coverage"),
        "active_genre": IntProperty(name="Active Genre", default=0,
            description="The genre selected in the list"),
        "output_path": StringProperty(name="Output", subtype="FILE_PATH", default="//clouds/sky.vdb",
                                      description="The bake's .vdb file (a frame-range bake numbers it)",
                                      options={"PATH_SUPPORTS_BLEND_RELATIVE"}),
        "memory_budget_gb": FloatProperty(name="Memory Budget (GiB)", min=0.01, default=8.0,
            description="Bakes and renders estimated above this memory are refused before they start, with advice"),
        "volume_object": PointerProperty(name="Volume", type=bpy.types.Object,
            description="The Volume object that shows the last bake"),
        "file_version": IntProperty(name="File Version", default=0, options={"HIDDEN"},
            description="Version of these settings when the file was saved (versioning.py upgrades older ones)"),
        "node_sky_object": PointerProperty(name="Node Sky", type=bpy.types.Object,
                                           description="Volume object showing the sky with Geometry Nodes"),
    }


classes = (MULTIGENRE_PG_cell, MULTIGENRE_PG_coverage_key, MULTIGENRE_PG_genre, MULTIGENRE_PG_sky)


def register():
    bpy.types.Scene.multigenre_sky = PointerProperty(type=MULTIGENRE_PG_sky)


def unregister():
    del bpy.types.Scene.multigenre_sky
