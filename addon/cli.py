"""Command line: ``python -m addon SUBCOMMAND ...`` from the repository root."""
import argparse
import contextlib
import shutil
import sys
import time
from pathlib import Path

from .core import atomic, levels, sequence
from .core import bake as bake_mod
from .core import sky as sky_mod

PART_FOLDER = ".multigenre-parts"


class ProgressLine:
    """One progress line on a terminal stream, rewritten in place."""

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


def _first_compile_notice():
    from .core import warm_up
    text = warm_up.notice()
    if text:
        print(f"note: {text}", file=sys.stderr)


def _compile(args):
    from .core import warm_up
    _first_compile_notice()
    t0 = time.perf_counter()
    warm_up.run(None if args.quiet else lambda what: print(f"compiling: {what}", file=sys.stderr))
    print(f"kernels ready in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


def _bake(args):
    sky = sky_mod.load(args.sky)
    if not sky.genres:
        raise ValueError(f"{args.sky}: nothing to bake: the sky has no [genres.NAME] table")
    if args.memory_budget is not None:
        sky.memory_budget_gb = args.memory_budget
    e = sky.export
    sky.export = sky_mod.Export(density_max=e.density_max if args.density_max is None else args.density_max,
                                units=args.units or e.units, velocity=e.velocity or args.velocity)
    frames = _frames(args, sky)
    _first_compile_notice()
    progress = ProgressLine(sys.stderr) if not args.quiet else None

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
        for (level, outer), active in zip(result.levels, s.get("voxels_active_levels", [])):
            print(f"wrote {levels.level_path(path, level.number)}: level {level.number}, "
                  f"{outer.sky.domain.voxel_size:g} m voxels over {outer.sky.domain.x[1] - outer.sky.domain.x[0]:g} "
                  f"m, {active} active voxels", file=sys.stderr)
    sequence.bake_frames(sky, frames, args.output, progress=progress, on_frame=report)
    return 0


def _render(args):
    from . import frames as frames_mod
    from .core.render import from_sky
    sky = sky_mod.load(args.sky)
    output = args.output.absolute()
    parts = str(output.parent / PART_FOLDER) if args.share_parts else None
    job = frames_mod.FrameJob(args.sky.resolve(), str(output), tuple(_frames(args, sky)),
                              args.width, args.height, args.mode, args.quality, args.scattering, args.procedural,
                              overwrite=args.overwrite or args.frames is None, part_folder=parts)
    frames_mod.check_outputs(job)
    from_sky.settings(sky, mode=args.mode, quality=args.quality, scattering=args.scattering).check()
    if args.cluster is not None or args.scheduler is not None:
        return _render_on_cluster(args, job)
    _first_compile_notice()
    stamp = job.stamp()
    records = frames_mod.render_chunk(job, list(job.frames), stamp, on_frame=lambda r: _report(r, args, sky),
                                      progress=None if args.quiet else _FrameProgress())
    failed = [r for r in records if r.status == "failed"]
    if len(job.frames) == 1 and failed:
        raise ValueError(failed[0].error)
    return _failures(failed, len(records))


class _FrameProgress:
    def __init__(self):
        self.line = ProgressLine(sys.stderr)

    def __call__(self, frame, fraction):
        self.line.verb = f"rendering frame {frame}"
        self.line(fraction, "")


def _report(record, args, sky):
    """One frame's line on stderr: written, kept (up to date) or failed (a range's; a single frame's error is
    the command's)."""
    if not args.quiet and record.status != "up to date":
        sys.stderr.write("\n")
    for w in record.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if record.status == "rendered":
        print(f"wrote {record.path}: {args.width}x{args.height}, {args.mode or sky.render.mode} mode, "
              f"{args.scattering or sky.render.scattering} scattering, {args.quality or sky.render.quality} quality, "
              f"{record.seconds:.2f} s", file=sys.stderr)
    elif record.status == "up to date":
        print(f"kept {record.path}: up to date (same sky, files, settings and program; --overwrite renders it "
              f"again)", file=sys.stderr)
    elif args.frames is not None:
        print(f"error: frame {record.frame}: {record.error}", file=sys.stderr)


def _failures(failed, total):
    from . import frames as frames_mod
    if not failed:
        return 0
    ranges = frames_mod.frame_ranges([r.frame for r in failed])
    print(f"error: {len(failed)} of {total} frames failed: {ranges}", file=sys.stderr)
    return 1


def _render_on_cluster(args, job):
    from distributed import Client

    from . import farm
    from . import frames as frames_mod
    with contextlib.ExitStack() as stack:
        if args.scheduler is not None:
            address = args.scheduler
        else:
            address = stack.enter_context(farm.local_cluster(args.cluster or farm.cores()))
        client = stack.enter_context(Client(address, timeout=30))
        if job.part_folder:
            stack.callback(shutil.rmtree, job.part_folder, True)
        summary = farm.run(job, client, chunk_size=args.chunk, stream=None if args.quiet else sys.stderr)
    for frame, error in sorted(summary.failed.items()):
        print(f"error: frame {frame}: {error}", file=sys.stderr)
    print(summary.line(), file=sys.stderr)
    if summary.failed:
        print(f"error: {len(summary.failed)} of {len(job.frames)} frames failed twice: "
              f"{frames_mod.frame_ranges(list(summary.failed))}", file=sys.stderr)
        return 1
    return 0


def _positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _cluster_workers(text):
    """``local`` (one worker per core) or ``local:N``."""
    name, _, count = text.partition(":")
    if name != "local":
        raise argparse.ArgumentTypeError(f"use local or local:N (N workers), got {text!r}; for an existing "
                                         f"cluster give --scheduler tcp://HOST:8786")
    return _positive_int(count) if count else 0


def parser(prog="python -m addon"):
    from . import version
    p = argparse.ArgumentParser(prog=prog, description="Multigenre Clouds: bake and render procedural skies.")
    p.add_argument("--version", action="version", version=f"Multigenre Clouds {version()}")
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
    b.add_argument("--density-max", type=float, metavar="D",
                   help="for other tools: scale the density so that its largest value is D (the metadata's "
                        "density_scale records it); default: the sky file's [export], else sigma in 1/m")
    b.add_argument("--units", choices=("m", "cm"), help="for other tools: lengths (and density per length) in "
                                                         "metres or centimetres (default: the sky file's, else m)")
    b.add_argument("--velocity", action="store_true",
                   help="add a 'velocity' vector grid: the winds carrying the clouds, for motion blur")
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
    r.add_argument("--overwrite", action="store_true",
                   help="with --frames: render every frame, also those whose image is up to date (by default an "
                        "image made from the same sky, files, settings and program is kept)")
    farm = r.add_mutually_exclusive_group()
    farm.add_argument("--cluster", type=_cluster_workers, nargs="?", const=0, metavar="local[:N]",
                      help="render the frames on a local Dask cluster of N worker processes (default: one per "
                           "core)")
    farm.add_argument("--scheduler", metavar="ADDRESS",
                      help="render the frames on an existing Dask cluster (for example tcp://HOST:8786)")
    r.add_argument("--chunk", type=_positive_int, metavar="N",
                   help="with --cluster or --scheduler: frames per task (default: one task per Dask thread)")
    r.add_argument("--share-parts", action="store_true",
                   help=f"with --cluster or --scheduler: keep each genre's baked part in {PART_FOLDER}/ beside the "
                        f"outputs, so that a task reuses the parts other tasks baked (removed at the end)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress line")
    r.set_defaults(run=_render)
    c = sub.add_parser("compile", help="compile the kernels ahead of the first bake and render (about 90 s once)",
                       description="Compile every kernel a bake and a render use into the kernel cache, so that "
                                   "the first bake and render after an install or update do not wait for it.")
    c.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    c.set_defaults(run=_compile)
    return p


def main(argv=None, prog="python -m addon"):
    atomic.terminate_cleanly()
    p = parser(prog)
    try:
        args = p.parse_args(argv)
    except SystemExit as exc:               # --help, --version and usage errors: their exit status
        return exc.code if isinstance(exc.code, int) else 2
    if args.command is None:
        p.print_help(sys.stderr)
        return 2
    if args.command == "bake" and args.output.suffix.lower() != ".vdb":
        print(f"error: --output must end in .vdb, got {args.output}", file=sys.stderr)
        return 2
    if args.command == "render" and args.output.suffix.lower() not in (".exr", ".png"):
        print(f"error: --output must end in .exr or .png, got {args.output}", file=sys.stderr)
        return 2
    if args.command == "render" and (args.share_parts or args.chunk) and args.cluster is None \
            and args.scheduler is None:
        print("error: --share-parts and --chunk need --cluster or --scheduler", file=sys.stderr)
        return 2
    if getattr(args, "frames", None) is not None:
        try:
            frames = sequence.parse_frames(args.frames)
            sequence.frame_path(args.output, frames[0], len(frames))
        except ValueError as exc:
            print(f"error: --frames: {exc}", file=sys.stderr)
            return 2
    if args.command == "bake" and args.memory_budget is not None and not args.memory_budget > 0:
        print(f"error: --memory-budget must be above 0, got {args.memory_budget}", file=sys.stderr)
        return 2
    if args.command == "bake" and args.density_max is not None and not args.density_max >= 0:
        print(f"error: --density-max must be 0 or above, got {args.density_max}", file=sys.stderr)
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
