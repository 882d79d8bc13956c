"""Geometry Nodes groups for the layer genres: the density of ``addon/core/layer.py`` as fields.

"Multigenre Layer" evaluates one layer genre at the Position field (metres) and outputs the fields Sigma
(1/m) and Sigma Mu; each genre (and cumulus species) gets a small group wrapping it with that genre's
defaults from ``genres.toml``, so it appears in the Add menu and the asset browser by name.
"""
from ..addon.core import genres, layer, streams
from .graph import Graph, new_tree

LAYER_GROUP = "Multigenre Layer"
PREFIX = "Multigenre "
COMMON_INPUTS = (  # name, kind, default, description
    ("Coverage", "FLOAT", 1.0, "Coverage in [0, 1], or a multiplier on the coverage image (a field)"),
    ("Use Coverage Image", "BOOLEAN", False, "Take the coverage from the image (first channel) over the map"),
    ("Coverage Image", "IMAGE", None, "Coverage map: float, non-colour; its bottom row is the map's -y edge"),
    ("Map Min", "VECTOR", (-5000.0, -5000.0, 0.0), "x and y (m) of the map's lower-left corner"),
    ("Map Max", "VECTOR", (5000.0, 5000.0, 0.0), "x and y (m) of the map's upper-right corner"),
    ("Density", "FLOAT", 1.0, "Multiplier on sigma"),
    ("Wind Offset", "VECTOR", (0.0, 0.0, 0.0), "Metres the wind has carried the clouds (x, y)"),
    ("Terrain Height", "FLOAT", 0.0, "Filtered terrain elevation under the point (m), a field"),
    ("Seed", "INT", 0, "The sky's seed"),
    ("Genre Number", "INT", 0, "Which noise streams the genre uses (genres.noise_number)"),
)


def socket_label(name):
    """A parameter's socket name: 'shape_scale_xy_m' -> 'Shape Scale Xy (m)'."""
    unit = " (m)" if name.endswith("_m") else " (s)" if name.endswith("_s") else " (deg)" if name.endswith(
        "_deg") else ""
    stem = name[:-2] if unit in (" (m)", " (s)") else name[:-4] if unit else name
    return stem.replace("_", " ").title() + unit


def parameter_inputs(g, kind, values=None):
    """One group input per parameter of a kind, with the parameter file's bounds and tooltip; defaults from
    ``values`` (a genre's defaults), else the lower bounds.  Returns the sockets by parameter name."""
    out = {}
    for spec in genres.parameter_specs(kind):
        value = spec.min if values is None else values[spec.name]
        out[spec.name] = g.input(socket_label(spec.name), "INT" if spec.integer else "FLOAT",
                                 int(value) if spec.integer else value, spec.min,
                                 spec.max if spec.max != float("inf") else None, spec.doc)
    return out


