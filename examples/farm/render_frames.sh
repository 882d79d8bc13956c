#!/bin/sh
# One farm task: render frames FIRST..LAST of a sky file with the project's environment.
#
#   examples/farm/render_frames.sh SKY.toml FIRST LAST OUTPUT_####.exr [render options...]
#
# Give each task of any farm manager (Deadline, Tractor, OpenCue, a batch queue, a shell loop) one command line
# like this, for consecutive runs of frames: a run bakes each genre once and reuses it while its inputs do not
# change.  Frames whose image is up to date (same sky, files, settings and program) are kept, so a task that is
# re-queued after a killed worker renders only what is missing.  The exit status is non-zero, naming the frames,
# when a frame fails; images are written whole or not at all.
set -eu
if [ $# -lt 4 ]; then
    echo "usage: $0 SKY.toml FIRST LAST OUTPUT_####.exr [render options...]" >&2
    exit 2
fi
sky=$1 first=$2 last=$3 output=$4
shift 4
repo=$(cd "$(dirname "$0")/../.." && pwd)
PYTHONPATH="$repo${PYTHONPATH:+:$PYTHONPATH}" exec "$repo/.venv/bin/python" -m addon render "$sky" --frames "$first-$last" -o "$output" "$@"
