"""Command line: ``python -m addon SUBCOMMAND ...`` from the repository root."""
import argparse
import sys
from pathlib import Path

from .core import bake as bake_mod
from .core import sky as sky_mod
from .core import vdb


class _Progress:
    def __init__(self, stream):
        self.stream = stream

    def __call__(self, fraction, message):
        self.stream.write(f"\rbaking {fraction * 100:5.1f}%  {message}   ")
        self.stream.flush()

    def close(self):
        self.stream.write("\n")


def _bake(args):
    sky = sky_mod.load(args.sky)
    if args.memory_budget is not None:
        sky.memory_budget_gb = args.memory_budget
    progress = _Progress(sys.stderr) if not args.quiet else None
    try:
        result = bake_mod.bake(sky, progress=progress)
    finally:
        if progress:
            progress.close()
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    out = vdb.write(result, args.output)
    s = result.stats
    print(f"wrote {out}: {s['voxels_active']} active voxels in {s['bricks_nonempty']} leaves "
          f"({s['bricks_evaluated']}/{s['bricks_total']} bricks evaluated) in {s['seconds']:.2f} s", file=sys.stderr)
    return 0


def parser():
    p = argparse.ArgumentParser(prog="python -m addon", description="Multigenre Clouds: bake procedural skies.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    b = sub.add_parser("bake", help="bake a sky file to an OpenVDB file (grids density = sigma in 1/m, and mu)",
                       description="Bake a sky file (TOML) to an OpenVDB file with grids 'density' (sigma, 1/m) "
                                   "and 'mu', in world-space metres.")
    b.add_argument("sky", type=Path, help="sky description file (.toml)")
    b.add_argument("-o", "--output", type=Path, required=True, help="output .vdb path (written atomically)")
    b.add_argument("--memory-budget", type=float, metavar="GIB",
                   help="refuse bakes estimated above this many GiB (default: the sky file's, else 8)")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress line")
    b.set_defaults(run=_bake)
    return p


def main(argv=None):
    p = parser()
    args = p.parse_args(argv)
    if args.command is None:
        p.print_help(sys.stderr)
        return 2
    if args.command == "bake" and args.output.suffix.lower() != ".vdb":
        print(f"error: --output must end in .vdb, got {args.output}", file=sys.stderr)
        return 2
    if args.command == "bake" and args.memory_budget is not None and not args.memory_budget > 0:
        print(f"error: --memory-budget must be above 0, got {args.memory_budget}", file=sys.stderr)
        return 2
    try:
        return args.run(args)
    except (sky_mod.SkyFileError, bake_mod.BakeRefused, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except bake_mod.BakeCancelled:
        print("error: cancelled", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("\nerror: interrupted", file=sys.stderr)
        return 130
