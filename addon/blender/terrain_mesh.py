"""A sky file's terrain height map as a mesh object (Load Sky File), which the bake then follows as it follows
any terrain mesh: Blender reads terrain from a mesh, the sky file from an image."""
import bpy
import numpy as np

from ..core import maps

OBJECT_NAME = "Multigenre Terrain"
MAX_SIDE = 256          # cells along a side (the bake casts at most 256 x 256 rays at a terrain mesh)


def from_height_map(scene, heights, domain, metres_per_unit):
    """A grid mesh over the whole domain (edges included) with the map's heights (rows top to bottom, metres,
    sampled bilinearly as the bake samples it); made once, then its mesh is replaced."""
    rows, cols = heights.shape
    n_r, n_c = min(rows, MAX_SIDE) + 1, min(cols, MAX_SIDE) + 1
    xs, ys = np.linspace(*domain.x, n_c), np.linspace(domain.y[1], domain.y[0], n_r)
    z = maps.sample_map(heights, domain.x, domain.y, xs, ys).T
    gx, gy = np.meshgrid(xs, ys)
    verts = np.stack([gx, gy, z], -1).reshape(-1, 3) / metres_per_unit
    idx = np.arange(n_r * n_c).reshape(n_r, n_c)
    quads = np.stack([idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:], idx[:-1, :-1]], -1).reshape(-1, 4)
    mesh = bpy.data.meshes.new(OBJECT_NAME)
    mesh.from_pydata(verts.tolist(), [], quads.tolist())
    mesh.update()
    obj = bpy.data.objects.get(OBJECT_NAME)
    if obj is None or obj.type != "MESH":
        obj = bpy.data.objects.new(OBJECT_NAME, mesh)
    else:
        old, obj.data = obj.data, mesh
        if old.users == 0:
            bpy.data.meshes.remove(old)
    if obj.name not in scene.collection.all_objects:
        scene.collection.objects.link(obj)
    return obj
