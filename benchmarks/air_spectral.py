"""What the engine's three wavelengths do to the clear sky's colour: the same atmosphere integrated over the
visible spectrum against its three wavelengths (680, 550, 440 nm), both by the Monte Carlo with every order
(benchmarks/air_path_tracer.py).

    .venv/bin/python benchmarks/air_spectral.py [--paths N]

The spectrum: 390-720 nm every 10 nm; Rayleigh scattering as 1 / lambda^4 through the engine's 550 nm value, the
Mie haze the same at every wavelength (as in the engine's constants), ozone interpolated linearly between the
engine's three values and held beyond them (a stand-in: the real Chappuis band is not piecewise linear); a sun of
flat spectrum; CIE 1931 colour matching by the multi-lobe fit of Wyman, Sloan and Shirley 2013 (JCGT 2(2)), linear
Rec. 709, white-balanced so that the flat spectrum is (1, 1, 1), as the engine's white sun is.  Each sky divided
by its zenith luminance, in the ten directions of benchmarks/clear_sky.py.  Writes
benchmarks/results/air_spectral.json and prints a table.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from addon.core.render import atmosphere as atm  # noqa: E402
from addon.core.sky import Sun  # noqa: E402
from benchmarks.air_path_tracer import sky_spectrum  # noqa: E402
from benchmarks.clear_sky import AZIMUTH, ELEVATIONS, LUMINANCE, directions  # noqa: E402

WAVELENGTHS = np.arange(390.0, 721.0, 10.0)
THREE = np.array([680.0, 550.0, 440.0])
# (weight, centre, width below, width above) of each lobe, nm: Wyman, Sloan and Shirley 2013, table 1.
LOBES = {"x": ((1.056, 599.8, 37.9, 31.0), (0.362, 442.0, 16.0, 26.7), (-0.065, 501.1, 20.4, 26.2)),
         "y": ((0.821, 568.8, 46.9, 40.5), (0.286, 530.9, 16.3, 31.1)),
         "z": ((1.217, 437.0, 11.8, 36.0), (0.681, 459.0, 26.0, 13.8))}
XYZ_TO_REC709 = np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]])
EYE = np.array([0.0, 0.0, 1.0])


def colour_matching(wavelengths: np.ndarray) -> np.ndarray:
    """x-bar, y-bar, z-bar at the wavelengths, (N, 3)."""
    out = np.zeros((len(wavelengths), 3))
    for k, lobes in enumerate(LOBES.values()):
        for weight, centre, below, above in lobes:
            width = np.where(wavelengths < centre, below, above)
            out[:, k] += weight * np.exp(-0.5 * ((wavelengths - centre) / width) ** 2)
    return out


def rgb_weights(wavelengths: np.ndarray) -> np.ndarray:
    """Linear Rec. 709 of each wavelength's radiance, (N, 3), a flat spectrum summing to (1, 1, 1)."""
    w = colour_matching(wavelengths) @ XYZ_TO_REC709.T
    return w / w.sum(axis=0)


def atmosphere_at(wavelengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rayleigh scattering and ozone absorption at the wavelengths, from the engine's three channels."""
    rayleigh = atm.RAYLEIGH_SCATTERING[1] * (THREE[1] / wavelengths) ** 4
    ozone = np.interp(wavelengths, THREE[::-1], np.asarray(atm.OZONE_ABSORPTION)[::-1])
    return rayleigh, ozone


def relative_errors(three: dict[str, np.ndarray], spectral: dict[str, np.ndarray]) -> dict[str, list]:
    """Each direction's colour over its zenith luminance, three wavelengths against the spectrum, minus 1."""
    z3, zs = three["zenith"] @ LUMINANCE, spectral["zenith"] @ LUMINANCE
    return {n: ((three[n] / z3) / (spectral[n] / zs) - 1.0).tolist() for n in three}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=120_000, help="Monte Carlo paths per direction and wavelength")
    args = parser.parse_args()
    weights = rgb_weights(WAVELENGTHS)
    rayleigh, ozone = atmosphere_at(WAVELENGTHS)
    rayleigh3, ozone3 = np.asarray(atm.RAYLEIGH_SCATTERING, float), np.asarray(atm.OZONE_ABSORPTION, float)
    rows = []
    for elevation in ELEVATIONS:
        sun = Sun(elevation, AZIMUTH, 1.0).direction()
        found = {k: {} for k in ("three_all", "three_first", "spectral_all", "spectral_first")}
        for name, d in directions(AZIMUTH).items():
            d = d / np.linalg.norm(d)
            first, higher, _ = sky_spectrum(EYE, d, sun, rayleigh, ozone, paths=args.paths)
            found["spectral_all"][name] = weights.T @ (first + higher)
            found["spectral_first"][name] = weights.T @ first
            first, higher, _ = sky_spectrum(EYE, d, sun, rayleigh3, ozone3, paths=args.paths)
            found["three_all"][name], found["three_first"][name] = first + higher, first
        row = {"sun_elevation": elevation}
        for orders in ("all", "first"):
            errors = relative_errors(found[f"three_{orders}"], found[f"spectral_{orders}"])
            off = np.array([e for n, e in errors.items() if n != "zenith"])
            row[orders] = {"mean_abs_error": float(np.abs(off).mean()), "max_abs_error": float(np.abs(off).max()),
                           "zenith_colour_error": errors["zenith"], "by_direction": errors}
        rows.append(row)
    (ROOT / "benchmarks" / "results" / "air_spectral.json").write_text(
        json.dumps({"paths": args.paths, "rows": rows}, indent=1))
    print("| sun | orders | three wavelengths against the spectrum: mean abs. error (9 directions) | max "
          "| zenith colour (R, G, B) |")
    print("|---|---|---|---|---|")
    for r in rows:
        for orders in ("all", "first"):
            m = r[orders]
            zen = ", ".join(f"{e:+.1%}" for e in m["zenith_colour_error"])
            print(f"| {r['sun_elevation']:g}° | {orders} | {m['mean_abs_error']:.1%} | {m['max_abs_error']:.0%} "
                  f"| {zen} |")


if __name__ == "__main__":
    main()
