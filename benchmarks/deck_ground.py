"""The light on the ground under the sheet genres' decks: the light solve against plane-parallel Monte Carlo.

    .venv/bin/python benchmarks/deck_ground.py [--photons 40000]

For the stratus, altostratus and nimbostratus presets (their own domain and voxel, no levels, their sun; ground
albedo 0, no sky light, Henyey-Greenstein g = 0.85, `default`): the sun's light the deck scatters onto the ground
(the light solve's ground tally, as a fraction of the sun's flux on a horizontal plane) over the middle half of
the domain, against the independent-column estimate: every column's vertical optical depth there, each given the
diffuse transmittance of a homogeneous plane-parallel slab of that optical depth (benchmarks/plane_parallel.py,
which shares no code with the engine), averaged.  That estimate leaves out the light crossing between columns,
so it is a check of the solve's transport through a deck, within a few per cent, not an exact answer.
Writes benchmarks/results/deck_ground.json and prints a table.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from addon.core import bake  # noqa: E402
from addon.core import sky as sky_mod  # noqa: E402
from addon.core.render import light_solve, records  # noqa: E402
from addon.core.render import phase as ph  # noqa: E402
from addon.core.render import renderer as R  # noqa: E402
from addon.core.render import volumes as V  # noqa: E402
from benchmarks.plane_parallel import slab_radiance  # noqa: E402

DECKS = ("stratus", "altostratus", "nimbostratus")
G = 0.85
QUANTILES = np.linspace(2.5, 97.5, 12)


def middle(a: np.ndarray) -> np.ndarray:
    nx, ny = a.shape[:2]
    return a[nx // 4: 3 * nx // 4, ny // 4: 3 * ny // 4]


def engine_ground(result: bake.BakeResult, sun: np.ndarray) -> tuple[float, float]:
    """The solve's scattered light on the ground over the middle half, per unit of the sun's horizontal flux."""
    packed = V.pack([V.from_bake(result)])
    hg = ph.Phase("henyey_greenstein", g=G)
    t = time.perf_counter()
    field = light_solve.solve(packed.clouds, None, packed.min_voxel, np.zeros(3), sun, np.ones(3), np.zeros(3),
                              np.zeros(3), records.Phase(hg.kind, hg.params, hg.cos_table, hg.values), G,
                              R.quality_presets()["default"])
    seconds = time.perf_counter() - t
    return float(middle(field.ground[..., 0]).mean() / sun[2]), seconds


def columns_estimate(tau: np.ndarray, elevation: float, photons: int) -> tuple[float, dict]:
    """Mean plane-parallel diffuse transmittance over the columns' optical depths (interpolated in tau)."""
    table = {}
    for t in np.unique(np.round(np.percentile(tau, QUANTILES), 1)):
        r = slab_radiance(float(max(t, 0.1)), G, elevation, np.array([[0.0, 0.0, 1.0]]), photons=photons,
                          batches=8)
        table[float(t)] = float(r["transmittance"] - r["direct_transmittance"])
    taus = np.array(sorted(table))
    return float(np.interp(tau.ravel(), taus, [table[t] for t in taus]).mean()), table


def measure(name: str, photons: int) -> dict:
    sky = sky_mod.load(ROOT / "examples" / "genres" / f"{name}.toml")
    sky = dataclasses.replace(sky, domain=dataclasses.replace(sky.domain, horizon_km=0.0))
    result = bake.bake(sky)
    sigma, _ = result.dense()
    tau = middle(sigma.sum(axis=2) * sky.domain.voxel_size)
    sun = np.asarray(sky.sun.direction(), float)
    engine, seconds = engine_ground(result, sun)
    estimate, table = columns_estimate(tau, sky.sun.elevation_deg, photons)
    return {"deck": name, "voxel_m": sky.domain.voxel_size, "sun_elevation_deg": sky.sun.elevation_deg,
            "tau_mean": float(tau.mean()), "tau_p10": float(np.percentile(tau, 10)),
            "tau_p90": float(np.percentile(tau, 90)), "engine": engine, "columns": estimate,
            "error": engine / estimate - 1.0, "solve_seconds": seconds, "plane_parallel": table}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photons", type=int, default=40000, help="plane-parallel photons per optical depth")
    args = ap.parse_args()
    rows = [measure(name, args.photons) for name in DECKS]
    (ROOT / "benchmarks" / "results" / "deck_ground.json").write_text(json.dumps(rows, indent=1))
    print("| deck | voxel | sun | column optical depth: mean (10th-90th percentile) | engine | columns, "
          "plane-parallel | engine against it | solve (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['deck']} | {r['voxel_m']:g} m | {r['sun_elevation_deg']:g}° | {r['tau_mean']:.1f} "
              f"({r['tau_p10']:.1f}-{r['tau_p90']:.1f}) | {r['engine']:.4f} | {r['columns']:.4f} | "
              f"{100 * r['error']:+.1f}% | {r['solve_seconds']:.1f} |")


if __name__ == "__main__":
    main()
