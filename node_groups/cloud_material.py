"""The "Multigenre Cloud" volume material for Cycles.

The VDB's ``density`` grid holds sigma in 1/m.  Cycles integrates density per
Blender unit, so the material multiplies it by the metres in one unit
(``scene.unit_settings.scale_length``, kept live by a driver); the volume
object is scaled by the inverse, so the optical depth is the same whatever
the scene's unit scale.

mu, the model's ambient modulation, is not needed by a path tracer: Cycles gathers the sky's light
inside the cloud itself, which is what the engine's mu * A term approximates.  The material reads the
``mu`` grid only for an optional "Ambient Boost" (0 by default): an emission sigma * mu * boost * Ambient
Colour per metre, the engine's ambient term, for renders with too few volume bounces to brighten deep
cloud.  With boost 1 and the engine's ambient colour it adds exactly the engine's ambient in-scattering.
"""
import bpy

MATERIAL_NAME = "Multigenre Cloud"
METRES_PER_UNIT_NODE = "Metres per unit"
AMBIENT_BOOST_NODE = "Ambient Boost"
AMBIENT_COLOUR_NODE = "Ambient Colour"


def _drive_unit_scale(target, path, expression, scene, index=-1):
    fcurve = target.driver_add(path, index)
    driver = fcurve.driver
    driver.type = "SCRIPTED"
    var = driver.variables.new()
    var.name = "s"
    var.type = "SINGLE_PROP"
    var.targets[0].id_type = "SCENE"
    var.targets[0].id = scene
    var.targets[0].data_path = "unit_settings.scale_length"
    driver.expression = expression
    return fcurve


def build(scene):
    """Create (or return) the cloud material for ``scene``."""
    mat = bpy.data.materials.get(MATERIAL_NAME)
    if mat is not None:
        return mat
    mat = bpy.data.materials.new(MATERIAL_NAME)
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    vol = tree.nodes.new("ShaderNodeVolumePrincipled")
    vol.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    vol.inputs["Absorption Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    vol.inputs["Anisotropy"].default_value = 0.8
    vol.inputs["Density Attribute"].default_value = "density"
    scale = tree.nodes.new("ShaderNodeValue")
    scale.name = scale.label = METRES_PER_UNIT_NODE
    scale.outputs[0].default_value = scene.unit_settings.scale_length
    _drive_unit_scale(scale.outputs[0], "default_value", "s", scene)
    tree.links.new(scale.outputs[0], vol.inputs["Density"])
    tree.links.new(vol.outputs["Volume"], out.inputs["Volume"])
    _ambient_emission(tree, scale, vol)
    scale.location, vol.location, out.location = (-300, 0), (0, 0), (300, 0)
    return mat


def _ambient_emission(tree, scale, vol):
    """Emission strength = density * mu * metres per unit * boost; colour = the ambient colour."""
    density = tree.nodes.new("ShaderNodeAttribute")
    density.attribute_name = "density"
    mu = tree.nodes.new("ShaderNodeAttribute")
    mu.attribute_name = "mu"
    boost = tree.nodes.new("ShaderNodeValue")
    boost.name = boost.label = AMBIENT_BOOST_NODE
    boost.outputs[0].default_value = 0.0
    colour = tree.nodes.new("ShaderNodeRGB")
    colour.name = colour.label = AMBIENT_COLOUR_NODE
    colour.outputs[0].default_value = (0.35, 0.5, 0.8, 1.0)
    product = None
    for socket in (density.outputs["Fac"], mu.outputs["Fac"], scale.outputs[0], boost.outputs[0]):
        if product is None:
            product = socket
            continue
        m = tree.nodes.new("ShaderNodeMath")
        m.operation = "MULTIPLY"
        tree.links.new(product, m.inputs[0])
        tree.links.new(socket, m.inputs[1])
        product = m.outputs[0]
    tree.links.new(product, vol.inputs["Emission Strength"])
    tree.links.new(colour.outputs[0], vol.inputs["Emission Color"])
    for n, node in enumerate((density, mu, boost, colour)):
        node.location = (-600, -200 - 150 * n)


def render_every_voxel(volume):
    """Cycles leaves out of a volume's bounds every voxel under the Volume's Clipping, 0.001 by default, a
    threshold for densities near 1.  sigma in 1/m is 1e-4 to 1e-3 in a cirrostratus, and smaller still where
    two levels cross-fade: Cycles lost much of a thin sheet and drew dark lines along the levels' edges.  The
    bake stores no empty voxel, so 0 keeps what it wrote and nothing more."""
    volume.render.clipping = 0.0


def drive_object_scale(obj, scene):
    """Scale a volume object written in metres into scene units, following the unit scale."""
    for axis in range(3):
        _drive_unit_scale(obj, "scale", "1 / s", scene, axis)
