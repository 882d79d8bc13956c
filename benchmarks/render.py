"""Render benchmark (not a test): time against error for each mode and quality preset, and the phase-function fit.

    .venv/bin/python benchmarks/render.py [--width 1360 --height 960]

On examples/mixed_sky.toml at 1360x960 (the paper's Table 2 size), renders every preset in full and simplified
mode, and the `reference` preset of each mode; the error is the relative RMSE of linear radiance against the
reference of the same mode.  The paper's model (`scattering = "paper"`): this measures the integrator's
steps and shadows; the multiple-scattering model's error is benchmarks/scattering.py's.  Writes
benchmarks/results/render.json, render.png (time against error) and phase.png, and prints the tables.
Paper, Table 2: 55.0 s full, 12.6 s simplified (Intel Core i7 + GTX 770).
"""
import argparse
import hashlib
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from addon.core import bake, sky  # noqa: E402
from addon.core.render import from_sky, image, phase, renderer  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
PRESETS = ("draft", "default", "high")


def rel_rmse(a, b):
    return float(np.sqrt(((a - b) ** 2).mean()) / np.sqrt((b ** 2).mean()))


def phase_errors():
    """The analytic cloud phase functions against the exact Lorenz-Mie phase of the droplet distribution."""
    cos, exact = phase.mie_table()
    theta = np.degrees(np.arccos(cos))
    out = {}
    g_exact = float(2 * math.pi * np.trapz(exact * cos, cos))
    for name, ph in (("jendersie_deon d=20um", phase.Phase("jendersie_deon", diameter_um=20.0)),
                     ("henyey_greenstein g=0.86", phase.Phase("henyey_greenstein", g=0.86)),
                     ("two_lobe_hg", phase.Phase("two_lobe_hg", g=0.9, g2=-0.3, weight=0.92)),
                     ("cornette_shanks g=0.86", phase.Phase("cornette_shanks", g=0.86))):
        values = ph(cos)
        w = np.gradient(cos)                      # weight by solid angle
        out[name] = {
            "rel_rmse_solid_angle_weighted": float(np.sqrt((w * (values - exact) ** 2).sum() / (w * exact ** 2).sum())),
            "median_abs_log10_ratio": float(np.median(np.abs(np.log10(values / exact)))),
            "g": float(2 * math.pi * np.trapz(values * cos, cos)),
        }
    out["mie_exact"] = {"g": g_exact}
    return out, theta, cos, exact


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--width", type=int, default=1360)
    ap.add_argument("--height", type=int, default=960)
    ap.add_argument("--sky", type=Path, default=ROOT / "examples" / "mixed_sky.toml")
    ap.add_argument("--reuse-reference", action="store_true",
                    help="reuse reference renders saved by an earlier run in out/bench_cache (same sky and size)")
    args = ap.parse_args(argv)
    s = sky.load(args.sky)
    t0 = time.perf_counter()
    baked = bake.bake(s)
    bake_s = time.perf_counter() - t0
    scene = from_sky.scene(s, baked=baked)
    renderer.render(scene, from_sky.settings(s, quality="draft", scattering="paper"), 8, 8)   # compile or load
    W, H = args.width, args.height
    rows = []
    RESULTS.mkdir(parents=True, exist_ok=True)
    cache = ROOT / "out" / "bench_cache"
    cache.mkdir(parents=True, exist_ok=True)
    # The cached reference goes stale when the model changes.
    key = hashlib.sha256(args.sky.read_bytes() + bake.MODEL_VERSION.encode()).hexdigest()[:12]
    for mode in ("full", "simplified"):
        cached = cache / f"reference_{key}_{mode}_{W}x{H}.npz"
        paper = {"mode": mode, "scattering": "paper"}
        if args.reuse_reference and cached.exists():
            data = np.load(cached)
            ref = renderer.RenderOutput(data["rgb"], data["trans"], data["depth"],
                                        {"seconds": float(data["seconds"]), "precompute_seconds": float(data["pre"])})
        else:
            ref = renderer.render(scene, from_sky.settings(s, quality="reference", **paper), W, H)
            np.savez(cached, rgb=ref.rgb, trans=ref.transmittance, depth=ref.depth, seconds=ref.stats["seconds"],
                     pre=ref.stats["precompute_seconds"])
        image.write(ref, RESULTS / f"render_{mode}_reference.png")
        rows.append({"mode": mode, "quality": "reference", "seconds": ref.stats["seconds"], "rel_rmse": 0.0,
                     "precompute_s": ref.stats["precompute_seconds"]})
        print(f"{mode} reference: {ref.stats['seconds']:.1f} s", flush=True)
        for q in PRESETS:
            scene.pack_cache.clear()        # each preset's time is a whole render's, its packing included
            out = renderer.render(scene, from_sky.settings(s, quality=q, **paper), W, H)
            rows.append({"mode": mode, "quality": q, "seconds": out.stats["seconds"],
                         "rel_rmse": rel_rmse(out.rgb, ref.rgb), "precompute_s": out.stats["precompute_seconds"]})
            if q == "default":
                image.write(out, RESULTS / f"render_{mode}_default.png")
            print(f"{mode} {q}: {out.stats['seconds']:.2f} s, rel RMSE {rows[-1]['rel_rmse'] * 100:.2f} %", flush=True)
    phases, theta, cos, exact = phase_errors()
    report = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                          "python": platform.python_version()},
              "sky": str(args.sky.relative_to(ROOT)), "width": W, "height": H, "bake_seconds": bake_s,
              "renders": rows, "phase_vs_exact_mie": phases,
              "paper_table_2": {"full_s": 55.036, "simplified_s": 12.599, "machine": "Intel Core i7 + NVIDIA GTX 770"}}
    (RESULTS / "render.json").write_text(json.dumps(report, indent=2))
    print_tables(report)
    plot(report, RESULTS / "render.png")
    plot_phase(theta, cos, exact, RESULTS / "phase.png")
    print(f"\nwrote {RESULTS / 'render.json'}, render.png, phase.png")


