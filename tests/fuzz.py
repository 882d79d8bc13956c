"""The project's fuzz harness: sky files, coverage maps and VDB inputs, valid, extreme and broken, each run
through the command line in its own process and judged by what a user would see.

A case ends well in one of two ways: a **result** (exit 0, every output reads back, its values finite and not
negative, nothing left beside it) or a **clean error** (exit 1 or 2, no traceback, the last line one
``error: ...``).  Anything else is a failure, by kind: ``crash`` (a signal, a traceback, another exit status),
``hang`` (past the time bound), ``bad output`` (exit 0 with an output that does not read back or holds NaN, Inf
or negative values) or ``lost files`` (temporaries left behind).

``tests/test_fuzz.py`` runs a bounded number of cases in the test command; ``benchmarks/stress.py`` runs many and
reports the counts.
"""
from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

REPO = Path(__file__).resolve().parent.parent
GENRES = ("stratus", "cumulus", "cumulus_congestus", "altocumulus", "cirrus", "nimbostratus", "cumulonimbus",
          "stratocumulus", "altostratus", "cirrostratus", "cirrocumulus", "cumulus_mediocris", "fog")
KILLER_NUMBERS = (0, -1, 1, 0.0, -0.0, 5e-324, 1e-300, 1e308, -1e308, 2 ** 63, -(2 ** 63), 10 ** 30,
                  math.inf, -math.inf, math.nan)
TIME_BOUND_S = 120.0
_TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=4)     # surrogates cannot be UTF-8


@dataclass
class Case:
    """One run: the files of its folder (name -> bytes) and the command's arguments after ``python -m addon``."""
    files: dict[str, bytes]
    args: list[str]
    note: str = ""


@dataclass
class Outcome:
    kind: str                   # "result", "clean error", or a failure: "crash", "hang", "bad output", "lost files"
    detail: str = ""
    seconds: float = 0.0
    case: Case = field(default=None, repr=False)

    @property
    def failed(self) -> bool:
        return self.kind not in ("result", "clean error")


# ---- TOML text (a small writer: the standard library reads TOML but does not write it) ----

def _value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)        # JSON's escapes are TOML's
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(type(v))


def to_toml(doc: dict, prefix: str = "") -> str:
    """TOML for a dict of scalars, lists, inline tables (dict values under ``inline``) and tables."""
    lines = [f"{json.dumps(k) if not k.isidentifier() else k} = {_value(v)}" for k, v in doc.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"\n[{prefix}{k}]")
            lines.append(to_toml(v, f"{prefix}{k}."))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines.append(f"\n[[{prefix}{k}]]")
                lines.append(to_toml(item, f"{prefix}{k}."))
    return "\n".join(line for line in lines if line)


# ---- strategies ----

def _number(lo: float, hi: float, broken: bool = True) -> st.SearchStrategy:
    """A number in [lo, hi] (its ends included: extreme but valid); when ``broken``, sometimes one that breaks
    things (a killer number, a string, a boolean)."""
    valid = st.one_of(st.floats(lo, hi), st.floats(lo, hi), st.sampled_from((lo, hi)))
    if not broken:
        return valid
    return st.one_of(valid, valid, valid, st.sampled_from(KILLER_NUMBERS), _TEXT, st.booleans())


def _pair(lo: float, hi: float, broken: bool = True) -> st.SearchStrategy:
    sorted_pair = st.tuples(st.floats(lo, hi), st.floats(lo, hi)).map(sorted).map(list)
    if not broken:
        return sorted_pair
    return st.one_of(sorted_pair, sorted_pair, st.lists(_number(lo, hi), max_size=3))


