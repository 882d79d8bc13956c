"""The air's multiple scattering (atmosphere.py's Psi_ms table) against a converged Monte Carlo of the same
atmosphere with every order (benchmarks/air_path_tracer.py).

    .venv/bin/python benchmarks/air_multiple.py [--paths N]

For the sun at 10, 30 and 60 deg and the ground black or of albedo 0.3: the clear sky's radiance seen from 1 m above
the ground in 10 directions (those of benchmarks/clear_sky.py), by the engine's `paper` model (single scattering)
and `multiple` model (single scattering plus the table), against the Monte Carlo's first order and its sum of all
orders.  Writes benchmarks/results/air_multiple.json and prints a table (mean and largest |error| over the
directions and channels).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from addon.core.render import renderer as R  # noqa: E402
from addon.core.sky import Camera, Sun  # noqa: E402
from benchmarks import air_path_tracer  # noqa: E402
from benchmarks.clear_sky import AZIMUTH, ELEVATIONS, directions  # noqa: E402

EYE = np.array([0.0, 0.0, 1.0])
ALBEDOS = (0.0, 0.3)


def engine(elevation: float, direction: np.ndarray, scattering: str, albedo: float) -> np.ndarray:
    """The engine's sky towards a direction: a 4 x 4 pixel render through a 500 mm lens, the ground's albedo
    given to the air's multiple scattering but the ground itself out of the picture."""
    camera = Camera.look_at(tuple(EYE), tuple(EYE + 1000.0 * direction), focal_mm=500.0)
    scene = R.RenderScene(camera, Sun(elevation, AZIMUTH, 1.0), [], None)
    settings = R.RenderSettings(sun_disk=False, ground=albedo > 0.0, ground_albedo=(albedo,) * 3,
                                scattering=scattering)
    return R.render(scene, settings, 4, 4).rgb.reshape(-1, 3).mean(axis=0)


def rows(paths: int) -> list[dict]:
    out = []
    for albedo in ALBEDOS:
        for elevation in ELEVATIONS:
            sun = Sun(elevation, AZIMUTH, 1.0).direction()
            for name, d in directions(AZIMUTH).items():
                d = d / np.linalg.norm(d)
                first, higher, error = air_path_tracer.sky_radiance(EYE, d, sun, albedo, paths)
                single, multiple = (engine(elevation, d, s, albedo) for s in ("paper", "multiple"))
                out.append({"albedo": albedo, "sun_elevation": elevation, "direction": name,
                            "mc_first": first.tolist(), "mc_higher": higher.tolist(), "mc_error": error.tolist(),
                            "engine_paper": single.tolist(), "engine_multiple": multiple.tolist()})
    return out


def summary(found: list[dict]) -> list[dict]:
    table = []
    for albedo in ALBEDOS:
        for elevation in ELEVATIONS:
            sel = [r for r in found if r["albedo"] == albedo and r["sun_elevation"] == elevation]
            total = np.array([np.add(r["mc_first"], r["mc_higher"]) for r in sel])
            first = np.array([r["mc_first"] for r in sel])
            higher = np.array([r["mc_higher"] for r in sel])
            paper, multiple = (np.array([r[k] for r in sel]) for k in ("engine_paper", "engine_multiple"))
            table.append({
                "albedo": albedo, "sun_elevation": elevation,
                "higher_share": float((higher / total).mean()),
                "paper_vs_first": float(np.abs(paper / first - 1.0).mean()),
                "paper_vs_all": float(np.abs(paper / total - 1.0).mean()),
                "multiple_vs_all": float(np.abs(multiple / total - 1.0).mean()),
                "multiple_vs_all_max": float(np.abs(multiple / total - 1.0).max()),
                "table_vs_higher": float(((multiple - paper).sum() / higher.sum()) - 1.0),
                "mc_noise": float((np.array([r["mc_error"] for r in sel]) / total).max())})
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=400_000, help="Monte Carlo paths per direction and channel")
    args = parser.parse_args()
    t0 = time.perf_counter()
    found = rows(args.paths)
    table = summary(found)
    result = {"paths": args.paths, "seconds": time.perf_counter() - t0, "summary": table, "rows": found}
    (ROOT / "benchmarks" / "results" / "air_multiple.json").write_text(json.dumps(result, indent=1))
    print("| ground albedo | sun | orders >= 2 in the sky | `paper` vs all orders | `multiple` vs all orders (max) "
          "| table vs orders >= 2 (sum) | `paper` vs first order | Monte Carlo noise (max) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in table:
        print(f"| {r['albedo']:g} | {r['sun_elevation']:g}° | {r['higher_share']:.1%} | {r['paper_vs_all']:.1%} | "
              f"{r['multiple_vs_all']:.1%} ({r['multiple_vs_all_max']:.1%}) | {r['table_vs_higher']:+.1%} | "
              f"{r['paper_vs_first']:.1%} | {r['mc_noise']:.2%} |")
    print(f"{result['seconds']:.0f} s")


if __name__ == "__main__":
    main()
