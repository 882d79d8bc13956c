"""Genre identifiers, species and default parameters, read from ``addon/data``.

The parameter schema (``layer_parameters.toml``) fixes the names, bounds and
order of a layer genre's parameters; ``genres.toml`` gives each genre's and
species' defaults.  The same tables back the sky file, the command line and
the Blender properties.
"""
from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DATA_DIR = Path(__file__).resolve().parent.parent / "data"

#: The ten tropospheric genres and their species (SPEC section 3), in a fixed order.
GENRE_SPECIES = {
    "cirrus": ("",),
    "cirrostratus": ("",),
    "cirrocumulus": ("",),
    "altostratus": ("",),
    "altocumulus": ("",),
    "stratus": ("",),
    "stratocumulus": ("",),
    "nimbostratus": ("",),
    "cumulus": ("humilis", "mediocris", "congestus"),
    "cumulonimbus": ("capillatus",),
}


@dataclass(frozen=True)
class ParameterSpec:
    name: str
    min: float
    max: float
    integer: bool
    doc: str

    def check(self, value: float, where: str) -> float:
        """Return ``value`` as the parameter's type, or raise ValueError naming ``where``."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where}: must be a number, got {value!r}")
        if self.integer and int(value) != value:
            raise ValueError(f"{where}: must be a whole number from {int(self.min)} to {int(self.max)}, got {value!r}")
        if not self.min <= value <= self.max:
            raise ValueError(f"{where}: must be from {self.min:g} to {self.max:g} ({self.doc}), got {value!r}")
        return int(value) if self.integer else float(value)


@dataclass(frozen=True)
class GenreDefaults:
    genre: str
    number: int
    default_species: str
    species: dict  # species -> {parameter: value}


#: Each genre's density function kind: the cumulonimbus has its own, every other genre is a layer.
KINDS = ("layer", "cumulonimbus")


def kind_of(genre: str) -> str:
    return "cumulonimbus" if genre == "cumulonimbus" else "layer"


@functools.cache
def parameter_specs(kind: str = "layer") -> tuple[ParameterSpec, ...]:
    """The ordered parameter schema of a density-function kind, as a tuple of ParameterSpec."""
    with open(DATA_DIR / f"{kind}_parameters.toml", "rb") as f:
        table = tomllib.load(f)
    return tuple(
        ParameterSpec(name, float(t["min"]), float(t["max"]), bool(t.get("integer", False)), t["doc"])
        for name, t in table.items()
    )


@functools.cache
def parameter_names(kind: str = "layer") -> tuple[str, ...]:
    return tuple(spec.name for spec in parameter_specs(kind))


@functools.cache
def modelled_genres() -> dict[str, GenreDefaults]:
    """Genres with a density model in this version: name -> GenreDefaults."""
    with open(DATA_DIR / "genres.toml", "rb") as f:
        table = tomllib.load(f)
    out = {}
    for genre, t in table.items():
        if genre not in GENRE_SPECIES:
            raise ValueError(f"genres.toml: unknown genre {genre!r}")
        specs = {s.name: s for s in parameter_specs(kind_of(genre))}
        species = {}
        for name, params in t["species"].items():
            if set(params) != set(specs):
                missing = sorted(set(specs) - set(params))
                extra = sorted(set(params) - set(specs))
                raise ValueError(f"genres.toml: {genre}.{name}: missing {missing}, unknown {extra}")
            species[name] = {k: specs[k].check(v, f"genres.toml: {genre}.{name}.{k}") for k, v in params.items()}
        out[genre] = GenreDefaults(genre, int(t["id"]), t["default_species"], species)
    return out


def defaults(genre: str, species: str | None = None) -> dict[str, float]:
    """Default parameters of a genre (and species) as a dict."""
    g = modelled_genres()[genre]
    return dict(g.species[g.default_species if species is None else species])


def pack(params: dict[str, float], kind: str = "layer") -> np.ndarray:
    """A parameter dict as the float64 vector the kernels read, in schema order."""
    return np.array([float(params[name]) for name in parameter_names(kind)], np.float64)


def band(params: dict[str, float]) -> tuple[float, float]:
    """Lowest and highest altitude (m) a layer genre can reach before terrain offset."""
    low = params["base_m"] - params["base_jitter_m"]
    high = params["base_m"] + params["base_jitter_m"] + params["thickness_m"] * (1.0 + params["top_jitter"])
    return low, high


def noise_number(genre: str, species: str) -> int:
    """The number that seeds a genre's noises: stable, distinct for each genre and species."""
    g = modelled_genres()[genre]
    return g.number * 4 + GENRE_SPECIES[genre].index(species)
