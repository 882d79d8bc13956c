"""Bake benchmark (not a test): throughput, cost against cloud fraction and domain size, culled against dense.

    python3.11 dev.py bench            (or .venv/bin/python benchmarks/bake.py [--quick])

Prints a table and writes benchmarks/results/bake.json and bake.png.
"""
import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from addon.core import bake, noise, sky  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"


def square_mask(fraction, size=256):
    """A coverage map with a centred square covering ``fraction`` of the domain's area."""
    mask = np.zeros((size, size))
    if fraction > 0:
        half = int(round(np.sqrt(fraction) * size / 2))
        c = size // 2
        mask[c - half:c + half, c - half:c + half] = 1.0
    return mask


def make_sky(extent_m, fraction, voxel=50.0):
    s = sky.from_dict({
        "seed": 1,
        "domain": {"x": [-extent_m / 2, extent_m / 2], "y": [-extent_m / 2, extent_m / 2], "z": [0.0, 4000.0],
                   "voxel_size": voxel},
        "genres": {"cumulus": {"coverage": 1.0}, "stratus": {"coverage": 1.0}},
        "bake": {"memory_budget_gb": 16.0},
    })
    for g in s.genres:
        g.coverage.source, g.coverage.array = "array", square_mask(fraction)
    return s


def timed_bake(s, dense=False, repeats=1):
    best = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = bake.bake(s, dense=dense)
        dt = time.perf_counter() - t0
        best = dt if best is None or dt < best else best
    return best, r


def noise_throughput(n=4_000_000):
    pts = np.random.default_rng(0).uniform(-1e4, 1e4, (n, 3))
    noise.perlin_points(pts[:1000])
    noise.worley_f1_points(pts[:1000])
    out = {}
    for name, fn in (("perlin", noise.perlin_points), ("worley_f1", noise.worley_f1_points)):
        t0 = time.perf_counter()
        fn(pts)
        out[name] = n / (time.perf_counter() - t0)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="smaller domains, for a fast look")
    args = ap.parse_args(argv)
    extent = 10000.0 if args.quick else 20000.0
    bake.bake(make_sky(2000.0, 0.5))     # compile or load the kernels first

    report = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                          "python": platform.python_version()},
              "noise_samples_per_s": noise_throughput()}
    rows = []
    for fraction in (0.0, 0.01, 0.10, 0.50):
        seconds, r = timed_bake(make_sky(extent, fraction), repeats=2)
        rows.append({"extent_km": extent / 1000, "fraction": fraction, "seconds": seconds,
                     "bricks_evaluated": r.stats["bricks_evaluated"], "bricks_total": r.stats["bricks_total"],
                     "voxels_active": r.stats["voxels_active"],
                     "active_voxels_per_s": r.stats["voxels_active"] / seconds})
    report["by_fraction"] = rows
    sizes = []
    for ext in ((5000.0, 10000.0, 20000.0) if args.quick else (5000.0, 10000.0, 20000.0, 40000.0)):
        seconds, r = timed_bake(make_sky(ext, 0.10))
        sizes.append({"extent_km": ext / 1000, "fraction": 0.10, "seconds": seconds,
                      "voxels_total": int(np.prod(r.shape)), "voxels_active": r.stats["voxels_active"]})
    report["by_domain_size"] = sizes
    s = make_sky(extent, 0.10)
    culled_s, culled = timed_bake(s)
    dense_s, dense = timed_bake(s, dense=True)
    report["culled_vs_dense"] = {"extent_km": extent / 1000, "fraction": 0.10, "culled_s": culled_s,
                                 "dense_s": dense_s, "speedup": dense_s / culled_s,
                                 "identical": bool(np.array_equal(culled.dense()[0], dense.dense()[0]))}
    report["per_genre"] = per_genre()
    report["reuse"] = reuse()
    print_tables(report)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "bake.json").write_text(json.dumps(report, indent=2))
    plot(report, RESULTS / "bake.png")
    print(f"\nwrote {RESULTS / 'bake.json'} and {RESULTS / 'bake.png'}")


def per_genre():
    """Each genre preset (and the mixed sky) as shipped: bake time and throughput."""
    rows = []
    for path in sorted((ROOT / "examples" / "genres").glob("*.toml")) + [ROOT / "examples" / "mixed_sky.toml"]:
        s = sky.load(path)
        seconds, r = timed_bake(s)
        evaluated = r.stats["bricks_evaluated"] * bake.BRICK ** 3
        rows.append({"sky": path.stem, "voxel_m": s.domain.voxel_size, "seconds": seconds,
                     "voxels_evaluated": evaluated, "voxels_active": r.stats["voxels_active"],
                     "evaluated_voxels_per_s": evaluated / seconds,
                     "active_voxels_per_s": r.stats["voxels_active"] / seconds})
    return rows


