"""Multiple scattering against an independent reference: homogeneous slabs, the engine's ``paper`` and ``multiple``
models, against plane-parallel Monte Carlo transport (benchmarks/plane_parallel.py, exact Henyey-Greenstein).

    .venv/bin/python benchmarks/scattering.py [--quick]

Each slab: optical depth tau (1 km thick, 10 m voxels, g = 0.85, non-absorbing), a sun of unit irradiance at
elevation e (azimuth 30 deg), no air, no sky, no ground; the camera 30 km above the slab looking straight down at
its middle (reflected radiance) or below it looking straight up (transmitted, the direct sun excluded), 16 x 16
pixels over 2 km: their mean is the radiance, their spread the photons' noise.  The reference is an infinite
slab: the slabs of optical depth 4 or less are 24 km wide, the others 8 km (width_for), and a wider slab's light
solve keeps the cells and the photons per area that the preset gives the 8 km slab.  The
references are cached in benchmarks/results/scattering_reference.json with their settings and reused while those
match.  No constant of the engine is fitted to these scenes: every scene is held out.  Prints a table and writes
benchmarks/results/scattering.json and scattering.png.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from addon.core.render import phase as ph  # noqa: E402
from addon.core.render import renderer as R  # noqa: E402
from addon.core.render import volumes as V  # noqa: E402
from benchmarks.plane_parallel import slab_radiance  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
REFERENCE = RESULTS / "scattering_reference.json"
G = 0.85
THICKNESS, BASE, WIDTH = 1000.0, 2000.0, 8000.0
# A thin slab's light reaches its middle from far away: its side faces let in light that an infinite slab does not
# have, and its edges cut off light that an infinite one sends in.  Measured at 8 / 16 / 24 km wide
# (docs/measurements.md, Slabs): tau 1 at 10 deg reflected +11.6 / +2.3 / +0.6 %, at 45 deg -4.1 / +1.2 / +0.2 %;
# tau 4 at 10 deg +11.6 / +4.2 / +2.3 %.
THIN_TAU, THIN_WIDTH = 4.0, 24000.0
TAUS = (1.0, 4.0, 16.0, 64.0)
ELEVATIONS = (10.0, 45.0, 80.0)
REFERENCE_SETTINGS = {"method": "plane_parallel.slab_radiance", "g": G, "photons": 400_000, "seed": 1,
                      "version": 1}


def width_for(tau: float) -> float:
    """The slab's width (m) for the benchmark's scenes: wide enough to stand for an infinite slab."""
    return THIN_WIDTH if tau <= THIN_TAU else WIDTH


def slab(tau: float, voxel: float = 10.0, horizontal: float = 250.0, width: float = WIDTH) -> V.CloudVolume:
    nz = int(round(THICKNESS / voxel)) + 4
    n = int(width / horizontal)
    s = np.zeros((n, n, nz), np.float32)
    s[:, :, 2:nz - 2] = tau / THICKNESS
    m = np.diag([horizontal, horizontal, voxel, 1.0])
    m[:3, 3] = (-horizontal * (n - 1) / 2, -horizontal * (n - 1) / 2, BASE + (0.5 - 2) * voxel)
    return V.CloudVolume.from_dense(s, np.ones_like(s), m, "slab")


def engine(tau: float, elevation: float, below: bool, scattering: str, quality: str,
           size: int = 16, photons_m: float | None = None, width: float = WIDTH,
           seed: int = 1) -> tuple[float, float, float]:
    """The engine's mean radiance over a size x size image of the slab's middle, the image's pixel noise (its
    relative standard deviation: the slab is uniform, and the view directions lie within 2 deg of the vertical)
    and the render's time (s); ``photons_m`` replaces the preset's photon count of the light solve, ``seed`` its
    random sequence.  A slab wider
    than WIDTH gets the preset's cell cap and photons times its area over WIDTH^2: the cells and the photons per
    area of the WIDTH slab."""
    z = BASE - 30000.0 if below else BASE + THICKNESS + 30000.0
    camera = R.Camera.look_at((0.0, 0.0, z), (0.0, 0.0, z + (1.0 if below else -1.0)), focal_mm=500.0)
    preset = R.quality_presets()[quality]
    area = (width / WIDTH) ** 2
    overrides = {"pixel_step": 1, "light_photons_m": area * (preset["light_photons_m"] if photons_m is None
                                                              else photons_m),
                 "light_max_mcells": area * preset["light_max_mcells"]}
    settings = R.RenderSettings(atmosphere=False, ambient=False, ground=False, sun_disk=False, quality=quality,
                                scattering=scattering, phase=ph.Phase("henyey_greenstein", g=G),
                                preset_overrides=overrides, light_seed=seed)
    t = time.perf_counter()
    scene = R.RenderScene(camera, R.Sun(elevation, 30.0, irradiance=1.0), [slab(tau, width=width)])
    out = R.render(scene, settings, size, size)
    seconds = time.perf_counter() - t
    values = out.rgb[..., 0]
    mean = float(values.mean())
    return mean, float(values.std() / mean) if mean > 0.0 else 0.0, seconds


def key(tau: float, elevation: float, below: bool) -> str:
    return f"tau{tau:g}_e{elevation:g}_{'transmitted' if below else 'reflected'}"


def references(taus: tuple = TAUS, elevations: tuple = ELEVATIONS) -> dict:
    cached = json.loads(REFERENCE.read_text()) if REFERENCE.exists() else {}
    if cached.get("settings") != REFERENCE_SETTINGS:
        cached = {"settings": REFERENCE_SETTINGS, "scenes": {}}
    scenes = cached["scenes"]
    for tau in taus:
        for e in elevations:
            if key(tau, e, False) in scenes:
                continue
            t = time.perf_counter()
            r = slab_radiance(tau, G, e, [[0.0, 0.0, 1.0]], photons=REFERENCE_SETTINGS["photons"],
                              seed=REFERENCE_SETTINGS["seed"])
            print(f"reference tau {tau:g} e {e:g}: {time.perf_counter() - t:.1f} s", flush=True)
            for below, name in ((False, "reflected"), (True, "transmitted")):
                scenes[key(tau, e, below)] = {"radiance": float(r[name][0]), "error": float(r[name + "_error"][0])}
            RESULTS.mkdir(exist_ok=True)
            REFERENCE.write_text(json.dumps(cached, indent=1))
    return scenes


def main(quick: bool = False) -> None:
    taus = (1.0, 4.0, 16.0) if quick else TAUS
    refs = references(taus)
    runs = [("paper", "default"), ("multiple", "draft"), ("multiple", "default")]
    rows = []
    print(f"{'scene':28s} {'reference':>10s}  " + "  ".join(f"{s + ' ' + q:>24s}" for s, q in runs))
    for tau in taus:
        for e in ELEVATIONS:
            for below in (False, True):
                k = key(tau, e, below)
                ref = refs[k]["radiance"]
                row = {"scene": k, "tau": tau, "elevation": e, "below": below, "width": width_for(tau),
                       "reference": ref, "reference_error": refs[k]["error"]}
                cells = []
                for scattering, quality in runs:
                    value, noise, seconds = engine(tau, e, below, scattering, quality, width=width_for(tau))
                    row[f"{scattering}_{quality}"] = {"radiance": value, "relative_error": value / ref - 1.0,
                                                      "pixel_noise": noise, "seconds": seconds}
                    cells.append(f"{value / ref - 1.0:+7.1%} ±{noise:4.1%} {seconds:5.1f} s")
                rows.append(row)
                print(f"{k:28s} {ref:10.4f}  " + "  ".join(f"{c:>24s}" for c in cells), flush=True)
    summary = {}
    for scattering, quality in runs:
        errors = np.array([abs(r[f"{scattering}_{quality}"]["relative_error"]) for r in rows])
        seconds = np.array([r[f"{scattering}_{quality}"]["seconds"] for r in rows])
        noise = np.array([r[f"{scattering}_{quality}"]["pixel_noise"] for r in rows])
        summary[f"{scattering}_{quality}"] = {"mean_abs_error": float(errors.mean()),
                                              "max_abs_error": float(errors.max()),
                                              "within_3_percent": int((errors <= 0.03).sum()),
                                              "within_10_percent": int((errors <= 0.10).sum()),
                                              "scenes": len(rows), "mean_seconds": float(seconds.mean()),
                                              "mean_pixel_noise": float(noise.mean())}
    print("\nsummary (|relative error| of the mean radiance; pixel noise; time per 16 x 16 render, light solve "
          "included)")
    for name, s in summary.items():
        print(f"  {name:18s} mean {s['mean_abs_error']:6.1%}  max {s['max_abs_error']:6.1%}  "
              f"within 3 %: {s['within_3_percent']}/{s['scenes']}  within 10 %: {s['within_10_percent']}/"
              f"{s['scenes']}  noise {s['mean_pixel_noise']:.1%}  {s['mean_seconds']:.1f} s")
    (RESULTS / "scattering.json").write_text(json.dumps({"rows": rows, "summary": summary,
                                                         "reference": REFERENCE_SETTINGS}, indent=1))
    plot(rows, runs)


def plot(rows: list, runs: list) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, below in zip(axes, (False, True)):
        sel = [r for r in rows if r["below"] == below]
        x = np.arange(len(sel))
        for n, (scattering, quality) in enumerate(runs):
            ax.bar(x + (n - 1) * 0.25, [100 * r[f"{scattering}_{quality}"]["relative_error"] for r in sel], 0.25,
                   label=f"{scattering} {quality}")
        ax.set_xticks(x, [f"τ{r['tau']:g} e{r['elevation']:g}" for r in sel], rotation=60, fontsize=7)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_title("reflected (from above)" if not below else "transmitted (from below)")
        ax.set_ylim(-100, 60)
    axes[0].set_ylabel("radiance error against plane-parallel Monte Carlo (%)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(RESULTS / "scattering.png", dpi=110)


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