@st.composite
def coverage_files(draw: st.DrawFn, broken: bool) -> tuple[str, bytes]:
    """A coverage map file: a .npy of values in [0, 1]; when ``broken``, also of any dtype, shape and values, a
    PNG header with no pixels, or junk."""
    kind = draw(st.sampled_from(("npy", "npy", "png_header", "junk"))) if broken else "npy"
    if kind == "npy":
        dtype = draw(st.sampled_from(("float32", "float64", "complex64", "int16", "bool", "uint8"))) \
            if broken else draw(st.sampled_from(("float32", "float64")))
        shape = draw(st.lists(st.integers(0, 24), min_size=1, max_size=3)) if broken \
            else [draw(st.integers(1, 24)), draw(st.integers(1, 24))]
        values = draw(st.sampled_from(("uniform", "negative", "nan", "huge"))) if broken else "uniform"
        rng = np.random.default_rng(draw(st.integers(0, 2 ** 16)))
        a = rng.uniform(0.0, 1.0, shape)
        if values == "negative":
            a -= 2.0
        elif values == "nan" and a.size:
            a.flat[0] = np.nan
        elif values == "huge":
            a *= 1e300
        buffer = io.BytesIO()
        with np.errstate(all="ignore"):
            np.save(buffer, a.astype(dtype))
        return "coverage.npy", buffer.getvalue()
    if kind == "png_header":
        import struct
        import zlib
        size = draw(st.sampled_from((1, 7, 100000, 2 ** 31 - 1)))
        def chunk(tag: bytes, data: bytes) -> bytes:
            return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))
        header = struct.pack(">IIBBBBB", size, size, 8, 0, 0, 0, 0)
        return "coverage.png", (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b""))
                                + chunk(b"IEND", b""))
    return draw(st.sampled_from(("coverage.png", "coverage.exr", "coverage.npy"))), draw(st.binary(max_size=64))


