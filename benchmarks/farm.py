"""The cold front's frames serial and on local Dask clusters, the measured task overheads, and a simulated farm.

    .venv/bin/python benchmarks/farm.py [--frames 1-25] [--width 320] [--height 180] [--quality draft]

Runs (each into a fresh output folder, so every frame is rendered):
  serial         one process, numba on every core, genre bakes reused from frame to frame
  N workers, c   a LocalCluster of N processes (numba threads = cores / N), chunks of c consecutive frames
and the same on benchmarks/skies/calm_deck.toml (a calm deck, reused between frames), also with the genre parts
shared between tasks through a folder (--share-parts).
Then measures Dask's cost per task (empty tasks) and a worker's start, and simulates W workers from the measured
per-frame times: each chunk pays one full bake, the task overhead, and runs on the first free worker.
Prints the tables and writes benchmarks/results/farm.json and farm.png.
"""
from __future__ import annotations

import argparse
import heapq
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from addon import farm, frames  # noqa: E402
from addon.core import sequence  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
SKY = ROOT / "examples" / "cold_front" / "cold_front.toml"


CALM_DECK = ROOT / "benchmarks" / "skies" / "calm_deck.toml"


def _job(folder: Path, args, sky: Path = SKY, share_parts: bool = False) -> frames.FrameJob:
    return frames.FrameJob(sky, str(folder / "frame_####.exr"), tuple(sequence.parse_frames(args.frames)),
                           args.width, args.height, quality=args.quality,
                           part_folder=str(folder / "parts") if share_parts else None)


def run_serial(folder: Path, args, sky: Path = SKY) -> dict:
    job = _job(folder, args, sky)
    t0 = time.perf_counter()
    records = frames.render_chunk(job, list(job.frames), job.stamp())
    return {"run": "serial", "workers": 0, "chunk": len(job.frames), "seconds": time.perf_counter() - t0,
            "records": [_row(r) for r in records]}


def run_cluster(folder: Path, args, workers: int, chunk: int | None, sky: Path = SKY,
                share_parts: bool = False) -> dict:
    from distributed import Client
    job = _job(folder, args, sky, share_parts)
    records = []
    t0 = time.perf_counter()
    with farm.local_cluster(workers) as cluster, Client(cluster) as client:
        started = time.perf_counter() - t0
        summary = farm.run(job, client, chunk_size=chunk, stream=None, on_record=records.append)
    size = chunk or farm.default_chunk_size(len(job.frames), workers)
    name = f"{workers} workers" + (", shared parts" if share_parts else "")
    return {"run": name, "workers": workers, "chunk": size, "seconds": time.perf_counter() - t0,
            "cluster_start_s": started, "failed": len(summary.failed), "records": [_row(r) for r in records]}


def _row(r: frames.FrameRecord) -> dict:
    return {"frame": r.frame, "seconds": r.seconds, "bake_s": r.bake_seconds, "reused": len(r.bakes_reused)}


def _small_render() -> float:
    """Seconds of a 16 x 9 draft render of the front's first frame (in a fresh process: mostly loading kernels)."""
    from addon.core import sky as sky_mod
    from addon.core.render import from_sky, renderer
    t0 = time.perf_counter()
    sky = sky_mod.load(SKY)
    renderer.render(from_sky.scene(sky), from_sky.settings(sky, quality="draft"), 16, 9)
    return time.perf_counter() - t0


def task_overhead(workers: int = 2, tasks: int = 400) -> dict:
    """Seconds per empty task through the scheduler, a cluster's start, and a worker's first frame's extra cost
    (loading the compiled kernels from the disk cache)."""
    from distributed import Client
    t0 = time.perf_counter()
    with farm.local_cluster(workers) as cluster, Client(cluster) as client:
        start = time.perf_counter() - t0
        client.gather(client.map(abs, range(tasks)))       # warm the connections
        t1 = time.perf_counter()
        client.gather(client.map(abs, range(-tasks, 0)))
        per_task = (time.perf_counter() - t1) / tasks
        names = list(client.scheduler_info(n_workers=-1)["workers"])
        first = client.gather([client.submit(_small_render, pure=False, workers=[w]) for w in names])
        again = client.gather([client.submit(_small_render, pure=False, workers=[w]) for w in names])
    warm_up = sum(first) / len(first) - sum(again) / len(again)
    return {"cluster_start_s": start, "task_s": per_task, "tasks": tasks, "worker_warm_up_s": warm_up}


