"""The long fuzz run: many generated sky files, coverage maps and VDB inputs through the command line
(tests/fuzz.py generates and judges them; tests/test_fuzz.py runs a few in the test command).

    .venv/bin/python benchmarks/stress.py [--cases N] [--seed S] [--jobs J]

Prints the counts (cases, results, clean errors, and each kind of failure: crash, hang, bad output, lost files),
the most common error lines, and writes benchmarks/results/stress.json with every failure's case.
"""
from __future__ import annotations

import argparse
import collections
import json
import re
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import fuzz  # noqa: E402
from hypothesis import HealthCheck, given, seed, settings  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"


def generate(n: int, random_seed: int) -> list[fuzz.Case]:
    cases = []

    @seed(random_seed)
    @settings(max_examples=n, deadline=None, database=None, phases=["generate"],
              suppress_health_check=list(HealthCheck))
    @given(fuzz.cases())
    def collect(case: fuzz.Case) -> None:
        cases.append(case)
    collect()
    return cases


def warm_up() -> None:
    """Compile the kernels once before the cases, so that no case's time includes a compile."""
    sky = (b'[domain]\nx = [-400.0, 400.0]\ny = [-400.0, 400.0]\nz = [0.0, 1500.0]\nvoxel_size = 50.0\n'
           b'[genres.stratus]\ncoverage = 1.0\n[genres.cumulonimbus]\ncoverage = 1.0\n')
    with tempfile.TemporaryDirectory(prefix="multigenre-stress-") as folder:
        for args in (["bake", "sky.toml", "-o", "out/sky.vdb", "-q"],
                     ["render", "sky.toml", "-o", "out/sky.exr", "--width", "8", "--height", "6", "--quality",
                      "draft", "-q"]):
            fuzz.run(fuzz.Case({"sky.toml": sky}, args), Path(folder), time_bound_s=1800.0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=1000)
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--jobs", type=int, default=2, help="cases run at once (each is its own process)")
    args = p.parse_args()
    warm_up()
    start = time.perf_counter()
    cases = generate(args.cases, args.seed)
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="multigenre-stress-") as folder, ThreadPoolExecutor(args.jobs) as pool:
        runs = pool.map(lambda nc: fuzz.run(nc[1], Path(folder) / str(nc[0])), enumerate(cases))
        for n, outcome in enumerate(runs, 1):
            outcomes.append(outcome)
            print(f"\r{n}/{len(cases)} cases", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    counts = collections.Counter(o.kind for o in outcomes)
    commands = collections.Counter((o.case.args[0], o.kind) for o in outcomes)
    # The reasons of the clean errors, without the case's folder and the numbers that vary.
    errors = collections.Counter(re.sub(r"[-+0-9.e]{2,}", "N", re.sub(r"/\S*/", "", o.detail))[:80]
                                 for o in outcomes if o.kind == "clean error")
    seconds = time.perf_counter() - start
    print(f"\n{len(outcomes)} cases in {seconds:.0f} s ({args.jobs} at a time), seed {args.seed}\n")
    print(f"{'outcome':<14}{'cases':>7}{'bake':>7}{'render':>8}")
    for kind in ("result", "clean error", "crash", "hang", "bad output", "lost files"):
        print(f"{kind:<14}{counts[kind]:>7}{commands['bake', kind]:>7}{commands['render', kind]:>8}")
    print("\nmost common clean errors:")
    for reason, n in errors.most_common(12):
        print(f"{n:>6}  {reason}")
    slowest = max(outcomes, key=lambda o: o.seconds)
    print(f"\nslowest case {slowest.seconds:.1f} s ({slowest.kind}); time bound {fuzz.TIME_BOUND_S:.0f} s")
    failures = [o for o in outcomes if o.failed]
    for o in failures[:10]:
        print(f"  {o.kind}: {o.detail}  ({' '.join(o.case.args)})")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "stress.json").write_text(json.dumps({
        "cases": len(outcomes), "seed": args.seed, "jobs": args.jobs, "seconds": seconds,
        "counts": {k: counts[k] for k in ("result", "clean error", "crash", "hang", "bad output", "lost files")},
        "by_command": {f"{c} {k}": n for (c, k), n in sorted(commands.items())},
        "clean_errors": dict(errors.most_common()),
        "slowest_s": slowest.seconds, "time_bound_s": fuzz.TIME_BOUND_S,
        "failures": [{"kind": o.kind, "detail": o.detail, "args": o.case.args,
                      "sky": o.case.files["sky.toml"].decode(errors="replace")} for o in failures],
    }, indent=1))
    print(f"\nwrote {RESULTS / 'stress.json'}")


if __name__ == "__main__":
    main()
