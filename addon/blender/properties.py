"""Sky settings stored on the scene (``scene.multigenre_sky``), mirroring ``core.sky``.

A genre's parameters are generated from ``addon/data/*_parameters.toml`` so
their bounds and tooltips are the sky file's."""
import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..core import genres as genre_table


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
        "enabled": BoolProperty(name="Enabled", default=True),
        "coverage_source": EnumProperty(name="Coverage", items=[
            ("CONSTANT", "Constant", "The same coverage everywhere"),
            ("IMAGE", "Image", "A coverage map laid over the domain (top edge = +y)"),
            ("KEYS", "Keyed Images", "Coverage maps keyed at frames, interpolated between keys"),
            ("PROCEDURAL", "Procedural", "Noise thresholded to cover a fraction of the domain")]),
        "coverage_value": FloatProperty(name="Value", min=0.0, max=1.0, default=1.0, subtype="FACTOR"),
        "coverage_image": PointerProperty(name="Image", type=bpy.types.Image),
        "coverage_keys": CollectionProperty(type=MULTIGENRE_PG_coverage_key),
        "active_key": IntProperty(name="Active Key", default=0),
        "interpolation": EnumProperty(name="Interpolation", items=[
            ("LINEAR", "Linear", "Blend the two maps around the frame in proportion to time"),
            ("SMOOTH", "Smooth", "Blend with a smoothstep: eases out of one key and into the next"),
            ("CONSTANT", "Constant", "Hold each key's map until the next key")]),
        "use_map_extent": BoolProperty(name="Map Extent", default=False,
                                       description="The maps cover their own extent, not the domain's (a map "
                                                   "larger than the domain can carry a front across it)"),
        "map_extent_x": FloatVectorProperty(name="Map X (m)", size=2, default=(-5000.0, 5000.0)),
        "map_extent_y": FloatVectorProperty(name="Map Y (m)", size=2, default=(-5000.0, 5000.0)),
        "map_outside": EnumProperty(name="Outside", items=[
            ("ZERO", "Clear", "No coverage beyond the map"), ("WRAP", "Repeat", "The map repeats")]),
        "use_own_wind": BoolProperty(name="Own Wind", default=False,
                                     description="This genre's altitude band has its own wind"),
        "wind": FloatVectorProperty(name="Wind (m/s)", size=2, default=(0.0, 0.0),
                                    description="Wind carrying this genre's coverage and clouds"),
        "coverage_amount": FloatProperty(name="Amount", min=0.0, max=1.0, default=0.5, subtype="FACTOR"),
        "coverage_scale": FloatProperty(name="Scale (m)", min=1.0, default=10000.0),
        "density": FloatProperty(name="Density", description="Multiplier on sigma", min=0.0, max=1000.0,
                                 default=1.0),
        "cells": CollectionProperty(type=MULTIGENRE_PG_cell),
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
        "seed": IntProperty(name="Seed", min=0, default=0),
        "x_range": FloatVectorProperty(name="X (m)", size=2, default=(-5000.0, 5000.0)),
        "y_range": FloatVectorProperty(name="Y (m)", size=2, default=(-5000.0, 5000.0)),
        "z_range": FloatVectorProperty(name="Altitude (m)", size=2, default=(0.0, 4000.0)),
        "voxel_size": FloatProperty(name="Voxel Size (m)", min=0.5, max=10000.0, default=50.0),
        "sun_elevation": FloatProperty(name="Sun Elevation", min=-90.0, max=90.0, default=35.0),
        "sun_azimuth": FloatProperty(name="Sun Azimuth", min=-360.0, max=360.0, default=135.0),
        "wind": FloatVectorProperty(name="Wind (m/s)", size=2, default=(0.0, 0.0),
                                    description="Wind carrying the coverage maps and the clouds (keyable)"),
        "start_hour": FloatProperty(name="Start Hour", min=-1e6, max=1e6, default=12.0,
                                    description="Hour of the day at the scene's first frame"),
        "hours_per_frame": FloatProperty(name="Hours per Frame", min=1e-6, max=1e4, default=1.0,
                                         description="Time-lapse rate: how much weather time a frame spans"),
        "upper_wind": FloatVectorProperty(name="Upper Wind (m/s)", size=2, default=(0.0, 0.0),
                                          description="Wind near the tropopause, which pushes anvils"),
        "terrain_object": PointerProperty(name="Terrain", type=bpy.types.Object,
                                          poll=lambda self, obj: obj.type == "MESH",
                                          description="Mesh whose low-pass filtered height the clouds follow"),
        "terrain_filter_radius": FloatProperty(name="Terrain Filter (m)", min=0.0, default=5000.0,
                                               description="Standard deviation of the terrain's low-pass filter"),
        "genres": CollectionProperty(type=MULTIGENRE_PG_genre),
        "active_genre": IntProperty(name="Active Genre", default=0),
        "output_path": StringProperty(name="Output", subtype="FILE_PATH", default="//clouds/sky.vdb",
                                      options={"PATH_SUPPORTS_BLEND_RELATIVE"}),
        "memory_budget_gb": FloatProperty(name="Memory Budget (GiB)", min=0.01, default=8.0),
        "volume_object": PointerProperty(name="Volume", type=bpy.types.Object),
        "node_sky_object": PointerProperty(name="Node Sky", type=bpy.types.Object,
                                           description="Volume object showing the sky with Geometry Nodes"),
    }


classes = (MULTIGENRE_PG_cell, MULTIGENRE_PG_coverage_key, MULTIGENRE_PG_genre, MULTIGENRE_PG_sky)


def register():
    bpy.types.Scene.multigenre_sky = PointerProperty(type=MULTIGENRE_PG_sky)


def unregister():
    del bpy.types.Scene.multigenre_sky