def simulate(frame_s: float, full_bake_s: float, reused_bake_s: float, frames_n: int, workers: int,
             task_s: float, start_s: float) -> float:
    """Wall time of ``frames_n`` frames on ``workers`` workers with the default chunks: every chunk bakes its first
    frame in full, the others reuse; chunks go to the first free worker."""
    size = farm.default_chunk_size(frames_n, workers)
    chunks = [min(size, frames_n - i) for i in range(0, frames_n, size)]
    free = [0.0] * workers
    for n in chunks:
        t = heapq.heappop(free)
        heapq.heappush(free, t + task_s + n * frame_s + full_bake_s + (n - 1) * reused_bake_s)
    return start_s + max(free)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", default="1-25")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=180)
    p.add_argument("--quality", default="draft")
    args = p.parse_args()
    cores = farm.cores()
    work = Path(tempfile.mkdtemp(prefix="multigenre-farm-bench-"))
    runs = []
    try:
        frames.render_chunk(_job(work / "warm", args), [sequence.parse_frames(args.frames)[0]], "warm-up")
        two_per_worker = math.ceil(len(sequence.parse_frames(args.frames)) / 4)
        plan = [("serial", None, None), ("cluster", 1, None), ("cluster", 2, None), ("cluster", 2, two_per_worker),
                ("cluster", 2, 1)]
        for n, (kind, workers, chunk) in enumerate(plan):
            folder = work / f"run{n}"
            run = run_serial(folder, args) if kind == "serial" else run_cluster(folder, args, workers, chunk)
            runs.append(run)
            print(f"{run['run']:>10}  chunk {run['chunk']:3d}  {run['seconds']:7.1f} s", flush=True)
        reuse = []
        for n, (workers, chunk, share) in enumerate([(None, None, False), (2, None, False), (2, 1, False),
                                                     (2, 1, True), (2, None, True)]):
            folder = work / f"reuse{n}"
            run = (run_serial(folder, args, CALM_DECK) if workers is None else
                   run_cluster(folder, args, workers, chunk, CALM_DECK, share))
            reuse.append(run)
            print(f"{CALM_DECK.stem}: {run['run']:>22}  chunk {run['chunk']:3d}  {run['seconds']:7.1f} s", flush=True)
        overhead = task_overhead()
    finally:
        shutil.rmtree(work, ignore_errors=True)

    serial = runs[0]
    rows = serial["records"]
    full = [r["bake_s"] for r in rows if r["reused"] == 0]
    reused = [r["bake_s"] for r in rows if r["reused"] > 0] or full
    frame_s = sum(r["seconds"] - r["bake_s"] for r in rows) / len(rows)
    model = {"frame_s_without_bake": frame_s, "full_bake_s": sum(full) / len(full),
             "reused_bake_s": sum(reused) / len(reused), **overhead}
    print(f"\n{len(rows)} frames of {SKY.name} at {args.width}x{args.height} {args.quality}, {cores} cores "
          f"({os.uname().machine})")
    print(f"{'run':>10} {'chunk':>6} {'wall s':>8} {'s/frame':>8} {'speed-up':>9} {'bakes reused':>13}")
    for run in runs:
        reused_n = sum(r["reused"] for r in run["records"])
        print(f"{run['run']:>10} {run['chunk']:>6} {run['seconds']:8.1f} {run['seconds'] / len(rows):8.2f} "
              f"{serial['seconds'] / run['seconds']:9.2f} {reused_n:>13}")
    print(f"\n{CALM_DECK.name} (a calm stratus deck under drifting cumulus), {len(rows)} frames:")
    print(f"{'run':>24} {'chunk':>6} {'wall s':>8} {'speed-up':>9} {'bakes reused':>13}")
    for run in reuse:
        reused_n = sum(r["reused"] for r in run["records"])
        print(f"{run['run']:>24} {run['chunk']:>6} {run['seconds']:8.1f} {reuse[0]['seconds'] / run['seconds']:9.2f} "
              f"{reused_n:>13}")
    print(f"\nper frame: render {frame_s:.2f} s, full bake {model['full_bake_s']:.2f} s, reused bake "
          f"{model['reused_bake_s']:.2f} s; Dask: {overhead['task_s'] * 1e3:.2f} ms per task, cluster start "
          f"{overhead['cluster_start_s']:.1f} s, a worker's first frame +{overhead['worker_warm_up_s']:.1f} s")

    # One worker per machine of this machine's speed (each worker its own cores): a farm, not this box.
    serial_equiv = frame_s + model["reused_bake_s"]
    sims = []
    print(f"\nsimulated farm (one machine like this per worker), {serial_equiv:.2f} s per reused frame:")
    print(f"{'frames':>7} {'workers':>8} {'chunk':>6} {'wall s':>8} {'speed-up':>9} {'efficiency':>11}")
    for n_frames in (len(rows), 240):
        start = overhead["cluster_start_s"] + overhead["worker_warm_up_s"]
        one = simulate(frame_s, model["full_bake_s"], model["reused_bake_s"], n_frames, 1, overhead["task_s"], start)
        for workers in (1, 2, 4, 8, 16, 32, 64, 128, 256):
            wall = simulate(frame_s, model["full_bake_s"], model["reused_bake_s"], n_frames, workers,
                            overhead["task_s"], start)
            sims.append({"frames": n_frames, "workers": workers, "chunk": farm.default_chunk_size(n_frames, workers),
                         "seconds": wall, "speedup": one / wall})
            print(f"{n_frames:>7} {workers:>8} {sims[-1]['chunk']:>6} {wall:8.1f} {one / wall:9.2f} "
                  f"{one / wall / workers:11.2f}")

    RESULTS.mkdir(parents=True, exist_ok=True)
    report = {"machine": {"cores": cores, "arch": os.uname().machine}, "sky": str(SKY.relative_to(ROOT)),
              "frames": args.frames, "size": [args.width, args.height], "quality": args.quality,
              "runs": runs, "calm_deck_runs": reuse, "model": model, "simulated": sims}
    (RESULTS / "farm.json").write_text(json.dumps(report, indent=2))
    _plot(sims)
    print(f"\nwrote {RESULTS / 'farm.json'}, farm.png")


def _plot(sims: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for n_frames in sorted({s["frames"] for s in sims}):
        rows = [s for s in sims if s["frames"] == n_frames]
        ax.loglog([s["workers"] for s in rows], [s["speedup"] for s in rows], "o-", label=f"{n_frames} frames")
    ax.loglog([1, 256], [1, 256], "k:", label="ideal")
    ax.set_xlabel("workers")
    ax.set_ylabel("speed-up over one worker")
    ax.set_title("Simulated farm from measured frame and task times")
    ax.legend()
    fig.tight_layout()
    fig.savefig(RESULTS / "farm.png", dpi=110)


if __name__ == "__main__":
    main()
