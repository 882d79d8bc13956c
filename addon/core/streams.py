"""The registry of noise streams: which stream of ``noise.octave_offsets`` each random quantity draws from.

Each genre's noise number owns 16 streams: the layer model's streams first, its procedural coverage last.  Each
cumulonimbus cell owns 8.  The node groups compute the same numbers (``node_groups/layer_genre.py``,
``cumulonimbus_group.py``), and ``noise.offset_id`` numbers the octaves and axes inside one stream.
"""
from __future__ import annotations

STREAMS_PER_GENRE = 16
STREAMS_PER_CELL = 8
CELLS_PER_GENRE = 64
# Inside one stream: an offset per octave and axis (noise.offset_id).
OCTAVES_PER_STREAM = 16
AXES = 3


def layer_stream(genre_number: int, stream: int) -> int:
    """Stream ``stream`` of a layer genre (see ``layer.STREAM_*``)."""
    return genre_number * STREAMS_PER_GENRE + stream


def coverage_stream(genre_number: int) -> int:
    """The stream of a genre's procedural coverage: the last of its 16."""
    return genre_number * STREAMS_PER_GENRE + STREAMS_PER_GENRE - 1


def cell_stream(genre_number: int, cell: int, stream: int) -> int:
    """Stream ``stream`` of cumulonimbus cell ``cell`` (see ``cumulonimbus.STREAM_*``)."""
    return (genre_number * CELLS_PER_GENRE + cell) * STREAMS_PER_CELL + stream
