"""The "Multigenre Cumulonimbus" group: one cell of ``addon/core/cumulonimbus.py`` as fields.

A hyperboloid tower around the cell's axis, with domain distortion, the anvil pushed downwind by the upper
wind, billows from completed Worley turbulence and the cirriform corolla; outputs Sigma and Sigma Mu.
"""
from ..addon.core import bake, genres, streams
from ..addon.core import cumulonimbus as cb
from .graph import Graph, new_tree
from .layer_genre import COMMON_INPUTS, parameter_inputs, socket_label

GROUP = "Multigenre Cumulonimbus"


def _profile_radius(g, z, p):
    """a sqrt(1 + ((z - z_w) / c)^2), c from the base radius below the waist and the anvil radius above."""
    a, zw = p["waist_radius_m"], p["waist_m"]

    def c_of(radius, height):
        k = g.math("MAXIMUM", g.div(radius, a), 1.0 + 1e-6)
        return g.div(g.math("MAXIMUM", height, 1e-3), g.math("SQRT", g.madd(k, k, -1.0)))
    below = c_of(p["base_radius_m"], g.sub(zw, p["base_m"]))
    above = c_of(p["anvil_radius_m"], g.sub(p["top_m"], zw))
    c = g.switch(g.lt(z, zw), above, below)
    t = g.div(g.sub(z, zw), c)
    return g.mul(a, g.math("SQRT", g.madd(t, t, 1.0)))