def reuse(path=ROOT / "examples" / "mixed_sky.toml", repeats=3):
    """Re-baking a frame where one genre changed, against that genre's share of a bake from scratch."""
    s = sky.load(path)

    def best(fn):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    full = best(lambda: bake.bake(s))
    nothing = bake.BakeCache()
    bake.bake(s, cache=nothing)
    unchanged = best(lambda: bake.bake(s, cache=nothing))
    rows = []
    for g in s.genres:
        alone = sky.load(path)
        alone.genres = [alone.layer(g.key)]
        share = best(lambda: bake.bake(alone))

        def rebake():
            cache = bake.BakeCache()
            bake.bake(s, cache=cache)
            g.density *= 1.01                      # this genre's inputs change, the others' do not
            t0 = time.perf_counter()
            r = bake.bake(s, cache=cache)
            g.density /= 1.01
            assert r.stats["parts_evaluated"] == [g.key] or g.kind == "cumulonimbus", r.stats
            return time.perf_counter() - t0
        rows.append({"genre": g.key, "alone_s": share, "rebake_s": min(rebake() for _ in range(repeats))})
    return {"sky": path.stem, "from_scratch_s": full, "nothing_changed_s": unchanged, "by_genre": rows}


def print_tables(r):
    m = r["machine"]
    print(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}")
    ns = r["noise_samples_per_s"]
    print(f"noise: Perlin {ns['perlin'] / 1e6:.1f} M samples/s, Worley F1 {ns['worley_f1'] / 1e6:.1f} M samples/s\n")
    print("| domain | coverage | bake (s) | bricks evaluated / total | active voxels | active voxels/s |")
    print("|---|---|---|---|---|---|")
    for row in r["by_fraction"]:
        print(f"| {row['extent_km']:.0f} km | {row['fraction'] * 100:.0f} % | {row['seconds']:.2f} | "
              f"{row['bricks_evaluated']} / {row['bricks_total']} | {row['voxels_active']} | "
              f"{row['active_voxels_per_s'] / 1e6:.2f} M |")
    print("\n| domain | coverage | voxels in domain | active voxels | bake (s) |")
    print("|---|---|---|---|---|")
    for row in r["by_domain_size"]:
        print(f"| {row['extent_km']:.0f} km | 10 % | {row['voxels_total'] / 1e6:.1f} M | "
              f"{row['voxels_active']} | {row['seconds']:.2f} |")
    print("\n| sky (examples/) | voxel (m) | bake (s) | voxels evaluated | active voxels | evaluated/s | active/s |")
    print("|---|---|---|---|---|---|---|")
    for row in r["per_genre"]:
        print(f"| {row['sky']} | {row['voxel_m']:.0f} | {row['seconds']:.2f} | {row['voxels_evaluated'] / 1e6:.1f} M | "
              f"{row['voxels_active'] / 1e6:.2f} M | {row['evaluated_voxels_per_s'] / 1e6:.1f} M | "
              f"{row['active_voxels_per_s'] / 1e6:.2f} M |")
    u = r["reuse"]
    print(f"\nre-baking {u['sky']} with one genre changed (from scratch {u['from_scratch_s']:.2f} s, "
          f"nothing changed {u['nothing_changed_s']:.2f} s):\n")
    print("| changed genre | that genre alone (s) | re-bake (s) | re-bake / from scratch |")
    print("|---|---|---|---|")
    for row in u["by_genre"]:
        print(f"| {row['genre']} | {row['alone_s']:.3f} | {row['rebake_s']:.3f} | "
              f"{row['rebake_s'] / u['from_scratch_s'] * 100:.0f} % |")
    c = r["culled_vs_dense"]
    print(f"\nculled {c['culled_s']:.2f} s, dense {c['dense_s']:.2f} s: {c['speedup']:.1f}x faster, "
          f"identical grids: {c['identical']}")


def plot(r, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    f = r["by_fraction"]
    a.plot([x["fraction"] * 100 for x in f], [x["seconds"] for x in f], "o-")
    a.axhline(r["culled_vs_dense"]["dense_s"], color="grey", ls="--", label="dense, 10 %")
    a.set(xlabel="coverage (% of domain)", ylabel="bake time (s)", title=f"{f[0]['extent_km']:.0f} km domain")
    a.legend()
    d = r["by_domain_size"]
    b.plot([x["extent_km"] for x in d], [x["seconds"] for x in d], "o-")
    b.set(xlabel="domain side (km)", ylabel="bake time (s)", title="10 % coverage")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    main()
