"""A small helper to write node trees as expressions: ``g.add(g.mul(a, 2.0), b)`` adds Math nodes and links.

Operands are output sockets or plain numbers (which become the input's default value).  Nodes are laid out
in columns by creation order, so a generated tree stays readable in the node editor.
"""
import bpy

from ..addon.core import streams

SOCKETS = {"FLOAT": "NodeSocketFloat", "INT": "NodeSocketInt", "BOOLEAN": "NodeSocketBool",
           "VECTOR": "NodeSocketVector", "GEOMETRY": "NodeSocketGeometry", "IMAGE": "NodeSocketImage"}


def new_tree(name, kind="GeometryNodeTree"):
    """A fresh, empty node group (an existing one of that name is emptied and reused)."""
    tree = bpy.data.node_groups.get(name)
    if tree is None:
        tree = bpy.data.node_groups.new(name, kind)
    tree.nodes.clear()
    tree.interface.clear()
    return tree


class Graph:
    def __init__(self, tree, rows=12):
        self.tree, self.nodes, self.links = tree, tree.nodes, tree.links
        self._count, self._rows = 0, rows
        self.group_in = self.node("NodeGroupInput")
        self.group_out = self.node("NodeGroupOutput")

    # ------------------------------------------------------------ structure
    def node(self, kind, **props):
        n = self.nodes.new(kind)
        for key, value in props.items():
            setattr(n, key, value)
        n.location = (220 * (self._count // self._rows), -160 * (self._count % self._rows))
        self._count += 1
        return n

    def input(self, name, kind="FLOAT", default=None, lo=None, hi=None, description=""):
        sock = self.tree.interface.new_socket(name, in_out="INPUT", socket_type=SOCKETS[kind])
        if default is not None:
            sock.default_value = default
        cast = int if kind == "INT" else float
        if lo is not None:
            sock.min_value = cast(lo)
        if hi is not None:
            sock.max_value = cast(min(hi, 2**31 - 1) if kind == "INT" else hi)
        sock.description = description
        return self.group_in.outputs[name]

    def output(self, name, kind, value):
        self.tree.interface.new_socket(name, in_out="OUTPUT", socket_type=SOCKETS[kind])
        self.set(self.group_out.inputs[name], value)

    def set(self, socket, value):
        if value is None:
            return
        if isinstance(value, bpy.types.NodeSocket):
            self.links.new(value, socket)
        else:
            socket.default_value = value

    # ------------------------------------------------------------ math
    def math(self, op, a, b=None, c=None, clamp=False):
        n = self.node("ShaderNodeMath", operation=op, use_clamp=clamp)
        for i, v in enumerate((a, b, c)):
            self.set(n.inputs[i], v)
        return n.outputs[0]

    def add(self, a, b):
        return self.math("ADD", a, b)

    def sub(self, a, b):
        return self.math("SUBTRACT", a, b)

    def mul(self, a, b):
        return self.math("MULTIPLY", a, b)

    def div(self, a, b):
        return self.math("DIVIDE", a, b)

    def clamp01(self, a):
        return self.math("ADD", a, 0.0, clamp=True)

    def lt(self, a, b):
        return self.math("LESS_THAN", a, b)

    def madd(self, a, b, c):
        """a * b + c"""
        return self.math("MULTIPLY_ADD", a, b, c)

    def lerp(self, a, b, t):
        return self.madd(self.sub(b, a), t, a)

    def smoothstep(self, e0, e1, x):
        """t = clamp((x - e0) / (e1 - e0)), t^2 (3 - 2t); a step at e1 when e1 <= e0."""
        width = self.math("MAXIMUM", self.sub(e1, e0), 1e-9)
        t = self.clamp01(self.div(self.sub(x, e0), width))
        return self.mul(self.mul(t, t), self.madd(t, -2.0, 3.0))

    def vec(self, x, y, z):
        n = self.node("ShaderNodeCombineXYZ")
        for i, v in enumerate((x, y, z)):
            self.set(n.inputs[i], v)
        return n.outputs[0]

    def xyz(self, v):
        n = self.node("ShaderNodeSeparateXYZ")
        self.set(n.inputs[0], v)
        return n.outputs[0], n.outputs[1], n.outputs[2]

    def vmath(self, op, a, b=None, scale=None):
        n = self.node("ShaderNodeVectorMath", operation=op)
        self.set(n.inputs[0], a)
        if b is not None:
            self.set(n.inputs[1], b)
        if scale is not None:
            self.set(n.inputs["Scale"], scale)
        return n.outputs[0]

    def switch(self, condition, if_false, if_true, kind="FLOAT"):
        n = self.node("GeometryNodeSwitch", input_type=kind)
        self.set(n.inputs["Switch"], condition)
        self.set(n.inputs["False"], if_false)
        self.set(n.inputs["True"], if_true)
        return n.outputs[0]

    def position(self):
        return self.node("GeometryNodeInputPosition").outputs[0]

    def coverage(self, value, image, use_image, map_min, map_max, offset):
        """Coverage as ``core.coverage``: ``value`` times the image's first channel over the map extent
        (Min to Max, metres), sampled at the position moved back by the wind offset; 0 beyond the map."""
        px, py, _ = self.xyz(self.position())
        ox, oy, _ = self.xyz(offset)
        x0, y0, _ = self.xyz(map_min)
        x1, y1, _ = self.xyz(map_max)
        u = self.div(self.sub(self.sub(px, ox), x0), self.sub(x1, x0))
        v = self.div(self.sub(self.sub(py, oy), y0), self.sub(y1, y0))
        tex = self.node("GeometryNodeImageTexture", interpolation="Linear", extension="CLIP")
        self.set(tex.inputs["Image"], image)
        self.set(tex.inputs["Vector"], self.vec(u, v, 0.0))
        red = self.xyz(tex.outputs["Color"])[0]
        return self.mul(value, self.switch(use_image, 1.0, red))

    # ------------------------------------------------------------ the core's noises
    def noise(self, v):
        """Blender's Noise Texture Fac, as ``core.noise.noise_texture``."""
        n = self.node("ShaderNodeTexNoise", noise_dimensions="3D", noise_type="FBM", normalize=True)
        n.inputs["Scale"].default_value = 1.0
        n.inputs["Detail"].default_value = 0.0
        n.inputs["Distortion"].default_value = 0.0
        self.set(n.inputs["Vector"], v)
        return n.outputs["Fac"]

    def completed_worley(self, v):
        """clamp(1 - F1), as ``core.noise.completed_worley``."""
        n = self.node("ShaderNodeTexVoronoi", voronoi_dimensions="3D", feature="F1", distance="EUCLIDEAN")
        n.inputs["Scale"].default_value = 1.0
        n.inputs["Randomness"].default_value = 1.0
        n.inputs["Detail"].default_value = 0.0
        self.set(n.inputs["Vector"], v)
        return self.math("SUBTRACT", 1.0, n.outputs["Distance"], clamp=True)

    def random_offset(self, seed, stream, octave):
        """The octave's offset vector, as ``core.noise.octave_offsets``: Random Value with ID from the stream."""
        parts = []
        for axis in range(3):
            ident = self.madd(self.madd(stream, float(streams.OCTAVES_PER_STREAM), float(octave)), float(streams.AXES),
                              float(axis))
            n = self.node("FunctionNodeRandomValue", data_type="FLOAT")
            n.inputs[2].default_value, n.inputs[3].default_value = 0.0, 1000.0     # the float Min and Max
            self.set(n.inputs["ID"], self.math("ROUND", ident))
            self.set(n.inputs["Seed"], seed)
            parts.append(n.outputs[1])
        return self.vec(*parts)

    def octave_sum(self, kind, q, octaves, lacunarity, gain, seed, stream, max_octaves):
        """Normalised octave sum of the Noise Texture (``"perlin"``) or completed Worley (``"worley"``):
        octave o at q * lacunarity^o + offset_o with weight gain^o, for o below ``octaves``; the octaves
        beyond are switched off (and not evaluated)."""
        total = 0.0
        for o in range(max_octaves):
            point = self.vmath("ADD", self.vmath("SCALE", q, scale=float(lacunarity) ** o),
                               self.random_offset(seed, stream, o))
            value = self.noise(point) if kind == "perlin" else self.completed_worley(point)
            term = self.switch(self.lt(float(o), octaves), 0.0, self.mul(value, float(gain) ** o))
            total = term if o == 0 else self.add(total, term)
        norm = self.div(self.sub(1.0, self.math("POWER", float(gain), octaves)), 1.0 - float(gain))
        return self.div(total, self.math("MAXIMUM", norm, 1e-9))
