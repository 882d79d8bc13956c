"""Command line: ``python -m addon SUBCOMMAND ...`` from the repository root."""
import argparse
import sys
from pathlib import Path

import numpy as np

from .core import atomic, sequence
from .core import bake as bake_mod
from .core import sky as sky_mod


class _Progress:
    def __init__(self, stream, verb="baking"):
        self.stream, self.verb = stream, verb

    def __call__(self, fraction, message):
        self.stream.write(f"\r{self.verb} {fraction * 100:5.1f}%  {message}   ")
        self.stream.flush()

    def close(self):
        self.stream.write("\n")


def _frames(args, sky):
    """The frames asked for: --frames (within the sky's [animation]), else the sky's current frame."""
    if args.frames is None:
        return [sky.current_frame]
    frames = sequence.parse_frames(args.frames)
    a = sky.animation
    if frames[0] < a.frame_start or frames[-1] > a.frame_end:
        raise ValueError(f"--frames {args.frames}: outside the sky's [animation] frames {a.frame_start}-"
                         f"{a.frame_end}; widen frame_start and frame_end there to bake or render them")
    return list(frames)


def _bake(args):
    sky = sky_mod.load(args.sky)
    if not sky.genres:
        raise ValueError(f"{args.sky}: nothing to bake: the sky has no [genres.NAME] table")
    if args.memory_budget is not None:
        sky.memory_budget_gb = args.memory_budget
    frames = _frames(args, sky)
    progress = _Progress(sys.stderr) if not args.quiet else None

    def report(frame, path, result):
        if progress:
            progress.close()
        for w in result.warnings:
            print(f"warning: {w}", file=sys.stderr)
        s = result.stats
        reused = f", reused {', '.join(s['parts_reused'])}" if s["parts_reused"] else ""
        print(f"wrote {path}: {s['voxels_active']} active voxels in {s['bricks_nonempty']} leaves "
              f"({s['bricks_evaluated']}/{s['bricks_total']} bricks evaluated{reused}) in {s['seconds']:.2f} s",
              file=sys.stderr)
    sequence.bake_frames(sky, frames, args.output, progress=progress, on_frame=report)
    return 0


def _render(args):
    from .core.render import from_sky, image, renderer
    sky = sky_mod.load(args.sky)
    frames = _frames(args, sky)
    paths = [atomic.check_writable(sequence.frame_path(args.output, f, len(frames))) for f in frames]
    from_sky.check_memory(sky)
    settings = from_sky.settings(sky, mode=args.mode, quality=args.quality, scattering=args.scattering)
    settings.procedural = args.procedural
    skies = [(f, sky.at_frame(f)) for f in frames]
    for (frame, sky_f, baked), path in zip(sequence.baked_frames(skies), paths):
        scene = from_sky.scene(sky_f, baked=baked, procedural=args.procedural)
        for w in (w for v in scene.volumes for w in v.warnings):
            print(f"warning: {w}", file=sys.stderr)
        progress = _Progress(sys.stderr, f"rendering frame {frame}") if not args.quiet else None
        out = renderer.render(scene, settings, args.width, args.height,
                              progress=(lambda f: progress(f, "")) if progress else None)
        if progress:
            progress.close()
        if not (np.isfinite(out.rgb).all()):
            raise ValueError("the render produced non-finite values")
        path = image.write(out, path, exposure_ev=sky.render.exposure_ev, irradiance=sky.sun.irradiance)
        print(f"wrote {path}: {args.width}x{args.height}, {settings.mode} mode, {settings.scattering} scattering, "
              f"{settings.quality} quality, "
              f"{out.stats['seconds']:.2f} s", file=sys.stderr)
    return 0


def _positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def parser():
    p = argparse.ArgumentParser(prog="python -m addon",
                                description="Multigenre Clouds: bake and render procedural skies.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    b = sub.add_parser("bake", help="bake a sky file to an OpenVDB file (grids density = sigma in 1/m, and mu)",
                       description="Bake a sky file (TOML) to an OpenVDB file with grids 'density' (sigma, 1/m) "
                                   "and 'mu', in world-space metres.")
    b.add_argument("sky", type=Path, help="sky description file (.toml)")
    b.add_argument("-o", "--output", type=Path, required=True, help="output .vdb path (written atomically)")
    b.add_argument("--frames", metavar="A-B",
                   help="bake frames A to B of the sky's animation; put #### in the output name for the number")
    b.add_argument("--memory-budget", type=float, metavar="GIB",
                   help="refuse bakes estimated above this many GiB (default: the sky file's, else 8)")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress line")
    b.set_defaults(run=_bake)
    r = sub.add_parser("render", help="render a sky file with the single-scattering sky-and-cloud renderer",
                       description="Render a sky file: its genres are baked first, its [[volumes]] .vdb files are "
                                   "added, and its [camera] and [render] tables set the view and the defaults.")
    r.add_argument("sky", type=Path, help="sky description file (.toml)")
    r.add_argument("-o", "--output", type=Path, required=True,
                   help="output image: .exr (linear radiance, cloud_transmittance, depth) or .png (view transform)")
    r.add_argument("--width", type=_positive_int, default=960, help="image width in pixels (default 960)")
    r.add_argument("--height", type=_positive_int, default=540, help="image height in pixels (default 540)")
    r.add_argument("--frames", metavar="A-B",
                   help="render frames A to B of the sky's animation; put #### in the output name for the number")
    r.add_argument("--mode", choices=("full", "simplified"), help="the paper's full or simplified mode")
    r.add_argument("--scattering", choices=("multiple", "paper"),
                   help="multiple scattering (the light solve), or the paper's single scattering plus mu A")
    r.add_argument("--quality", choices=("draft", "default", "high", "reference"), help="quality preset")
    r.add_argument("--procedural", action="store_true",
                   help="evaluate the clouds from the model at every sample instead of the baked grids (a "
                        "reference for small images: 15 to 20 times slower than the grid reference)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress line")
    r.set_defaults(run=_render)
    return p


def main(argv=None):
    atomic.terminate_cleanly()
    p = parser()
    args = p.parse_args(argv)
    if args.command is None:
        p.print_help(sys.stderr)
        return 2
    if args.command == "bake" and args.output.suffix.lower() != ".vdb":
        print(f"error: --output must end in .vdb, got {args.output}", file=sys.stderr)
        return 2
    if args.command == "render" and args.output.suffix.lower() not in (".exr", ".png"):
        print(f"error: --output must end in .exr or .png, got {args.output}", file=sys.stderr)
        return 2
    if args.frames is not None:
        try:
            frames = sequence.parse_frames(args.frames)
            sequence.frame_path(args.output, frames[0], len(frames))
        except ValueError as exc:
            print(f"error: --frames: {exc}", file=sys.stderr)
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
