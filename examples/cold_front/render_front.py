"""Bake the cold front to a VDB sequence and render its frames, a strip of six and a short animation.

    .venv/bin/python examples/cold_front/render_front.py [--frames 1-25] [--out out/cold_front] [--docs]

writes OUT/vdb/front_####.vdb (the sequence a Blender Volume object plays), OUT/frames/front_####.png,
OUT/strip.png and OUT/front.gif; ``--docs`` also copies the strip and the animation into docs/.
Genres whose coverage did not change from one frame to the next are not baked again.
"""
import argparse
import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
sys.path.insert(0, str(REPO))

from addon.core import sequence, vdb  # noqa: E402
from addon.core import sky as sky_mod
from addon.core.render import from_sky, image, renderer  # noqa: E402

STRIP_FRAMES = (4, 8, 11, 13, 16, 20)


def render_frames(sky, frames, out, width, height, quality, write_vdb=True):
    settings = from_sky.settings(sky, quality=quality)
    rows = []
    for frame, s, result in sequence.baked_frames([(f, sky.at_frame(f)) for f in frames]):
        t_bake = result.stats["seconds"]
        if write_vdb:
            vdb.write(result, sequence.frame_path(out / "vdb" / "front_####.vdb", frame))
        picture = renderer.render(from_sky.scene(s, baked=result), settings, width, height)
        path = image.write(picture, sequence.frame_path(out / "frames" / "front_####.png", frame),
                           exposure_ev=sky.render.exposure_ev, irradiance=sky.sun.irradiance)
        rows.append((frame, s.animation.hour(frame), t_bake, picture.stats["seconds"],
                     len(result.stats["parts_reused"])))
        print(f"frame {frame:3d}  hour {rows[-1][1]:5.1f}  bake {t_bake:5.2f} s  render "
              f"{picture.stats['seconds']:5.2f} s  reused {rows[-1][4]} genre(s)  -> {path.name}", flush=True)
    return rows


def contact_strip(out, frames, hours, columns=3):
    from PIL import Image, ImageDraw
    tiles = [Image.open(sequence.frame_path(out / "frames" / "front_####.png", f)).convert("RGB") for f in frames]
    w, h = tiles[0].size
    rows = -(-len(tiles) // columns)
    sheet = Image.new("RGB", (columns * w, rows * h))
    draw = ImageDraw.Draw(sheet)
    for n, (tile, hour) in enumerate(zip(tiles, hours)):
        x, y = (n % columns) * w, (n // columns) * h
        sheet.paste(tile, (x, y))
        draw.text((x + 8, y + 6), f"{int(hour):02d}:{int(round(hour % 1 * 60)):02d}", fill=(255, 255, 255))
    sheet.save(out / "strip.png")
    return out / "strip.png"


def animation(out, frames, size=(320, 180), ms_per_frame=250):
    from PIL import Image
    images = [Image.open(sequence.frame_path(out / "frames" / "front_####.png", f)).convert("RGB").resize(size)
              for f in frames]
    images[0].save(out / "front.gif", save_all=True, append_images=images[1:], duration=ms_per_frame, loop=0)
    return out / "front.gif"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", default=None, help="A-B (default: the sky file's frame range)")
    p.add_argument("--out", type=Path, default=REPO / "out" / "cold_front")
    p.add_argument("--width", type=int, default=480)
    p.add_argument("--height", type=int, default=270)
    p.add_argument("--quality", default="default", choices=("draft", "default", "high", "reference"))
    p.add_argument("--no-vdb", action="store_true", help="render only, without writing the VDB sequence")
    p.add_argument("--docs", action="store_true", help="copy the strip and the animation into docs/")
    args = p.parse_args(argv)
    sky = sky_mod.load(HERE / "cold_front.toml")
    a = sky.animation
    frames = list(sequence.parse_frames(args.frames or f"{a.frame_start}-{a.frame_end}"))
    t0 = time.perf_counter()
    rows = render_frames(sky, frames, args.out, args.width, args.height, args.quality, not args.no_vdb)
    total = time.perf_counter() - t0
    print(f"{len(frames)} frames in {total:.1f} s (bake {sum(r[2] for r in rows):.1f} s, "
          f"render {sum(r[3] for r in rows):.1f} s)")
    strip = [f for f in STRIP_FRAMES if f in frames] or frames[:6]
    outputs = [contact_strip(args.out, strip, [a.hour(f) for f in strip])]
    if len(frames) > 1:
        outputs.append(animation(args.out, frames))
    for path in outputs:
        print(f"wrote {path}")
        if args.docs:
            shutil.copy(path, REPO / "docs" / f"cold_front_{path.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