@st.composite
def vdb_files(draw: st.DrawFn, broken: bool) -> bytes:
    """A VDB with a float density grid of a few positive voxels; when ``broken``, random grids (float, double,
    bool, int, vector; named density, mu or other; odd voxel sizes and values), sometimes truncated or with bytes
    changed."""
    sys.path.insert(0, str(REPO))
    from addon.core import bundled
    ov = bundled.openvdb()
    names = draw(st.lists(st.sampled_from(("density", "mu", "temperature")), max_size=3, unique=True)) \
        if broken else ["density"]
    grids = []
    for name in names:
        kinds = ("FloatGrid", "FloatGrid", "DoubleGrid", "BoolGrid", "Int32Grid", "Vec3SGrid")
        kind = draw(st.sampled_from(kinds)) if broken else "FloatGrid"
        grid = getattr(ov, kind)()
        grid.name = name
        acc = grid.getAccessor()
        for _ in range(draw(st.integers(0 if broken else 1, 6))):
            ijk = tuple(draw(st.integers(-2000, 2000) if broken else st.integers(-8, 8)) for _ in range(3))
            value = draw(st.sampled_from((0.05, -0.5, 2.0, 1e30, math.nan, math.inf) if broken else (0.05, 0.002)))
            if kind == "BoolGrid":
                value = True
            elif kind == "Int32Grid":
                value = 3
            elif kind == "Vec3SGrid":
                value = (value, value, value)
            acc.setValueOn(ijk, value)
        voxel = draw(st.sampled_from((1.0, 25.0, 0.05, 1e-4, 1e6) if broken else (1.0, 25.0, 100.0)))
        grid.transform = ov.createLinearTransform(voxelSize=voxel)
        grids.append(grid)
    import tempfile
    with tempfile.TemporaryDirectory(prefix="multigenre-fuzz-") as folder:
        path = Path(folder) / "v.vdb"
        ov.write(str(path), grids=grids)
        data = path.read_bytes()
    if broken and draw(st.booleans()):
        if draw(st.booleans()):
            data = data[:draw(st.integers(0, len(data)))]
        else:               # a few bytes changed anywhere, the header's lengths and offsets among them
            changed = bytearray(data)
            for _ in range(draw(st.integers(1, 4))):
                changed[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
            data = bytes(changed)
    return data


@st.composite
def genre_tables(draw: st.DrawFn, genre: str, files: dict[str, bytes], broken: bool) -> dict:
    table = {}
    choice = draw(st.sampled_from(("constant", "constant", "procedural", "image")))
    if choice == "constant":
        table["coverage"] = draw(_number(0.0, 1.0, broken))
    elif choice == "procedural":
        table["coverage"] = {"source": "procedural", "amount": draw(_number(0.0, 1.0, broken)),
                             "scale_m": draw(_number(100.0, 20000.0, broken))}
    else:
        name, data = draw(coverage_files(broken))
        files[name] = data
        table["coverage"] = {"source": "image", "image": name,
                             "channel": draw(st.integers(-1, 4) if broken else st.just(0))}
    keys = [("density", 0.0, 3.0), ("wind", -50.0, 50.0)]
    if broken:      # parameters that only some genres have, and one that none has
        keys += [("sigma", 0.0, 0.5), ("base_m", 0.0, 12000.0), ("thickness_m", 0.0, 6000.0), ("bogus", 0.0, 1.0)]
    for key, lo, hi in keys:
        if draw(st.integers(0, 5)) == 0:
            table[key] = draw(_pair(lo, hi, broken)) if key == "wind" else draw(_number(lo, hi, broken))
    if draw(st.integers(0, 4)) == 0 and (broken or genre == "cumulonimbus"):
        table["cells"] = draw(st.lists(_pair(-3000.0, 3000.0, broken), max_size=40))
    return table


@st.composite
def sky_documents(draw: st.DrawFn, files: dict[str, bytes], broken: bool) -> dict:
    """A sky file as a dict, small enough to run in seconds: within the validator's ranges (their ends included)
    unless ``broken``."""
    half = draw(st.floats(200.0, 3000.0))
    whole = st.integers(0, 2 ** 31 - 1)
    doc = {"seed": draw(st.one_of(whole, _number(0, 100)) if broken else whole)}
    if draw(st.integers(0, 3)):
        doc["domain"] = {"x": [-half, half], "y": [-half, half], "z": [0.0, draw(st.floats(500.0, 12000.0))],
                         "voxel_size": draw(st.one_of(st.floats(20.0, 200.0), _number(1.0, 500.0, broken)))}
        if draw(st.integers(0, 5)) == 0:
            doc["domain"]["x"] = draw(_pair(-1e7, 1e7, broken))
    if draw(st.booleans()):
        doc["sun"] = {"elevation_deg": draw(_number(-90.0, 90.0, broken)),
                      "azimuth_deg": draw(_number(-360.0, 360.0, broken))}
        if draw(st.booleans()):
            doc["sun"]["irradiance"] = draw(_number(0.0, 1e6, broken))
    if draw(st.booleans()):
        doc["camera"] = {"position": [0.0, -2.0 * half, draw(_number(0.0, 5000.0, broken))],
                         "target": [0.0, 0.0, 1000.0], "focal_mm": draw(_number(1.0, 300.0, broken))}
    if draw(st.booleans()):
        qualities = ("draft", "default", "best") if broken else ("draft", "default")
        fields = (("quality", st.sampled_from(qualities)), ("scattering", st.sampled_from(("multiple", "paper"))),
                  ("g", _number(-0.99, 0.99, broken)), ("exposure_ev", _number(-30.0, 30.0, broken)))
        doc["render"] = {k: draw(v) for k, v in fields if draw(st.booleans())}
    if draw(st.booleans()):
        doc["wind"] = {"velocity": draw(_pair(-50.0, 50.0, broken))}
    if draw(st.integers(0, 4)) == 0:
        doc["terrain"] = {"filter_radius_m": draw(_number(0.0, 1e6, broken))}
    if draw(st.integers(0, 4)) == 0:
        start = draw(_number(1, 10) if broken else st.integers(1, 10))
        end = draw(_number(1, 20) if broken else st.integers(start, 20))
        doc["animation"] = {"frame_start": start, "frame_end": end,
                            "hours_per_frame": draw(_number(0.01, 10.0, broken))}
    # The budget keeps valid skies small (their time follows their memory): at most 2 GiB, or an invalid one.
    # A larger budget is a large job, not a hang: an 8,500 km sky allowed 323,221 GiB baked 70 % in 45 s.
    budgets = [st.just(0.25), st.just(0.25), st.floats(0.001, 2.0)]
    if broken:
        budgets.append(st.sampled_from((0, -1, math.nan, math.inf, "x", True)))
    doc["bake"] = {"memory_budget_gb": draw(st.one_of(*budgets))}
    genres = draw(st.lists(st.sampled_from(GENRES if broken else GENRES[:-3]), max_size=3, unique=True))
    if genres:
        doc["genres"] = {g: draw(genre_tables(g, files, broken)) for g in genres}
    if draw(st.integers(0, 3)) == 0:
        files["volume.vdb"] = draw(vdb_files(broken))
        doc["volumes"] = [{"path": "volume.vdb", "density_scale": draw(_number(0.0, 10.0, broken))}]
    return doc


def _mutate(draw: st.DrawFn, text: bytes) -> bytes:
    how = draw(st.sampled_from(("none", "none", "none", "truncate", "flip", "insert")))
    if how == "none" or not text:
        return text
    at = draw(st.integers(0, len(text) - 1))
    if how == "truncate":
        return text[:at]
    if how == "flip":
        return text[:at] + bytes([text[at] ^ (1 << draw(st.integers(0, 7)))]) + text[at + 1:]
    return text[:at] + draw(st.binary(min_size=1, max_size=8)) + text[at:]


@st.composite
def cases(draw: st.DrawFn) -> Case:
    """Half the cases valid (extremes included), half broken: fuzzed fields, files and bytes."""
    files = {}
    broken = draw(st.booleans())
    doc = draw(sky_documents(files, broken))
    text = to_toml(doc).encode()
    files["sky.toml"] = _mutate(draw, text) if broken else text
    if draw(st.booleans()) and doc.get("genres"):
        args = ["bake", "sky.toml", "-o", "out/sky.vdb", "--memory-budget", "0.25", "-q"]
    else:
        out = draw(st.sampled_from(("out/sky.exr", "out/sky.png")))
        size = [str(draw(st.integers(1, 24))), str(draw(st.integers(1, 16)))]
        args = ["render", "sky.toml", "-o", out, "--width", size[0], "--height", size[1], "--quality", "draft", "-q"]
    if draw(st.integers(0, 9)) == 0:
        args += draw(st.sampled_from((["--frames", "1-3"], ["--frames", "0-1000000"], ["--frames", "x"])))
        args[3] = args[3].replace("sky.", "sky_####.")
    return Case(files, args)


# ---- running and judging one case ----

def _noise_free(stderr: str) -> list[str]:
    """stderr without OpenVDB's binding chatter at exit (nanobind's leak report), which is not the program's."""
    return [line for line in stderr.splitlines() if line.strip() and not line.startswith(("nanobind:", " - "))]


def _check_output(path: Path) -> str:
    """'' if the output reads back with finite, non-negative values, else what is wrong."""
    sys.path.insert(0, str(REPO))
    from addon.core import bundled
    if path.suffix == ".vdb":
        try:
            grids, _ = bundled.openvdb().readAll(str(path))
        except Exception as exc:
            return f"{path.name} does not read back: {exc}"
        for g in grids:
            lo, hi = g.evalActiveVoxelBoundingBox() if g.activeVoxelCount() else ((0, 0, 0), (0, 0, 0))
            dims = [int(b - a) + 1 for a, b in zip(lo, hi)]
            if np.prod(dims, dtype=float) > 2e8:
                continue
            a = np.zeros(dims, np.float32)
            g.copyToArray(a, ijk=tuple(int(v) for v in lo))
            if not np.isfinite(a).all() or (a < 0).any():
                return f"{path.name}: grid {g.name} holds NaN, Inf or negative values"
        return ""
    oiio = bundled.openimageio()
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        return f"{path.name} does not read back"
    pixels = inp.read_image("float")
    inp.close()
    if pixels is None or not np.isfinite(pixels).all() or (pixels < 0).any():
        return f"{path.name}: pixels missing, not finite or negative"
    return ""


def run(case: Case, folder: Path, time_bound_s: float = TIME_BOUND_S) -> Outcome:
    """Write the case's files into ``folder``, run it, and judge the outcome."""
    import time
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in case.files.items():
        (folder / name).write_bytes(data)
    args = [a if not a.startswith(("sky.", "out/")) else str(folder / a) for a in case.args]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    start = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "addon", *args], cwd=REPO, capture_output=True, text=True,
                              timeout=time_bound_s, env=env, errors="replace")
    except subprocess.TimeoutExpired:
        return Outcome("hang", f"past {time_bound_s:.0f} s", time.perf_counter() - start, case)
    return judge(proc.returncode, proc.stderr, folder, time.perf_counter() - start, case)


