"""The benchmark's own path tracer (the converged reference where Cycles' 1024 bounces are too few) against the
plane-parallel Monte Carlo of a homogeneous slab, which shares no code with it."""
import math

import numpy as np
import pytest

from benchmarks import path_tracer
from benchmarks.plane_parallel import slab_radiance

TAU, THICKNESS, VOXEL, WIDTH = 4.0, 1000.0, 100.0, 24000.0
SUN_ELEVATION, G = 45.0, 0.85


def slab_image(eye_z: float, looking_up: bool, bounces: int | None, samples: int = 8192) -> tuple[float, float]:
    """Mean radiance of an 8 x 8 image of the middle of a wide slab, straight down from above or up from below,
    and its standard error (the pixels are independent)."""
    n, layers = int(WIDTH / VOXEL), int(THICKNESS / VOXEL)
    density = np.full((n, n, layers), TAU / THICKNESS, np.float32)
    origin = np.array([-WIDTH / 2 + VOXEL / 2, -WIDTH / 2 + VOXEL / 2, 1000.0 + VOXEL / 2])
    rotation = np.diag([1.0, -1.0, -1.0]) if looking_up else np.eye(3)         # the camera looks down its -z
    e = np.radians(SUN_ELEVATION)
    sun = np.array([0.0, np.cos(e), np.sin(e)])
    image = path_tracer.render(density, origin, VOXEL, np.array([0.0, 0.0, eye_z]), rotation, 0.05, 8, 8, sun,
                               np.radians(0.27), G, samples, bounces, seed=3)
    assert np.isfinite(image).all() and image.min() >= 0.0
    return float(image.mean()), float(image.std() / np.sqrt(image.size))


@pytest.fixture(scope="module")
def reference():
    return slab_radiance(TAU, G, SUN_ELEVATION, np.array([[0.0, 0.0, 1.0]]), photons=400_000)


@pytest.mark.parametrize("below", [False, True])
def test_the_path_tracer_gives_a_slabs_scattered_radiance(reference, below):
    key = "transmitted" if below else "reflected"
    expected, error = reference[key][0], reference[f"{key}_error"][0]
    measured, own_error = slab_image(500.0 if below else 4000.0, looking_up=below, bounces=None)
    # Measured: within 1 % of the reference at 4096 samples in three seeds, each with a standard error of 0.8-1.5 %.
    assert measured == pytest.approx(expected, abs=0.01 * expected + 3.0 * math.hypot(error, own_error))


def test_the_path_tracers_bounces_count_as_cycles_volume_bounces():
    # Zero bounces: the sun's light scattered once (Cycles' single scattering), which the slab gives exactly.
    single = slab_radiance(TAU, G, SUN_ELEVATION, np.array([[0.0, 0.0, 1.0]]), photons=200_000, max_order=1)
    assert slab_image(4000.0, False, 0, 2048)[0] == pytest.approx(single["reflected"][0], rel=0.03)
    assert slab_image(4000.0, False, 2, 2048)[0] < 0.5 * slab_image(4000.0, False, None, 2048)[0]