def print_tables(r):
    m = r["machine"]
    print(f"\nmachine: {m['cpu']}, {m['cores']} cores; {r['sky']} at {r['width']}x{r['height']}; "
          f"bake {r['bake_seconds']:.1f} s (not included below)")
    print("| mode | quality | time (s) | of which precomputation (s) | rel. RMSE vs reference |")
    print("|---|---|---|---|---|")
    for row in r["renders"]:
        err = "—" if row["quality"] == "reference" else f"{row['rel_rmse'] * 100:.2f} %"
        print(f"| {row['mode']} | {row['quality']} | {row['seconds']:.2f} | {row['precompute_s']:.2f} | {err} |")
    print("\n| phase function | solid-angle weighted rel. RMSE vs exact Mie | median abs log10 ratio | g |")
    print("|---|---|---|---|")
    for name, v in r["phase_vs_exact_mie"].items():
        if name == "mie_exact":
            print(f"| exact Lorenz-Mie (r_eff 10 um, v_eff 0.1, 550 nm) | — | — | {v['g']:.4f} |")
        else:
            print(f"| {name} | {v['rel_rmse_solid_angle_weighted'] * 100:.1f} % | {v['median_abs_log10_ratio']:.3f} "
                  f"| {v['g']:.4f} |")


def plot(r, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for mode, marker in (("full", "o-"), ("simplified", "s-")):
        rows = [x for x in r["renders"] if x["mode"] == mode and x["quality"] != "reference"]
        ax.plot([x["seconds"] for x in rows], [x["rel_rmse"] * 100 for x in rows], marker, label=mode)
        for x in rows:
            ax.annotate(x["quality"], (x["seconds"], x["rel_rmse"] * 100), textcoords="offset points", xytext=(4, 4))
    ax.axvline(12.599, color="grey", ls="--", lw=0.8, label="paper, simplified (GPU)")
    ax.axhline(1.0, color="grey", ls=":", lw=0.8, label="1 % target")
    ax.set(xlabel=f"time (s), {r['width']}x{r['height']}, {r['machine']['cores']} CPU cores",
           ylabel="relative RMSE vs reference (%)", yscale="log", title="Time against error, mixed sky")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def plot_phase(theta, cos, exact, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogy(theta, exact, label="exact Lorenz-Mie", lw=2)
    ax.semilogy(theta, phase.Phase("jendersie_deon", diameter_um=20.0)(cos), label="Jendersie-d'Eon, d = 20 um")
    ax.semilogy(theta, phase.Phase("henyey_greenstein", g=0.86)(cos), label="Henyey-Greenstein, g = 0.86", ls="--")
    ax.set(xlabel="scattering angle (degrees)", ylabel="phase function (1/sr)", title="Cloud phase functions")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    main()