def judge(returncode: int, stderr: str, folder: Path, seconds: float = 0.0, case: Case | None = None) -> Outcome:
    """The outcome of a finished run: its exit status, its stderr and what it left in ``folder``."""
    lines = _noise_free(stderr)
    left = sorted(p.name for p in folder.rglob(".*") if ".tmp" in p.name)
    if returncode < 0 or "Traceback" in stderr or returncode not in (0, 1, 2):
        return Outcome("crash", f"exit {returncode}: {' | '.join(lines[-3:])}", seconds, case)
    if left:
        return Outcome("lost files", f"left {left}", seconds, case)
    if returncode == 0:
        outputs = sorted((folder / "out").glob("*")) if (folder / "out").is_dir() else []
        if not outputs:
            return Outcome("bad output", "exit 0 and no output", seconds, case)
        for path in outputs:
            problem = _check_output(path)
            if problem:
                return Outcome("bad output", problem, seconds, case)
        return Outcome("result", "", seconds, case)
    errors = [line for line in lines if line.startswith("error:")]
    usage = returncode == 2 and any("usage:" in line for line in lines)
    if not lines or not (lines[-1].startswith("error:") or usage) or len(errors) > 1:
        return Outcome("crash", f"exit {returncode} without one error line: {' | '.join(lines[-3:])}", seconds,
                       case)
    return Outcome("clean error", lines[-1], seconds, case)
