"""The noise kernels: parity with Blender's own nodes, octave sums, seeds, thread counts."""
import numba
import numpy as np
import pytest

from addon.core import noise


def _blender_node_values(bpy, points):
    """Evaluate Blender's Noise Texture Fac and Voronoi F1 distance at points, through Geometry Nodes."""
    mesh = bpy.data.meshes.new("noise_points")
    mesh.vertices.add(len(points))
    mesh.vertices.foreach_set("co", points.astype(np.float32).ravel())
    obj = bpy.data.objects.new("noise_points", mesh)
    bpy.context.scene.collection.objects.link(obj)
    tree = bpy.data.node_groups.new("noise_parity", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = tree.nodes, tree.links
    gin, gout, pos = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput"), nodes.new("GeometryNodeInputPosition")
    perlin = nodes.new("ShaderNodeTexNoise")
    perlin.noise_dimensions, perlin.noise_type, perlin.normalize = "3D", "FBM", True
    perlin.inputs["Scale"].default_value = 1.0
    perlin.inputs["Detail"].default_value = 0.0
    perlin.inputs["Distortion"].default_value = 0.0
    voronoi = nodes.new("ShaderNodeTexVoronoi")
    voronoi.voronoi_dimensions, voronoi.feature, voronoi.distance = "3D", "F1", "EUCLIDEAN"
    voronoi.inputs["Scale"].default_value = 1.0
    voronoi.inputs["Randomness"].default_value = 1.0
    voronoi.inputs["Detail"].default_value = 0.0
    store_p = nodes.new("GeometryNodeStoreNamedAttribute")
    store_v = nodes.new("GeometryNodeStoreNamedAttribute")
    store_p.inputs["Name"].default_value, store_v.inputs["Name"].default_value = "perlin", "voronoi"
    links.new(pos.outputs[0], perlin.inputs["Vector"])
    links.new(pos.outputs[0], voronoi.inputs["Vector"])
    links.new(gin.outputs[0], store_p.inputs["Geometry"])
    links.new(perlin.outputs["Fac"], store_p.inputs["Value"])
    links.new(store_p.outputs[0], store_v.inputs["Geometry"])
    links.new(voronoi.outputs["Distance"], store_v.inputs["Value"])
    links.new(store_v.outputs[0], gout.inputs[0])
    obj.modifiers.new("parity", "NODES").node_group = tree
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    out = {}
    for name in ("perlin", "voronoi"):
        values = np.empty(len(points), np.float32)
        evaluated.attributes[name].data.foreach_get("value", values)
        out[name] = values.astype(np.float64)
    return out


@pytest.fixture(scope="module")
def parity_points():
    rng = np.random.default_rng(2024)
    pts = np.concatenate([
        rng.uniform(-20.0, 20.0, (6000, 3)),          # around the origin, negative coordinates included
        rng.uniform(-1.0e5, 1.0e5, (6000, 3)),        # up to +-1e5, where Perlin wraps
        rng.choice([-1.0e5, 1.0e5], (200, 3)) + rng.uniform(-3, 3, (200, 3)),
    ])
    return pts.astype(np.float32).astype(np.float64)   # Blender positions are float32


def test_perlin_matches_blender_noise_texture(blender, parity_points):
    ref = _blender_node_values(blender, parity_points)["perlin"]
    ours = noise.noise_texture_points(parity_points)
    assert np.abs(ours - ref).max() <= 1e-4
    assert ref.std() > 0.05            # a real field, not a constant


def test_worley_matches_blender_voronoi_f1(blender, parity_points):
    ref = _blender_node_values(blender, parity_points)["voronoi"]
    ours = noise.worley_f1_points(parity_points)
    assert np.abs(ours - ref).max() <= 1e-4
    assert ref.std() > 0.05


def test_completed_worley_is_one_minus_f1_clamped():
    pts = np.random.default_rng(1).uniform(-50, 50, (5000, 3))
    f1 = noise.worley_f1_points(pts)
    cw = noise.completed_worley_points(pts)
    np.testing.assert_allclose(cw, np.clip(1 - f1, 0, 1))


@pytest.mark.parametrize("octaves", [1, 3, 6])
def test_octave_sums_are_normalised(octaves):
    pts = np.random.default_rng(octaves).uniform(-300, 300, (20000, 3))
    fbm = noise.fbm_perlin_points(pts, octaves=octaves)
    turb = noise.worley_turbulence_points(pts, octaves=octaves)
    for field in (fbm, turb):
        assert field.min() >= 0.0 and field.max() <= 1.0
        assert np.isfinite(field).all()


def test_one_octave_fbm_is_the_noise_texture_at_its_offset():
    pts = np.random.default_rng(3).uniform(-10, 10, (1000, 3))
    off = noise.octave_offsets(5, 2, 1)
    np.testing.assert_allclose(noise.fbm_perlin_points(pts, octaves=1, seed=5, stream=2),
                               noise.noise_texture_points(pts + off[0]), atol=1e-12)


def test_turbulence_uses_lacunarity_and_persistence():
    pts = np.random.default_rng(4).uniform(-10, 10, (1000, 3))
    off = noise.octave_offsets(0, 0, 2)
    expected = (noise.completed_worley_points(pts + off[0])
                + 0.33 * noise.completed_worley_points(3.0 * pts + off[1])) / 1.33
    np.testing.assert_allclose(noise.worley_turbulence_points(pts, octaves=2), expected, atol=1e-12)


def test_seed_changes_the_field_and_same_seed_repeats():
    pts = np.random.default_rng(5).uniform(-100, 100, (5000, 3))
    a = noise.fbm_perlin_points(pts, seed=1)
    b = noise.fbm_perlin_points(pts, seed=2)
    assert np.abs(a - b).mean() > 0.02
    np.testing.assert_array_equal(a, noise.fbm_perlin_points(pts, seed=1))


def test_same_bits_whatever_the_thread_count():
    pts = np.random.default_rng(6).uniform(-1e4, 1e4, (50000, 3))
    results = []
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        results.append((noise.fbm_perlin_points(pts, octaves=5), noise.worley_turbulence_points(pts)))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for a, b in zip(*results):
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("bad", [0, 13, 2.5])
def test_bad_octave_counts_are_rejected(bad):
    with pytest.raises(ValueError, match="octaves"):
        noise.fbm_perlin_points(np.zeros((1, 3)), octaves=bad)


def test_bad_point_arrays_are_rejected():
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        noise.perlin_points(np.zeros((4, 2)))


def test_brick_entry_point_matches_points():
    origin, h = (-12.5, 3.0, 100.25), 0.37
    brick = noise.on_brick(noise.worley_turbulence_points, origin, h, octaves=3, seed=4)
    assert brick.shape == (8, 8, 8)
    i, j, k = 5, 2, 7
    point = np.array([[origin[0] + i * h, origin[1] + j * h, origin[2] + k * h]])
    assert brick[i, j, k] == noise.worley_turbulence_points(point, octaves=3, seed=4)[0]