def build_layer_group():
    """The generic layer-genre density group (fields in, Sigma and Sigma Mu out)."""
    tree = new_tree(LAYER_GROUP)
    g = Graph(tree, rows=16)
    common = {name: g.input(name, kind, default, description=doc) for name, kind, default, doc in COMMON_INPUTS}
    p = parameter_inputs(g, "layer")
    seed = common["Seed"]
    stream0 = g.mul(common["Genre Number"], float(streams.STREAMS_PER_GENRE))

    def stream(s):
        return g.add(stream0, float(s))

    px, py, pz = g.xyz(g.position())
    ox, oy, _ = g.xyz(common["Wind Offset"])
    x, y = g.sub(px, ox), g.sub(py, oy)
    # Column bounds: base and thickness modulated by 2-D noise (octave 0 offsets of two streams).
    j = p["jitter_scale_m"]
    uv = g.vec(g.div(x, j), g.div(y, j), 0.0)
    n0 = g.noise(g.vmath("ADD", uv, g.random_offset(seed, stream(layer.STREAM_BASE), 0)))
    n1 = g.noise(g.vmath("ADD", uv, g.random_offset(seed, stream(layer.STREAM_TOP), 0)))
    base = g.add(g.madd(p["base_jitter_m"], g.madd(n0, 2.0, -1.0), p["base_m"]),
                 g.mul(p["terrain_follow"], common["Terrain Height"]))
    thickness = g.mul(p["thickness_m"], g.madd(p["top_jitter"], g.madd(n1, 2.0, -1.0), 1.0))
    h = g.div(g.sub(pz, base), thickness)
    inside = g.mul(g.math("GREATER_THAN", h, -1e-30), g.lt(h, 1.0))
    fade = g.mul(g.smoothstep(0.0, p["bottom_fade"], h),
                 g.sub(1.0, g.smoothstep(g.sub(1.0, p["top_fade"]), 1.0, h)))
    # Streak frame: u along the streaks, stretched.
    angle = g.math("RADIANS", p["streak_angle_deg"])
    ca, sa = g.math("COSINE", angle), g.math("SINE", angle)
    u = g.div(g.add(g.mul(x, ca), g.mul(y, sa)), p["shape_stretch"])
    v = g.sub(g.mul(y, ca), g.mul(x, sa))

    def mixed(q, octaves, worley_weight, perlin_stream, worley_stream, invert):
        perlin = g.octave_sum("perlin", q, octaves, layer.LACUNARITY_PERLIN, layer.GAIN_PERLIN, seed,
                              stream(perlin_stream), layer.MAX_OCTAVES)
        worley = g.octave_sum("worley", q, octaves, layer.LACUNARITY_WORLEY, layer.PERSISTENCE_WORLEY, seed,
                              stream(worley_stream), layer.MAX_OCTAVES)
        if invert:
            worley = g.sub(1.0, worley)
        a = g.switch(g.lt(worley_weight, 1.0), 0.0, g.mul(g.sub(1.0, worley_weight), perlin))
        b = g.switch(g.math("GREATER_THAN", worley_weight, 0.0), 0.0, g.mul(worley_weight, worley))
        return g.add(a, b)

    sxy = p["shape_scale_xy_m"]
    q = g.vec(g.div(u, sxy), g.div(v, sxy), g.div(pz, p["shape_scale_z_m"]))
    phi = mixed(q, p["shape_octaves"], p["shape_worley"], layer.STREAM_SHAPE_PERLIN, layer.STREAM_SHAPE_WORLEY,
                False)
    phi = g.clamp01(g.madd(g.sub(phi, 0.5), layer.SHAPE_CONTRAST, 0.5))
    shape = g.div(g.sub(g.mul(phi, fade), g.sub(1.0, p["fill"])), p["fill"])
    es = p["erosion_scale_m"]
    r = g.vec(g.div(u, es), g.div(v, es), g.div(pz, es))
    erosion = g.mul(p["erosion_strength"], mixed(r, p["erosion_octaves"], p["erosion_worley"],
                                                 layer.STREAM_EROSION_PERLIN, layer.STREAM_EROSION_WORLEY, True))
    erosion = g.switch(g.math("GREATER_THAN", p["erosion_octaves"], 0.5), 0.0, erosion)
    d = g.mul(g.clamp01(g.sub(shape, erosion)), g.math("GREATER_THAN", shape, 0.0))
    cov = g.coverage(common["Coverage"], common["Coverage Image"], common["Use Coverage Image"], common["Map Min"],
                     common["Map Max"], common["Wind Offset"])
    sigma = g.mul(g.mul(g.mul(cov, g.mul(p["sigma"], common["Density"])), d), inside)
    mu = g.lerp(p["mu_bottom"], p["mu_top"], h)
    g.output("Sigma", "FLOAT", sigma)
    g.output("Sigma Mu", "FLOAT", g.mul(sigma, mu))
    return tree


def genre_group_name(genre, species):
    return PREFIX + (f"{genre} {species}" if species else genre).title()


def build_genre_group(genre, species, layer_group):
    """One genre's group: the layer group with this genre's defaults and noise number."""
    tree = new_tree(genre_group_name(genre, species))
    g = Graph(tree)
    node = g.node("GeometryNodeGroup")
    node.node_tree = layer_group
    defaults = genres.defaults(genre, species)
    for name, kind, default, doc in COMMON_INPUTS:
        if name == "Genre Number":
            node.inputs[name].default_value = genres.noise_number(genre, species)
            continue
        g.set(node.inputs[name], g.input(name, kind, default, description=doc))
    for name, sock in parameter_inputs(g, "layer", defaults).items():
        g.set(node.inputs[socket_label(name)], sock)
    g.output("Sigma", "FLOAT", node.outputs["Sigma"])
    g.output("Sigma Mu", "FLOAT", node.outputs["Sigma Mu"])
    return tree


def build_all():
    """The layer group and one group per modelled layer genre (and cumulus species)."""
    base = build_layer_group()
    out = {LAYER_GROUP: base}
    for genre, info in genres.modelled_genres().items():
        if genres.kind_of(genre) != "layer":
            continue
        for species in info.species:
            tree = build_genre_group(genre, species, base)
            out[tree.name] = tree
    return out