def build():
    tree = new_tree(GROUP)
    g = Graph(tree, rows=16)
    common = {name: g.input(name, kind, default, description=doc) for name, kind, default, doc in COMMON_INPUTS
              if name != "Genre Number"}
    density, offset, terrain, seed = (common[k] for k in ("Density", "Wind Offset", "Terrain Height", "Seed"))
    cov = g.coverage(common["Coverage"], common["Coverage Image"], common["Use Coverage Image"], common["Map Min"],
                     common["Map Max"], offset)
    species = genres.modelled_genres()["cumulonimbus"].default_species
    defaults = genres.defaults("cumulonimbus", species)
    stream0 = g.input("Cell Stream", "INT", streams.cell_stream(genres.noise_number("cumulonimbus", species), 0, 0),
                      description="(noise number * 64 + cell) * 8, as the core numbers")
    centre = g.input("Centre", "VECTOR", (0.0, 0.0, 0.0), description="Axis of the cell at the first frame (m)")
    upper = g.input("Upper Wind", "VECTOR", (0.0, 0.0, 0.0), description="Wind near the tropopause (m/s)")
    p = parameter_inputs(g, "cumulonimbus", defaults)

    def stream(s):
        return g.add(stream0, float(s))

    wx, wy, wz = g.xyz(g.position())
    ox, oy, _ = g.xyz(offset)
    x, y = g.sub(wx, ox), g.sub(wy, oy)
    z = g.sub(wz, g.mul(p["terrain_follow"], terrain))
    base, top = p["base_m"], p["top_m"]
    inside = g.mul(g.math("GREATER_THAN", g.sub(z, base), -1e-30), g.math("GREATER_THAN", g.sub(top, z), -1e-30))
    h = g.div(g.sub(z, base), g.sub(top, base))
    # Domain distortion (its vertical part fades out towards the flat base).
    inv = g.div(1.0, p["distortion_scale_m"])
    q = g.vmath("SCALE", g.vec(x, y, z), scale=inv)

    def bend(s):
        n = g.noise(g.vmath("ADD", q, g.random_offset(seed, stream(s), 0)))
        return g.mul(p["distortion_m"], g.madd(n, 2.0, -1.0))
    distorted = g.math("GREATER_THAN", p["distortion_m"], 0.0)
    dx = g.switch(distorted, 0.0, bend(cb.STREAM_DX))
    dy = g.switch(distorted, 0.0, bend(cb.STREAM_DY))
    dz = g.switch(distorted, 0.0, g.mul(h, bend(cb.STREAM_DZ)))
    px, py = g.add(x, dx), g.add(y, dy)
    pz = g.math("MINIMUM", g.math("MAXIMUM", g.add(z, dz), base), top)
    zw = p["waist_m"]
    t = g.div(g.sub(pz, zw), g.math("MAXIMUM", g.sub(top, zw), 1e-3))
    drift = g.mul(g.mul(g.mul(t, t), p["anvil_drift_s"]), g.math("GREATER_THAN", pz, zw))
    ux, uy, _ = g.xyz(upper)
    cx, cy, _ = g.xyz(centre)
    rx = g.sub(px, g.madd(ux, drift, cx))
    ry = g.sub(py, g.madd(uy, drift, cy))
    rho = g.math("SQRT", g.add(g.mul(rx, rx), g.mul(ry, ry)))
    r = _profile_radius(g, pz, p)
    # The tower: a soft edge, eroded by billows.
    s = g.math("MINIMUM", g.div(g.sub(r, rho), p["edge_m"]), 1.0)
    binv = g.div(1.0, p["billow_scale_m"])
    turb = g.octave_sum("worley", g.vmath("SCALE", g.vec(px, py, pz), scale=binv), p["billow_octaves"], 3.0, 0.33,
                        seed, stream(cb.STREAM_BILLOW), cb.MAX_OCTAVES)
    billows = g.mul(p["billow_strength"], g.sub(1.0, turb))
    billowed = g.mul(g.math("GREATER_THAN", p["billow_octaves"], 0.5),
                     g.math("GREATER_THAN", p["billow_strength"], 0.0))
    s = g.sub(s, g.switch(billowed, 0.0, billows))
    tower = g.mul(p["sigma"], g.clamp01(s))
    # The corolla: a streaked cirriform fringe in the anvil layer, from r out to corolla_factor * r.
    k = p["corolla_factor"]
    fade = g.sub(1.0, g.div(g.sub(rho, r), g.math("MAXIMUM", g.mul(g.sub(k, 1.0), r), 1e-3)))
    speed = g.math("SQRT", g.add(g.mul(ux, ux), g.mul(uy, uy)))
    calm = g.lt(speed, 1e-30)
    ax = g.switch(calm, g.div(ux, g.math("MAXIMUM", speed, 1e-30)), 1.0)
    ay = g.switch(calm, g.div(uy, g.math("MAXIMUM", speed, 1e-30)), 0.0)
    along = g.div(g.add(g.mul(px, ax), g.mul(py, ay)), g.mul(p["anvil_radius_m"], 8.0))
    across = g.div(g.sub(g.mul(py, ax), g.mul(px, ay)), p["anvil_radius_m"])
    streak = g.noise(g.vmath("ADD", g.vec(g.mul(along, 4.0), g.mul(across, 4.0), g.div(pz, p["anvil_thickness_m"])),
                             g.random_offset(seed, stream(cb.STREAM_COROLLA), 0)))
    corolla = g.mul(g.mul(p["corolla_sigma"], fade), g.clamp01(g.madd(streak, 2.0, -0.6)))
    in_anvil = g.mul(g.math("GREATER_THAN", pz, g.sub(top, p["anvil_thickness_m"])), g.lt(rho, g.mul(k, r)))
    corolla = g.mul(corolla, g.mul(in_anvil, g.math("GREATER_THAN", p["corolla_sigma"], 0.0)))
    in_tower = g.lt(rho, r)
    sigma = g.switch(in_tower, corolla, tower)
    sigma = g.mul(g.mul(g.mul(sigma, density), cov), inside)
    mu = g.lerp(p["mu_bottom"], p["mu_top"], h)
    g.output("Sigma", "FLOAT", sigma)
    g.output("Sigma Mu", "FLOAT", g.mul(sigma, mu))
    return tree


def cell_centres(sky, layer):
    """The cells of a cumulonimbus entry at the first frame (they move with the wind), as the bake places them."""
    p = bake.plan(sky)
    if p.cells is None:
        return []
    return [tuple(p.cells.centres[i] - p.cells.shifts[i]) for i, key in enumerate(p.cells.owners) if key == layer.key]


def set_inputs(node, sky, layer, index, centre):
    """Fill one cell node's inputs from a cumulonimbus entry of the sky."""
    for spec in genres.parameter_specs("cumulonimbus"):
        node.inputs[socket_label(spec.name)].default_value = layer.params[spec.name]
    node.inputs["Cell Stream"].default_value = streams.cell_stream(layer.number, index, 0)
    node.inputs["Centre"].default_value = (centre[0], centre[1], 0.0)
    node.inputs["Upper Wind"].default_value = (*sky.wind.upper_velocity, 0.0)
