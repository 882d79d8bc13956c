"""The single-scattering sky-and-cloud renderer (Cortial et al. 2017, section 4), bpy-free.

``renderer.render(scene, settings)`` returns linear radiance and passes; the
Blender RenderEngine and the command line are thin layers over it.
"""
from __future__ import annotations

